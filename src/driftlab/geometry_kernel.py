"""Scalar forms of :mod:`driftlab.geometry`'s helpers for the fused kernels (numba; the
convention of :mod:`driftlab.kernel`): one vector's length, and the wrap of an angle the
kernels compute, each written to give NumPy's result to the bit."""

from __future__ import annotations

import math

import numba

from driftlab.kernel import JIT_OPTIONS


@numba.njit(**JIT_OPTIONS)
def length(x, y):
    """:func:`driftlab.geometry.length` of ``(x, y)``: ``sqrt(x² + y²)``."""
    return math.sqrt(x * x + y * y)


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
