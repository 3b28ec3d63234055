"""Scalar forms of :mod:`driftlab.geometry`'s helpers for the fused kernels (numba; the
convention of :mod:`driftlab.kernel`): one vector's length and whether it is within a radius,
its angle, and the wrap of an angle the kernels compute, each written to give the NumPy
reference's result to the bit."""

from __future__ import annotations

import math

import numba

from driftlab.geometry import ATAN_MOREBITS, ATAN_P, ATAN_Q
from driftlab.kernel import JIT_OPTIONS

_P0, _P1, _P2, _P3, _P4 = ATAN_P
_Q0, _Q1, _Q2, _Q3, _Q4 = ATAN_Q
_NEAR_LO, _NEAR_HI = 1.0 - 2.0**-40, 1.0 + 2.0**-40


@numba.njit(**JIT_OPTIONS)
def length(x, y):
    """:func:`driftlab.geometry.length` of ``(x, y)``: ``sqrt(x² + y²)``."""
    return math.sqrt(x * x + y * y)


@numba.njit(inline="always", **JIT_OPTIONS)
def within(x, y, r):
    """``length(x, y) <= r``, exactly, without the square root unless ``x² + y²`` is within a
    relative 2⁻⁴⁰ of ``r²`` (a comparison waiting on a square root stalls the loop).  Below
    ``r²(1 − 2⁻⁴⁰)`` the rounded root is below ``r`` and above ``r²(1 + 2⁻⁴⁰)`` above it: the
    roundings of ``r²``, of its bounds and of the root move them by a few 2⁻⁵³ only.  NaN is
    not within any radius, nothing within a negative one, as with the root."""
    s = x * x + y * y
    rr = r * r
    if s < rr * _NEAR_LO:
        return r >= 0.0
    if s > rr * _NEAR_HI:
        return False
    return math.sqrt(s) <= r


@numba.njit(inline="always", **JIT_OPTIONS)
def atan2(y, x):
    """:func:`driftlab.geometry.atan2`, operation for operation (inlined: no libm call)."""
    if x != x or y != y:
        return x + y
    ax, ay = abs(x), abs(y)
    steep = ay > ax
    num = ax if steep else ay
    den = ay if steep else ax
    t = num / den if den > 0.0 else 0.0
    big = t > 0.66
    u = (t - 1.0) / (t + 1.0) if big else t
    z = u * u
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    r = u * (z * p / q) + u
    a = (math.pi / 4 + (r + 0.5 * ATAN_MOREBITS)) if big else r
    a = (math.pi / 2 + ATAN_MOREBITS - a) if steep else a
    a = (math.pi - a) if math.copysign(1.0, x) < 0.0 else a
    return math.copysign(a, y)


@numba.njit(**JIT_OPTIONS)
def remainder(x, b):
    """``np.remainder(x, b)`` for ``b > 0`` (NumPy's sign rules, ``+0.0`` for a zero result), with
    ``−b < x < 2b`` — every angle the kernels wrap — done without ``fmod``: there ``fmod(x, b)``
    is ``x``, or ``x − b`` exactly for ``b <= x < 2b`` (Sterbenz's lemma)."""
    if 0.0 < x < b:
        return x
    if -b < x < 0.0:
        return x + b
    if b <= x < 2.0 * b:
        return x - b
    if x == 0.0:
        return 0.0
    return x % b
