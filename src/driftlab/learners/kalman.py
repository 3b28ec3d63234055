"""A Kalman filter of the systematic error, with its noise learned online: one adaptive filter per axis.

The model, per stream and axis: the systematic error ``b`` is a random walk observed in noise,

    b_t = b_{t−1} + w_t,   w_t ~ N(0, q)        (the floor, the battery, the heading reference drift)
    e_t = b_t + v_t,       v_t ~ N(0, r)        (one error sample)

and the correction is the filter's estimate ``μ_c = b̂``.  With ``λ = q / r`` fixed the filter is

    p⁻ = p + λ,   K = p⁻ / (p⁻ + 1),   b̂ ← b̂ + K (e − b̂),   p = K        (variances in units of r)

**The thesis's learners are special cases** (docs/model.md, the learners): the gain settles at
the ``K`` with ``λ = K² / (1 − K)``, so AIA (Eq. 4.5, α = 0.5) is the steady state of
``λ = 0.5`` — a bias that jumps by about 0.7 σ every sample — and IAM (Eq. 4.6, α = 0.1) that of
``λ = 1/90``; ATC (Eq. 4.4) is ``q = 0`` (the mean of the samples so far) frozen after ``T``.
None of them knows ``r`` or ``q``, nor how sure it is.

**What this learner adds.**  ``r`` is estimated from the errors' first differences
(:mod:`driftlab.learners.noise_scale`), and ``q`` is not fixed: the bias is taken to stay put
except for *jumps* — a floor change, a knock — that happen with probability ``ε =
jump_probability`` per sample and have a standard deviation of ``jump_sd`` noise standard
deviations, i.e. ``w_t`` is the two-component Gaussian mixture ``(1 − ε) N(0, 0) + ε N(0, λ_J r)``
with ``λ_J = jump_sd²``.  The exact posterior of that model is a mixture that doubles every
sample; the filter keeps one Gaussian per axis by collapsing it after each sample, the
first-order generalised pseudo-Bayesian filter (GPB1: Ackerson & Fu, IEEE Trans. Automatic
Control 15(1), 1970; Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking
and Navigation*, 2001, §11.6.4).  With ``S₀ = p + 1`` and ``S_J = S₀ + λ_J`` the innovation
``ν = e − b̂`` (``z² = ν² / r``) is explained by a jump with probability

    π = ε N(ν; 0, r S_J) / (ε N(ν; 0, r S_J) + (1 − ε) N(ν; 0, r S₀))

and, with ``D = 1/S₀ − 1/S_J`` (the difference of the two hypotheses' gains),

    K = 1 − 1/S₀ + π D,    b̂ ← b̂ + K ν,    p = K + π (1 − π) D² z²

— the mixture's mean and variance (the last term is the spread between the hypotheses: one
surprising sample makes the filter unsure, so the next samples move it fast).  In effect ``q``
is estimated sample by sample from the innovation: ``q̂_t = π λ_J r``, near 0 while the errors
agree with the estimate, large after a change — while the error stays put the correction is
the mean of every sample since the last change (σ/√n), and after a jump of a few σ the filter
re-learns within a sample or two.  This is an innovation-based adaptive estimation of ``q``
that costs one filter per axis (one exponential per stream and axis); an interacting multiple
model of several drift levels (Blom & Bar-Shalom 1988) needs several.  While ``r̂`` rests on
few differences the two hypotheses are weighed by the Student-t predictive with that many
degrees of freedom, so that a noise scale from a handful of samples does not pass for a jump.
The first sample is taken whole (a diffuse prior: no pull towards 0).  :attr:`Kalman.covariance`
gives each stream's uncertainty, so a caller can tell a confident correction from a guess.

With ``drift_sd`` given the learner is one plain Kalman filter of that ``q = drift_sd²`` (no
jumps); with ``noise_sd`` given ``r = noise_sd²`` is not estimated; with ``initial_sd`` (and
``noise_sd``) the prior is ``N(0, initial_sd²)`` instead of diffuse — then
``Kalman(noise_sd=σ, drift_sd=σα/√(1−α), initial_sd=σ√α)`` *is* IAM/AIA with that α, sample for
sample (``tests/test_learners_new.py``).

The step is written twice (:mod:`driftlab.kernel`): the NumPy reference below, and fused loops
(:mod:`driftlab.learners.kalman_kernel`) that run in the steady state for batches of
:data:`~driftlab.learners.noise_scale.FUSED_MIN_STREAMS` streams or more unless
``DRIFTLAB_KERNEL=numpy``; the two are tested equal (``docs/decisions.md``, decisions 23 and 25).

The defaults — a jump of 5 σ once in 5,000 samples, going on with probability 0.8 — keep the
memory long on a constant bias (after 200 samples the spread is within 1.5 σ/√200) and take a
jump of a few σ within a sample or two; :class:`~driftlab.learners.huber.Huber`, whose clipped
samples carry less evidence each, expects jumps more often (1 in 1,000, of 3 σ).

>>> kf = Kalman()
>>> kf.update([[4.0, -2.0]]).tolist()       # the first sample is taken whole
[[4.0, -2.0]]
>>> kf = Kalman(noise_sd=1.0, drift_sd=0.0)  # q = 0: the running mean, as ATC's training
>>> _ = kf.update([[1.0, 0.0]]); kf.update([[3.0, 2.0]]).tolist()
[[2.0, 1.0]]
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.learners.noise_scale import noise_variance, update_noise_scale, use_fused
from driftlab.learners.stateful import ArrayLearner, Layout
from driftlab.validate import check_int, check_number


def _optional(name: str, value: Any, **bounds: Any) -> float | None:
    return None if value is None else check_number(name, value, **bounds)


class Kalman(ArrayLearner):
    """Random-walk Kalman filter of the error, its noise learned online (GPB1 of jumps); knows its uncertainty.

    Args:
        noise_sd: ``√r``, the standard deviation of one error sample around the systematic
            error, in the errors' unit (cm or px); ``None``: estimated online.
        drift_sd: ``√q``, the standard deviation of the systematic error's change per sample;
            ``None``: learned online, as jumps of probability ``jump_probability``.
        initial_sd: the prior standard deviation of the systematic error around 0 (needs
            ``noise_sd``); ``None``: a diffuse prior, the first sample taken whole.
        jump_probability: ``ε``, the prior probability per sample that the systematic error jumps.
        jump_sd: the jump's standard deviation, in noise standard deviations.
        jump_persistence: the probability that a jump goes on at the next sample (a change that
            takes a few samples, or evidence that builds up over them).
        memory: samples the noise estimate averages (:mod:`driftlab.learners.noise_scale`).
    """

    name = "kalman"
    #: The Huber subclass clips the innovation (:meth:`_innovation`); the kernel needs to know.
    _clip: float = math.inf

    def __init__(self, noise_sd: float | None = None, drift_sd: float | None = None,
                 initial_sd: float | None = None, jump_probability: float = 0.0002, jump_sd: float = 5.0,
                 jump_persistence: float = 0.8, memory: int = 100) -> None:
        super().__init__()
        self.noise_sd = _optional("noise_sd", noise_sd, low=0.0, low_open=True)
        self.drift_sd = _optional("drift_sd", drift_sd, low=0.0)
        self.initial_sd = _optional("initial_sd", initial_sd, low=0.0)
        if self.initial_sd is not None and self.noise_sd is None:
            raise DriftlabError("initial_sd needs noise_sd: a prior's width is set against a known noise")
        self.jump_probability = check_number("jump_probability", jump_probability, low=0.0, high=0.5,
                                             low_open=True)
        self.jump_sd = check_number("jump_sd", jump_sd, low=0.0, low_open=True)
        self.jump_persistence = check_number("jump_persistence", jump_persistence, low=self.jump_probability,
                                             high=1.0, high_open=True)
        self.memory = check_int("memory", memory, 2)
        self._jump_ratio = self.jump_sd**2  # λ_J
        self._odds = (1.0 - self.jump_probability) / self.jump_probability  # (1 − ε) / ε
        self._stay = self.jump_persistence - self.jump_probability  # β: c = ε + β π_{t−1}

    def params(self) -> dict[str, Any]:
        return {"noise_sd": self.noise_sd, "drift_sd": self.drift_sd, "initial_sd": self.initial_sd,
                "jump_probability": self.jump_probability, "jump_sd": self.jump_sd,
                "jump_persistence": self.jump_persistence, "memory": self.memory}

    # ----------------------------------------------------------------------------- state
    # Axis-first: (2,) + batch per axis, so that every broadcast runs along the batch (NumPy is slow
    # along a last axis of length 2).  x: b̂; p: its variance in units of r; jump: π of the last sample.
    def _layout(self) -> Layout:
        layout: Layout = {"x": ((2,), ()), "p": ((2,), ()), "jump": ((), ())}
        if self.noise_sd is None:
            layout.update(last=((2,), ()), dvar=((2,), ()))
        return layout

    def _initialise(self, state: dict[str, np.ndarray]) -> None:
        if self.initial_sd is not None:
            state["p"][...] = (self.initial_sd / self.noise_sd) ** 2

    @property
    def _adaptive(self) -> bool:
        """Whether ``q`` is learned (jumps weighed) rather than given."""
        return self.drift_sd is None

    def _step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
              state: dict[str, np.ndarray]) -> None:
        axes = (2,) + count.shape
        work = self._work
        e = work("e", axes)
        e[...] = np.moveaxis(errors, -1, 0)  # (2,) + batch
        x, p = state["x"], state["p"]
        if self.noise_sd is None:
            r = update_noise_scale(e, count, state["last"], state["dvar"], self.memory, out=work("r", axes))
        else:
            r = np.full(axes, self.noise_sd**2)
        steady = count.size and count.min() > (0 if self.noise_sd is not None else self.memory)
        if self._adaptive and steady and correction.flags.c_contiguous and use_fused(count.size):
            self._fused_step(e, r, correction, state)
            return
        inv_r = np.divide(1.0, r, out=r)
        nu = np.subtract(e, x, out=work("nu", axes))
        if not self._adaptive:
            lam = self.drift_sd**2 * inv_r if self.noise_sd is None else (self.drift_sd / self.noise_sd) ** 2
            gain = np.add(p, lam, out=work("gain", axes))  # p⁻
            s = np.add(gain, 1.0, out=work("s0", axes))
            moved, _ = self._innovation(nu, s, inv_r, work("z2", axes))
            gain /= s  # K = p⁻ / (p⁻ + 1)
            p[...] = gain
            state["jump"][...] = 0.0
        else:
            s0 = np.add(p, 1.0, out=work("s0", axes))  # S₀ = p + 1 (no jump: q = 0)
            inv0 = np.divide(1.0, s0, out=work("inv0", axes))
            d = np.add(s0, self._jump_ratio, out=work("d", axes))  # S_J
            np.divide(1.0, d, out=d)
            np.subtract(inv0, d, out=d)  # D = 1/S₀ − 1/S_J
            moved, z2 = self._innovation(nu, s0, inv_r, work("z2", axes))
            pi = self._jump_weight(z2, inv0, d, self._dof(count), out=state["jump"])
            gain = np.multiply(d, pi, out=work("gain", axes))
            gain -= inv0
            gain += 1.0  # K = 1 − 1/S₀ + π D
            # p = K + π (1 − π) D² z²
            np.square(d, out=d)
            d *= z2
            spread = np.subtract(1.0, pi, out=work("spread", count.shape))
            spread *= pi
            d *= spread
            np.add(gain, d, out=p)
        moved *= gain
        x += moved
        if self.initial_sd is None and count.size and count.min() == 0:  # a diffuse first sample: taken whole
            fresh = count == 0
            x[:, fresh] = e[:, fresh]
            p[:, fresh] = 1.0
            state["jump"][fresh] = 0.0
        np.moveaxis(correction, -1, 0)[...] = x

    def _fused_step(self, e: np.ndarray, r: np.ndarray, correction: np.ndarray, state: dict[str, np.ndarray]) -> None:
        """The adaptive step in the steady state by the fused loops (:mod:`driftlab.learners.kalman_kernel`)."""
        import driftlab.learners.kalman_kernel as kalman_kernel

        flat, streams = (2, e[0].size), (e[0].size,)
        work = self._work
        x, p, jump = state["x"].reshape(flat), state["p"].reshape(flat), state["jump"].reshape(streams)
        moved, inv0, d, z2 = (work(name, flat) for name in ("nu", "inv0", "d", "z2"))
        ratio, u, odds, spread = (work(name, streams) for name in ("ratio", "u", "odds", "spread"))
        exponent = work("exponent32", streams, np.float32)
        kalman_kernel.prepare(e.reshape(flat), x, p, r.reshape(flat), self._jump_ratio, self._clip,
                              moved, inv0, d, z2, ratio, u)
        kalman_kernel.weigh(ratio, u, jump, self._stay, self.jump_probability, odds, exponent)
        np.exp(exponent, out=exponent)
        kalman_kernel.finish(odds, exponent, jump, spread, moved, inv0, d, z2, x, p, correction.reshape(streams + (2,)))

    def _innovation(self, nu: np.ndarray, s0: np.ndarray, inv_r: np.ndarray,
                    z2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The innovation the state moves by, and its square in units of ``r``, ``z²`` (in ``z2``),
        that weighs the jump.  ``s0``: ``S₀``, the predictive variance without a jump in units of
        ``r``.  The Kalman filter moves by the innovation as it is;
        :class:`~driftlab.learners.huber.Huber` bounds it."""
        np.square(nu, out=z2)
        z2 *= inv_r
        return nu, z2

    def _jump_weight(self, z2: np.ndarray, inv0: np.ndarray, d: np.ndarray, dof: np.ndarray,
                     out: np.ndarray) -> np.ndarray:
        """``π``, the probability that the stream's systematic error jumped at this sample, ``batch``,
        in ``out``: both axes together (a floor change moves both).

        Gaussian predictives (``dof`` infinite): the odds against a jump are
        ``(1 − ε)/ε · Π_axes √(S_J/S₀) · e^{−Σ_axes z² D / 2}`` (``S_J/S₀ = 1 + λ_J/S₀``; the
        exponent is never positive, so nothing overflows; it is evaluated in single precision —
        ``π`` is a weight, and a float32 exponential costs a quarter of a float64 one).  While
        ``r̂`` rests on ``dof`` differences the predictives are Student-t of ``dof`` degrees.
        """
        work = self._work
        if np.isinf(dof).all():
            ratio = np.multiply(inv0, self._jump_ratio, out=work("ratio", inv0.shape))
            ratio += 1.0
            odds = np.multiply(ratio[0], ratio[1], out=work("odds", out.shape))
            np.sqrt(odds, out=odds)
            odds *= self._prior_odds(out)
            u = np.multiply(z2, d, out=ratio)
            exponent = np.add(u[0], u[1], out=work("exponent32", out.shape, np.float32), casting="same_kind")
            exponent *= np.float32(-0.5)
            np.exp(exponent, out=exponent)
            odds *= exponent
        else:
            s0, sj = 1.0 / inv0, 1.0 / (inv0 - d)
            gaussian = np.isinf(dof)  # the streams past their warm-up, among others still in it
            dof = np.where(gaussian, 1.0, dof)
            half = 0.5 * (dof + 1.0)
            log_ratio = 0.5 * np.log(sj / s0) - np.where(
                gaussian, 0.5 * z2 * d, half * (np.log1p(z2 / (s0 * dof)) - np.log1p(z2 / (sj * dof))))
            odds = np.exp(np.minimum(np.log(self._prior_odds(out)) + log_ratio.sum(axis=0), 700.0))
        odds += 1.0
        np.divide(1.0, odds, out=out)
        return out

    def _prior_odds(self, last: np.ndarray) -> np.ndarray:
        """The prior odds against a jump at this sample, ``(1 − c)/c`` with ``c = ε + β π_{t−1}``."""
        c = np.multiply(last, self._stay, out=self._work("prior_c", last.shape))
        c += self.jump_probability
        odds = np.subtract(1.0, c, out=self._work("prior_odds", last.shape))
        odds /= c
        return odds

    def _dof(self, count: np.ndarray) -> np.ndarray:
        """The degrees of freedom of ``r̂`` per stream: the differences behind it, ``batch`` — ∞
        (Gaussian) when ``r`` is given or once the stream's ``r̂`` rests on ``memory`` differences."""
        if self.noise_sd is not None or (count.size and count.min() > self.memory):
            return np.array(np.inf)
        return np.where(count > self.memory, np.inf, np.clip(count - 1, 1, self.memory))

    # ----------------------------------------------------------------------------- uncertainty
    def _r_now(self) -> np.ndarray:
        if self.noise_sd is not None:
            return np.full(self._state["p"].shape, self.noise_sd**2)
        return noise_variance(self._state["dvar"])

    @property
    def covariance(self) -> np.ndarray:
        """Each stream's posterior covariance of the systematic error, ``batch + (2, 2)``
        (diagonal: the axes are filtered independently), in the errors' unit squared;
        infinite before a stream's first sample (nothing is known) — and, while ``r`` is
        estimated, before its second."""
        _ = self.correction  # the clear error when there is no state
        var = np.moveaxis(self._state["p"] * self._r_now(), 0, -1)
        unknown = self._count < (1 if self.noise_sd is not None else 2)  # r̂ needs two samples
        if self.initial_sd is None:
            var = np.where(unknown[..., None], np.inf, var)
        out = np.zeros(var.shape + (2,))
        out[..., 0, 0], out[..., 1, 1] = var[..., 0], var[..., 1]
        return out

    @property
    def std(self) -> np.ndarray:
        """``√diag(covariance)``, ``batch + (2,)``: the standard error of each axis's correction."""
        cov = self.covariance
        return np.sqrt(np.stack([cov[..., 0, 0], cov[..., 1, 1]], axis=-1))

    @property
    def jump_posterior(self) -> np.ndarray:
        """``π`` of each stream's last sample, ``batch``: the probability that its systematic error
        jumped there (0 with ``drift_sd`` given)."""
        _ = self.correction
        return self._state["jump"].copy()
