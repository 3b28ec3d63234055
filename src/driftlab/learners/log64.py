"""Cephes' double-precision natural logarithm, ``log``, written out as NumPy operations.

S. L. Moshier, *Cephes Math Library*, ``log.c``: ``x = 2^k f`` with ``f`` in ``[√½, √2)`` (from the
bits of ``x``), ``log x = k ln 2 + log(1 + g)`` with ``g = f − 1`` and
``log(1 + g) ≈ g − g²/2 + g³ P(g)/Q(g)`` (``P``, ``Q`` of degree 5, here evaluated by Estrin's
scheme; ``ln 2`` in two parts, so that ``k ln 2`` adds no rounding); within an ulp of ``log``.
(Cephes switches to another rational form for ``|k| > 2``; this one is as accurate there, and one
form keeps the loop free of branches.)
The Student-t BOCPD (:class:`~driftlab.learners.bocpd_t.StudentBOCPD`) takes its logarithms by it
rather than by NumPy's ``log``, which a compiled loop calls one value at a time: its fused step
(:func:`driftlab.learners.bocpd_t_kernel.log64`) computes the same operations four to a vector,
so the two agree to the bit.  For positive normal ``x`` (the only values it is given).
"""

from __future__ import annotations

import numpy as np

#: ``P``'s and ``Q``'s coefficients, the highest power first (``Q`` is monic: its leading 1 left out).
P = (1.01875663804580931796e-4, 4.97494994976747001425e-1, 4.70579119878881725854e0, 1.44989225341610930846e1,
     1.79368678507819816313e1, 7.70838733755885391666e0)
Q = (1.12873587189167450590e1, 4.52279145837532221105e1, 8.29875266912776603211e1, 7.11544750618563894466e1,
     2.31251620126765340583e1)
#: ``ln 2 = C1 + C2``, ``C1`` with few bits (``k C1`` exact).
C1, C2 = 0.693359375, -2.121944400546905827679e-4
SQRT_HALF = 0.70710678118654752440
#: The bits of a float64: the exponent's shift and bias, the mask that keeps sign and fraction, and
#: the exponent of ``[½, 1)``.
EXPONENT_SHIFT, BIAS = 52, 1022
KEEP = np.int64(-0x7FF0000000000001)  # 0x800F_FFFF_FFFF_FFFF
HALF_EXPONENT = np.int64(1022 << 52)


def log64(x: np.ndarray) -> np.ndarray:
    """``log x``, element-wise, for a float64 array of positive normal numbers (a new array)."""
    bits = np.ascontiguousarray(x, dtype=np.float64).view(np.int64)
    k = ((bits >> EXPONENT_SHIFT) & 0x7FF) - BIAS  # x = 2^k f, f in [½, 1)
    f = ((bits & KEEP) | HALF_EXPONENT).view(np.float64)
    low = f < SQRT_HALF
    k = (k - low).astype(np.float64)
    g = np.where(low, f + f, f) - 1.0  # f in [√½, √2), less 1
    z = g * g
    z2 = z * z  # P and Q by Estrin's scheme: shorter chains of dependent operations than Horner's
    p = (P[0] * g + P[1]) * z2 + ((P[2] * g + P[3]) * z + (P[4] * g + P[5]))
    q = (g + Q[0]) * z2 + ((Q[1] * g + Q[2]) * z + (Q[3] * g + Q[4]))
    y = g * (z * p / q)
    y = y + k * C2
    y = y - z * 0.5
    return (g + y) + k * C1
