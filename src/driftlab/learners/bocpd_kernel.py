"""The fused form of :class:`~driftlab.learners.bocpd.BOCPD`'s step (numba).

The NumPy reference (:meth:`BOCPD._step <driftlab.learners.bocpd.BOCPD._step>`) is the
definition; at 10,000 streams its dozens of passes over ``(slots, 2, N)`` arrays cost more than
the arithmetic.  Here the whole step is one call, :func:`step`, of a few loops along the streams,
each over a handful of arrays so that it vectorises (a loop that touches many arrays is left
scalar by the compiler: it cannot prove them apart):

1. the errors axis-first, the noise estimate (:func:`driftlab.learners.noise_scale_kernel.update`),
   ``1/r``;
2. per run: ``1/(n + 1)``, ``1/f = n/(n + 1)`` and the exponent ``−(z_x + z_y)/(2f)`` (single
   precision); the exponentials by :func:`exp32`, a loop of its own over float32 (8 to a vector);
   the predictives ``e^{…}/f`` times the run's probability, and their total per stream;
3. a stream whose total is below ``TINY`` is weighed in log space (:func:`_log_space`: a rare,
   scalar path, as the reference's);
4. per run: the probability normalised and the estimate; the least and most probable run after
   the hazard (the first minimum and maximum: NumPy's tie rule) and the pruning — the least
   probable's place to a new run, its probability to the most probable's (:func:`prune_weights`,
   shared, as :func:`prepare` is, with :mod:`driftlab.learners.bocpd_t_kernel`); then per run
   every run grown by the sample, or the new one in its place; the correction.  Choices are
   selects, not branches (the comparisons are unpredictable), and no select keeps the value of
   the array it is stored to (that becomes a masked store, slow on x86).

Steps 2–4 take the streams in blocks of :data:`BLOCK`, whose work arrays stay in the cache
between the loops (as :mod:`driftlab.learners.bocpd_t_kernel`'s step; at 10,000 streams the
kernel alone took 258 against 276 µs whole-length, the same results to the bit).

Elementwise expressions are in the reference's order of operations (and :func:`exp32` is the
reference's :func:`~driftlab.learners.expf.exp32` operation for operation, in float32); the sums
over runs may be added in another order than NumPy's ``einsum``, so the two agree to rounding
(1e-12).  Arrays are flat: ``(slots, N)`` per run, ``(slots, 2, N)`` per run and axis, ``(2, N)``
per axis.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

import driftlab.learners.noise_scale_kernel as noise_scale_kernel
from driftlab import simd
from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.expf import C1, C2, LOG2E, LOW, P

_P0, _P1, _P2, _P3, _P4, _P5 = P
_HALF, _ONE = np.float32(0.5), np.float32(1.0)
_TWO_M32 = np.float32(2.0**-32)
#: Streams per block (:func:`step`'s work arrays hold one block; also
#: :mod:`driftlab.learners.bocpd_t_kernel`'s).
BLOCK = 256
#: The rows of :func:`step`'s ``scratch``: the total, ``1/r`` (2), the estimate (2), then twice the
#: least and most probable run's probability and place (as floats).
_TOTAL, _INV_R, _EST, _FIND = 0, 1, 3, 5
SCRATCH_ROWS = 13


@intrinsic
def _float32_from_bits(typingctx, bits):  # pragma: no cover - compiled
    """The float32 whose IEEE bits are the int32 ``bits`` (a bit cast: it vectorises)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.FloatType())

    return types.float32(types.int32), codegen


@numba.njit(inline="always", **JIT_OPTIONS)
def exp32(x):  # pragma: no cover - compiled
    """:func:`driftlab.learners.expf.exp32` for one float32 ``x ≤ 0``: the same float32 operations
    (the power of two ``2^(k + 32)`` by a bit cast, then ``2^−32``, as there)."""
    x = x if x > LOW else LOW
    k = np.floor(LOG2E * x + _HALF)
    r = x - k * C1
    r = r - k * C2
    p = ((((_P0 * r + _P1) * r + _P2) * r + _P3) * r + _P4) * r + _P5
    p = p * (r * r) + r + _ONE
    bits = (np.int32(k) + np.int32(127 + 32)) << np.int32(23)
    return p * _float32_from_bits(np.int32(bits)) * _TWO_M32


@numba.njit(inline="always", **JIT_OPTIONS)
def exp32v(x):  # pragma: no cover - compiled
    """:func:`exp32` of each lane of a :data:`driftlab.simd.f32v`: the same float32 operations."""
    x = simd.where(x > LOW, x, LOW)
    k = simd.floor(LOG2E * x + _HALF)
    r = x - k * C1
    r = r - k * C2
    p = ((((_P0 * r + _P1) * r + _P2) * r + _P3) * r + _P4) * r + _P5
    p = p * (r * r) + r + _ONE
    bits = (simd.to_i32(k) + np.int32(127 + 32)) << np.int32(23)
    return p * simd.from_bits(bits) * _TWO_M32


@numba.njit(**JIT_OPTIONS)
def step(errors, count, last, dvar, memory, noise_var, w, n, m, hazard, kappa, tiny, correction, e, r, grow,
         u, exponent, scratch):  # pragma: no cover - compiled
    """The whole step, in place; ``False``, with the state untouched, if a stream takes its first
    error (the reference's case).  ``errors``, ``correction`` ``(N, 2)``; ``count`` ``(N,)``;
    ``last``, ``dvar`` ``(2, N)`` the noise estimate's state, unused if ``noise_var > 0`` (a known
    noise variance); ``w``, ``n`` ``(slots, N)``, ``m`` ``(slots, 2, N)`` the runs.  Work arrays:
    ``e``, ``r`` ``(2, N)``; for a block of ``B`` streams: ``grow``, ``u`` ``(slots, B)``,
    ``exponent`` ``(slots, B)`` float32, ``scratch`` ``(SCRATCH_ROWS, B)``."""
    streams = count.shape[0]
    # 1. the errors axis-first, the noise estimate
    if not prepare(errors, count, last, dvar, memory, noise_var, e, r, 1):
        return False
    block = grow.shape[1]
    for start in range(0, streams, block):
        _block(start, min(block, streams - start), w, n, m, hazard, kappa, tiny, correction, e, r, grow, u, exponent,
               scratch)
    return True


@numba.njit(inline="always", **JIT_OPTIONS)
def _block(start, size, w, n, m, hazard, kappa, tiny, correction, e, r, grow, u, exponent,
           scratch):  # pragma: no cover - compiled
    """Steps 2–4 for the streams ``start`` to ``start + size`` (the work arrays hold a block, so
    that they stay in the cache between the loops; the state is taken by slices of its rows)."""
    slots, stop = w.shape[0], start + size
    e0, e1 = e[0, start:stop], e[1, start:stop]
    total, inv_r0, inv_r1 = scratch[_TOTAL], scratch[_INV_R], scratch[_INV_R + 1]
    r0, r1 = r[0, start:stop], r[1, start:stop]
    for i in range(size):
        inv_r0[i] = 1.0 / r0[i]
        inv_r1[i] = 1.0 / r1[i]
    # 2. the predictive of the sample under each run, times its probability
    for k in range(slots):
        nk, mk0, mk1, gk, xk = n[k, start:stop], m[k, 0, start:stop], m[k, 1, start:stop], grow[k], exponent[k]
        for i in range(size):
            g = 1.0 / (nk[i] + 1.0)
            f = nk[i] * g
            d0 = e0[i] - mk0[i]
            d1 = e1[i] - mk1[i]
            quad = (d0 * d0 * inv_r0[i] + d1 * d1 * inv_r1[i]) * f
            gk[i] = g
            xk[i] = np.float32(quad * -0.5)
    for k in range(slots):
        xk = exponent[k]
        for i in range(size):
            xk[i] = exp32(xk[i])
    for i in range(size):
        total[i] = 0.0
    for k in range(slots):
        wk, nk, gk, xk, uk = w[k, start:stop], n[k, start:stop], grow[k], exponent[k], u[k]
        for i in range(size):
            v = wk[i] * (np.float64(xk[i]) * (nk[i] * gk[i]))
            uk[i] = v
            total[i] += v
    # 3. a sample far off every probable run: weighed in log space
    for i in range(size):
        if not total[i] > tiny:
            total[i] = _log_space(e, inv_r0, inv_r1, w, n, m, grow, u, start, i, kappa)
    # 4. the runs' probabilities normalised, the estimate (the runs grown by the sample), the
    #    pruning; every run grown, the least probable's place to a new run
    estimate(u, total, m, e, grow, start, size, scratch, _EST)
    low = prune_weights(u, hazard, w, start, size, scratch, _FIND)
    grow_runs(low, n, m, e, grow, kappa, correction, start, size, scratch, _EST)


@numba.njit(inline="always", **JIT_OPTIONS)
def estimate(u, total, m, e, grow, start, size, scratch, row):  # pragma: no cover - compiled
    """The block's run probabilities ``u[:, :size]`` normalised (``total`` their totals, left
    holding their reciprocals) and the estimate, the runs grown by the sample averaged, into
    ``scratch[row]`` and ``scratch[row + 1]`` (shared with :mod:`driftlab.learners.bocpd_t_kernel`)."""
    stop = start + size
    est0, est1 = scratch[row], scratch[row + 1]
    for i in range(size):
        total[i] = 1.0 / total[i]
        est0[i] = 0.0
        est1[i] = 0.0
    for k in range(u.shape[0]):
        uk, gk = u[k], grow[k]
        for i in range(size):
            uk[i] = uk[i] * total[i]
        for a in range(2):
            mka, ea, esta = m[k, a, start:stop], e[a, start:stop], scratch[row + a]
            for i in range(size):
                esta[i] += uk[i] * (mka[i] + (ea[i] - mka[i]) * gk[i])


@numba.njit(inline="always", **JIT_OPTIONS)
def grow_runs(low, n, m, e, grow, kappa, correction, start, size, scratch, row):  # pragma: no cover - compiled
    """Every run's ``n`` and ``m`` grown by the sample, or a new run's (``kappa``, the estimate in
    ``scratch[row]``, ``scratch[row + 1]``) in the place ``low`` (floats) of the least probable; the
    estimate into ``correction`` (shared with :mod:`driftlab.learners.bocpd_t_kernel`)."""
    stop = start + size
    for k in range(n.shape[0]):
        place = float(k)
        nk, gk = n[k, start:stop], grow[k]
        for i in range(size):
            v, lo = nk[i] + 1.0, low[i]
            nk[i] = kappa if lo == place else v
        for a in range(2):
            mka, ea, esta = m[k, a, start:stop], e[a, start:stop], scratch[row + a]
            for i in range(size):
                v, x, lo = mka[i] + (ea[i] - mka[i]) * gk[i], esta[i], low[i]
                mka[i] = x if lo == place else v
    est0, est1 = scratch[row], scratch[row + 1]
    c = correction[start:stop]
    for i in range(size):
        c[i, 0] = est0[i]
        c[i, 1] = est1[i]


@numba.njit(inline="always", **JIT_OPTIONS)
def prepare(errors, count, last, dvar, memory, noise_var, e, r, first):  # pragma: no cover - compiled
    """The errors axis-first into ``e`` and the noise variance into ``r`` (``noise_var`` if ``> 0``, else
    the online estimate); ``False``, with nothing but ``e`` written, if a stream has taken fewer than
    ``first`` errors (the reference's cases)."""
    streams = count.shape[0]
    e0, e1 = e[0], e[1]
    fewest = first
    for i in range(streams):
        e0[i] = errors[i, 0]
        e1[i] = errors[i, 1]
        fewest = min(fewest, count[i])
    if fewest < first:
        return False
    if noise_var > 0.0:
        r[...] = noise_var
    else:
        noise_scale_kernel.update(e, count, last, dvar, memory, r)
    return True


@numba.njit(inline="always", **JIT_OPTIONS)
def prune_weights(u, hazard, w, start, size, scratch, row):  # pragma: no cover - compiled
    """The runs' probabilities after the hazard and the pruning, into ``w[:, start:start + size]``,
    from their normalised probabilities ``u[:, :size]``: the least probable's place to a new run
    (probability ``hazard``), its probability to the most probable's.  Returns the least probable's
    places (as floats, in ``[:size]`` of a row of ``scratch``; its rows ``row`` to ``row + 7`` are used).

    The least and most probable are the first (NumPy's tie rule), found from one set of rows to the
    other.  Every value is loaded before the selects, and no select keeps the value of the array it
    is stored to: either would become a masked load or store (slow)."""
    slots = u.shape[0]
    keep = 1.0 - hazard
    w_low, w_high, low, high = scratch[row], scratch[row + 1], scratch[row + 2], scratch[row + 3]
    u0 = u[0]
    for i in range(size):
        v = u0[i] * keep
        w_low[i] = v
        w_high[i] = v
        low[i] = 0.0
        high[i] = 0.0
    for k in range(1, slots):
        src, dst = row + 4 * ((k + 1) % 2), row + 4 * (k % 2)
        w_low, w_high, low, high = scratch[src], scratch[src + 1], scratch[src + 2], scratch[src + 3]
        to_w_low, to_w_high, to_low, to_high = scratch[dst], scratch[dst + 1], scratch[dst + 2], scratch[dst + 3]
        uk = u[k]
        place = float(k)
        for i in range(size):
            v, v_low, v_high, lo, hi = uk[i] * keep, w_low[i], w_high[i], low[i], high[i]
            below = v < v_low
            above = v > v_high
            to_low[i] = place if below else lo
            to_high[i] = place if above else hi
            to_w_low[i] = v if below else v_low
            to_w_high[i] = v if above else v_high
        w_low, w_high, low, high = to_w_low, to_w_high, to_low, to_high
    for k in range(slots):
        place = float(k)
        uk, wk = u[k], w[k, start:start + size]
        for i in range(size):
            v, merged, lo, hi = uk[i] * keep, w_high[i] + w_low[i], low[i], high[i]
            v = merged if hi == place else v
            wk[i] = hazard if lo == place else v
    return low


@numba.njit(**JIT_OPTIONS)
def _log_space(e, inv_r0, inv_r1, w, n, m, grow, u, start, i, kappa):  # pragma: no cover - compiled
    """Stream ``start + i``'s runs weighed in log space (the reference's branch): ``u[:, i]`` gets the
    weights relative to the best predicting run — every run with a sample alike when none
    predicted this one at all.  Returns their total.  (``inv_r0``, ``inv_r1``, ``grow``, ``u``: the
    block's, from 0.)"""
    slots = w.shape[0]
    at = start + i
    best = -np.inf
    for k in range(slots):
        f = n[k, at] * grow[k, i]
        d0 = e[0, at] - m[k, 0, at]
        d1 = e[1, at] - m[k, 1, at]
        quad = (d0 * d0 * inv_r0[i] + d1 * d1 * inv_r1[i]) * f
        u[k, i] = -0.5 * quad + math.log(f)
        best = max(best, u[k, i])
    total = 0.0
    for k in range(slots):
        u[k, i] = w[k, at] * math.exp(u[k, i] - best)
        total += u[k, i]
    if not total > 0.0:  # every probable run predicted it hopelessly: keep them alike
        total = 0.0
        for k in range(slots):
            u[k, i] = 1.0 if n[k, at] > kappa else 0.0
            total += u[k, i]
    return total
