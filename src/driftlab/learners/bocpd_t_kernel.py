"""The fused form of :class:`~driftlab.learners.bocpd_t.StudentBOCPD`'s step (numba).

The NumPy reference (:meth:`StudentBOCPD._step <driftlab.learners.bocpd_t.StudentBOCPD._step>`) is
the definition; here the whole step is one call, :func:`step`, of loops along the streams, each
over a few arrays so that it vectorises (BOCPD's kernel, :mod:`driftlab.learners.bocpd_kernel`,
whose preparation — the errors axis-first, the noise estimate — and pruning it shares):

1. per run: ``1/(κ + 1)`` and the next ``A``, looked up by the run's length in :func:`run_table`
   (the values the reference computes, ``1/(κ + 1)`` and ``A``'s recurrence, tabulated once: a
   division and a logarithm fewer per run and step); per run and axis
   ``β' = β + κ (e − m)²/(2κ')``; per run ``log(β'_x β'_y)`` and the log predictive
   ``A(n) + α log(β_x β_y) − (α + ½) log(β'_x β'_y)``, the logarithms by :func:`log64` (Cephes'
   ``log``, the reference's :func:`~driftlab.learners.log64.log64` operation for operation, four
   to a vector);
2. the log predictives less their maximum over the stream's runs, their exponentials in single
   precision (:func:`driftlab.learners.bocpd_kernel.exp32`) times the runs' probabilities, and
   their total; a stream whose total is below ``TINY`` is weighed in log space (:func:`_log_space`,
   a rare scalar path, as the reference's);
3. the probabilities normalised and the estimate; the pruning
   (:func:`driftlab.learners.bocpd_kernel.prune_weights`); every run grown — ``A``, ``κ``,
   ``log(β_x β_y)``, ``m``, ``β`` — or a new run in the least probable's place; the correction.

A run of ``j`` samples has ``κ = κ₀ + j`` (``κ₀`` plus 1 ``j`` times, exactly as the reference
adds it), and ``A`` and ``1/(κ + 1)`` are functions of ``j`` alone, so the table's are the
reference's to the bit.  Where a block holds a run longer than the table (``TABLE_MAX``
samples), that run's row is computed as the reference does.  Why: on this project's machine a
loop of :func:`log64` takes about 2.2 ns an element (one of multiplications 0.45), the lookup
(scalar loads: the compiler does not vectorise them) about 1 ns (``docs/decisions.md``,
decision 31).

The streams are taken in blocks of :data:`driftlab.learners.bocpd_kernel.BLOCK`, whose work
arrays stay in the cache.  Choices
are selects, not branches, as in BOCPD's kernel.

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

from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.bocpd_kernel import estimate, exp32, grow_runs, prepare, prune_weights
from driftlab.learners.log64 import BIAS, C1, C2, EXPONENT_SHIFT, HALF_EXPONENT, KEEP, SQRT_HALF, P, Q

_P0, _P1, _P2, _P3, _P4, _P5 = P
_Q0, _Q1, _Q2, _Q3, _Q4 = Q
_EXPONENT_MASK = np.int64(0x7FF)
_TWO_52, _TWO_52_BITS = 2.0**52, np.int64(0x4330000000000000)
_BIAS, _BIAS_LOW = float(BIAS), float(BIAS + 1)
#: The rows of :func:`step`'s ``scratch``: the total, the maximum log predictive, the estimate (2),
#: ``log(β₀_x β₀_y)`` of a new run, then :func:`~driftlab.learners.bocpd_kernel.prune_weights`'s 8.
_TOTAL, _BEST, _EST, _LOG_PRIOR, _FIND = 0, 1, 2, 4, 5
SCRATCH_ROWS = 13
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


@numba.njit(**JIT_OPTIONS)
def run_table(length, kappa, alpha0, a0):  # pragma: no cover - compiled
    """``(2, length)``: for a run of ``j`` samples (``κ = κ₀ + j``), row 0 its ``A`` and row 1
    ``1/(κ + 1)``, by the reference's operations (``κ`` plus 1 per sample, ``A(0) = a0`` and
    ``A(j + 1) = log(α² κ/(κ + 2)) − A(j)``)."""
    table = np.empty((2, length))
    nj, aj = kappa, a0
    for j in range(length):
        table[0, j] = aj
        table[1, j] = 1.0 / (nj + 1.0)
        alpha = (nj - kappa) * 0.5 + alpha0
        aj = log64(alpha * alpha * nj / (nj + 2.0)) - aj
        nj += 1.0
    return table


@numba.njit(**JIT_OPTIONS)
def step(errors, count, last, dvar, memory, noise_var, w, n, m, b, logb, a, hazard, kappa, alpha0, a0, tiny,
         correction, table, e, r, grow, logp, u, exponent, b_next, log_next, a_next,
         scratch):  # pragma: no cover - compiled
    """The whole step, in place; ``False``, with the state untouched, if a stream takes its first or
    second error (the reference's cases).  ``errors``, ``correction`` ``(N, 2)``; ``count`` ``(N,)``;
    ``last``, ``dvar`` ``(2, N)`` the noise estimate's state, unused if ``noise_var > 0`` (a known
    noise variance); ``w``, ``n``, ``logb``, ``a`` ``(slots, N)``, ``m``, ``b`` ``(slots, 2, N)`` the runs;
    ``a0`` a new run's ``A``; ``table`` :func:`run_table`'s (of at least 2 runs).  Work arrays,
    ``(2, N)``: ``e``, ``r``; for a block of ``B`` streams: ``grow``, ``logp``, ``u``, ``log_next``,
    ``a_next`` ``(slots, B)``; ``exponent`` ``(slots, B)`` float32;
    ``b_next`` ``(slots, 2, B)``; ``scratch`` ``(SCRATCH_ROWS, B)``."""
    streams = count.shape[0]
    if not prepare(errors, count, last, dvar, memory, noise_var, e, r, 2):
        return False
    block = grow.shape[1]
    for start in range(0, streams, block):
        _block(start, min(block, streams - start), w, n, m, b, logb, a, hazard, kappa, alpha0, a0, tiny, correction,
               table, e, r, grow, logp, u, exponent, b_next, log_next, a_next, scratch)
    return True


@numba.njit(inline="always", **JIT_OPTIONS)
def _block(start, size, w, n, m, b, logb, a, hazard, kappa, alpha0, a0, tiny, correction, table, e, r, grow, logp,
           u, exponent, b_next, log_next, a_next, scratch):  # pragma: no cover - compiled
    """:func:`step` for the streams ``start`` to ``start + size``: the work arrays hold a block, so that
    they stay in the cache between the loops.  (The state is taken by slices of its rows, indexed
    from 0: an index offset by ``start`` could be negative for all the compiler knows, and a
    negative index wraps around, which keeps the loop from vectorising.)"""
    slots, stop = w.shape[0], start + size
    total, best, log_prior = scratch[_TOTAL], scratch[_BEST], scratch[_LOG_PRIOR]
    r0, r1 = r[0, start:stop], r[1, start:stop]
    # 1. per run: the growth and the next A (looked up), β', log(β'_x β'_y) and the log predictive
    table_a, table_grow = table[0], table[1]
    last = table_a.shape[0] - 2  # the longest run looked up (its next A is the table's last)
    index = scratch[_TOTAL].view(np.int64)  # free until step 2
    for k in range(slots):
        nk, gk, ak, ank = n[k, start:stop], grow[k], a[k, start:stop], a_next[k]
        longest, shortest = 0, 0
        for i in range(size):
            # the run's samples: κ − κ₀ to the nearest integer (by the bits of 2^52 + it), in [0, last]
            j = _bits((nk[i] - kappa) + _TWO_52) - _TWO_52_BITS
            longest = max(longest, j)
            shortest = min(shortest, j)
            index[i] = min(max(j, 0), last)
        for i in range(size):
            at = np.uint64(index[i])
            ank[i] = table_a[at + np.uint64(1)]
            gk[i] = table_grow[at]
        if longest > last or shortest < 0:  # a run beyond the table in this block: the row as the reference
            for i in range(size):
                gk[i] = 1.0 / (nk[i] + 1.0)
            for i in range(size):
                alpha = (nk[i] - kappa) * 0.5 + alpha0
                ank[i] = log64(alpha * alpha * nk[i] / (nk[i] + 2.0)) - ak[i]
        for x in range(2):
            mkx, bkx, ex, bnx = m[k, x, start:stop], b[k, x, start:stop], e[x, start:stop], b_next[k, x]
            for i in range(size):
                d = ex[i] - mkx[i]
                bnx[i] = bkx[i] + d * d * (nk[i] * gk[i] * 0.5)
        bn0, bn1, lnk = b_next[k, 0], b_next[k, 1], log_next[k]
        lbk, lpk = logb[k, start:stop], logp[k]
        for i in range(size):
            ln = log64(bn0[i] * bn1[i])
            lnk[i] = ln
            alpha = (nk[i] - kappa) * 0.5 + alpha0
            lpk[i] = ak[i] + alpha * lbk[i] - (alpha + 0.5) * ln
    # 2. less their maximum, the exponentials, times the runs' probabilities
    #    (the running maximum from one row to another, ending in ``best``: a select stored to the
    #    array it keeps the value of would be a masked store, slow)
    lp0 = logp[0]
    if slots == 1:
        for i in range(size):
            best[i] = lp0[i]
    src = lp0
    for k in range(1, slots):
        lpk, dst = logp[k], scratch[_BEST if (slots - 1 - k) % 2 == 0 else _TOTAL]
        for i in range(size):
            dst[i] = max(src[i], lpk[i])
        src = dst
    for k in range(slots):
        lpk, xk = logp[k], exponent[k]
        for i in range(size):
            v = lpk[i] - best[i]
            lpk[i] = v
            xk[i] = np.float32(v)
    for k in range(slots):
        xk = exponent[k]
        for i in range(size):
            xk[i] = exp32(xk[i])
    for i in range(size):
        total[i] = 0.0
    for k in range(slots):
        wk, xk, uk = w[k, start:stop], exponent[k], u[k]
        for i in range(size):
            v = wk[i] * np.float64(xk[i])
            uk[i] = v
            total[i] += v
    for i in range(size):
        if not total[i] > tiny:
            total[i] = _log_space(w, logp, u, start, i)
    # 3. the probabilities normalised, the estimate (the runs grown by the sample), the pruning;
    #    every run grown — A, log(β_x β_y), β here, κ and m as BOCPD's — or a new run in its place
    estimate(u, total, m, e, grow, start, size, scratch, _EST)
    for i in range(size):
        log_prior[i] = log64(r0[i] * alpha0 * (r1[i] * alpha0))
    low = prune_weights(u, hazard, w, start, size, scratch, _FIND)
    for k in range(slots):
        place = float(k)
        ak, lbk, lnk, ank = a[k, start:stop], logb[k, start:stop], log_next[k], a_next[k]
        for i in range(size):
            v, lo = ank[i], low[i]
            ak[i] = a0 if lo == place else v
        for i in range(size):
            v, y, lo = lnk[i], log_prior[i], low[i]
            lbk[i] = y if lo == place else v
        for x in range(2):
            bkx, bnx, rx = b[k, x, start:stop], b_next[k, x], r[x, start:stop]
            for i in range(size):
                v, y, lo = bnx[i], rx[i] * alpha0, low[i]
                bkx[i] = y if lo == place else v
    grow_runs(low, n, m, e, grow, kappa, correction, start, size, scratch, _EST)


@numba.njit(**JIT_OPTIONS)
def _log_space(w, logp, u, start, i):  # pragma: no cover - compiled
    """Stream ``start + i``'s runs weighed in log space (the reference's branch): ``u[:, i]`` gets the
    weights relative to the most probable after the sample, ``e^{log w + log p − max}`` (``logp[:, i]``
    the log predictives less their maximum).  Returns their total."""
    slots = w.shape[0]
    best = -np.inf
    for k in range(slots):
        p = w[k, start + i]
        v = math.log(p) + logp[k, i] if p > 0.0 else -np.inf
        u[k, i] = v
        best = max(best, v)
    total = 0.0
    for k in range(slots):
        u[k, i] = math.exp(u[k, i] - best)
        total += u[k, i]
    return total
