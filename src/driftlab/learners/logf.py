"""Cephes' single-precision logarithm, ``logf``, and a ``log1p`` from it, written out as NumPy float32 operations.

S. L. Moshier, *Cephes Math Library*, ``logf.c``: ``x = 2^k f`` with ``f`` in ``[√½, √2)`` (from the
bits of ``x``), ``log x = k ln 2 + g − g²/2 + g³ P(g)`` with ``g = f − 1`` and ``P`` of degree 8 (here
evaluated by Estrin's scheme: shorter chains of dependent operations than Horner's; ``ln 2`` in
two parts, so that ``k ln 2`` adds no rounding); within two ulps of ``log``.  ``log1p32(t)`` is
``log u + c/u`` for ``u = 1 + t`` rounded and ``c = t − (u − 1)`` its rounding error, exact (the
correction term of fdlibm's ``log1p``, ``s_log1p.c``) — with ``1/u`` taken as ``2^−e``, ``u``'s
binary exponent, from its bits: ``c`` is below half an ulp of ``u``, so a factor within 2 of
``1/u`` leaves the result within rounding, and there is no division.  As accurate for the small
``t`` a long run's sample brings as for large: within 1.6 ulps of ``log1p`` from 10⁻³⁰ to 10³⁰
(Kahan's ``log u · t/(u − 1)``, the form before, within 2.3, and a division slower).

The Student-t BOCPD (:class:`~driftlab.learners.bocpd_t.StudentBOCPD`) takes its predictives'
logarithms by them; its fused step (:mod:`driftlab.learners.bocpd_t_kernel`) computes the same
operations sixteen to a vector, so the two agree to the bit.  ``log32`` of ``+inf`` is
``128 ln 2`` (finite: a hopeless sample's predictive stays a number); of positive normal numbers
otherwise.
"""

from __future__ import annotations

import numpy as np

_F32 = np.float32
#: ``P``'s coefficients, the highest power first.
P = tuple(_F32(c) for c in (7.0376836292e-2, -1.1514610310e-1, 1.1676998740e-1, -1.2420140846e-1,
                            1.4249322787e-1, -1.6668057665e-1, 2.0000714765e-1, -2.4999993993e-1,
                            3.3333331174e-1))
#: ``ln 2 = C1 + C2``, ``C1`` with few bits (``k C1`` exact).
C1, C2 = _F32(0.693359375), _F32(-2.12194440e-4)
SQRT_HALF = _F32(0.707106781186547524)
#: The bits of a float32: the exponent's field, the mask keeping sign and fraction, the exponent of
#: ``[½, 1)``; and ``2^23`` as a float and its bits (the exponent field read as a float by them).
EXPONENT_SHIFT, EXPONENT_FIELD, BIAS = 23, 0xFF, _F32(126.0)
KEEP = np.int32(-0x7F800001)  # 0x807F_FFFF
HALF_EXPONENT = np.int32(0x3F000000)
TWO_23, TWO_23_BITS = _F32(2.0**23), np.int32(0x4B000000)
#: The largest ``t`` :func:`log1p32` takes as it is (larger: this; its log is 69).
T_MAX = _F32(1e30)
#: float32's least and largest positive normal numbers (where one logarithm of a product will do).
TINY_NORMAL, LARGEST = np.finfo(np.float32).tiny, np.finfo(np.float32).max
#: The bits of ``2^−e`` for a float32 of exponent ``e`` in ``[1, 2)``: this less its exponent field.
RECIPROCAL_EXPONENT = np.int32(254 << EXPONENT_SHIFT)
EXPONENT_BITS = np.int32(EXPONENT_FIELD << EXPONENT_SHIFT)


def log32(x: np.ndarray) -> np.ndarray:
    """``log x``, element-wise, for a float32 array of positive normal numbers or ``+inf`` (a new array)."""
    bits = np.ascontiguousarray(x, dtype=np.float32).view(np.int32)
    exponent = (((bits >> EXPONENT_SHIFT) & EXPONENT_FIELD) | TWO_23_BITS).view(np.float32) - TWO_23
    f = ((bits & KEEP) | HALF_EXPONENT).view(np.float32)  # x = 2^(e + 1) f, f in [½, 1)
    low = f < SQRT_HALF
    k = exponent - BIAS - np.where(low, _F32(1.0), _F32(0.0))
    g = np.where(low, f + f, f) - _F32(1.0)  # f in [√½, √2), less 1
    z = g * g
    z2 = z * z
    p = (((P[0] * g + P[1]) * z + (P[2] * g + P[3])) * z2 + ((P[4] * g + P[5]) * z + (P[6] * g + P[7]))) * g + P[8]
    y = p * g * z
    y = y + k * C2
    y = y - z * _F32(0.5)
    return g + y + k * C1


def log1p32(t: np.ndarray) -> np.ndarray:
    """``log(1 + t)``, element-wise, for a float32 array of ``t ≥ 0`` (a new array; ``t`` above
    :data:`T_MAX` taken as it)."""
    t = np.minimum(np.asarray(t, dtype=np.float32), T_MAX)
    u = t + _F32(1.0)
    c = t - (u - _F32(1.0))  # u's rounding error, exact
    scale = (RECIPROCAL_EXPONENT - (u.view(np.int32) & EXPONENT_BITS)).view(np.float32)  # 2^−e, within 2 of 1/u
    return log32(u) + c * scale
