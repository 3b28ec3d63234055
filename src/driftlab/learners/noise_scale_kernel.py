"""The fused form of :func:`driftlab.learners.noise_scale.update_noise_scale` (numba).

The NumPy reference makes about ten passes over the ``(2, N)`` arrays (difference, square, clip,
the running mean, the variance); this loop makes one, with every expression in the reference's
order of operations (the clip level ``CLIP² v``, the factor ``1/κ`` as a product, the weight
``1 / min(max(n, 1), memory)``), so the two agree to the last bit.
"""

from __future__ import annotations

import numba

from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.noise_limits import CLIP, KAPPA, MIN_VARIANCE

_CAP = CLIP**2
_INV_KAPPA = 1.0 / KAPPA


@numba.njit(inline="always", **JIT_OPTIONS)
def steady_update(v, d, weight):  # pragma: no cover - compiled
    """One stream's estimate ``v`` of ``Var(d)`` after the difference ``d`` in the steady state
    (past the first ``memory`` differences, ``weight = 1/memory``): ``v + (min(d², CLIP² v)/κ − v)·weight``."""
    return v + (min(d * d, v * _CAP) * _INV_KAPPA - v) * weight


@numba.njit(**JIT_OPTIONS)
def update(errors, count, last, dvar, memory, out):  # pragma: no cover - compiled
    """In place, for flat arrays: ``errors``, ``last``, ``dvar``, ``out`` ``(2, N)``; ``count`` ``(N,)``."""
    streams = count.shape[0]
    for a in range(2):
        for i in range(streams):
            c = count[i]
            d = errors[a, i] - last[a, i]
            d2 = d * d
            v = dvar[a, i]
            cap = v * _CAP
            t = (d2 if d2 <= cap else cap) * _INV_KAPPA
            if c < 2:
                t = d2
            weight = 0.0 if c < 1 else 1.0 / min(max(float(c), 1.0), float(memory))
            v = v + (t - v) * weight
            dvar[a, i] = v
            last[a, i] = errors[a, i]
            s = v * 0.5
            out[a, i] = s if s >= MIN_VARIANCE else MIN_VARIANCE
