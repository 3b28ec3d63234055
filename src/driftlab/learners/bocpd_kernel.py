"""The fused form of :class:`~driftlab.learners.bocpd.BOCPD`'s step (numba).

The NumPy reference (:meth:`BOCPD._step <driftlab.learners.bocpd.BOCPD._step>`) is the
definition; at 10,000 streams its dozens of passes over ``(slots, 2, N)`` arrays cost more than
the arithmetic.  Here the same step is three loops around the exponential, which NumPy takes in
single precision exactly as the reference does:

1. :func:`exponents` — per run and stream: ``1/f = n/(n + 1)`` and the exponent
   ``−(z_x + z_y)/(2f)`` (single precision);
2. :func:`weigh` — the predictives ``e^{…}/f`` and their total per stream (the caller falls back
   on the reference when a stream's total is too small: log space);
3. :func:`grow` — the weights normalised, every run grown by the sample, the estimate, the
   hazard, and :func:`prune`: the least probable run makes way for a new one, its probability
   added to the most probable's (the first minimum and maximum, NumPy's tie rule).

Elementwise expressions are in the reference's order of operations; the sums over runs may be
added in another order than NumPy's ``einsum``, so the two agree to rounding (1e-12).  Arrays
are flat: ``(slots, N)`` per run, ``(slots, 2, N)`` per run and axis, ``(2, N)`` per axis.
"""

from __future__ import annotations

import numba
import numpy as np

from driftlab.kernel import JIT_OPTIONS


@numba.njit(**JIT_OPTIONS)
def exponents(e, r, n, m, inv_f, quad, exponent, inv_r):  # pragma: no cover - compiled
    """``inv_r``: ``(2, N)`` scratch, ``1/r``."""
    slots, streams = n.shape
    half = -0.5
    for a in range(2):
        for i in range(streams):
            inv_r[a, i] = 1.0 / r[a, i]
    for k in range(slots):
        for i in range(streams):
            f = n[k, i] / (n[k, i] + 1.0)
            d0 = e[0, i] - m[k, 0, i]
            d1 = e[1, i] - m[k, 1, i]
            q = (d0 * d0 * inv_r[0, i] + d1 * d1 * inv_r[1, i]) * f
            inv_f[k, i] = f
            quad[k, i] = q
            exponent[k, i] = np.float32(q * half)


@numba.njit(**JIT_OPTIONS)
def weigh(exponent, inv_f, w, pred, total):  # pragma: no cover - compiled
    slots, streams = w.shape
    for i in range(streams):
        total[i] = 0.0
    for k in range(slots):
        for i in range(streams):
            v = np.float64(exponent[k, i]) * inv_f[k, i]
            pred[k, i] = v
            total[i] += w[k, i] * v


@numba.njit(**JIT_OPTIONS)
def grow(e, pred, total, w, n, m, hazard, kappa, estimate, correction, index, value):  # pragma: no cover - compiled
    """``index`` ``(2, N)`` integer and ``value`` ``(2, N)`` float scratch arrays (:func:`prune`)."""
    slots, streams = w.shape
    keep = 1.0 - hazard
    for i in range(streams):
        total[i] = 1.0 / total[i]
    inv_n = value[0]  # scratch until the pruning
    for k in range(slots):
        for i in range(streams):
            w[k, i] = w[k, i] * pred[k, i] * total[i]
            n[k, i] = n[k, i] + 1.0
            inv_n[i] = 1.0 / n[k, i]
        for a in range(2):
            for i in range(streams):
                m[k, a, i] = m[k, a, i] + (e[a, i] - m[k, a, i]) * inv_n[i]
    for a in range(2):
        for i in range(streams):
            estimate[a, i] = w[0, i] * m[0, a, i]
        for k in range(1, slots):
            for i in range(streams):
                estimate[a, i] += w[k, i] * m[k, a, i]
    for i in range(streams):
        correction[i, 0] = estimate[0, i]
        correction[i, 1] = estimate[1, i]
    for k in range(slots):
        for i in range(streams):
            w[k, i] = w[k, i] * keep
    prune(w, n, m, estimate, hazard, kappa, index, value)


@numba.njit(**JIT_OPTIONS)
def prune(w, n, m, estimate, hazard, kappa, index, value):  # pragma: no cover - compiled
    """In place: ``w``, ``n`` ``(slots, N)``, ``m`` ``(slots, 2, N)``, ``estimate`` ``(2, N)``
    (``index``, ``value``: unused scratch, kept for the call's shape).  Per stream, the first
    least and most probable run (NumPy's tie rule) by selects on scalars, then the merge and the
    new run."""
    slots, streams = w.shape
    for i in range(streams):
        low = 0
        high = 0
        w_low = w[0, i]
        w_high = w_low
        for k in range(1, slots):  # selects, not branches: the comparisons are unpredictable
            v = w[k, i]
            below = v < w_low
            above = v > w_high
            low = k if below else low
            w_low = v if below else w_low
            high = k if above else high
            w_high = v if above else w_high
        w[high, i] = w_high + w_low
        w[low, i] = hazard
        n[low, i] = kappa
        m[low, 0, i] = estimate[0, i]
        m[low, 1, i] = estimate[1, i]


@numba.njit(**JIT_OPTIONS)
def split_axes(errors, e):  # pragma: no cover - compiled
    """``e[a, i] = errors[i, a]``: the ``(N, 2)`` errors axis-first, ``(2, N)`` (NumPy's strided copy is slower)."""
    for i in range(errors.shape[0]):
        e[0, i] = errors[i, 0]
        e[1, i] = errors[i, 1]
