"""The fused form of :func:`driftlab.learners.noise_scale.update_noise_scale` (numba).

The NumPy reference makes about ten passes over the ``(2, N)`` arrays (difference, square, clip,
the running mean, the variance); this loop makes one, with every expression in the reference's
order of operations (the clip level ``CLIP² v``, the factor ``1/κ`` as a product, the weight
``1 / min(max(n, 1), memory)``), so the two agree to the last bit.
"""

from __future__ import annotations

import numba
import numpy as np

from driftlab import simd
from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.noise_limits import CLIP, KAPPA, MIN_VARIANCE

_CAP = CLIP**2
_INV_KAPPA = 1.0 / KAPPA
_TWO_52, _TWO_52_BITS = 2.0**52, np.int64(0x4330000000000000)


@numba.njit(inline="always", **JIT_OPTIONS)
def steady_update(v, d, weight):  # pragma: no cover - compiled
    """One stream's estimate ``v`` of ``Var(d)`` after the difference ``d`` in the steady state
    (past the first ``memory`` differences, ``weight = 1/memory``): ``v + (min(d², CLIP² v)/κ − v)·weight``."""
    return v + (min(d * d, v * _CAP) * _INV_KAPPA - v) * weight


@numba.njit(inline="always", **JIT_OPTIONS)
def group_weight(count, i, memory):  # pragma: no cover - compiled
    """Streams ``i`` to ``i + LANES``: their counts as floats and the weight of their new difference
    (0 before the first, ``1 / min(max(n, 1), memory)`` after)."""
    c = simd.from_bits(simd.load(count, i) | _TWO_52_BITS) - _TWO_52  # the count as a float (0 ≤ c < 2^52)
    bounded = simd.where(1.0 > c, 1.0, c)
    return c, simd.where(c < 1.0, 0.0, 1.0 / simd.where(float(memory) < bounded, float(memory), bounded))


@numba.njit(inline="always", **JIT_OPTIONS)
def group_variance(e, c, weight, last, dvar, a, i):  # pragma: no cover - compiled
    """Streams ``i`` to ``i + LANES`` of axis ``a`` take the errors ``e`` (a vector; ``c``, ``weight`` of
    :func:`group_weight`): ``last`` and ``dvar`` updated in place, ``σ̂²`` returned."""
    d = e - simd.load(last, (a, i))
    d2 = d * d
    v = simd.load(dvar, (a, i))
    cap = v * _CAP
    t = simd.where(c < 2.0, d2, simd.where(d2 <= cap, d2, cap) * _INV_KAPPA)
    v = v + (t - v) * weight
    simd.store(dvar, (a, i), v)
    simd.store(last, (a, i), e)
    s = v * 0.5
    return simd.where(s >= MIN_VARIANCE, s, MIN_VARIANCE)


@numba.njit(**JIT_OPTIONS)
def update_rows(errors, count, last, dvar, memory, out, stop):  # pragma: no cover - compiled
    """:func:`update` of the streams up to ``stop`` (a multiple of ``LANES``) for errors as the learners
    take them, ``(N, 2)`` (a stream a row: its two columns read as vectors, :func:`driftlab.simd.load_pairs`);
    the same operations."""
    for i in range(0, stop, simd.LANES):
        e0, e1 = simd.load_pairs(errors, i)
        c, weight = group_weight(count, i, memory)
        simd.store(out, (0, i), group_variance(e0, c, weight, last, dvar, 0, i))
        simd.store(out, (1, i), group_variance(e1, c, weight, last, dvar, 1, i))


@numba.njit(**JIT_OPTIONS)
def update(errors, count, last, dvar, memory, out):  # pragma: no cover - compiled
    """In place, for flat arrays: ``errors``, ``last``, ``dvar``, ``out`` ``(2, N)``; ``count`` ``(N,)``.
    Sixteen streams at a time in explicit vectors (:mod:`driftlab.simd`: the loop's branches and its
    integer count kept the compiler's loop scalar, 1.3 ns a value), the last ``N mod 16`` one by one;
    the same operations either way."""
    streams = count.shape[0]
    whole = streams - streams % simd.LANES
    for i in range(0, whole, simd.LANES):
        c, weight = group_weight(count, i, memory)
        simd.store(out, (0, i), group_variance(simd.load(errors, (0, i)), c, weight, last, dvar, 0, i))
        simd.store(out, (1, i), group_variance(simd.load(errors, (1, i)), c, weight, last, dvar, 1, i))
    for a in range(2):
        for i in range(whole, streams):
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
