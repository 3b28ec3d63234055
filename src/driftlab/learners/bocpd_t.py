"""Bayesian online changepoint detection with an unknown mean *and* noise per segment (Student-t predictive).

:class:`~driftlab.learners.bocpd.BOCPD` gives every run length the same noise ``σ`` (one per
axis, estimated online).  Where segments differ in their noise — the step scenario's floors, of
7, 2.4, 2.1 and 3 cm standard deviation — a run that knows its own segment's spread weighs the
next sample better: a quiet segment's run is not fooled by a sample a noisy one would take in
its stride, and a noisy segment's run does not take its own scatter for a change.  This learner
is Adams & MacKay's own example model (R. P. Adams and D. J. C. MacKay, *Bayesian Online
Changepoint Detection*, arXiv:0710.3742, 2007, §3.1): per axis, a segment's mean ``b`` and
precision ``λ = 1/σ²`` have the conjugate Normal–Gamma prior ``λ ~ Gamma(α₀, β₀)``,
``b | λ ~ N(m₀, 1/(κ₀λ))``; after each sample ``e`` a run's posterior (``κ, m, α, β``) becomes

    κ' = κ + 1,   m' = (κ m + e)/κ',   α' = α + ½,   β' = β + κ (e − m)²/(2κ'),

and it predicts the next sample by a Student-t of ``2α`` degrees of freedom, location ``m`` and
scale² ``β (κ + 1)/(α κ)``.  Both axes are one run's (a floor changes both), so a run's
predictive is the product of its two axes'.  Written by the posteriors before and after the
sample (the t density is the ratio of the two evidences), the log predictive of a run with
``n`` samples is, up to a constant common to every run,

    log p = A(n) + α log(β_x β_y) − (α + ½) log(β'_x β'_y)
          = A(n) − ½ log(β_x β_y) − (α + ½) log1p(u_x + u_y + u_x u_y),   u = (β' − β)/β,
    A(n)  = 2 [log Γ(α + ½) − log Γ(α)] + log(κ/(κ + 1)),     α = α₀ + n/2,  κ = κ₀ + n.

The second form is the one computed: the first subtracts two large, nearly equal products (α
grows with the run), the second takes the growth of ``log(β_x β_y)`` directly, well conditioned
for a long run's small ``u`` — one logarithm per run and step; ``log(β_x β_y)`` is kept, grown by
it.  ``A(n)`` depends on the run's length alone: it is looked up in a table (:func:`a_table`, from
``log Γ`` in double precision), past :data:`TABLE_MAX` samples taken from its asymptotic series
(:func:`a_far`).

The rest is :class:`~driftlab.learners.bocpd.BOCPD`'s: the run lengths weighed by their
predictives, grown, the correction the posterior mean of the segment's mean averaged over
them, and the ``slots`` most probable kept (each sample a new run in the least probable's
place, its probability to the most probable).  A new run's prior: its mean centred on the
current estimate with ``κ₀ = 1/prior_sd²`` (``prior_sd`` in the segment's noise standard
deviations), ``α₀ = prior_dof/2`` (the prior on the noise weighs as ``prior_dof`` samples; a new
run predicts with ``prior_dof`` degrees of freedom) and ``β₀ = α₀ σ̂²`` (its noise variance
centred on ``σ̂²``: the difference-variance estimate of :mod:`driftlab.learners.noise_scale` of
``memory`` samples, or ``noise_sd²``).  The first run's ``β₀`` is set at the first difference
(before it the stream has one run, whose weight is 1 whatever it predicts).

**Defaults** (hazard 0.01, 4 slots, ``prior_sd`` 2 — ``κ₀`` = 0.25 —, ``prior_dof`` 2, memory
30): on the learner benchmark's step scenario (100 seeds) they give an RMSE of 2.71 cm in the
closed loop (``bocpd`` 3.02, AIA 3.74) and 2.11 cm in the open loop; more slots help little
(2.68 at 6, 2.67 untruncated), a narrower prior hurts (``κ₀`` = 1/25: 2.82); on the other
scenarios it is about as good as ``bocpd`` (``docs/decisions.md``, decision 31).

**Precision and speed.**  The runs' state (weights, ``κ``, ``m``, ``β``) is single precision
(float32), and so is the step's arithmetic; ``log(β_x β_y)``, a sum over the run's samples, is
kept in double.  The logarithms are Cephes' ``logf`` and a ``log1p`` from it
(:mod:`driftlab.learners.logf`), the weights' exponential BOCPD's ``expf``
(:func:`~driftlab.learners.expf.exp32`), each written out so that the fused step
(:mod:`driftlab.learners.bocpd_t_kernel`, sixteen streams at a time in explicit vectors) computes
them operation for operation: the two steps are tested equal to the bit.  Against the same
learner in double precision the corrections differ by a median 2e-7 and at most 4e-5 (in the
errors' unit: 600 steps of 400 streams whose mean and noise, 1 → 3, change at step 300), the
learner benchmark's RMSEs not in their second decimal; the single precision halves the step's
vector operations and memory, which brings its update at 10,000 robots within 10× of IAM's
(``docs/decisions.md``, decisions 36 and 37).
Errors are taken within ±:data:`ERROR_MAX` (their squares, summed over a run, must stay below
float32's largest number); a run longer than 2^24 samples (a week at 30 samples/s) stops
lengthening (``κ`` + 1 rounds to ``κ``), its weights unharmed.  A stream whose weights
under-flow is weighed in log space, as in ``bocpd``.

>>> learner = StudentBOCPD()
>>> for k, e in enumerate([0.1, -0.2, 0.1, 0.0, 0.2, -0.1, 6.0, 6.2, 5.8, 6.1]):
...     c = learner.update([[e, 0.1 * (-1) ** k]])
>>> round(float(learner.run_length[0]), 1)        # the run since the change: 4 samples
3.9
>>> round(float(c[0, 0]), 2)                      # their mean, 6.03, a quarter sample (κ₀) towards 0
5.69
"""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.learners.bocpd import BOCPD, TINY
from driftlab.learners.expf import exp32
from driftlab.learners.logf import LARGEST, TINY_NORMAL, log1p32, log32
from driftlab.learners.stateful import Layout
from driftlab.validate import check_number

_F32 = np.float32
#: The longest run whose ``A`` is looked up (4 bytes a sample: 4 MB; 9.7 h at 30 samples/s); longer
#: runs' by :func:`a_far`.
TABLE_MAX = 2**20
#: Errors are taken within ±this (in the errors' unit) — single precision holds the squares of a
#: segment's errors summed over 10⁸ samples below its largest number.
ERROR_MAX = 1e12
_TINY32 = _F32(TINY)


def a_table(length: int, kappa: float, alpha0: float) -> np.ndarray:
    """``(length,)`` float32: ``A(j) = 2 [log Γ(α + ½) − log Γ(α)] + log(κ/(κ + 1))`` of a run of ``j``
    samples (``α = α₀ + j/2``, ``κ = κ₀ + j``), in double precision, rounded."""
    from scipy.special import gammaln

    j = np.arange(length, dtype=np.float64)
    alpha, kappa_j = alpha0 + 0.5 * j, kappa + j
    return (2.0 * (gammaln(alpha + 0.5) - gammaln(alpha)) + np.log(kappa_j / (kappa_j + 1.0))).astype(np.float32)


def a_far(n: np.ndarray, kappa: np.float32, alpha0: np.float32) -> np.ndarray:
    """``A`` of runs of :data:`TABLE_MAX` samples or more (float32 ``n = κ``): ``log α − 1/(4α) −
    log(1 + 1/κ)``, within 1e-17 of the exact (the next term is ``1/(96 α³)``)."""
    alpha = (n - kappa) * _F32(0.5) + alpha0
    return log32(alpha) - _F32(0.25) / alpha - log1p32(_F32(1.0) / n)


def log_space(w: np.ndarray, logp: np.ndarray) -> np.ndarray:
    """Runs' weights ``w·e^{log p}`` (float32, ``(slots, streams)``) relative to the most probable,
    by their logarithms: for streams whose every probable run predicted the sample hopelessly."""
    with np.errstate(divide="ignore"):
        logw = np.where(w > 0, log32(np.where(w > 0, w, _F32(1.0))) + logp, _F32(-np.inf))
    logw -= logw.max(axis=0)
    return exp32(logw)


def _run_sum(x: np.ndarray) -> np.ndarray:
    """The sum over the runs (the first axis), added in the runs' order (the fused step's)."""
    total = x[0].copy()
    for k in range(1, len(x)):
        total += x[k]
    return total


def _log_product(b: np.ndarray) -> np.ndarray:
    """``log(β_x β_y)`` (single precision, as double) of float32 ``β`` ``(runs, 2) + batch``: the log of
    the product where it is a normal float32 number (one logarithm), else ``log β_x + log β_y``."""
    with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
        product = b[:, 0] * b[:, 1]
        normal = (product >= TINY_NORMAL) & (product <= LARGEST)
        return np.where(normal, log32(np.where(normal, product, _F32(1.0))),
                        log32(b[:, 0]) + log32(b[:, 1])).astype(np.float64)


class StudentBOCPD(BOCPD):
    """BOCPD with a Normal–Gamma model per segment: its mean and its noise learned, Student-t predictions.

    Args:
        hazard: the probability per sample that a new segment starts (1 / the expected
            segment length).
        slots: run lengths kept, the most probable ones (the truncation that bounds the cost per step).
        prior_sd: how far from the current estimate a new segment's mean may be, in the segment's
            noise standard deviations (``κ₀ = 1/prior_sd²``).
        prior_dof: the weight of a new segment's prior on its noise variance, in samples
            (``2α₀``: the degrees of freedom of a new run's Student-t predictive).
        noise_sd: the noise standard deviation the prior of a new segment's noise is centred on,
            in the errors' unit; ``None``: the online estimate.
        memory: samples the online noise estimate averages (:mod:`driftlab.learners.noise_scale`).
    """

    name = "bocpd-t"

    def __init__(self, hazard: float = 0.01, slots: int = 4, prior_sd: float = 2.0, prior_dof: float = 2.0,
                 noise_sd: float | None = None, memory: int = 30) -> None:
        super().__init__(hazard=hazard, slots=slots, prior_sd=prior_sd, noise_sd=noise_sd, memory=memory)
        self.prior_dof = check_number("prior_dof", prior_dof, low=0.0, low_open=True)
        self._alpha = 0.5 * self.prior_dof
        self._run_table: np.ndarray | None = None  # a_table's, grown as the runs grow
        self._kappa32, self._alpha32 = _F32(self._kappa), _F32(self._alpha)

    def params(self) -> dict[str, Any]:
        return {"hazard": self.hazard, "slots": self.slots, "prior_sd": self.prior_sd, "prior_dof": self.prior_dof,
                "noise_sd": self.noise_sd, "memory": self.memory}

    #: The runs' state in single precision (the log of ``β_x β_y``, a sum over the run's samples, in double).
    _dtypes = {"w": np.float32, "n": np.float32, "m": np.float32, "b": np.float32}

    def _layout(self) -> Layout:
        # BOCPD's (w, n = κ, m) and per run β (axis-first, (slots, 2) + batch) and log(β_x β_y);
        # until a stream's first difference β holds only its samples' part (its prior is added then)
        k = self.slots
        return {**super()._layout(), "b": ((k, 2), ()), "logb": ((k,), ())}

    def _a(self, n: np.ndarray) -> np.ndarray:
        """``A(n)`` of runs with ``κ = n`` (float32): looked up in :func:`a_table`'s values, past
        :data:`TABLE_MAX` samples by :func:`a_far`."""
        j = (n - self._kappa32).astype(np.int64)
        longest = int(j.max(initial=0)) + 1
        table = self._a_table(min(longest, TABLE_MAX))
        near = table[np.minimum(j, table.size - 1)]
        if longest <= TABLE_MAX:
            return near
        return np.where(j < TABLE_MAX, near, a_far(n, self._kappa32, self._alpha32))

    def _a_table(self, longest: int) -> np.ndarray:
        """:func:`a_table` of at least ``longest`` runs (kept, grown by doubling)."""
        table = self._run_table
        if table is None or table.size < longest:
            length = min(max(256, 1 << max(longest - 1, 1).bit_length()), TABLE_MAX)
            table = self._run_table = a_table(length, self._kappa, self._alpha)
        return table

    def _step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
              state: dict[str, np.ndarray]) -> None:
        begun = self._begin(errors, count, correction, state)
        if begun is None:
            return
        e, r, low = begun
        f32 = _F32
        e = np.clip(e, -ERROR_MAX, ERROR_MAX).astype(f32)
        kappa, alpha0 = self._kappa32, self._alpha32
        prior = r.astype(f32) * alpha0  # β₀ of a new run, per axis
        w, n, m, b, logb = state["w"], state["n"], state["m"], state["b"], state["logb"]
        if low in (0, 1):  # at a stream's first difference every run's β gets its prior
            second = count == 1
            b[...] = np.where(second[None], b + prior[None], b)
            logb[...] = np.where(second, _log_product(b), logb)
        # 1. the log predictive of the sample under each run (both axes), less its maximum over the runs
        grow = f32(1.0) / (n + f32(1.0))
        f = n * grow  # κ/(κ + 1)
        d = e - m  # (slots, 2) + batch
        delta = d * d * (f * f32(0.5))[:, None]  # β' − β = κ (e − m)²/(2κ')
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # β = 0 before the first difference
            u = delta / b
            growth = log1p32(u[:, 0] + u[:, 1] + u[:, 0] * u[:, 1])  # log(β'_x β'_y / β_x β_y)
        alpha = (n - kappa) * f32(0.5) + alpha0
        logp = self._a(n) - f32(0.5) * logb.astype(f32) - (alpha + f32(0.5)) * growth
        if low == 0:
            logp = np.where(count == 0, f32(0.0), logp)  # one run, and no prior on its noise yet
        logp -= logp.max(axis=0)
        fresh = w * exp32(logp.copy())
        total = _run_sum(fresh)
        if not total.min(initial=np.inf) > TINY:  # the probable runs predicted it hopelessly: in log space
            lost = ~(total > TINY)
            fresh[:, lost] = log_space(w[:, lost], logp[:, lost])
            total = _run_sum(fresh)
        w[...] = fresh * (f32(1.0) / total)
        # 2. every run grows by the sample
        n += f32(1.0)
        m += d * grow[:, None]
        b += delta
        logb += growth
        estimate = _run_sum(w[:, None] * m)
        np.moveaxis(correction, -1, 0)[...] = estimate
        # 3. a new run in the least probable's place (BOCPD's pruning); before a stream's first
        #    difference its noise prior is left to be added then
        w *= 1.0 - self.hazard
        if count.size == 0:
            return
        b_new = prior if low > 0 else np.where(count == 0, f32(0.0), prior)
        self._prune(w, [(n, kappa), (m, estimate[None]), (b, b_new[None]), (logb, _log_product(b_new[None]))])

    def _fused_step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
                    state: dict[str, np.ndarray]) -> bool:
        """The whole step by one fused call (:func:`driftlab.learners.bocpd_t_kernel.step`); ``False``,
        with nothing done, when a stream takes its first or second error (the reference's cases)."""
        import driftlab.learners.bocpd_t_kernel as bocpd_t_kernel

        streams = count.size
        flat, noise = self._kernel_state(state, streams)
        work = self._work

        def step(table: np.ndarray) -> int:
            return bocpd_t_kernel.step(
                errors.reshape(streams, 2), count.reshape(streams), *noise, flat["w"], flat["n"], flat["m"],
                flat["b"], flat["logb"], self.hazard, self._kappa32, self._alpha32, _TINY32, table, TABLE_MAX,
                ERROR_MAX, correction.reshape(streams, 2), work("r", (2, streams)),
                work("group", (bocpd_t_kernel.work_size(self.slots),), np.float32))

        outcome = step(self._a_table(1))
        if outcome == bocpd_t_kernel.SHORT_TABLE:  # a run may be longer than the table holds: grown, then again
            outcome = step(self._a_table(min(int(count.max()) + 1, TABLE_MAX)))
        return outcome == bocpd_t_kernel.DONE
