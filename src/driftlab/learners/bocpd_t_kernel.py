"""The fused form of :class:`~driftlab.learners.bocpd_t.StudentBOCPD`'s step (numba).

The NumPy reference (:meth:`StudentBOCPD._step <driftlab.learners.bocpd_t.StudentBOCPD._step>`) is
the definition; here the whole step is one call, :func:`step`: the errors axis-first and the noise
estimate (:func:`driftlab.learners.bocpd_kernel.prepare`, shared with BOCPD's kernel), then one
loop, :func:`_groups`, that takes the streams :data:`driftlab.simd.LANES` (eight) at a time in
explicit vectors (:mod:`driftlab.simd`) through the whole step:

1. per run: ``1/(κ + 1)``, the next ``A`` (looked up by the run's length in :func:`run_table`: the
   reference's recurrence tabulated once, a logarithm fewer per run and step), per axis
   ``β' = β + κ (e − m)²/(2κ')``; the logarithms of every run's ``β'_x β'_y`` and of a new run's
   ``β₀_x β₀_y`` by :func:`log64v` (Cephes' ``log``, the reference's
   :func:`~driftlab.learners.log64.log64` operation for operation), in a loop of their own; the
   log predictives ``A(n) + α log(β_x β_y) − (α + ½) log(β'_x β'_y)`` and their maximum;
2. the log predictives less it, their exponentials in single precision
   (:func:`driftlab.learners.bocpd_kernel.exp32v`) times the runs' probabilities, and their
   total; a stream whose total is below ``TINY`` is weighed in log space (:func:`_log_space_lane`,
   a rare scalar path, as the reference's);
3. the probabilities normalised and the estimate; the least and most probable run after the
   hazard and the pruning; every run grown — ``A``, ``κ``, ``log(β_x β_y)``, ``m``, ``β`` — or a
   new run in the least probable's place (selects, not branches); the correction.

A run of ``j`` samples has ``κ = κ₀ + j`` (``κ₀`` plus 1 ``j`` times, exactly as the reference adds
it) and ``A`` is a function of ``j`` alone, so the table's values are the reference's to the bit;
where eight streams hold a run longer than the table (``TABLE_MAX`` samples), their next ``A`` is
computed as the reference does.  The last ``N mod 8`` streams run on copies padded with the last
stream (:func:`driftlab.learners.bocpd_kernel.spare`).

Why by hand: a loop that does the whole step to many arrays is one the compiler leaves scalar, so
the earlier form of this kernel was some twenty loops along the streams, each over a few arrays;
here the step's values stay in registers and the level-1 cache from the first load of a stream's
state to the last store.  Eight streams a vector (two AVX2 registers of four) rather than four,
and the logarithms in a loop of their own, because the step is bound by the latency of its long
chains of operations (a logarithm's is some 25 deep): independent chains side by side keep the
processor busy (``docs/decisions.md``, decision 35).

Elementwise expressions are in the reference's order of operations; the sums over runs may be
added in another order than NumPy's, so the two agree to rounding (1e-12).  Arrays are flat:
``(slots, N)`` per run, ``(slots, 2, N)`` per run and axis, ``(2, N)`` per axis.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from driftlab import simd
from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.bocpd_kernel import estimate, exp32v, find_runs, grow_run, prepare, spare, store_correction
from driftlab.learners.log64 import BIAS, C1, C2, EXPONENT_SHIFT, HALF_EXPONENT, KEEP, SQRT_HALF, P, Q

_P0, _P1, _P2, _P3, _P4, _P5 = P
_Q0, _Q1, _Q2, _Q3, _Q4 = Q
_EXPONENT_MASK = np.int64(0x7FF)
_TWO_52, _TWO_52_BITS = 2.0**52, np.int64(0x4330000000000000)
_BIAS, _BIAS_LOW = float(BIAS), float(BIAS + 1)
#: The longest run :func:`run_table` is asked for (2 × 8 bytes a sample: 0.5 MB); longer runs take
#: the recurrence.
TABLE_MAX = 2**15


@intrinsic
def _bits(typingctx, x):  # pragma: no cover - compiled
    """The int64 whose bits are the float64 ``x``'s (a bit cast: it vectorises)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _from_bits(typingctx, bits):  # pragma: no cover - compiled
    """The float64 whose bits are the int64 ``bits``."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@numba.njit(inline="always", **JIT_OPTIONS)
def log64(x):  # pragma: no cover - compiled
    """:func:`driftlab.learners.log64.log64` for one positive normal float64 ``x``: the same operations."""
    bits = _bits(x)
    # the exponent as a float by the bits of 2^52 + exponent (AVX2 has no vector int64 → float64)
    k = _from_bits(((bits >> EXPONENT_SHIFT) & _EXPONENT_MASK) | _TWO_52_BITS) - _TWO_52
    f = _from_bits((bits & KEEP) | HALF_EXPONENT)
    low = f < SQRT_HALF
    kf = k - (_BIAS_LOW if low else _BIAS)
    g = (f + f if low else f) - 1.0
    z = g * g
    z2 = z * z
    p = (_P0 * g + _P1) * z2 + ((_P2 * g + _P3) * z + (_P4 * g + _P5))
    q = (g + _Q0) * z2 + ((_Q1 * g + _Q2) * z + (_Q3 * g + _Q4))
    y = g * (z * p / q)
    y = y + kf * C2
    y = y - z * 0.5
    return (g + y) + kf * C1


@numba.njit(inline="always", **JIT_OPTIONS)
def log64v(x):  # pragma: no cover - compiled
    """:func:`log64` of each lane of a :data:`driftlab.simd.f64v`: the same operations."""
    bits = simd.bits(x)
    k = simd.from_bits(((bits >> EXPONENT_SHIFT) & _EXPONENT_MASK) | _TWO_52_BITS) - _TWO_52
    f = simd.from_bits((bits & KEEP) | HALF_EXPONENT)
    low = f < SQRT_HALF
    kf = k - simd.where(low, _BIAS_LOW, _BIAS)
    g = simd.where(low, f + f, f) - 1.0
    z = g * g
    z2 = z * z
    p = (_P0 * g + _P1) * z2 + ((_P2 * g + _P3) * z + (_P4 * g + _P5))
    q = (g + _Q0) * z2 + ((_Q1 * g + _Q2) * z + (_Q3 * g + _Q4))
    y = g * (z * p / q)
    y = y + kf * C2
    y = y - z * 0.5
    return (g + y) + kf * C1


@numba.njit(**JIT_OPTIONS)
def run_table(length, kappa, alpha0, a0):  # pragma: no cover - compiled
    """``(length,)``: for a run of ``j`` samples (``κ = κ₀ + j``) its ``A``, by the reference's
    operations (``κ`` plus 1 per sample, ``A(0) = a0`` and ``A(j + 1) = log(α² κ/(κ + 2)) − A(j)``)."""
    table = np.empty(length)
    nj, aj = kappa, a0
    for j in range(length):
        table[j] = aj
        alpha = (nj - kappa) * 0.5 + alpha0
        aj = log64(alpha * alpha * nj / (nj + 2.0)) - aj
        nj += 1.0
    return table


@numba.njit(**JIT_OPTIONS)
def step(errors, count, last, dvar, memory, noise_var, w, n, m, b, logb, a, hazard, kappa, alpha0, a0, tiny,
         correction, table, e, r, work):  # pragma: no cover - compiled
    """The whole step, in place; ``False``, with the state untouched, if a stream takes its first or
    second error (the reference's cases).  ``errors``, ``correction`` ``(N, 2)``; ``count`` ``(N,)``;
    ``last``, ``dvar`` ``(2, N)`` the noise estimate's state, unused if ``noise_var > 0`` (a known
    noise variance); ``w``, ``n``, ``logb``, ``a`` ``(slots, N)``, ``m``, ``b`` ``(slots, 2, N)`` the runs;
    ``a0`` a new run's ``A``; ``table`` :func:`run_table`'s (of at least 2 runs).  Work arrays: ``e``,
    ``r`` ``(2, N)``; ``work`` of :func:`work_size`."""
    streams = count.shape[0]
    if not prepare(errors, count, last, dvar, memory, noise_var, e, r, 2):
        return False
    lanes = simd.LANES
    whole = streams - streams % lanes
    _groups(whole, w, n, m, b, logb, a, hazard, kappa, alpha0, a0, tiny, correction, table, e, r, work)
    if whole < streams:  # the last streams, fewer than LANES: on copies, the last stream again in the spare lanes
        tail = streams - whole
        spare_w, spare_n, spare_m, spare_b = spare(w, whole), spare(n, whole), spare(m, whole), spare(b, whole)
        spare_logb, spare_a, spare_c = spare(logb, whole), spare(a, whole), np.empty((lanes, 2))
        _groups(lanes, spare_w, spare_n, spare_m, spare_b, spare_logb, spare_a, hazard, kappa, alpha0, a0, tiny,
                spare_c, table, spare(e, whole), spare(r, whole), work)
        w[:, whole:] = spare_w[:, :tail]
        n[:, whole:] = spare_n[:, :tail]
        logb[:, whole:] = spare_logb[:, :tail]
        a[:, whole:] = spare_a[:, :tail]
        m[:, :, whole:] = spare_m[:, :, :tail]
        b[:, :, whole:] = spare_b[:, :, :tail]
        correction[whole:] = spare_c[:tail]
    return True


#: The rows of :func:`_groups`' ``work``, each of ``slots + 1`` vectors (:func:`_at`): the runs' weights,
#: their log predictives less the maximum, ``log(β'_x β'_y)`` (and a new run's ``log(β₀_x β₀_y)``), the
#: next ``A``, ``1/(κ + 1)``, ``β'`` (2); then one vector, the totals.
_U, _LP, _LN, _AN, _G, _BN = 0, 1, 2, 3, 4, 5
WORK_ROWS = 7


def work_size(slots: int) -> int:
    """The length of :func:`step`'s ``work`` for ``slots`` runs."""
    return (WORK_ROWS * (slots + 1) + 1) * simd.LANES


@numba.njit(inline="always", **JIT_OPTIONS)
def _at(row, k, slots):  # pragma: no cover - compiled
    """Where vector ``k`` of ``work``'s row ``row`` starts."""
    return (row * (slots + 1) + k) * simd.LANES


@numba.njit(**JIT_OPTIONS)
def _groups(stop, w, n, m, b, logb, a, hazard, kappa, alpha0, a0, tiny, correction, table, e, r,
            work):  # pragma: no cover - compiled
    """The step of the streams up to ``stop`` (a multiple of ``LANES``), eight at a time, lane by lane the
    operations of the NumPy reference (:mod:`driftlab.simd`); ``work`` of :func:`work_size`.  (The
    group's body is written in the loop, and the functions inlined into it are straight-line code:
    around a branch numba would count a reference to each of a function's arrays, atomically, at
    every eight streams.)"""
    slots = w.shape[0]
    lanes = simd.LANES
    last = table.shape[0] - 2  # the longest run looked up (its next A is the table's last)
    for i in range(0, stop, lanes):
        e0, e1 = simd.load(e, (0, i)), simd.load(e, (1, i))
        # 1. per run: the growth and the next A (looked up), β' and β'_x β'_y; a new run's β₀_x β₀_y;
        #    their logarithms (a loop of its own, whose iterations overlap); the log predictives
        r0, r1 = simd.load(r, (0, i)), simd.load(r, (1, i))
        for k in range(slots):
            nk, ak = simd.load(n, (k, i)), simd.load(a, (k, i))
            gk = 1.0 / (nk + 1.0)
            j = simd.bits((nk - kappa) + _TWO_52) - _TWO_52_BITS  # the run's samples, by the bits of 2^52 + them
            if simd.any_lane(j > last) or simd.any_lane(j < 0):  # beyond the table: as the reference
                alpha = (nk - kappa) * 0.5 + alpha0
                ank = log64v(alpha * alpha * nk / (nk + 2.0)) - ak
            else:
                ank = simd.gather(table, j + 1)
            d = e0 - simd.load(m, (k, 0, i))
            bn0 = simd.load(b, (k, 0, i)) + d * d * (nk * gk * 0.5)
            d = e1 - simd.load(m, (k, 1, i))
            bn1 = simd.load(b, (k, 1, i)) + d * d * (nk * gk * 0.5)
            simd.store(work, _at(_AN, k, slots), ank)
            simd.store(work, _at(_G, k, slots), gk)
            simd.store(work, _at(_BN, k, slots), bn0)
            simd.store(work, _at(_BN + 1, k, slots), bn1)
            simd.store(work, _at(_LN, k, slots), bn0 * bn1)
        simd.store(work, _at(_LN, slots, slots), r0 * alpha0 * (r1 * alpha0))
        for k in range(slots + 1):
            at = _at(_LN, k, slots)
            simd.store(work, at, log64v(simd.load(work, at)))
        best = simd.splat(-np.inf)
        for k in range(slots):
            nk = simd.load(n, (k, i))
            alpha = (nk - kappa) * 0.5 + alpha0
            ln = simd.load(work, _at(_LN, k, slots))
            lp = simd.load(a, (k, i)) + alpha * simd.load(logb, (k, i)) - (alpha + 0.5) * ln
            best = lp if k == 0 else simd.maximum(best, lp)
            simd.store(work, _at(_LP, k, slots), lp)
        # 2. less their maximum, the exponentials (single precision), times the runs' probabilities
        total = simd.splat(0.0)
        for k in range(slots):
            at = _at(_LP, k, slots)
            v = simd.load(work, at) - best
            simd.store(work, at, v)
            u = simd.load(w, (k, i)) * simd.to_f64(exp32v(simd.to_f32(v)))
            simd.store(work, _at(_U, k, slots), u)
            total = total + u
        if not simd.all_lanes(total > tiny):  # a stream's probable runs predicted it hopelessly: in log space
            totals = _at(WORK_ROWS, 0, slots)
            simd.store(work, totals, total)
            for lane in range(lanes):
                if not work[totals + lane] > tiny:
                    work[totals + lane] = _log_space_lane(w, work, i, lane)
            total = simd.load(work, totals)
        # 3. the probabilities normalised, the estimate (the runs grown by the sample), the pruning;
        #    every run grown — A, κ, log(β_x β_y), m, β — or a new run in the least probable's place
        est0, est1 = estimate(work, _at(_U, 0, slots), _at(_G, 0, slots), slots, total, m, e0, e1, i)
        log_prior = simd.load(work, _at(_LN, slots, slots))
        keep = 1.0 - hazard
        low, high, merged = find_runs(work, _at(_U, 0, slots), slots, keep)
        for k in range(slots):
            new = low == float(k)
            simd.store(a, (k, i), simd.where(new, a0, simd.load(work, _at(_AN, k, slots))))
            simd.store(logb, (k, i), simd.where(new, log_prior, simd.load(work, _at(_LN, k, slots))))
            simd.store(b, (k, 0, i), simd.where(new, r0 * alpha0, simd.load(work, _at(_BN, k, slots))))
            simd.store(b, (k, 1, i), simd.where(new, r1 * alpha0, simd.load(work, _at(_BN + 1, k, slots))))
            grow_run(w, n, m, work, _at(_U, k, slots), _at(_G, k, slots), k, i, low, high, merged, hazard, keep,
                     kappa, e0, e1, est0, est1)
        store_correction(correction, i, est0, est1)


@numba.njit(**JIT_OPTIONS)
def _log_space_lane(w, work, i, lane):  # pragma: no cover - compiled
    """Stream ``i + lane``'s runs weighed in log space (the reference's branch): the ``_U`` row of
    ``work`` gets the weights relative to the most probable after the sample, ``e^{log w + log p − max}``
    (its ``_LP`` row the log predictives less their maximum).  Returns their total."""
    slots = w.shape[0]
    best = -np.inf
    for k in range(slots):
        p = w[k, i + lane]
        v = math.log(p) + work[_at(_LP, k, slots) + lane] if p > 0.0 else -np.inf
        work[_at(_U, k, slots) + lane] = v
        best = max(best, v)
    total = 0.0
    for k in range(slots):
        at = _at(_U, k, slots) + lane
        work[at] = math.exp(work[at] - best)
        total += work[at]
    return total
