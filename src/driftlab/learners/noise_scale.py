"""The noise variance of an error stream, estimated online from its first differences.

The new learners (Kalman, Huber, CUSUM, BOCPD) need the standard deviation ``σ`` of the
error samples around their systematic part, and must not be told it: it is 1 cm on one
floor and 7 cm on another (thesis Table 4.3), in cm in the point-mass simulation and in px
on the arena.  Consecutive errors ``e_t = b_t + v_t`` with a slowly varying systematic part
``b_t`` differ by ``d_t = e_t − e_{t−1} ≈ v_t − v_{t−1}``, whose variance is ``2σ²`` whatever
``b`` is — a step or a tracking jump spoils only one or two differences.  The estimate is a
running mean of ``d²`` that is robust to those:

    v_t = v_{t−1} + w_t (min(d_t², c² v_{t−1}) / κ(c) − v_{t−1}),    σ̂² = v_t / 2

with ``w_t = max(1/n, 1/memory)`` (a plain mean of the first ``memory`` differences, then an
exponential memory of that length, so that a new floor's noise is learned), each ``d²``
clipped at ``c = 2.5`` standard deviations (from the third difference on), and
``κ(c) = E[min(z², c²)]`` for a standard normal ``z``, which makes the clipped mean unbiased
for Gaussian noise.  This is the Winsorised variance of robust statistics (Huber & Ronchetti,
*Robust Statistics*, 2nd ed., 2009, §5.4) made recursive, applied to differences as in the
von Neumann successive-difference estimator of a variance.
"""

from __future__ import annotations

import numpy as np

from driftlab.kernel import fused
from driftlab.learners.noise_limits import CLIP, KAPPA, MIN_VARIANCE  # noqa: F401 (re-exported)

#: Differences an estimate must rest on before a detector trusts it (CUSUM's warm-up).
WARMUP = 10
#: The learners' fused kernels (:mod:`driftlab.kernel`) run from this many streams on: below it
#: the NumPy references are as fast, and a process that never updates a big batch does not pay
#: numba's import and the loading of the compiled kernels (about 2 s).  Both give the same numbers.
FUSED_MIN_STREAMS = 2000


def use_fused(streams: int) -> bool:
    """Whether a learner step over ``streams`` streams runs its fused kernel."""
    return streams >= FUSED_MIN_STREAMS and fused()


def update_noise_scale(errors: np.ndarray, count: np.ndarray, last: np.ndarray, dvar: np.ndarray,
                       memory: int, out: np.ndarray | None = None) -> np.ndarray:
    """Take one error per stream into the difference-variance estimate, in place.

    The arrays are axis-first, ``(2,) + batch`` (so that the per-stream ``count`` broadcasts
    along the batch, NumPy's fast way).

    Args:
        errors: ``(2,) + batch`` the new errors.
        count: ``batch`` errors taken before these.
        last: ``(2,) + batch`` the previous error of each stream (updated to ``errors``).
        dvar: ``(2,) + batch`` the estimate of ``Var(d) = 2σ²`` (updated).
        memory: differences averaged before the estimate becomes an exponential average.
        out: an optional ``(2,) + batch`` work array that receives ``σ̂²`` (no temporaries are
            allocated in the steady state).

    Returns:
        ``σ̂²``, ``(2,) + batch`` (at least :data:`MIN_VARIANCE`; meaningless before the second
        error of a stream, where ``count == 0``).
    """
    if errors.ndim > 1 and use_fused(count.size) and last.flags.c_contiguous and dvar.flags.c_contiguous \
            and (out is None or out.flags.c_contiguous):
        return _update_fused(errors, count, last, dvar, memory, out)
    target = np.subtract(errors, last, out=out)
    np.square(target, out=target)  # d²
    low = int(count.min()) if count.size else memory
    if low >= memory:  # the steady state: every stream past its first `memory` differences
        np.multiply(dvar, CLIP**2, out=last)  # `last` is free once d is taken: a work array
        np.minimum(target, last, out=target)
        target *= 1.0 / KAPPA
        target -= dvar
        target *= 1.0 / memory
        dvar += target
    else:
        d2 = target.copy()
        np.minimum(target, CLIP**2 * dvar, out=target)
        target *= 1.0 / KAPPA
        if low < 2:  # the first difference sets the scale; clip from the next on
            target = np.where(count >= 2, target, d2)
        weight = 1.0 / np.clip(count, 1.0, memory)
        if low < 1:
            weight = weight * (count >= 1)
        target -= dvar
        target *= weight
        dvar += target
    last[...] = errors
    np.multiply(dvar, 0.5, out=target)
    return np.maximum(target, MIN_VARIANCE, out=target)


def _update_fused(errors: np.ndarray, count: np.ndarray, last: np.ndarray, dvar: np.ndarray, memory: int,
                  out: np.ndarray | None) -> np.ndarray:
    """:func:`update_noise_scale` by the fused loop (:mod:`driftlab.learners.noise_scale_kernel`)."""
    import driftlab.learners.noise_scale_kernel as noise_scale_kernel

    if out is None:
        out = np.empty_like(errors)
    flat = (2, count.size)
    noise_scale_kernel.update(np.ascontiguousarray(errors).reshape(flat), count.reshape(-1), last.reshape(flat),
                              dvar.reshape(flat), memory, out.reshape(flat))
    return out


def noise_variance(dvar: np.ndarray) -> np.ndarray:
    """``σ̂²`` from the difference-variance estimate ``dvar`` (:func:`update_noise_scale`)."""
    return np.maximum(0.5 * dvar, MIN_VARIANCE)
