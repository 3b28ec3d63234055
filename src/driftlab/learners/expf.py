"""Cephes' single-precision exponential, ``expf``, written out as NumPy float32 operations.

S. L. Moshier, *Cephes Math Library*, ``expf.c``: ``e^x = 2^k e^r`` with ``k`` the nearest integer
to ``x / ln 2`` and ``r = x − k ln 2`` (ln 2 in two parts, so that ``r`` is exact), ``|r| ≤ ln 2 / 2``,
and ``e^r ≈ 1 + r + r² P(r)`` with ``P`` of degree 5; relative error below 1e-7.  BOCPD takes its
predictives' exponential by it (:class:`~driftlab.learners.bocpd.BOCPD`) rather than by NumPy's
``exp``, whose vectorised float32 form a compiled loop cannot reproduce: its fused step
(:func:`driftlab.learners.bocpd_kernel.exp32`) computes the same float32 operations, so the two
agree to the bit (``docs/decisions.md``, decision 28).
"""

from __future__ import annotations

import numpy as np

_F32 = np.float32
LOG2E, C1, C2 = _F32(1.44269504088896341), _F32(0.693359375), _F32(-2.12194440e-4)
#: ``P``'s coefficients, the highest power first.
P = tuple(_F32(c) for c in (1.9875691500e-4, 1.3981999507e-3, 8.3334519073e-3, 4.1665795894e-2,
                            1.6666665459e-1, 5.0000001201e-1))
#: Below this ``e^x`` is below half the smallest sub-normal float32: the argument is clamped to it.
LOW = _F32(-104.0)
_TWO_M32 = _F32(2.0**-32)


def exp32(x: np.ndarray, work: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """``e^x``, element-wise, for a float32 array ``x ≤ 0``, in place (``x`` is returned).

    ``work``: two float32 arrays and an int32 one of ``x``'s shape, so that nothing is allocated.
    The power of two is applied as ``2^(k + 32)`` (its bit pattern) and then ``2^−32``: exact, then
    one rounding, as ``ldexp``'s, also where the result is sub-normal.
    """
    k, r, bits = work if work is not None else (np.empty_like(x), np.empty_like(x), np.empty(x.shape, np.int32))
    np.maximum(x, LOW, out=x)
    np.multiply(x, LOG2E, out=k)
    k += _F32(0.5)
    np.floor(k, out=k)  # the nearest integer to x / ln 2
    np.multiply(k, C1, out=r)
    np.subtract(x, r, out=r)
    np.multiply(k, C2, out=x)
    r -= x  # r = x − k ln 2
    np.copyto(bits, k, casting="unsafe")
    bits += 127 + 32
    bits <<= 23  # 2^(k + 32)
    np.multiply(r, P[0], out=x)  # Horner's scheme: ((((c₀ r + c₁) r + c₂) r + c₃) r + c₄) r + c₅
    for c in P[1:-1]:
        x += c
        x *= r
    x += P[-1]
    np.multiply(r, r, out=k)
    x *= k
    x += r
    x += _F32(1.0)  # e^r = 1 + r + r² P(r)
    x *= bits.view(np.float32)
    x *= _TWO_M32
    return x
