"""The fused form of :class:`driftlab.learners.kalman_ar1.KalmanAR1`'s step (numba).

The NumPy reference makes some sixty passes over the ``(2, N)`` arrays (the two difference
variances, the correlation, the prediction, the gains, the covariance); this loop makes one,
in the steady state (every stream past its first ``memory`` samples: the noise estimates' weight
is ``1/memory``), with every expression in the reference's order of operations (the noise
estimates as :mod:`driftlab.learners.noise_scale_kernel` computes them), so the two agree to the
bit (``tests/test_learners_new.py``).
"""

from __future__ import annotations

import numba

from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.noise_limits import MIN_VARIANCE
from driftlab.learners.noise_scale_kernel import steady_update


@numba.njit(**JIT_OPTIONS)
def step(e, state, estimate, track_noise, correlation, max_correlation, drift_ratio,
         memory):  # pragma: no cover - compiled
    """In place, in the steady state (every stream past ``memory`` samples): ``e`` ``(2, N)``,
    ``state`` ``(rows, 2, N)``, the rows ``b, eps, pbb, pbe, pee`` and, with ``estimate`` or
    ``track_noise``, ``last1, last2, v1, v2`` (the noise's difference variances: for ``φ`` with
    ``estimate``, else ``φ = correlation``).  No branch in the loop but on the arguments: it runs
    in SIMD lanes.  It writes ``state`` alone (one array, no aliasing to rule out: a write to ``e``
    made it 3x slower; the shrinkage is the caller's), and ``track`` is derived here (as an
    argument of its own it, too, made the loop 3x slower)."""
    streams = e.shape[1]
    twice = 2.0 * drift_ratio
    weight = 1.0 / float(memory)
    track = estimate or track_noise
    for a in range(2):
        for i in range(streams):
            x = e[a, i]
            if track:
                previous = state[5, a, i]
                u1 = steady_update(state[7, a, i], x - previous, weight)
                u2 = steady_update(state[8, a, i], x - state[6, a, i], weight)
                state[7, a, i] = u1
                state[8, a, i] = u2
                state[5, a, i] = x
                state[6, a, i] = previous
            if estimate:
                phi = min(max(u2 / max(u1, MIN_VARIANCE) - 1.0, 0.0), max_correlation)
            else:
                phi = correlation
            q = phi / (1.0 - phi) * twice + drift_ratio
            p_bb = state[2, a, i] + q
            p_be = state[3, a, i] * phi
            phi2 = phi * phi
            p_ee = state[4, a, i] * phi2 + 1.0 - phi2
            predicted = phi * state[1, a, i]
            nu = x - state[0, a, i] - predicted
            num_b = p_bb + p_be
            num_e = p_be + p_ee
            inv_s = 1.0 / (num_b + num_e)
            k_b = num_b * inv_s
            k_e = num_e * inv_s
            state[2, a, i] = p_bb - num_b * k_b
            state[3, a, i] = p_be - num_b * k_e
            state[4, a, i] = p_ee - num_e * k_e
            state[0, a, i] = state[0, a, i] + k_b * nu
            state[1, a, i] = predicted + k_e * nu
