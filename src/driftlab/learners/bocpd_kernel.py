"""The fused form of :class:`~driftlab.learners.bocpd.BOCPD`'s step (numba).

The NumPy reference (:meth:`BOCPD._step <driftlab.learners.bocpd.BOCPD._step>`) is the
definition; at 10,000 streams its dozens of passes over ``(slots, 2, N)`` arrays cost more than
the arithmetic.  Here the whole step is one call, :func:`step`: the streams' counts checked
(:func:`count_range`), the noise estimate (:func:`noise_variance`), then one loop, :func:`_groups`,
that takes the streams :data:`driftlab.simd.LANES` (sixteen) at a time in explicit vectors
(:mod:`driftlab.simd`) through the whole step — the errors read as the two columns of their
``(N, 2)`` array (:func:`driftlab.simd.load_pairs`), the correction written back so
(:func:`driftlab.simd.store_pairs`):

1. per run: ``1/(n + 1)``, ``1/f = n/(n + 1)`` and the exponent ``−(z_x + z_y)/(2f)``; its
   exponential in single precision by :func:`exp32v` (the reference's
   :func:`~driftlab.learners.expf.exp32` operation for operation), the predictive ``e^{…}/f`` times
   the run's probability, and their total per stream;
2. a stream whose total is below ``TINY`` is weighed in log space (:func:`_log_space_lane`: a rare,
   scalar path, as the reference's);
3. per run: the probability normalised and the estimate; the least and most probable run after
   the hazard (the first minimum and maximum: NumPy's tie rule) and the pruning — the least
   probable's place to a new run, its probability to the most probable's; then every run grown
   by the sample, or the new one in its place; the correction.  Choices are selects, not
   branches (the comparisons are unpredictable).

The last ``N mod 16`` streams run on copies padded with the last stream (:func:`spare`,
:func:`spare_noise`).  Why by hand, and sixteen lanes: :mod:`driftlab.learners.bocpd_t_kernel`'s docstring and
``docs/decisions.md``, decision 35 (the earlier form, some ten loops along the streams in blocks
of 256, took 258 µs at 10,000 streams).

Elementwise expressions are in the reference's order of operations; the sums over runs may be
added in another order than NumPy's ``einsum``, so the two agree to rounding (1e-12).  Arrays are
flat: ``(slots, N)`` per run, ``(slots, 2, N)`` per run and axis, ``(2, N)`` per axis.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from driftlab import simd
from driftlab.kernel import JIT_OPTIONS
from driftlab.learners.expf import C1, C2, LOG2E, LOW, P
from driftlab.learners.noise_scale_kernel import update_rows

_P0, _P1, _P2, _P3, _P4, _P5 = P
_HALF, _ONE = np.float32(0.5), np.float32(1.0)
_TWO_M32 = np.float32(2.0**-32)
#: The rows of :func:`_groups`' ``work``, each of ``slots`` vectors (:func:`_at`): the runs'
#: weights, ``1/(n + 1)``; then two vectors, ``1/r`` per axis, and one, the totals.
_U, _G = 0, 1
WORK_ROWS = 2


def work_size(slots: int) -> int:
    """The length of :func:`step`'s ``work`` for ``slots`` runs."""
    return (WORK_ROWS * slots + 3) * simd.LANES


@numba.njit(inline="always", **JIT_OPTIONS)
def _at(row, k, slots):  # pragma: no cover - compiled
    """Where vector ``k`` of ``work``'s row ``row`` starts."""
    return (row * slots + k) * simd.LANES


@numba.njit(inline="always", **JIT_OPTIONS)
def exp32v(x):  # pragma: no cover - compiled
    """:func:`driftlab.learners.expf.exp32` of each lane of a :data:`driftlab.simd.f32v`: the same float32
    operations."""
    x = simd.where(x > LOW, x, LOW)
    k = simd.floor(LOG2E * x + _HALF)
    r = x - k * C1
    r = r - k * C2
    p = ((((_P0 * r + _P1) * r + _P2) * r + _P3) * r + _P4) * r + _P5
    p = p * (r * r) + r + _ONE
    bits = (simd.to_i32(k) + np.int32(127 + 32)) << np.int32(23)
    return p * simd.from_bits(bits) * _TWO_M32


@numba.njit(**JIT_OPTIONS)
def step(errors, count, last, dvar, memory, noise_var, w, n, m, hazard, kappa, tiny, correction, r,
         work):  # pragma: no cover - compiled
    """The whole step, in place; ``False``, with the state untouched, if a stream takes its first
    error (the reference's case).  ``errors``, ``correction`` ``(N, 2)``; ``count`` ``(N,)`` (int64);
    ``last``, ``dvar`` ``(2, N)`` the noise estimate's state, unused if ``noise_var > 0`` (a known
    noise variance); ``w``, ``n`` ``(slots, N)``, ``m`` ``(slots, 2, N)`` the runs.  Work arrays: ``r``
    ``(2, N)``, ``work`` of :func:`work_size`."""
    streams = count.shape[0]
    if count_range(count, 1)[0] < 1:
        return False
    lanes = simd.LANES
    whole = streams - streams % lanes
    noise_variance(whole, errors, count, last, dvar, memory, noise_var, r)
    _groups(whole, errors, r, w, n, m, hazard, kappa, tiny, correction, work)
    if whole < streams:  # the last streams, fewer than LANES: on copies, the last stream again in the spare lanes
        tail = streams - whole
        spare_w, spare_n, spare_m, spare_c = spare(w, whole), spare(n, whole), spare(m, whole), np.empty((lanes, 2))
        spare_e, spare_r = spare_noise(whole, errors, count, last, dvar, memory, noise_var)
        _groups(lanes, spare_e, spare_r, spare_w, spare_n, spare_m, hazard, kappa, tiny, spare_c, work)
        w[:, whole:] = spare_w[:, :tail]
        n[:, whole:] = spare_n[:, :tail]
        m[:, :, whole:] = spare_m[:, :, :tail]
        correction[whole:] = spare_c[:tail]
    return True


@numba.njit(inline="always", **JIT_OPTIONS)
def count_range(count, first):  # pragma: no cover - compiled
    """The fewest errors a stream has taken (``first`` if every stream has taken at least as many:
    the fused steps take a stream from its ``first``-th error on) and the most (0 if none)."""
    fewest, most = first, 0
    for c in count:
        fewest = min(fewest, c)
        most = max(most, c)
    return fewest, most


@numba.njit(**JIT_OPTIONS)
def spare(x, start):  # pragma: no cover - compiled
    """A copy of ``x``'s streams (its last axis) from ``start``, ``LANES`` of them, the last stream
    repeated (shared with :mod:`driftlab.learners.bocpd_t_kernel`)."""
    streams = x.shape[-1]
    rows = x.size // streams
    flat = x.reshape((rows, streams))
    out = np.empty((rows, simd.LANES), x.dtype)
    for row in range(rows):
        for j in range(simd.LANES):
            out[row, j] = flat[row, min(start + j, streams - 1)]
    return out.reshape(x.shape[:-1] + (simd.LANES,))


@numba.njit(**JIT_OPTIONS)
def spare_noise(whole, errors, count, last, dvar, memory, noise_var):  # pragma: no cover - compiled
    """The errors and noise variance of the streams from ``whole`` (fewer than ``LANES``) on copies
    padded as :func:`spare`'s, their noise estimate's state updated in place."""
    tail = count.shape[0] - whole
    spare_last, spare_dvar = spare(last, whole), spare(dvar, whole)
    spare_e, spare_r = spare_rows(errors, whole), np.empty((2, simd.LANES))
    noise_variance(simd.LANES, spare_e, spare(count, whole), spare_last, spare_dvar, memory, noise_var, spare_r)
    last[:, whole:] = spare_last[:, :tail]
    dvar[:, whole:] = spare_dvar[:, :tail]
    return spare_e, spare_r


@numba.njit(**JIT_OPTIONS)
def spare_rows(x, start):  # pragma: no cover - compiled
    """:func:`spare` of an ``(N, 2)`` array, whose streams are its rows."""
    streams = x.shape[0]
    out = np.empty((simd.LANES, 2), x.dtype)
    for j in range(simd.LANES):
        out[j] = x[min(start + j, streams - 1)]
    return out


@numba.njit(**JIT_OPTIONS)
def noise_variance(stop, errors, count, last, dvar, memory, noise_var, r):  # pragma: no cover - compiled
    """The noise variance of the streams up to ``stop`` into ``r`` ``(2, N)``: ``noise_var`` if ``> 0``,
    else the online estimate (:func:`driftlab.learners.noise_scale_kernel.update_rows`), in a pass of
    its own (in the loop over the groups it measured slower: ``docs/decisions.md``, decision 37)."""
    if noise_var > 0.0:
        r[:, :stop] = noise_var
    else:
        update_rows(errors, count, last, dvar, memory, r, stop)


@numba.njit(**JIT_OPTIONS)
def _groups(stop, errors, r, w, n, m, hazard, kappa, tiny, correction, work):  # pragma: no cover - compiled
    """The step of the streams up to ``stop`` (a multiple of ``LANES``), sixteen at a time, lane by lane
    the operations of the NumPy reference (:mod:`driftlab.simd`).  (The group's body is written in the
    loop, and the functions inlined into it are straight-line code: around a branch numba would
    count a reference to each of a function's arrays, atomically, at every sixteen streams.)"""
    slots = w.shape[0]
    lanes = simd.LANES
    inv_r_at, totals = _at(WORK_ROWS, 0, slots), _at(WORK_ROWS, 2, slots)
    for i in range(0, stop, lanes):
        e0, e1 = simd.load_pairs(errors, i)
        inv_r0, inv_r1 = 1.0 / simd.load(r, (0, i)), 1.0 / simd.load(r, (1, i))
        # 1. the predictive of the sample under each run, times its probability
        total = simd.splat(0.0)
        for k in range(slots):
            nk = simd.load(n, (k, i))
            gk = 1.0 / (nk + 1.0)
            f = nk * gk
            d0 = e0 - simd.load(m, (k, 0, i))
            d1 = e1 - simd.load(m, (k, 1, i))
            quad = (d0 * d0 * inv_r0 + d1 * d1 * inv_r1) * f
            x = exp32v(simd.to_f32(quad * -0.5))
            u = simd.load(w, (k, i)) * (simd.to_f64(x) * (nk * gk))
            simd.store(work, _at(_G, k, slots), gk)
            simd.store(work, _at(_U, k, slots), u)
            total = total + u
        # 2. a sample far off every probable run: weighed in log space
        if not simd.all_lanes(total > tiny):
            simd.store(work, inv_r_at, inv_r0)
            simd.store(work, inv_r_at + lanes, inv_r1)
            simd.store(work, totals, total)
            for lane in range(lanes):
                if not work[totals + lane] > tiny:
                    work[totals + lane] = _log_space_lane(errors, w, n, m, kappa, work, i, lane)
            total = simd.load(work, totals)
        # 3. the runs' probabilities normalised, the estimate (the runs grown by the sample), the
        #    pruning; every run grown, the least probable's place to a new run
        est0, est1 = estimate(work, _at(_U, 0, slots), _at(_G, 0, slots), slots, total, m, e0, e1, i)
        keep = 1.0 - hazard
        low, high, merged = find_runs(work, _at(_U, 0, slots), slots, keep)
        for k in range(slots):
            grow_run(w, n, m, work, _at(_U, k, slots), _at(_G, k, slots), k, i, low, high, merged, hazard, keep,
                     kappa, e0, e1, est0, est1)
        simd.store_pairs(correction, i, est0, est1)


@numba.njit(inline="always", **JIT_OPTIONS)
def estimate(work, u0, g0, slots, total, m, e0, e1, i):  # pragma: no cover - compiled
    """The runs' probabilities (``slots`` vectors of ``work`` from ``u0``) normalised by their
    ``total``, in place, and the estimate: the runs' means grown by the sample (the errors ``e0``,
    ``e1``; ``1/(n + 1)`` the vectors from ``g0``) averaged, per axis.  Shared by both BOCPD steps,
    as :func:`find_runs` and :func:`grow_run` are."""
    inverse = 1.0 / total
    est0, est1 = simd.zeros_like(total), simd.zeros_like(total)
    for k in range(slots):
        at = u0 + k * simd.LANES
        u = simd.load(work, at) * inverse
        simd.store(work, at, u)
        gk = simd.load(work, g0 + k * simd.LANES)
        mk = simd.load(m, (k, 0, i))
        est0 = est0 + u * (mk + (e0 - mk) * gk)
        mk = simd.load(m, (k, 1, i))
        est1 = est1 + u * (mk + (e1 - mk) * gk)
    return est0, est1


@numba.njit(inline="always", **JIT_OPTIONS)
def find_runs(work, u0, slots, keep):  # pragma: no cover - compiled
    """The least and the most probable run after the hazard (``keep`` = 1 − hazard; the first of
    equals, NumPy's tie rule), as places (floats), and the sum of their probabilities."""
    w_low = simd.load(work, u0) * keep
    w_high = w_low
    low, high = simd.zeros_like(w_low), simd.zeros_like(w_low)  # places, in the weights' precision
    for k in range(1, slots):
        v = simd.load(work, u0 + k * simd.LANES) * keep
        below, above = v < w_low, v > w_high
        place = float(k)
        low, high = simd.where(below, place, low), simd.where(above, place, high)
        w_low, w_high = simd.where(below, v, w_low), simd.where(above, v, w_high)
    return low, high, w_high + w_low


@numba.njit(inline="always", **JIT_OPTIONS)
def grow_run(w, n, m, work, u_at, g_at, k, i, low, high, merged, hazard, keep, kappa, e0, e1, est0,
             est1):  # pragma: no cover - compiled
    """Run ``k``'s probability after the hazard and the pruning (``hazard`` where it is the least
    probable, whose place a new run takes; the least and most probable's together where it is the
    most probable), its ``n`` and ``m`` grown by the sample — or the new run's, ``kappa`` and the
    estimate."""
    place = float(k)
    new = low == place
    v = simd.load(work, u_at) * keep
    simd.store(w, (k, i), simd.where(new, hazard, simd.where(high == place, merged, v)))
    gk = simd.load(work, g_at)
    simd.store(n, (k, i), simd.where(new, kappa, simd.load(n, (k, i)) + 1.0))
    mk = simd.load(m, (k, 0, i))
    simd.store(m, (k, 0, i), simd.where(new, est0, mk + (e0 - mk) * gk))
    mk = simd.load(m, (k, 1, i))
    simd.store(m, (k, 1, i), simd.where(new, est1, mk + (e1 - mk) * gk))


@numba.njit(**JIT_OPTIONS)
def _log_space_lane(errors, w, n, m, kappa, work, i, lane):  # pragma: no cover - compiled
    """Stream ``i + lane``'s runs weighed in log space (the reference's branch): the ``_U`` row of
    ``work`` gets the weights relative to the best predicting run — every run with a sample alike
    when none predicted this one at all.  Returns their total.  (``work`` holds ``1/(n + 1)`` per
    run and ``1/r`` per axis.)"""
    slots, lanes = w.shape[0], simd.LANES
    at = i + lane
    inv_r_at = _at(WORK_ROWS, 0, slots) + lane
    inv_r0, inv_r1 = work[inv_r_at], work[inv_r_at + lanes]
    best = -np.inf
    for k in range(slots):
        f = n[k, at] * work[_at(_G, k, slots) + lane]
        d0 = errors[at, 0] - m[k, 0, at]
        d1 = errors[at, 1] - m[k, 1, at]
        quad = (d0 * d0 * inv_r0 + d1 * d1 * inv_r1) * f
        v = -0.5 * quad + math.log(f)
        work[_at(_U, k, slots) + lane] = v
        best = max(best, v)
    total = 0.0
    for k in range(slots):
        u = _at(_U, k, slots) + lane
        work[u] = w[k, at] * math.exp(work[u] - best)
        total += work[u]
    if not total > 0.0:  # every probable run predicted it hopelessly: keep them alike
        total = 0.0
        for k in range(slots):
            u = _at(_U, k, slots) + lane
            work[u] = 1.0 if n[k, at] > kappa else 0.0
            total += work[u]
    return total
