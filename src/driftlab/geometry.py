"""Plane geometry on ``(..., 2)`` arrays: unit vectors and the path frame.

Arena frame: image pixels (or cm), x right, y down.  The **path frame** of a direction
``a`` has its first axis along ``a`` and its second axis ``perp(a)``, ``a`` turned by +90°
from +x toward +y — with y down, that is to the *right* of the direction of travel.  It is
the frame of the thesis's motion analysis (§4.1: x along the drive direction, y lateral).
"""

from __future__ import annotations

import numpy as np


def norm(v: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis."""
    return np.hypot(v[..., 0], v[..., 1])


def unit(v: np.ndarray) -> np.ndarray:
    """``v / |v|``; zero vectors give (1, 0) so that a direction is always defined."""
    return _divide(v, norm(v))


def _divide(v: np.ndarray, size: np.ndarray) -> np.ndarray:
    """``v / size``, (1, 0) where ``size`` is not positive (zero or NaN vectors)."""
    size = size[..., None]
    safe = np.where(size > 0, size, 1.0)
    return np.where(size > 0, v / safe, np.array([1.0, 0.0]))


def length(v: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis as ``sqrt(x² + y²)``: :func:`norm` without ``hypot``'s
    guard against overflow, the same to an ulp at arena scales and several times cheaper.  The
    per-frame arena step (controller, pass stream) uses it, so that its fused kernels can
    compute the very same numbers."""
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])


#: Cephes' arctangent (S. L. Moshier, *Cephes Math Library*, ``atan.c``): the coefficients of its
#: rational approximation ``atan(u) ≈ u + u·z·P(z)/Q(z)``, ``z = u²``, and ``π/2 − float(π/2)``.
ATAN_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
          -1.228866684490136173410e2, -6.485021904942025371773e1)
ATAN_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
          4.853903996359136964868e2, 1.945506571482613964425e2)
ATAN_MOREBITS = 6.123233995736765886130e-17


def atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``atan2(y, x)`` in (−π, π], written out (``docs/decisions.md`` decision 30): Cephes'
    arctangent of ``t = min(|x|, |y|) / max(|x|, |y|) ≤ 1`` (for ``t > 0.66`` that of
    ``(t − 1)/(t + 1)`` plus π/4), then the octant: ``π/2 − a`` where ``|y| > |x|``, ``π − a``
    where ``x < 0`` (or −0), the sign of ``y``; NaN where ``x`` or ``y`` is.  Within a couple of units in
    the last place of libm's ``atan2`` (NumPy's ``arctan2``); the fused kernels compute the same
    operations (:func:`driftlab.geometry_kernel.atan2`), inlined instead of a libm call, so the
    two agree to the bit.  For finite ``x``, ``y``."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ax, ay = np.abs(x), np.abs(y)
    steep = ay > ax
    num, den = np.where(steep, ax, ay), np.where(steep, ay, ax)
    t = np.divide(num, den, out=np.zeros(np.broadcast(num, den).shape), where=den > 0.0)
    big = t > 0.66
    u = np.where(big, (t - 1.0) / (t + 1.0), t)
    z = u * u
    p = (((ATAN_P[0] * z + ATAN_P[1]) * z + ATAN_P[2]) * z + ATAN_P[3]) * z + ATAN_P[4]
    q = ((((z + ATAN_Q[0]) * z + ATAN_Q[1]) * z + ATAN_Q[2]) * z + ATAN_Q[3]) * z + ATAN_Q[4]
    r = u * (z * p / q) + u
    a = np.where(big, np.pi / 4 + (r + 0.5 * ATAN_MOREBITS), r)  # atan(t)
    a = np.where(steep, np.pi / 2 + ATAN_MOREBITS - a, a)
    a = np.where(np.signbit(x), np.pi - a, a)  # (x = −0 as libm: π for y = ±0)
    return np.where(np.isnan(x) | np.isnan(y), x + y, np.copysign(a, y))


def direction(v: np.ndarray) -> np.ndarray:
    """:func:`unit` with :func:`length`: ``v / |v|``, zero (or NaN) vectors give (1, 0)."""
    return _divide(v, length(v))


def perp(a: np.ndarray) -> np.ndarray:
    """``a`` turned by +90° (from +x toward +y): ``(−a_y, a_x)``."""
    return np.stack([-a[..., 1], a[..., 0]], axis=-1)


def to_path_frame(v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Components of ``v`` along the unit direction ``a`` and along ``perp(a)``."""
    return np.stack([v[..., 0] * a[..., 0] + v[..., 1] * a[..., 1],
                     -v[..., 0] * a[..., 1] + v[..., 1] * a[..., 0]], axis=-1)


def from_path_frame(w: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The arena vector whose path-frame components along ``a`` are ``w``."""
    return np.stack([w[..., 0] * a[..., 0] - w[..., 1] * a[..., 1],
                     w[..., 0] * a[..., 1] + w[..., 1] * a[..., 0]], axis=-1)
