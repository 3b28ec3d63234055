"""Bayesian online changepoint detection (Adams & MacKay 2007) of the systematic error.

The errors are modelled as segments: within a segment they scatter around a constant mean
``b`` (per axis, noise ``σ``), and a new segment starts before any sample with probability
``hazard`` (a floor change, a knock, a recalibration).  The learner keeps the posterior over the
*run length* — how many samples ago the current segment began — and, for each run length, the
conjugate posterior of the segment's mean: with the prior ``b ~ N(m₀, σ²/κ₀)`` and ``n``
samples of sum ``S``, ``b | data ~ N((κ₀m₀ + S)/(κ₀ + n), σ²/(κ₀ + n))``, which predicts the
next error as ``N(mean, σ²(1 + 1/(κ₀ + n)))``.  Each sample (R. P. Adams and D. J. C. MacKay,
*Bayesian Online Changepoint Detection*, arXiv:0710.3742, 2007, Algorithm 1):

1. weighs every run length by how well it predicted the sample (both axes together: a floor
   changes both);
2. grows every run by the sample, keeping ``1 − hazard`` of its probability, and starts a new
   run of probability ``hazard`` whose prior is centred on the current estimate with a wide
   spread (``prior_sd`` noise standard deviations: ``κ₀ = 1/prior_sd²``);
3. gives as the correction the posterior mean of the current segment's mean, averaged over run
   lengths.

While nothing changes one long run keeps nearly all the probability and the correction is the
mean of its samples (σ/√n); after a change the run that began there takes over within a sample
or two for a shift of a few σ, and its mean re-learns from the samples since the change.

**Bounded cost.**  The run-length distribution is truncated to the ``slots`` most probable run
lengths (the pruning of Adams & MacKay §2.4, which drop the runs of negligible probability, made
fixed-size so that a step costs ``O(slots)`` per stream and is batched over every stream): each
sample a new run begins in the place of the least probable one, whose probability goes to the
most probable.  While nothing changes the long run keeps its place and the others turn over;
after a change the run that began there gains probability with every sample and is kept until it
takes over, however long that takes — so four slots do what a ring of the eight most recent run
lengths did (``docs/decisions.md``, decisions 24 and 25).  The noise ``σ`` is estimated online
(:mod:`driftlab.learners.noise_scale`) unless ``noise_sd`` is given.

**Precision and speed.**  The predictive's exponential is taken in single precision (it is a
weight; 1e-7 relative changes no correction that matters), by Cephes' ``expf`` written out
(:mod:`driftlab.learners.expf`), so that the fused loop computes it operation for operation, 8
to a vector; a stream whose every run's predictive under-flows is weighed in log space.  The
step is written twice (:mod:`driftlab.kernel`): the NumPy reference below, and one fused call
(:mod:`driftlab.learners.bocpd_kernel`) for big batches; the two are tested equal
(``docs/decisions.md``, decision 28).

>>> learner = BOCPD(noise_sd=1.0)
>>> for e in [0.1, -0.2, 0.1, 0.0, 6.0, 6.2, 5.8]:
...     c = learner.update([[e, 0.0]])
>>> round(float(c[0, 0]), 1)                      # the run since the change
6.0
"""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.learners.expf import exp32
from driftlab.learners.noise_scale import update_noise_scale, use_fused
from driftlab.learners.stateful import ArrayLearner, Layout
from driftlab.validate import check_int, check_number

#: Below this total probability of the sample (single-precision exponentials under-flow near
#: 1e-38) a stream's runs are weighed in log space.
TINY = 1e-30


class BOCPD(ArrayLearner):
    """Bayesian online changepoint detection: the mean of the current segment, averaged over run lengths.

    Args:
        hazard: the probability per sample that a new segment starts (1 / the expected
            segment length).
        slots: run lengths kept, the most probable ones (the truncation that bounds the cost per step).
        prior_sd: how far from the current estimate a new segment's mean may be, in noise
            standard deviations (the width of the prior of a new segment).
        noise_sd: the noise's standard deviation in the errors' unit; ``None``: estimated online.
        memory: samples the noise estimate averages (:mod:`driftlab.learners.noise_scale`).
    """

    name = "bocpd"

    def __init__(self, hazard: float = 0.01, slots: int = 4, prior_sd: float = 10.0,
                 noise_sd: float | None = None, memory: int = 100) -> None:
        super().__init__()
        self.hazard = check_number("hazard", hazard, low=0.0, high=1.0, low_open=True, high_open=True)
        self.slots = check_int("slots", slots, 2)
        self.prior_sd = check_number("prior_sd", prior_sd, low=0.0, low_open=True)
        self.noise_sd = None if noise_sd is None else check_number("noise_sd", noise_sd, low=0.0, low_open=True)
        self.memory = check_int("memory", memory, 2)
        self._kappa = 1.0 / self.prior_sd**2
        self._kernel_cache: tuple | None = None  # _kernel_state's

    def params(self) -> dict[str, Any]:
        return {"hazard": self.hazard, "slots": self.slots, "prior_sd": self.prior_sd,
                "noise_sd": self.noise_sd, "memory": self.memory}

    def _layout(self) -> Layout:
        k = self.slots
        # w: run-length probabilities; n: κ₀ + samples of the run; m: its posterior mean (axis-first,
        # (slots, 2) + batch).  Slot 0 is the long run; slots 1 … slots − 1 a ring of the most recent.
        layout: Layout = {"w": ((k,), ()), "n": ((k,), ()), "m": ((k, 2), ())}
        if self.noise_sd is None:
            layout.update(last=((2,), ()), dvar=((2,), ()))
        return layout

    def _initialise(self, state: dict[str, np.ndarray]) -> None:
        state["w"][0] = 1.0  # one run, begun before the first sample, prior centred on 0
        state["n"][...] = self._kappa

    def _begin(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
               state: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, int] | None:
        """The start of a step: ``None`` if the fused step did the whole of it; else the errors
        axis-first ``e``, the noise variance ``r`` (both ``(2,) + batch``; the online estimate taken
        in, or ``noise_sd²``) and the least count of the streams (−1 if there are none)."""
        work = self._work
        if use_fused(count.size) and errors.flags.c_contiguous and correction.flags.c_contiguous \
                and self._fused_step(errors, count, correction, state):
            return None
        e = work("e", (2,) + count.shape)
        e[...] = np.moveaxis(errors, -1, 0)  # (2,) + batch
        low = int(count.min()) if count.size else -1  # -1: no streams
        if self.noise_sd is None:
            r = update_noise_scale(e, count, state["last"], state["dvar"], self.memory, out=work("r", e.shape))
        else:
            r = np.full(e.shape, self.noise_sd**2)
        return e, r, low

    def _step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
              state: dict[str, np.ndarray]) -> None:
        begun = self._begin(errors, count, correction, state)
        if begun is None:
            return
        e, r, low = begun
        work = self._work
        if low == 0 and self.noise_sd is None:
            r = np.where(count == 0, 1.0, r)  # one run only: its weight does not need r
        inv_r = np.divide(1.0, r, out=r)
        w, n, m = state["w"], state["n"], state["m"]
        slots = (self.slots,) + count.shape
        # 1. the predictive probability of the sample under each run length (both axes):
        #    N(e; m, r f) per axis, f = 1 + 1/n, i.e. ∝ e^{−(z_x + z_y) / (2f)} / f with z = (e − m)² / r.
        step = np.add(n, 1.0, out=work("step", slots))
        np.divide(1.0, step, out=step)  # 1/(n + 1): also the step of the growth below
        inv_f = np.multiply(n, step, out=work("inv_f", slots))  # 1/f = n / (n + 1)
        d = np.subtract(e, m, out=work("d", m.shape))  # (slots, 2) + batch
        z = np.multiply(d, d, out=work("z", m.shape))
        z *= inv_r
        quad = np.add(z[:, 0], z[:, 1], out=work("quad", slots))
        quad *= inv_f
        # the exponential in single precision (a weight: 1e-7 relative is harmless), by exp32
        pred32 = np.multiply(quad, -0.5, out=work("pred32", slots, np.float32), casting="same_kind")
        exp32(pred32, (work("exp32_k", slots, np.float32), work("exp32_r", slots, np.float32),
                       work("exp32_bits", slots, np.int32)))
        pred = np.multiply(pred32, inv_f, out=work("pred", slots))
        total = np.einsum("k...,k...->...", w, pred, out=work("total", count.shape))
        if total.min(initial=np.inf) > TINY:
            w *= pred
        else:  # a sample far off every probable run: weighed in log space, as Adams & MacKay
            lost = ~(total > TINY)
            logpred = -0.5 * quad[:, lost] + np.log(inv_f[:, lost])
            logpred -= logpred.max(axis=0)
            fresh = w[:, lost] * np.exp(logpred)
            hopeless = ~(fresh.sum(axis=0) > 0)  # every probable run predicted it hopelessly: keep them alike
            if hopeless.any():
                fresh[:, hopeless] = n[:, lost][:, hopeless] > self._kappa
            w *= pred
            w[:, lost] = fresh
            total = w.sum(axis=0)
        w *= np.divide(1.0, total, out=total)
        # 2. every run grows by the sample
        n += 1.0
        d *= step[:, None]
        m += d
        estimate = np.einsum("k...,ka...->a...", w, m, out=work("estimate", e.shape))
        np.moveaxis(correction, -1, 0)[...] = estimate
        # 3. a new run begins (probability hazard) in the place of the least probable, whose probability
        #    goes to the most probable: the K most probable run lengths kept (Adams & MacKay §2.4's pruning)
        w *= 1.0 - self.hazard
        if count.size == 0:
            return
        self._prune(w, [(n, self._kappa), (m, estimate[None])])

    def _fused_step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
                    state: dict[str, np.ndarray]) -> bool:
        """The whole step by one fused call (:func:`driftlab.learners.bocpd_kernel.step`); ``False``,
        with nothing done, when a stream takes its first error (the reference's case)."""
        import driftlab.learners.bocpd_kernel as bocpd_kernel

        streams = count.size
        flat, noise = self._kernel_state(state, streams)
        work = self._work
        return bocpd_kernel.step(errors.reshape(streams, 2), count.reshape(streams), *noise, flat["w"], flat["n"],
                                 flat["m"], self.hazard, self._kappa, TINY, correction.reshape(streams, 2),
                                 work("r", (2, streams)), work("group", (bocpd_kernel.work_size(self.slots),)))

    def _kernel_state(self, state: dict[str, np.ndarray], streams: int) -> tuple[dict[str, np.ndarray], tuple]:
        """The fused steps' view of the state: each array flat (``prefix + (streams,)``; contiguous, as
        :meth:`~driftlab.learners.stateful.ArrayLearner._update` makes a masked step's copies),
        and the noise arguments ``(last, dvar, memory, noise_var)`` (:meth:`_noise_args`).  Kept for the
        learner's own state dict (a reset makes a new one, whose arrays are new; a copied or pickled
        learner starts without them, :meth:`__getstate__`): a step's Python costs less."""
        cached = self._kernel_cache
        if cached is not None and cached[0] is state and cached[1] == streams:
            return cached[2], cached[3]
        flat = {name: state[name].reshape(prefix + (streams,)) for name, (prefix, _) in self._layout().items()}
        last, dvar, noise_var = self._noise_args(flat, (2, streams))
        noise = (last, dvar, self.memory, noise_var)
        if state is self._state:
            self._kernel_cache = (state, streams, flat, noise)
        return flat, noise

    def __getstate__(self) -> dict[str, Any]:
        """The learner without :meth:`_kernel_state`'s views, for a copy or a pickle: a copy's views
        would be copies of the arrays, not views of the copy's own."""
        return {**self.__dict__, "_kernel_cache": None}

    def _noise_args(self, flat_state: dict[str, np.ndarray],
                    flat: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, float]:
        """The fused steps' noise arguments ``(last, dvar, noise_var)``: the online estimate's state
        (flat) and −1; or, with ``noise_sd``, a work array in their place (unused) and ``noise_sd²``."""
        if self.noise_sd is None:
            return flat_state["last"], flat_state["dvar"], -1.0
        unused = self._work("no noise state", flat)
        return unused, unused, self.noise_sd**2

    def _prune(self, w: np.ndarray, fresh: list[tuple[np.ndarray, np.ndarray | float]]) -> None:
        """The least probable run of each stream makes way for a new one, its probability added to
        the most probable's (step 4 of :func:`driftlab.learners.bocpd_kernel.step`).  ``fresh``: each
        per-run state array (run first, ``(slots,) + inner + batch``) with the new run's value
        (a number, or ``(1,) + inner + batch``)."""
        low = np.argmin(w, axis=0)[None]
        high = np.argmax(w, axis=0)[None]
        merged = np.take_along_axis(w, high, axis=0)
        merged += np.take_along_axis(w, low, axis=0)
        np.put_along_axis(w, high, merged, axis=0)
        np.put_along_axis(w, low, self.hazard, axis=0)
        for array, value in fresh:
            at = low.reshape((1,) + (1,) * (array.ndim - w.ndim) + low.shape[1:])
            np.put_along_axis(array, at, value, axis=0)

    @property
    def run_length(self) -> np.ndarray:
        """The expected number of samples in each stream's current segment, ``batch``."""
        _ = self.correction
        return (self._state["w"] * (self._state["n"] - self._kappa)).sum(axis=0)

    @property
    def change_probability(self) -> np.ndarray:
        """The probability that each stream's segment began within the last 5 samples, ``batch``."""
        _ = self.correction
        return (self._state["w"] * ((self._state["n"] - self._kappa) <= 5)).sum(axis=0)
