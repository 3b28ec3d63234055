"""The fused form of :class:`~driftlab.learners.bocpd_t.StudentBOCPD`'s step (numba).

The NumPy reference (:meth:`StudentBOCPD._step <driftlab.learners.bocpd_t.StudentBOCPD._step>`) is
the definition; here the whole step is one call, :func:`step`: the streams' counts checked
(:func:`driftlab.learners.bocpd_kernel.count_range`; and the table of ``A`` long enough), the noise
estimate (:func:`~driftlab.learners.bocpd_kernel.noise_variance`), then one loop, :func:`_groups`,
that takes the streams :data:`driftlab.simd.LANES` (sixteen) at a time in explicit vectors
(:mod:`driftlab.simd`) through the whole step, in single precision as the reference (the runs'
state is float32; ``log(β_x β_y)`` float64) — the errors and the correction as the columns of
their ``(N, 2)`` arrays, as in BOCPD's kernel:

1. per run: ``1/(κ + 1)``, per axis ``β' − β = κ (e − m)²/(2κ')`` and ``u = (β' − β)/β``, and
   ``A(n)`` (looked up in the reference's table, :func:`driftlab.learners.bocpd_t.a_table`, or past
   it by :func:`a_far_v`); the growths ``log(β'_x β'_y / β_x β_y) = log1p(u_x + u_y + u_x u_y)`` by
   :func:`log1p32v` in a loop of their own; the log predictives ``A − ½ log(β_x β_y) − (α + ½) ·
   growth`` and their maximum;
2. the log predictives less it, their exponentials (:func:`driftlab.learners.bocpd_kernel.exp32v`)
   times the runs' probabilities, and their total; where a stream's total is below ``TINY``, its
   runs weighed in log space (the reference's :func:`~driftlab.learners.bocpd_t.log_space`, the
   whole group computed, the stream's lanes taken);
3. the probabilities normalised and the estimate; the pruning; every run grown — ``κ``, ``m``,
   ``β``, ``log(β_x β_y)`` — or a new run in the least probable's place (selects, not branches;
   :func:`~driftlab.learners.bocpd_kernel.estimate`, :func:`~driftlab.learners.bocpd_kernel.find_runs`
   and :func:`~driftlab.learners.bocpd_kernel.grow_run`, shared with BOCPD's kernel); the correction.

The last ``N mod 16`` streams run on copies padded with the last stream
(:func:`driftlab.learners.bocpd_kernel.spare`, :func:`~driftlab.learners.bocpd_kernel.spare_noise`).
Why by hand, and why single precision: ``docs/decisions.md``, decisions 35 to 37.

Every expression is the reference's, in its order of operations, and the sums over runs are added
in the runs' order in both, so the two agree to the bit.  Arrays are flat: ``(slots, N)`` per run,
``(slots, 2, N)`` per run and axis, ``(2, N)`` per axis.
"""

from __future__ import annotations

import numba
import numpy as np

import driftlab.learners.logf as logf
from driftlab import simd
from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.bocpd_kernel import (
    count_range,
    estimate,
    exp32v,
    find_runs,
    grow_run,
    noise_variance,
    spare,
    spare_noise,
)

_L0, _L1, _L2, _L3, _L4, _L5, _L6, _L7, _L8 = logf.P
_F32 = np.float32
_ONE, _HALF, _QUARTER, _ZERO = _F32(1.0), _F32(0.5), _F32(0.25), _F32(0.0)
_F_SHIFT, _F_FIELD = np.int32(logf.EXPONENT_SHIFT), np.int32(logf.EXPONENT_FIELD)


@numba.njit(inline="always", **JIT_OPTIONS)
def log32v(x):  # pragma: no cover - compiled
    """:func:`driftlab.learners.logf.log32` of each lane of a :data:`driftlab.simd.f32v`: the same operations."""
    bits = simd.bits(x)
    exponent = simd.from_bits(((bits >> _F_SHIFT) & _F_FIELD) | logf.TWO_23_BITS) - logf.TWO_23
    f = simd.from_bits((bits & logf.KEEP) | logf.HALF_EXPONENT)
    low = f < logf.SQRT_HALF
    k = exponent - logf.BIAS - simd.where(low, _ONE, _ZERO)
    g = simd.where(low, f + f, f) - _ONE
    z = g * g
    z2 = z * z
    p = (((_L0 * g + _L1) * z + (_L2 * g + _L3)) * z2 + ((_L4 * g + _L5) * z + (_L6 * g + _L7))) * g + _L8
    y = p * g * z
    y = y + k * logf.C2
    y = y - z * _HALF
    return g + y + k * logf.C1


@numba.njit(inline="always", **JIT_OPTIONS)
def log1p32v(t):  # pragma: no cover - compiled
    """:func:`driftlab.learners.logf.log1p32` of each lane of a :data:`driftlab.simd.f32v` (``t ≥ 0``)."""
    t = simd.where(logf.T_MAX < t, logf.T_MAX, t)
    u = t + _ONE
    c = t - (u - _ONE)
    return log32v(u) + c * simd.from_bits(logf.RECIPROCAL_EXPONENT - (simd.bits(u) & logf.EXPONENT_BITS))


@numba.njit(inline="always", **JIT_OPTIONS)
def _clipped(x, bound):  # pragma: no cover - compiled
    """The errors ``x`` (float64) within ±``bound`` (float32), in single precision — as the reference's
    ``np.clip`` then ``astype``: rounding to float32 keeps the order, so clipping after it gives the
    same numbers, on half the registers."""
    y = simd.to_f32(x)
    return simd.where(bound < y, bound, simd.where(y < -bound, -bound, y))


@numba.njit(inline="always", **JIT_OPTIONS)
def a_far_v(n, kappa, alpha0):  # pragma: no cover - compiled
    """:func:`driftlab.learners.bocpd_t.a_far` of each lane: the same operations."""
    alpha = (n - kappa) * _HALF + alpha0
    return log32v(alpha) - _QUARTER / alpha - log1p32v(_ONE / n)


#: :func:`step`'s outcomes: the reference's case (a stream's first or second error), nothing done;
#: the step done; the table of ``A`` too short for the longest run, nothing done.
REFERENCE, DONE, SHORT_TABLE = 0, 1, 2


@numba.njit(**JIT_OPTIONS)
def step(errors, count, last, dvar, memory, noise_var, w, n, m, b, logb, hazard, kappa, alpha0, tiny, table,
         table_max, error_max, correction, r, work):  # pragma: no cover - compiled
    """The whole step, in place; :data:`DONE`, or, with the state untouched, :data:`REFERENCE` (a stream
    takes its first or second error: the reference's cases) or :data:`SHORT_TABLE` (a run may be longer
    than ``table``, :func:`~driftlab.learners.bocpd_t.a_table`'s, which holds fewer than ``table_max``
    values: grow it to the longest count + 1).  ``errors``, ``correction`` ``(N, 2)``; ``count``
    ``(N,)`` (int64); ``last``, ``dvar`` ``(2, N)`` the noise estimate's state, unused if ``noise_var >
    0`` (a known noise variance); ``w``, ``n`` ``(slots, N)``, ``m``, ``b`` ``(slots, 2, N)`` the runs
    (float32), ``logb`` ``(slots, N)`` (float64); ``kappa``, ``alpha0``, ``tiny`` float32; runs longer
    than a full table (of ``table_max``) take ``A`` from its series; the errors are taken within
    ``±error_max``.  Work arrays: ``r`` ``(2, N)``; ``work`` float32, of :func:`work_size`."""
    streams = count.shape[0]
    fewest, most = count_range(count, 2)
    if fewest < 2:
        return REFERENCE
    far = most + 1 > table.shape[0]  # a run's samples are at most its stream's
    if far and table.shape[0] < table_max:
        return SHORT_TABLE
    lanes = simd.LANES
    whole = streams - streams % lanes
    noise_variance(whole, errors, count, last, dvar, memory, noise_var, r)
    _groups(whole, errors, r, w, n, m, b, logb, hazard, kappa, alpha0, tiny, far, error_max, correction, table, work)
    if whole < streams:  # the last streams, fewer than LANES: on copies, the last stream again in the spare lanes
        tail = streams - whole
        spare_w, spare_n, spare_m, spare_b = spare(w, whole), spare(n, whole), spare(m, whole), spare(b, whole)
        spare_logb, spare_c = spare(logb, whole), np.empty((lanes, 2))
        spare_e, spare_r = spare_noise(whole, errors, count, last, dvar, memory, noise_var)
        _groups(lanes, spare_e, spare_r, spare_w, spare_n, spare_m, spare_b, spare_logb, hazard, kappa, alpha0, tiny,
                far, error_max, spare_c, table, work)
        w[:, whole:] = spare_w[:, :tail]
        n[:, whole:] = spare_n[:, :tail]
        logb[:, whole:] = spare_logb[:, :tail]
        m[:, :, whole:] = spare_m[:, :, :tail]
        b[:, :, whole:] = spare_b[:, :, :tail]
        correction[whole:] = spare_c[:tail]
    return DONE


#: The rows of :func:`_groups`' ``work``, each of ``slots`` vectors (:func:`_at`): the runs' weights,
#: their log predictives less the maximum, their growths of ``log(β_x β_y)`` (first ``u_x + u_y + u_x
#: u_y``), ``A``, ``1/(κ + 1)``, ``β' − β`` (2), and their log weights (in log space only).
_U, _LP, _GROWTH, _A, _G, _DELTA, _LOG_W = 0, 1, 2, 3, 4, 5, 7
WORK_ROWS = 8


def work_size(slots: int) -> int:
    """The length of :func:`step`'s ``work`` for ``slots`` runs."""
    return WORK_ROWS * slots * simd.LANES


@numba.njit(inline="always", **JIT_OPTIONS)
def _at(row, k, slots):  # pragma: no cover - compiled
    """Where vector ``k`` of ``work``'s row ``row`` starts."""
    return (row * slots + k) * simd.LANES


@numba.njit(**JIT_OPTIONS)
def _groups(stop, errors, r, w, n, m, b, logb, hazard, kappa, alpha0, tiny, far,
            error_max, correction, table, work):  # pragma: no cover - compiled
    """The step of the streams up to ``stop`` (a multiple of ``LANES``), sixteen at a time, lane by lane
    the operations of the NumPy reference (:mod:`driftlab.simd`); ``work`` of :func:`work_size`.  (The
    group's body is written in the loop, and the functions inlined into it are straight-line code:
    around a branch numba would count a reference to each of a function's arrays, atomically, at
    every sixteen streams.)"""
    slots = w.shape[0]
    lanes = simd.LANES
    size = np.int32(table.shape[0])
    keep = 1.0 - hazard
    bound = np.float32(error_max)
    for i in range(0, stop, lanes):
        x0, x1 = simd.load_pairs(errors, i)
        r0, r1 = simd.load(r, (0, i)), simd.load(r, (1, i))
        e0, e1 = _clipped(x0, bound), _clipped(x1, bound)
        prior0, prior1 = simd.to_f32(r0) * alpha0, simd.to_f32(r1) * alpha0
        # 1. per run: the growth, β' − β, u and A; the growths of log(β_x β_y); the log predictives
        for k in range(slots):
            nk = simd.load(n, (k, i))
            gk = _ONE / (nk + _ONE)
            f = nk * gk
            d = e0 - simd.load(m, (k, 0, i))
            delta0 = d * d * (f * _HALF)
            d = e1 - simd.load(m, (k, 1, i))
            delta1 = d * d * (f * _HALF)
            u0, u1 = delta0 / simd.load(b, (k, 0, i)), delta1 / simd.load(b, (k, 1, i))
            j = simd.to_i32(nk - kappa)  # the run's samples
            if far and simd.any_lane(j >= size):
                ak = simd.where(j < size, simd.gather(table, simd.where(j < size, j, size - np.int32(1))),
                                a_far_v(nk, kappa, alpha0))
            else:
                ak = simd.gather(table, j)
            simd.store(work, _at(_GROWTH, k, slots), u0 + u1 + u0 * u1)
            simd.store(work, _at(_A, k, slots), ak)
            simd.store(work, _at(_G, k, slots), gk)
            simd.store(work, _at(_DELTA, k, slots), delta0)
            simd.store(work, _at(_DELTA + 1, k, slots), delta1)
        for k in range(slots):
            at = _at(_GROWTH, k, slots)
            simd.store(work, at, log1p32v(simd.load(work, at)))
        best = simd.splat(_F32(-np.inf))
        for k in range(slots):
            alpha = (simd.load(n, (k, i)) - kappa) * _HALF + alpha0
            growth = simd.load(work, _at(_GROWTH, k, slots))
            lp = simd.load(work, _at(_A, k, slots)) - _HALF * simd.to_f32(simd.load(logb, (k, i))) \
                - (alpha + _HALF) * growth
            best = simd.maximum(best, lp)
            simd.store(work, _at(_LP, k, slots), lp)
        # 2. less their maximum, the exponentials, times the runs' probabilities
        total = simd.zeros_like(best)
        for k in range(slots):
            at = _at(_LP, k, slots)
            v = simd.load(work, at) - best
            simd.store(work, at, v)
            u = simd.load(w, (k, i)) * exp32v(v)
            simd.store(work, _at(_U, k, slots), u)
            total = total + u
        if not simd.all_lanes(total > tiny):  # a stream's probable runs predicted it hopelessly: in log space
            fine = total > tiny
            top = simd.splat(_F32(-np.inf))
            for k in range(slots):
                wk = simd.load(w, (k, i))
                some = wk > _ZERO
                logw = simd.where(some, log32v(simd.where(some, wk, _ONE)) + simd.load(work, _at(_LP, k, slots)),
                                  _F32(-np.inf))
                simd.store(work, _at(_LOG_W, k, slots), logw)
                top = simd.maximum(top, logw)
            total = simd.zeros_like(best)
            for k in range(slots):
                at = _at(_U, k, slots)
                u = simd.where(fine, simd.load(work, at), exp32v(simd.load(work, _at(_LOG_W, k, slots)) - top))
                simd.store(work, at, u)
                total = total + u
        # 3. the probabilities normalised, the estimate (the runs grown by the sample), the pruning;
        #    every run grown — κ, m, β, log(β_x β_y) — or a new run in the least probable's place
        est0, est1 = estimate(work, _at(_U, 0, slots), _at(_G, 0, slots), slots, total, m, e0, e1, i)
        product = prior0 * prior1  # log(β₀_x β₀_y) by one logarithm where the product is a normal number
        if simd.all_lanes(product >= logf.TINY_NORMAL) and simd.all_lanes(product <= logf.LARGEST):
            log_prior = simd.to_f64(log32v(product))
        else:
            normal = simd.where(product >= logf.TINY_NORMAL, product, _F32(np.inf)) <= logf.LARGEST
            log_prior = simd.to_f64(simd.where(normal, log32v(simd.where(normal, product, _ONE)),
                                               log32v(prior0) + log32v(prior1)))
        low, high, merged = find_runs(work, _at(_U, 0, slots), slots, keep)
        for k in range(slots):
            grow_run(w, n, m, work, _at(_U, k, slots), _at(_G, k, slots), k, i, low, high, merged, hazard, keep,
                     kappa, e0, e1, est0, est1)
            new = low == float(k)
            b0, b1 = simd.load(b, (k, 0, i)), simd.load(b, (k, 1, i))
            simd.store(b, (k, 0, i), simd.where(new, prior0, b0 + simd.load(work, _at(_DELTA, k, slots))))
            simd.store(b, (k, 1, i), simd.where(new, prior1, b1 + simd.load(work, _at(_DELTA + 1, k, slots))))
            growth = simd.to_f64(simd.load(work, _at(_GROWTH, k, slots)))
            simd.store(logb, (k, i), simd.where(new, log_prior, simd.load(logb, (k, i)) + growth))
        simd.store_pairs(correction, i, simd.to_f64(est0), simd.to_f64(est1))
