"""The fused form of :class:`~driftlab.learners.cusum.Cusum`'s step up to the alarm test (numba).

The NumPy reference (:meth:`Cusum._step <driftlab.learners.cusum.Cusum._step>`) is the
definition: some thirty passes over ``(2, N)`` and ``(2, 2, N)`` arrays, several of them through
the strided view of the correction, and the alarms handled on their flat indices.  This loop
does the same per stream and axis in one pass — the segment's mean, the standardised deviation,
the two cumulative sums, the errors since each sum was last 0, and an alarm where a sum passes
the threshold — in the reference's order of operations, so the two agree to the last bit.
"""

from __future__ import annotations

import math

import numba

from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.noise_limits import MIN_VARIANCE

_ROOT2 = math.sqrt(2.0)


@numba.njit(inline="always", **JIT_OPTIONS)
def _axis(a, i, x, inv_sd, on, drift, n, g, s, k, correction):  # pragma: no cover - compiled
    nn = n[a, i] + 1.0
    n[a, i] = nn
    mean = correction[i, a]
    mean = mean + (x - mean) / nn
    correction[i, a] = mean
    z = (x - mean) * inv_sd * on
    up = g[0, a, i] + z - drift
    down = g[1, a, i] - z - drift
    up = up if up >= 0.0 else 0.0
    down = down if down >= 0.0 else 0.0
    g[0, a, i] = up
    g[1, a, i] = down
    run_up = 1.0 if up > 0.0 else 0.0
    run_down = 1.0 if down > 0.0 else 0.0
    s[0, a, i] = (s[0, a, i] + x) * run_up
    s[1, a, i] = (s[1, a, i] + x) * run_down
    k[0, a, i] = (k[0, a, i] + 1.0) * run_up
    k[1, a, i] = (k[1, a, i] + 1.0) * run_down


@numba.njit(inline="always", **JIT_OPTIONS)
def _inv_sd(v):  # pragma: no cover - compiled
    """``√2 / √max(v, 2 MIN_VARIANCE)``: ``1/σ̂`` from the difference variance."""
    return _ROOT2 / math.sqrt(v if v >= 2 * MIN_VARIANCE else 2 * MIN_VARIANCE)


@numba.njit(**JIT_OPTIONS)
def step(e, count, start, noise_inv_sd, dvar, drift, threshold, min_samples, n, g, s, k, changes,
         correction):  # pragma: no cover - compiled
    """``e``, ``dvar``, ``n`` ``(2, N)``; ``g``, ``s``, ``k`` ``(2, 2, N)`` (side, axis); ``count``
    ``(N,)``; ``correction`` ``(N, 2)``; ``start``: the count from which the sums run;
    ``noise_inv_sd``: ``1/σ`` when it is given, else NaN (``σ̂`` from ``dvar``); ``changes``
    ``(2, N)`` the alarms so far.  Both axes of a stream in one iteration, so that the correction's
    pairs are written in order."""
    streams = count.shape[0]
    if noise_inv_sd == noise_inv_sd:
        for i in range(streams):
            on = 1.0 if count[i] >= start else 0.0
            _axis(0, i, e[0, i], noise_inv_sd, on, drift, n, g, s, k, correction)
            _axis(1, i, e[1, i], noise_inv_sd, on, drift, n, g, s, k, correction)
    else:
        for i in range(streams):
            on = 1.0 if count[i] >= start else 0.0
            _axis(0, i, e[0, i], _inv_sd(dvar[0, i]), on, drift, n, g, s, k, correction)
            _axis(1, i, e[1, i], _inv_sd(dvar[1, i]), on, drift, n, g, s, k, correction)
    # the alarms (rare): a scan of their own, so that the loops above stay free of the branch
    for a in range(2):
        for i in range(streams):
            up, down = g[0, a, i], g[1, a, i]
            if (up > threshold or down > threshold) and n[a, i] >= min_samples:
                side = 0 if up > threshold else 1  # the upper sum first when both alarm
                since = k[side, a, i]
                correction[i, a] = s[side, a, i] / (since if since >= 1.0 else 1.0)
                n[a, i] = since
                changes[a, i] += 1.0
                for j in range(2):
                    g[j, a, i] = 0.0
                    s[j, a, i] = 0.0
                    k[j, a, i] = 0.0
