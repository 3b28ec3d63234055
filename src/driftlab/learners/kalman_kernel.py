"""The fused form of :class:`~driftlab.learners.kalman.Kalman`'s adaptive step (numba).

The NumPy reference (:meth:`Kalman._step <driftlab.learners.kalman.Kalman._step>`) is the
definition; it makes some forty passes over the ``(2, N)`` arrays.  Here the same step, in the
steady state (every stream past its first sample and its noise estimate's warm-up, where the
Gaussian predictives apply), is three loops, with the exponential in between done by NumPy in
single precision exactly as the reference does it:

1. :func:`prepare` — per axis: the innovation, ``S₀``, ``1/S₀``, ``D``, the innovation the state
   moves by (clipped by Huber's ψ when ``clip`` is finite), ``z²``; per stream the product of
   ``S_J/S₀`` and the sum of ``z² D`` over the axes;
2. :func:`weigh` — per stream: the prior odds against a jump and the exponent ``−Σ z² D / 2``;
3. :func:`finish` — ``π``, the gain, the new estimate, its variance and the correction.

Every expression is written in the reference's order of operations, so the two agree to the
last bit (``tests/test_learners_new.py``).  Arrays are flat: ``(2, N)`` per axis, ``(N,)`` per
stream, the correction ``(N, 2)``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from driftlab.kernel import JIT_OPTIONS


@numba.njit(**JIT_OPTIONS)
def prepare(e, x, p, r, jump_ratio, clip, moved, inv0, d, z2, ratio, u):  # pragma: no cover - compiled
    streams = e.shape[1]
    for a in range(2):
        if clip < math.inf:
            for i in range(streams):
                s0 = p[a, i] + 1.0
                i0 = 1.0 / s0
                d[a, i] = i0 - 1.0 / (s0 + jump_ratio)
                inv0[a, i] = i0
                sd = math.sqrt(1.0 / r[a, i] / s0)
                psi = min(max((e[a, i] - x[a, i]) * sd, -clip), clip)
                moved[a, i] = psi / sd
                z2[a, i] = psi * psi * s0
        else:
            for i in range(streams):
                s0 = p[a, i] + 1.0
                i0 = 1.0 / s0
                d[a, i] = i0 - 1.0 / (s0 + jump_ratio)
                inv0[a, i] = i0
                nu = e[a, i] - x[a, i]
                moved[a, i] = nu
                z2[a, i] = nu * nu * (1.0 / r[a, i])
    for i in range(streams):
        ratio[i] = (inv0[0, i] * jump_ratio + 1.0) * (inv0[1, i] * jump_ratio + 1.0)
        u[i] = z2[0, i] * d[0, i] + z2[1, i] * d[1, i]


@numba.njit(**JIT_OPTIONS)
def weigh(ratio, u, jump, stay, jump_probability, odds, exponent):  # pragma: no cover - compiled
    half = np.float32(-0.5)
    for i in range(ratio.shape[0]):
        c = jump[i] * stay + jump_probability
        odds[i] = math.sqrt(ratio[i]) * ((1.0 - c) / c)
        exponent[i] = np.float32(u[i]) * half


@numba.njit(**JIT_OPTIONS)
def finish(odds, exponent, jump, spread, moved, inv0, d, z2, x, p, correction):  # pragma: no cover - compiled
    streams = odds.shape[0]
    for i in range(streams):
        pi = 1.0 / (odds[i] * np.float64(exponent[i]) + 1.0)
        jump[i] = pi
        spread[i] = (1.0 - pi) * pi
    for a in range(2):
        for i in range(streams):
            dd = d[a, i]
            gain = dd * jump[i] - inv0[a, i] + 1.0
            p[a, i] = gain + dd * dd * z2[a, i] * spread[i]
            x[a, i] = x[a, i] + moved[a, i] * gain
    for i in range(streams):
        correction[i, 0] = x[0, i]
        correction[i, 1] = x[1, i]
