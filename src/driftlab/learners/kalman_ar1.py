"""A Kalman filter of the systematic error whose noise is coloured: AR(1), its correlation learned online.

The errors the arena feeds a learner are not white: one sample's noise carries into the next
(the command latency, the heading controller's lag, the robot still turning out of the last
target: a lag-1 autocorrelation of 0.33–0.98 per robot and axis, docs/decisions.md, decision 29).
A filter that takes them for independent samples reads a run of correlated noise as the bias
moving and chases it — :class:`~driftlab.learners.kalman.Kalman` the more so because its noise
estimate from first differences sees only ``1 − φ`` of the variance, so that ordinary noise looks
like a jump.  Here, per stream and axis, the noise is modelled as what it is,

    b_t = b_{t−1} + w_t,            w_t ~ N(0, q)              (the systematic error, a random walk)
    ε_t = φ ε_{t−1} + u_t,          u_t ~ N(0, (1 − φ²) s²)    (AR(1) noise of variance s²)
    e_t = b_t + ε_t                                            (one error sample)

and filtered with the state augmented by the noise, ``x = (b, ε)``: with ``F = diag(1, φ)``,
``Q = diag(q, (1 − φ²) s²)``, ``H = (1, 1)`` and no white measurement noise,

    x⁻ = F x̂,   P⁻ = F P Fᵀ + Q,   ν = e − H x⁻,   S = H P⁻ Hᵀ,   K = P⁻ Hᵀ / S,
    x̂ = x⁻ + K ν,   P = P⁻ − K S Kᵀ

— the coloured-noise Kalman filter of Bryson & Henrikson (J. Spacecraft and Rockets 5(6),
1968), in its state-augmentation form (D. Simon, *Optimal State Estimation*, 2006, §7.2;
Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and Navigation*, 2001).
The correction is ``μ_c = b̂`` (optionally shrunk by its own uncertainty, below); the noise's own
state ``ε̂`` is not corrected for (feeding it back would be the chasing this filter avoids).

**Only the correction the evidence supports** (``shrink = k > 0``, off by default): per axis,

    μ_c = b̂ · b̂² / (b̂² + k · P_bb s²),      s² = V₁ / (2 (1 − φ̂))   (the model's noise variance),

``P_bb s²`` the filter's posterior variance of ``b̂`` — the Wiener gain of an estimate whose
signal power is read off the estimate itself (empirical Bayes; the smooth form of the
positive-part James–Stein rule ``b̂ · max(0, 1 − k P_bb s² / b̂²)``).  A bias ``z`` posterior
standard deviations away is kept to ``z² / (z² + k)`` of it (whole for a confident correction);
one within its own uncertainty is mostly dropped, so that where a robot has no systematic error
worth correcting the learner drives nearly as Default does and its correction does not wander
with the noise.  The filter itself is not touched (``b̂``, the state, is the unshrunk
correction), the factor is never above 1, and ``shrink = 0`` is the plain ``μ_c = b̂``.  On AR(1)
noise (φ = 0.8, s = 5) around no bias it brings the correction's RMS error from 2.9 to 2.3
(``k = 0.25``) and 1.6 (``k = 1``); around a bias of 8 s it leaves it at 2.9–3.0.  On the arena
grid it changed nothing measurable: over 40 seeds ``k = 0.25`` improved on Default in 0.09
[−0.16, +0.36] pairs more than the plain filter, and the positive-part rule (whose slope is 2 at
its threshold) lost pairs (docs/decisions.md, decision 29) — so it is off by default.  With
``correlation`` given and ``shrink > 0`` the difference variances are estimated for ``s²`` alone.

**The drift is set against the noise that averaging sees.**  The mean of ``n`` samples of AR(1)
noise has the variance ``s² (1 + φ) / ((1 − φ) n)``: correlated samples are worth
``(1 − φ) / (1 + φ)`` independent ones each (0.11 at φ = 0.8).  So ``q`` is given relative to
that long-run variance,

    q = drift_ratio · s² (1 + φ) / (1 − φ),

so that ``drift_ratio = 1/90`` — the ``q / r`` whose steady state is IAM's α = 0.1 (Eq. 4.6;
docs/model.md, the learners) — is IAM in white noise, with IAM's memory for a lasting change of
the error in coloured noise too (what it does differently there is to weigh each sample by what
the noise's past predicts of it).  The default, ``drift_ratio = 0.005`` (α ≈ 0.07 in white noise),
was chosen on the arena grid (docs/decisions.md, decision 29).  Everything is in units of
``s²``, so the gains depend on ``φ`` alone and ``s`` never needs estimating (but for the
shrinkage).  What it measured there, over 40 seeds: pairs improved on Default 22.2 of 24
[21.9, 22.5] against IAM's 21.65 [21.2, 22.1] (paired by seed +0.55 [+0.03, +1.07]: a small
edge; 10 seeds at a time it ties), more of them at u = 20, with a lower mean MAE and more passes
per hour.  It is
not quieter from sample to sample (it moves by each sample's surprise against what the noise's
past predicts of it: on AR(1) noise of φ = 0.8 and s = 5 around a constant bias, 1.4 per sample
against IAM's 0.55 and ``kalman``'s 1.3), but its error there is IAM's (RMSE 4.1 against 4.0;
``kalman``, fooled into jumps, 6.0).

**φ** is estimated from the variances of the lag-1 and lag-2 differences, which a slowly moving
bias hardly touches: for AR(1) noise ``V_k = Var(e_t − e_{t−k}) = 2 s² (1 − φ^k)``, so

    φ̂ = V₂ / V₁ − 1,

clipped to ``[0, max_correlation]`` (0 until a stream's third sample), each ``V_k`` the robust
running mean of the squared differences of :mod:`driftlab.learners.noise_scale` (Winsorised; a
plain mean of the first ``memory`` differences, then an exponential memory of that length) — the
von Neumann successive-difference estimate taken to two lags.  A random walk of the bias adds
``k q`` to ``V_k`` and lifts ``φ̂`` a little.

**Equivalences** (``tests/test_learners_new.py``), with ``shrink = 0``: with ``correlation = 0`` the filter is the
random-walk Kalman filter ``Kalman(noise_sd=σ, drift_sd=σ √drift_ratio)``, sample for sample
(both take the first sample whole), and its gain settles at IAM's α for
``drift_ratio = α² / (1 − α)``; with ``drift_ratio = 0`` (and ``φ`` given) the correction is
the generalised-least-squares mean of a constant bias in AR(1) noise.

The step is written twice (:mod:`driftlab.kernel`): the NumPy reference below, and a fused loop
(:mod:`driftlab.learners.kalman_ar1_kernel`) that runs in the steady state for batches of
:data:`~driftlab.learners.noise_scale.FUSED_MIN_STREAMS` streams or more unless
``DRIFTLAB_KERNEL=numpy``; the two are tested equal.

>>> learner = KalmanAR1(correlation=0.0, drift_ratio=0.0)   # white noise, a constant bias: the mean
>>> _ = learner.update([[1.0, 0.0]]); learner.update([[3.0, 2.0]]).tolist()
[[2.0, 1.0]]
"""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.learners.noise_scale import MIN_VARIANCE, update_noise_scale, use_fused
from driftlab.learners.stateful import ArrayLearner, Layout
from driftlab.validate import check_int, check_number


class KalmanAR1(ArrayLearner):
    """Kalman filter of a random-walk bias in AR(1) noise (state ``[b, ε]``), the noise's correlation learned online.

    Args:
        drift_ratio: the variance of the systematic error's change per sample, in units of the
            noise's long-run variance ``s² (1 + φ) / (1 − φ)`` (1/90 would be IAM's gain in white noise).
        correlation: ``φ``, the lag-1 autocorrelation of the noise; ``None``: estimated online.
        max_correlation: the largest ``φ`` the estimate may take (near 1 the noise is a random
            walk the bias cannot be told from).
        memory: samples the correlation estimate averages.
        shrink: ``k`` of the correction's shrinkage toward 0 by the estimate's own uncertainty,
            ``μ_c = b̂ · b̂² / (b̂² + k · Var(b̂))`` per axis (module docstring); 0 (the default): off,
            ``μ_c = b̂`` (measured no better on the arena grid: docs/decisions.md, decision 29).
    """

    name = "kalman-ar1"

    def __init__(self, drift_ratio: float = 0.005, correlation: float | None = None, max_correlation: float = 0.9,
                 memory: int = 100, shrink: float = 0.0) -> None:
        super().__init__()
        self.drift_ratio = check_number("drift_ratio", drift_ratio, low=0.0)
        self.correlation = None if correlation is None else check_number(
            "correlation", correlation, low=0.0, high=1.0, high_open=True)
        self.max_correlation = check_number("max_correlation", max_correlation, low=0.0, high=1.0, high_open=True)
        self.memory = check_int("memory", memory, 2)
        self.shrink = check_number("shrink", shrink, low=0.0)

    def params(self) -> dict[str, Any]:
        return {"drift_ratio": self.drift_ratio, "correlation": self.correlation,
                "max_correlation": self.max_correlation, "memory": self.memory, "shrink": self.shrink}

    # ----------------------------------------------------------------------------- state
    # One array, (rows, 2) + batch (axis-first: the broadcasts run along the batch; one array, so that
    # the fused loop needs no proof that its arrays are apart): b, eps: x̂; pbb, pbe, pee: P in units
    # of s²; with φ estimated or a shrinkage (which needs s²), last1, last2: e_{t−1}, e_{t−2}; v1, v2:
    # the estimates of V₁ and V₂.
    def _layout(self) -> Layout:
        return {"filter": ((len(self._rows()), 2), ())}

    def _rows(self) -> tuple[str, ...]:
        rows = ("b", "eps", "pbb", "pbe", "pee")
        return rows + ("last1", "last2", "v1", "v2") if self._tracks_noise else rows

    @property
    def _tracks_noise(self) -> bool:
        """Whether the noise's difference variances are estimated (for φ, or for ``s²``)."""
        return self.correlation is None or self.shrink > 0.0

    def _unpack(self, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return dict(zip(self._rows(), state["filter"]))

    def _step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
              state: dict[str, np.ndarray]) -> None:
        axes = (2,) + count.shape
        work = self._work
        e = work("e", axes)
        e[...] = np.moveaxis(errors, -1, 0)
        steady = count.size and count.min() > self.memory
        if steady and use_fused(count.size) and state["filter"].flags.c_contiguous:
            self._fused_step(e, state["filter"])
            if self.shrink:  # from the new state, as the reference below does
                rows = self._unpack(state)
                phi = work("phi", axes)
                if self.correlation is None:
                    self._correlation_of(rows["v1"], rows["v2"], phi, work("t1", axes))
                else:
                    phi[...] = self.correlation
                self._shrunk(rows["b"], rows["pbb"], self._noise_variance(rows["v1"], phi, work("s2", axes)), out=e)
                np.moveaxis(correction, -1, 0)[...] = e
            else:
                np.moveaxis(correction, -1, 0)[...] = state["filter"][0]
            return
        state = self._unpack(state)
        b, eps, pbb, pbe, pee = (state[name] for name in ("b", "eps", "pbb", "pbe", "pee"))
        t1, t2 = work("t1", axes), work("t2", axes)
        phi = work("phi", axes)
        if self._tracks_noise:
            self._estimate_correlation(e, count, state, phi, t1)
        if self.correlation is not None:
            phi[...] = self.correlation
        if self.shrink:
            s2 = self._noise_variance(state["v1"], phi, work("s2", axes))
        nu = np.subtract(e, b, out=work("nu", axes))
        # Predict: P⁻ = F P Fᵀ + Q (units of s²).
        pbb += self._drift(phi, t1)
        pbe *= phi
        np.square(phi, out=t1)
        pee *= t1
        pee += 1.0
        pee -= t1
        np.multiply(phi, eps, out=t2)  # ε⁻ = φ ε̂
        nu -= t2  # ν = e − b⁻ − ε⁻
        # Gains K = P⁻ Hᵀ / S: numerators (P⁻_bb + P⁻_bε, P⁻_bε + P⁻_εε), S their sum.
        num_b = np.add(pbb, pbe, out=work("num_b", axes))
        num_e = np.add(pbe, pee, out=work("num_e", axes))
        inv_s = np.add(num_b, num_e, out=work("inv_s", axes))
        np.divide(1.0, inv_s, out=inv_s)
        k_b = np.multiply(num_b, inv_s, out=t1)
        k_e = np.multiply(num_e, inv_s, out=phi)  # (φ is spent)
        # P = P⁻ − K S Kᵀ:  S K_b K_b = num_b K_b, S K_b K_ε = num_b K_ε, S K_ε K_ε = num_e K_ε.
        np.multiply(num_b, k_b, out=inv_s)
        pbb -= inv_s
        np.multiply(num_b, k_e, out=inv_s)
        pbe -= inv_s
        np.multiply(num_e, k_e, out=inv_s)
        pee -= inv_s
        k_b *= nu
        b += k_b
        k_e *= nu
        np.add(t2, k_e, out=eps)
        if count.size and count.min() == 0:  # the first sample is taken whole: b̂ = e, the noise unknown
            fresh = count == 0
            b[:, fresh] = e[:, fresh]
            eps[:, fresh] = 0.0
            pbb[:, fresh], pbe[:, fresh], pee[:, fresh] = 1.0, -1.0, 1.0
        if self.shrink:
            self._shrunk(b, pbb, s2, out=e)
            np.moveaxis(correction, -1, 0)[...] = e
        else:
            np.moveaxis(correction, -1, 0)[...] = b

    def _fused_step(self, e: np.ndarray, state: np.ndarray) -> None:
        """The step in the steady state by the fused loop (:mod:`driftlab.learners.kalman_ar1_kernel`)."""
        import driftlab.learners.kalman_ar1_kernel as kalman_ar1_kernel

        streams = e[0].size
        kalman_ar1_kernel.step(e.reshape(2, streams), state.reshape(len(state), 2, streams), self.correlation is None,
                               self._tracks_noise, self.correlation or 0.0, self.max_correlation, self.drift_ratio,
                               self.memory)

    @staticmethod
    def _noise_variance(v1: np.ndarray, phi: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``s² = V₁ / (2 (1 − φ))``, the model's noise variance, in ``out``."""
        np.subtract(1.0, phi, out=out)
        out *= 2.0
        return np.divide(v1, out, out=out)

    def _shrunk(self, b: np.ndarray, pbb: np.ndarray, s2: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``b̂ · b̂² / (b̂² + k P_bb s²)`` in ``out`` (``pbb`` in units of ``s²``; ``s2`` is spent)."""
        s2 *= pbb
        s2 *= self.shrink  # k Var(b̂)
        np.square(b, out=out)
        s2 += out
        np.maximum(s2, MIN_VARIANCE, out=s2)
        np.divide(out, s2, out=out)
        out *= b
        return out

    def _drift(self, phi: np.ndarray, work: np.ndarray) -> np.ndarray:
        """``q / s² = drift_ratio · (1 + φ) / (1 − φ)`` in ``work``."""
        np.subtract(1.0, phi, out=work)
        np.divide(phi, work, out=work)
        work *= 2.0 * self.drift_ratio
        work += self.drift_ratio  # λ (1 + 2φ / (1 − φ))
        return work

    def _estimate_correlation(self, e: np.ndarray, count: np.ndarray, state: dict[str, np.ndarray],
                              phi: np.ndarray, work: np.ndarray) -> None:
        """Take ``e`` into the estimates of ``V₁`` and ``V₂`` (:mod:`driftlab.learners.noise_scale`,
        on the lag-1 and the lag-2 differences) and put ``φ̂ = clip(V₂ / V₁ − 1)`` in ``phi``."""
        last1, last2, v1, v2 = state["last1"], state["last2"], state["v1"], state["v2"]
        before = self._work("before", work.shape)
        before[...] = last1  # e_{t−1}: the next sample's e_{t−2}
        update_noise_scale(e, count, last1, v1, self.memory, out=work)
        update_noise_scale(e, np.maximum(count - 1, 0), last2, v2, self.memory, out=work)  # from the third sample
        last2[...] = before
        self._correlation_of(v1, v2, phi, work)

    def _correlation_of(self, v1: np.ndarray, v2: np.ndarray, phi: np.ndarray, work: np.ndarray) -> None:
        """``φ̂ = clip(V₂ / V₁ − 1, 0, max_correlation)`` in ``phi``."""
        np.maximum(v1, MIN_VARIANCE, out=work)
        np.divide(v2, work, out=phi)
        phi -= 1.0
        np.clip(phi, 0.0, self.max_correlation, out=phi)

    # ----------------------------------------------------------------------------- what it learned
    @property
    def noise_correlation(self) -> np.ndarray:
        """``φ`` per stream and axis, ``batch + (2,)``: the current estimate (or the
        ``correlation`` given)."""
        _ = self.correction  # the clear error when there is no state
        if self.correlation is not None:
            return np.full(self._correction.shape, self.correlation)
        v1, v2 = self._state["filter"][-2:]
        phi = np.clip(v2 / np.maximum(v1, MIN_VARIANCE) - 1.0, 0.0, self.max_correlation)
        return np.moveaxis(phi, 0, -1)
