"""A heading offset that drifts at a steady rate, and a speed gain: the heading learner for a drifting reference.

A Sphero's heading reference is not stable: it drifts during a run (the inner drive slips in
the shell; thesis §6.3.2: the robots must be recalibrated periodically), so the robot heads
further off the command as the run goes on — the point-mass benchmark's ``ramp``.  The heading
learner (:class:`~driftlab.learners.heading.Heading`) follows such a drift only as far as its
forgetting lets it, always a few samples behind.  This one models it: the commanded
displacement ``c`` becomes the observed ``o = k e^{iθ_t} c`` with a constant speed gain ``k`` and
a heading offset that changes linearly, ``θ_t = θ₀ + ω t`` — three numbers, which it estimates by
weighted least squares with exponential forgetting ``λ``, in polar form:

    k̂ = Σ λ^{t−s} w_s |y_s| / Σ λ^{t−s} w_s,        y_s = o_s / c_s
    (θ̂, ω̂) = argmin Σ λ^{t−s} w_s (arg y_s − θ − ω (s − t))²  (+ the priors)

recursively (the sums of the 2 × 2 normal equations are moved to the current sample's time at
every step, so nothing grows with ``t``).  The angle of each sample is measured against the
predicted heading, ``arg y_s = θ̂_pred + arg(y_s / ĝ_pred)``, so it never wraps (the prediction's
rotor ``e^{iθ̂_pred}`` is kept and turned by each step's change of ``θ̂``); the weights are
``w = |c|²/L²`` times Huber's ``min(1, clip/|ρ − 1|)`` for a sample ``ρ = y/ĝ_pred`` far off the
prediction, so one wild sample moves the estimate a bounded step.  The priors: ``prior_samples``
samples of ``g = 1`` (``θ = 0``, ``k = 1``) and ``rate_prior`` samples' weight on ``ω = 0`` (per 100
samples), forgotten like any sample.

The correction (``(δθ, k − 1)``, as the heading learner's, and applied the same way: the command
turned by ``−δθ`` and scaled by ``1/k``) is the *prediction for the next sample*, ``θ̂ + ω̂``: it
is what the next motion is corrected with.  Where the heading does not drift, ``ω̂`` stays near 0
and the learner is the heading learner with a longer memory (λ = 0.995, ~400 samples); it costs
an arctangent and a small rotation per stream and sample.  The step is written twice
(:mod:`driftlab.kernel`): the NumPy reference, and a fused loop for big batches
(:func:`driftlab.learners.heading_kernel.learn_drift`); the two are tested equal.

On the point-mass benchmark's ramp (the heading 3° off at the start, 10° at the end) it is
36 % below IAM, the best of the thesis's learners, where no additive learner gets 25 % below it
(``docs/decisions.md``, decision 26).

>>> learner = HeadingDrift(prior_samples=0.0, rate_prior=0.0)           # no priors: the line through the samples
>>> for t in range(4):                                   # heading 2°, 3°, 4°, 5° off: 1° a sample
...     a = np.radians(2.0 + t)
...     c = learner.update([[50.0 * (1 - np.cos(a)), -50.0 * np.sin(a)]])
>>> round(float(np.degrees(c[0, 0])), 2)                  # the next sample's: 6°
6.0
"""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.learners.heading import Heading
from driftlab.learners.noise_scale import use_fused
from driftlab.learners.stateful import Layout
from driftlab.validate import check_number

#: The time unit of the drift rate: ω is per 100 samples (it keeps the normal equations balanced).
RATE_UNIT = 100


class HeadingDrift(Heading):
    """Heading offset drifting at a rate ω, and speed gain k, by recursive least squares in polar form.

    Args:
        forgetting: ``λ`` in (0, 1], the weight of the past per sample.
        reference_length: the length of the command assumed when none is given, in the errors' unit.
        prior_samples: the prior's weight, in samples of ``g = 1``.
        rate_prior: the weight of the prior ``ω = 0``, in samples (of the rate per 100 samples).
        clip: the relative residual ``|ρ − 1|`` beyond which a sample is weighed down.
    """

    name = "heading-drift"

    def __init__(self, forgetting: float = 0.995, reference_length: float = 50.0, prior_samples: float = 0.5,
                 rate_prior: float = 0.5, clip: float = 0.25) -> None:
        super().__init__(forgetting=forgetting, reference_length=reference_length, prior_samples=prior_samples,
                         clip=clip)
        self.rate_prior = check_number("rate_prior", rate_prior, low=0.0)

    def params(self) -> dict[str, Any]:
        return {**super().params(), "rate_prior": self.rate_prior}

    def _layout(self) -> Layout:
        # gain: Σw, Σw|y|; angle: the normal equations Σw, Σwτ, Σwτ², Σwθ, Σwθτ (τ in RATE_UNIT samples,
        # 0 at the last sample); heading: the next sample's predicted θ and its rotor (cos θ, sin θ).
        # Component-first (each component a contiguous array over the batch: the fused loop runs along it).
        return {"gain": ((2,), ()), "angle": ((5,), ()), "heading": ((3,), ())}

    def _initialise(self, state: dict[str, np.ndarray]) -> None:
        state["gain"][0] = self.prior_samples
        state["gain"][1] = self.prior_samples  # |y| = 1
        state["angle"][0] = self.prior_samples
        state["angle"][2] = self.rate_prior
        state["heading"][1] = 1.0  # θ = 0: the rotor 1

    @staticmethod
    def _solve(angle: np.ndarray, ahead: float) -> np.ndarray:
        """``θ̂ + ω̂ · ahead`` (``ahead`` in RATE_UNIT samples) from the normal equations; 0 without data."""
        a00, a01, a11, b0, b1 = angle
        det = a00 * a11 - a01 * a01
        known = det > 0
        safe = np.where(known, det, 1.0)
        out = np.where(known, (a11 * b0 - a01 * b1) / safe + (a00 * b1 - a01 * b0) / safe * ahead, 0.0)
        only_level = ~known & (a00 > 0)  # no rate information at all (rate_prior = 0, one time): the mean
        return np.where(only_level, b0 / np.where(a00 > 0, a00, 1.0), out)

    def _learn(self, errors: np.ndarray, command: np.ndarray | None, correction: np.ndarray,
               state: dict[str, np.ndarray]) -> None:
        shape = errors.shape[:-1]
        streams = int(np.prod(shape))
        if use_fused(streams) and correction.flags.c_contiguous and all(v.flags.c_contiguous for v in state.values()):
            import driftlab.learners.heading_kernel as heading_kernel

            flat = (streams, 2)
            heading_kernel.learn_drift(np.ascontiguousarray(errors, dtype=float).reshape(flat),
                                       np.zeros((0, 2)) if command is None
                                       else np.ascontiguousarray(command, dtype=float).reshape(flat),
                                       self.reference_length, self.forgetting, self.clip, float(RATE_UNIT),
                                       state["gain"].reshape(2, streams), state["angle"].reshape(5, streams),
                                       state["heading"].reshape(3, streams), correction.reshape(flat),
                                       self._work("split", (4, streams)))
            return
        h = 1.0 / RATE_UNIT
        gain, angle, heading = state["gain"], state["angle"], state["heading"]
        a00, a01, a11, b0, b1 = (angle[j, ...] for j in range(5))  # views (also for one stream, batch ())
        # the normal equations moved to this sample's time (τ → τ − 1 sample)
        b1 -= h * b0
        a11 += h * h * a00 - 2.0 * h * a01
        a01 -= h * a00
        theta_pred, cos_p, sin_p = heading
        known = gain[0] > 0
        k = np.where(known, gain[1] / np.where(known, gain[0], 1.0), 1.0)
        # y = o/c = o c̄/|c|², and ρ = y / ĝ_pred = y e^{−iθ_pred} / k: the sample against the prediction
        if command is None:
            cx, cy = np.full(errors.shape[:-1], self.reference_length), np.zeros(errors.shape[:-1])
        else:
            cx, cy = command[..., 0], command[..., 1]
        ox, oy = cx - errors[..., 0], cy - errors[..., 1]
        c2 = cx * cx + cy * cy
        commanded = c2 > 0
        inv_c2 = 1.0 / np.where(commanded, c2, 1.0)
        yx, yy = (ox * cx + oy * cy) * inv_c2, (oy * cx - ox * cy) * inv_c2
        rx, ry = (yx * cos_p + yy * sin_p) / k, (yy * cos_p - yx * sin_p) / k
        residual = np.arctan2(ry, rx)  # arg ρ: the angle off the prediction
        size = np.hypot(rx - 1.0, ry)  # |ρ − 1|: how far off the sample is, relative
        weight = np.where(commanded, c2 / self.reference_length**2, 0.0)
        weight *= np.minimum(1.0, self.clip / np.maximum(size, 1e-300))
        lam = self.forgetting
        gain *= lam
        gain[0] += weight
        gain[1] += weight * np.hypot(yx, yy)
        angle *= lam
        a00 += weight
        b0 += weight * (theta_pred + residual)
        # the next sample's heading, and its rotor turned by the change (exactly: cos and sin of it)
        theta_next = self._solve(angle, h)
        turn = theta_next - theta_pred
        cos_t, sin_t = np.cos(turn), np.sin(turn)
        cos_n, sin_n = cos_p * cos_t - sin_p * sin_t, sin_p * cos_t + cos_p * sin_t
        norm = np.hypot(cos_n, sin_n)  # kept on the unit circle against rounding
        heading[0], heading[1], heading[2] = theta_next, cos_n / norm, sin_n / norm
        correction[..., 0] = theta_next
        known = gain[0] > 0
        correction[..., 1] = np.where(known, gain[1] / np.where(known, gain[0], 1.0), 1.0) - 1.0

    @property
    def gain(self) -> np.ndarray:
        """``ĝ = k e^{iδθ}`` for the next sample, as ``(re, im)``, ``batch + (2,)``."""
        c = self.correction
        k = c[..., 1] + 1.0
        return np.stack([k * np.cos(c[..., 0]), k * np.sin(c[..., 0])], axis=-1)

    @property
    def drift_rate_rad(self) -> np.ndarray:
        """``ω̂``, ``batch``: the heading offset's change per sample, radians counter-clockwise."""
        _ = self.correction
        return self._solve(self._state["angle"], 1.0 / RATE_UNIT) - self._solve(self._state["angle"], 0.0)
