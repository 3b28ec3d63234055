"""CUSUM: the mean of the errors since the last change, a change found by Page's cumulative sums.

Per stream and axis the correction is the running mean ``m`` of the errors of the current
segment, so while nothing changes it averages ever longer (σ/√n, like ATC's training but never
frozen).  Each error's deviation from that mean, in units of the noise,
``z_t = (e_t − m_t) / σ̂`` (``m_t`` including ``e_t``), feeds the two one-sided cumulative sums
of Page (Biometrika 41, 1954), in the Page–Hinkley form (Hinkley, Biometrika 58, 1971)::

    g⁺_t = max(0, g⁺_{t−1} + z_t − k),      g⁻_t = max(0, g⁻_{t−1} − z_t − k)

with the reference ``k = drift`` (half the smallest change, in σ, worth detecting).  When one
of them exceeds ``h = threshold`` a change is declared; the change is taken to have happened
just after that sum was last 0, and the new segment's mean is the mean of the errors since
then — so the correction re-learns from the few samples that raised the alarm instead of
starting from nothing.  With ``k = 0.5`` and ``h = 7`` a Gaussian stream of known σ raises a
false alarm per sum about once every 7,000 samples (Siegmund's approximation of the average run
length, ``(e^{2k(h+1.166)} − 2k(h+1.166) − 1) / (2k²)``; an estimated σ raises more), and a
shift of 2 σ is found in about 5 samples (``(h + 1.166)/(δ − k)``), one of 5 σ in about 2.
While σ is estimated the sums wait for ``σ̂`` to rest on 10 differences.

``σ̂`` is estimated online (:mod:`driftlab.learners.noise_scale`) unless ``noise_sd`` is
given; with ``noise_sd = 1``, ``drift = δ`` and ``threshold = λ`` the detector is the
Page–Hinkley test of river's ``drift.PageHinkley(delta=δ, threshold=λ, alpha=1)``, sample for
sample up to its first detection (``tests/test_learners_new.py``).

The step is written twice (:mod:`driftlab.kernel`): the NumPy reference, and a fused loop
(:mod:`driftlab.learners.cusum_kernel`) for big batches; the two are tested equal.

>>> learner = Cusum(noise_sd=1.0)
>>> for e in [0.0, 0.2, -0.1, 5.0, 5.1, 4.9]:
...     c = learner.update([[e, 0.0]])
>>> round(float(c[0, 0]), 2)                    # re-learnt from the three samples after the step
5.0
"""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.learners.noise_scale import MIN_VARIANCE, WARMUP, update_noise_scale, use_fused
from driftlab.learners.stateful import ArrayLearner, Layout
from driftlab.validate import check_int, check_number


class Cusum(ArrayLearner):
    """Mean of the errors since the last change; changes found by two-sided CUSUM (Page–Hinkley).

    Args:
        drift: ``k``, the CUSUM reference in standard deviations of the noise (half the
            smallest shift worth detecting).
        threshold: ``h``, the alarm threshold in standard deviations.
        min_samples: no alarm before the segment holds this many samples.
        noise_sd: the noise's standard deviation in the errors' unit; ``None``: estimated online.
        memory: samples the noise estimate averages (:mod:`driftlab.learners.noise_scale`).
    """

    name = "cusum"

    def __init__(self, drift: float = 0.5, threshold: float = 7.0, min_samples: int = 1,
                 noise_sd: float | None = None, memory: int = 100) -> None:
        super().__init__()
        self.drift = check_number("drift", drift, low=0.0)
        self.threshold = check_number("threshold", threshold, low=0.0, low_open=True)
        self.min_samples = check_int("min_samples", min_samples, 1)
        self.noise_sd = None if noise_sd is None else check_number("noise_sd", noise_sd, low=0.0, low_open=True)
        self.memory = check_int("memory", memory, 2)

    def params(self) -> dict[str, Any]:
        return {"drift": self.drift, "threshold": self.threshold, "min_samples": self.min_samples,
                "noise_sd": self.noise_sd, "memory": self.memory}

    def _layout(self) -> Layout:
        # Axis-first.  n: samples in the segment, (2,) + batch; g: the two sums, (side, 2) + batch with
        # side 0 the upper, 1 the lower; s and k: the sum and number of errors since that sum was last
        # 0, (side, 2) + batch; changes: alarms raised so far, (2,) + batch.  The two sides are stacked
        # so that one NumPy call updates both.
        layout: Layout = {"n": ((2,), ()), "g": ((2, 2), ()), "s": ((2, 2), ()), "k": ((2, 2), ()),
                          "changes": ((2,), ())}
        if self.noise_sd is None:
            layout.update(last=((2,), ()), dvar=((2,), ()))
        return layout

    def _step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
              state: dict[str, np.ndarray]) -> None:
        shape = (2,) + count.shape
        sides = (2,) + shape
        e = self._work("e", shape)
        e[...] = np.moveaxis(errors, -1, 0)
        mean = np.moveaxis(correction, -1, 0)  # a view: the correction is updated through it
        z = self._work("z", shape)
        if self.noise_sd is None:
            update_noise_scale(e, count, state["last"], state["dvar"], self.memory, out=z)
        start = 1 if self.noise_sd is not None else WARMUP + 1
        if count.size and correction.flags.c_contiguous and use_fused(count.size):
            import driftlab.learners.cusum_kernel as cusum_kernel

            streams = count.size
            known = self.noise_sd is not None
            cusum_kernel.step(e.reshape(2, streams), count.reshape(-1), start,
                              1.0 / self.noise_sd if known else np.nan,
                              (e if known else state["dvar"]).reshape(2, streams),  # dvar unused when σ is given
                              self.drift, self.threshold, float(self.min_samples), state["n"].reshape(2, streams),
                              *(state[name].reshape(2, 2, streams) for name in ("g", "s", "k")),
                              state["changes"].reshape(2, streams), correction.reshape(streams, 2))
            return
        if self.noise_sd is None:
            # 1/σ̂ = 1/√max(dvar/2, MIN_VARIANCE) = √2 / √max(dvar, 2 MIN_VARIANCE)
            inv_sd = np.maximum(state["dvar"], 2 * MIN_VARIANCE, out=self._work("sd", shape))
            np.sqrt(inv_sd, out=inv_sd)
            np.divide(np.sqrt(2.0), inv_sd, out=inv_sd)
        else:
            inv_sd = 1.0 / self.noise_sd
        n = state["n"]
        n += 1.0
        np.subtract(e, mean, out=z)
        z /= n
        mean += z
        np.subtract(e, mean, out=z)
        z *= inv_sd
        # The first sample is its segment's mean; with σ estimated, the sums wait until σ̂ rests on
        # WARMUP differences (one from a handful would raise false alarms).
        if count.size and count.min() < start:
            z *= count >= start
        g, sums, since = state["g"], state["s"], state["k"]
        g[0] += z
        g[1] -= z
        g -= self.drift
        np.maximum(g, 0.0, out=g)
        # The errors since each sum was last 0: the new segment, should that sum raise the alarm.
        running = np.greater(g, 0.0, out=self._work("running", sides))  # 1.0 / 0.0: a product, not a mask
        sums += e
        sums *= running
        since += 1.0
        since *= running
        if g.max(initial=0.0) > self.threshold:  # an alarm (rare)
            self._alarms(count, mean, state)

    def _alarms(self, count: np.ndarray, mean: np.ndarray, state: dict[str, np.ndarray]) -> None:
        """The streams whose sum passed the threshold start a new segment (the mean of the errors
        since that sum was last 0)."""
        shape = (2,) + count.shape
        g, sums, since, n = state["g"], state["s"], state["k"], state["n"]
        up, down = g[0] > self.threshold, g[1] > self.threshold
        if self.min_samples > 1:
            up &= n >= self.min_samples
            down &= n >= self.min_samples
        # few: handled on their indices (index tuples, not flat views: after a mask the state
        # arrays are copies that need not be contiguous)
        alarm = np.unravel_index(np.flatnonzero(up | down), shape)
        if alarm[0].size:
            side = np.where(up[alarm], 0, 1)  # the upper sum first when both alarm
            at = (side, *alarm)
            s_new, n_new = sums[at], since[at]
            mean[alarm] = s_new / np.maximum(n_new, 1.0)
            n[alarm] = n_new
            state["changes"][alarm] += 1.0
            for name in ("g", "s", "k"):
                state[name][(slice(None), *alarm)] = 0.0

    def restart(self, mask: np.ndarray) -> None:
        """Clear the cumulative sums of the streams of ``mask`` (both axes), as after an alarm —
        for a caller that acted on a change of one axis and would not hear of it again on the other."""
        _ = self.correction
        chosen = np.asarray(mask, bool)
        for name in ("g", "s", "k"):
            self._state[name][:, :, chosen] = 0.0

    @property
    def changes(self) -> np.ndarray:
        """The changes detected so far in each stream, per axis, ``batch + (2,)``."""
        _ = self.correction
        return np.moveaxis(self._state["changes"], 0, -1).astype(int)

    @property
    def segment_samples(self) -> np.ndarray:
        """Samples in each stream's current segment, per axis, ``batch + (2,)`` (the memory in use)."""
        _ = self.correction
        return np.moveaxis(self._state["n"], 0, -1).copy()
