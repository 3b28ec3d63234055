"""The fused form of :class:`~driftlab.learners.heading.Heading`'s step (numba).

The NumPy reference (:meth:`Heading._learn <driftlab.learners.heading.Heading._learn>`) is the
definition.  At 10,000 streams its cost is mostly ``np.arctan2`` (a scalar libm call per
stream) and the complex arithmetic's passes; this loop does the whole step per stream, with the
angle from :func:`driftlab.geometry_kernel.atan2` — Cephes' double-precision arctangent
(S. L. Moshier, *Cephes Math Library*, ``atan.c``), written out and inlined, the one the arena's
kernels use (``docs/decisions.md``, decision 30) — and the gain's modulus as
``√(re² + im²)``.  Both agree with NumPy's ``arctan2`` and ``abs`` to a couple of units in the
last place, so the two forms agree to rounding (1e-13).
"""

from __future__ import annotations

import math

import numba

from driftlab.geometry_kernel import atan2
from driftlab.kernel import JIT_OPTIONS


@numba.njit(**JIT_OPTIONS)
def learn(errors, command, length, forgetting, clip, num, den, correction):  # pragma: no cover - compiled
    """In place, per stream: ``errors``, ``command``, ``num`` (re, im), ``correction`` ``(N, 2)``;
    ``den`` ``(N,)``; ``command`` of shape ``(0, 2)`` means ``(length, 0)`` for every stream."""
    streams = den.shape[0]
    clip2 = clip * clip
    if command.shape[0] == 0:
        for i in range(streams):
            _update(i, length, 0.0, length * length, errors, forgetting, clip2, num, den, correction)
    else:
        for i in range(streams):
            cx, cy = command[i, 0], command[i, 1]
            _update(i, cx, cy, cx * cx + cy * cy, errors, forgetting, clip2, num, den, correction)
    for i in range(streams):  # the turn and the gain: a loop of its own, free of the update's branches
        gx, gy = correction[i, 0], correction[i, 1]
        correction[i, 0] = atan2(gy, gx)
        correction[i, 1] = math.sqrt(gx * gx + gy * gy) - 1.0


@numba.njit(inline="always", **JIT_OPTIONS)
def _update(i, cx, cy, c2, errors, forgetting, clip2, num, den, correction):  # pragma: no cover - compiled
    """One stream's sums ``N``, ``D``; ``ĝ = N/D`` left in ``correction[i]`` (for the turn and gain)."""
    ox, oy = cx - errors[i, 0], cy - errors[i, 1]  # the observed displacement o = c − e
    d = den[i]
    known = d > 0.0
    inv = 1.0 / d if known else 0.0
    gx = num[i, 0] * inv if known else 1.0
    gy = num[i, 1] * inv if known else 0.0
    rx = ox - (gx * cx - gy * cy)  # ρ c = o − ĝ c
    ry = oy - (gx * cy + gy * cx)
    r2 = rx * rx + ry * ry
    weight = c2 / (r2 if r2 >= 1e-300 else 1e-300) * clip2
    weight = math.sqrt(weight if weight <= 1.0 else 1.0)
    nx = num[i, 0] * forgetting + (ox * cx + oy * cy) * weight  # N ← λ N + w o c̄
    ny = num[i, 1] * forgetting + (oy * cx - ox * cy) * weight
    d = d * forgetting + weight * c2  # D ← λ D + w |c|²
    num[i, 0], num[i, 1], den[i] = nx, ny, d
    known = d > 0.0
    inv = 1.0 / d if known else 0.0
    correction[i, 0] = nx * inv if known else 1.0
    correction[i, 1] = ny * inv if known else 0.0


@numba.njit(inline="always", **JIT_OPTIONS)
def _cos_sin(x):  # pragma: no cover - compiled
    """``(cos x, sin x)`` for |x| ≤ 2π without a libm call (so that the loop vectorises): Taylor to
    x⁸ / x⁹ on x/64, then six double-angle steps (relative error ~1e-14)."""
    u = x * (1.0 / 64.0)
    z = u * u
    c = 1.0 - z * (0.5 - z * (1.0 / 24 - z * (1.0 / 720 - z * (1.0 / 40320))))
    s = u * (1.0 - z * (1.0 / 6 - z * (1.0 / 120 - z * (1.0 / 5040 - z * (1.0 / 362880)))))
    for _ in range(6):
        c, s = c * c - s * s, 2.0 * s * c
    return c, s


@numba.njit(**JIT_OPTIONS)
def learn_drift(errors, command, length, forgetting, clip, rate_unit, gain, angle, heading, correction,
                split):  # pragma: no cover - compiled
    """:class:`~driftlab.learners.heading_drift.HeadingDrift`'s step, in place: ``errors``,
    ``command`` (``(0, 2)``: ``(length, 0)`` for all), ``correction`` ``(N, 2)``; ``gain``
    ``(2, N)``, ``angle`` ``(5, N)``, ``heading`` ``(3, N)`` (component-first); ``split``: a
    ``(4, N)`` scratch array.  The ``(N, 2)`` inputs are first copied axis-first into ``split``
    (interleaved loads keep the main loop from vectorising), then one loop does the whole step per
    stream (:func:`_drift_step`, on scalars: the state is read once and written once), then the
    correction is interleaved."""
    streams = gain.shape[1]
    default = command.shape[0] == 0
    e0, e1, c0, c1 = split[0], split[1], split[2], split[3]
    for i in range(streams):
        e0[i] = errors[i, 0]
        e1[i] = errors[i, 1]
    if not default:
        for i in range(streams):
            c0[i] = command[i, 0]
            c1[i] = command[i, 1]
    g0, g1 = gain[0], gain[1]
    a00, a01, a11, b0, b1 = angle[0], angle[1], angle[2], angle[3], angle[4]
    theta, cos_h, sin_h = heading[0], heading[1], heading[2]
    h = 1.0 / rate_unit
    inv_l2 = 1.0 / (length * length)
    if default:  # the default's |c|² and 1/|c|² are the loop's constants
        c2 = length * length
        inv_c2 = 1.0 / (c2 if c2 > 0.0 else 1.0)
        for i in range(streams):
            (g0[i], g1[i], a00[i], a01[i], a11[i], b0[i], b1[i], theta[i], cos_h[i], sin_h[i],
             c1[i]) = _drift_step(e0[i], e1[i], length, 0.0, c2, inv_c2, g0[i], g1[i], a00[i], a01[i], a11[i],
                                  b0[i], b1[i], theta[i], cos_h[i], sin_h[i], h, forgetting, clip, inv_l2)
    else:
        for i in range(streams):
            cx, cy = c0[i], c1[i]
            c2 = cx * cx + cy * cy
            inv_c2 = 1.0 / (c2 if c2 > 0.0 else 1.0)
            (g0[i], g1[i], a00[i], a01[i], a11[i], b0[i], b1[i], theta[i], cos_h[i], sin_h[i],
             c1[i]) = _drift_step(e0[i], e1[i], cx, cy, c2, inv_c2, g0[i], g1[i], a00[i], a01[i], a11[i],
                                  b0[i], b1[i], theta[i], cos_h[i], sin_h[i], h, forgetting, clip, inv_l2)
    for i in range(streams):  # the interleaved (N, 2) stores in a loop of their own
        correction[i, 0] = theta[i]
        correction[i, 1] = c1[i]


@numba.njit(inline="always", **JIT_OPTIONS)
def _drift_step(ex, ey, cx, cy, c2, inv_c2, g0, g1, a00, a01, a11, b0, b1, theta, cos_h, sin_h, h, forgetting,
                clip, inv_l2):  # pragma: no cover - compiled
    """One stream's step of :func:`learn_drift` on scalars (no arrays: an inlined function with
    array arguments gets reference counting in the loop, which keeps it from vectorising).  Returns
    the new state and the correction's ``k − 1``."""
    # 1. the normal equations moved to this sample's time (τ → τ − 1 sample)
    b1 = b1 - h * b0
    a11 = a11 + (h * h * a00 - 2.0 * h * a01)
    a01 = a01 - h * a00
    # 2. the sample against the prediction: its angle off it, its weight, |y|
    ox, oy = cx - ex, cy - ey
    yx, yy = (ox * cx + oy * cy) * inv_c2, (oy * cx - ox * cy) * inv_c2
    inv_k = g0 / g1 if g0 > 0.0 and g1 > 0.0 else 1.0
    rx = (yx * cos_h + yy * sin_h) * inv_k
    ry = (yy * cos_h - yx * sin_h) * inv_k
    size = math.sqrt((rx - 1.0) * (rx - 1.0) + ry * ry)
    weight = c2 * inv_l2 * min(1.0, clip / max(size, 1e-300))
    observed = theta + atan2(ry, rx)
    g0 = g0 * forgetting + weight
    g1 = g1 * forgetting + weight * math.sqrt(yx * yx + yy * yy)
    a00 = a00 * forgetting + weight
    b0 = b0 * forgetting + weight * observed
    a01 = a01 * forgetting
    a11 = a11 * forgetting
    b1 = b1 * forgetting
    # 3. the next sample's heading, its rotor turned by the change, the correction
    det = a00 * a11 - a01 * a01
    inv_det = 1.0 / (det if det > 0.0 else 1.0)
    level = b0 / a00 if a00 > 0.0 else 0.0
    fit = (a11 * b0 - a01 * b1) * inv_det + (a00 * b1 - a01 * b0) * inv_det * h
    theta_next = fit if det > 0.0 else level
    cos_t, sin_t = _cos_sin(theta_next - theta)
    cos_n = cos_h * cos_t - sin_h * sin_t
    sin_n = sin_h * cos_t + cos_h * sin_t
    inv_norm = 1.0 / math.sqrt(cos_n * cos_n + sin_n * sin_n)
    k_minus_1 = (g1 / g0 if g0 > 0.0 else 1.0) - 1.0
    return g0, g1, a00, a01, a11, b0, b1, theta_next, cos_n * inv_norm, sin_n * inv_norm, k_minus_1
