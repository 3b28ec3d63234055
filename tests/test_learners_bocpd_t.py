"""The Student-t BOCPD (driftlab.learners.bocpd_t): the contract in non-default configurations, the
exact Adams–MacKay recursion it truncates, the behaviour it is for (re-learning after a change, a
segment's own noise), and its fused kernel against the NumPy reference.

Tolerances are standard errors with fixed seeds, as in test_learners_new.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from driftlab.kernel import use_kernel
from driftlab.learners import StudentBOCPD, make_learner
from driftlab.learners.checks import check_learner

REPS = 1000


@pytest.fixture
def small_batches_fused(monkeypatch):
    """The kernels run from the first stream on (by default only from FUSED_MIN_STREAMS)."""
    from driftlab.learners import noise_scale

    monkeypatch.setattr(noise_scale, "FUSED_MIN_STREAMS", 1)


@pytest.mark.parametrize("learner", [StudentBOCPD(slots=2), StudentBOCPD(noise_sd=0.5),
                                     StudentBOCPD(prior_sd=1.0, prior_dof=6.0, memory=5)], ids=repr)
def test_keeps_the_contract(learner):
    check_learner(learner)


def _exact(errors: np.ndarray, hazard: float, kappa0: float, alpha0: float, noise_sd: float) -> np.ndarray:
    """Adams & MacKay's recursion over every run length, one stream ``(T, 2)``: the Normal–Gamma
    posterior of each run, its Student-t predictive by scipy; a new run's prior centred on the estimate."""
    stats = pytest.importorskip("scipy.stats")
    w = np.array([1.0])
    kappa, alpha = np.array([kappa0]), np.array([alpha0])
    m, beta = np.zeros((1, 2)), np.full((1, 2), alpha0 * noise_sd**2)
    out = []
    for t, e in enumerate(errors):
        if t > 0:
            scale = np.sqrt(beta * ((kappa + 1) / (alpha * kappa))[:, None])
            logp = stats.t.logpdf(e, df=2 * alpha[:, None], loc=m, scale=scale).sum(axis=1)
            w = w * np.exp(logp - logp.max())
            w /= w.sum()
        beta = beta + (kappa / (2 * (kappa + 1)))[:, None] * (e - m) ** 2
        m = m + (e - m) / (kappa + 1)[:, None]
        kappa, alpha = kappa + 1, alpha + 0.5
        estimate = w @ m
        out.append(estimate)
        w = np.append(w * (1 - hazard), hazard)
        kappa, alpha = np.append(kappa, kappa0), np.append(alpha, alpha0)
        m, beta = np.vstack([m, estimate]), np.vstack([beta, np.full(2, alpha0 * noise_sd**2)])
    return np.array(out)


def test_untruncated_it_is_the_exact_run_length_recursion():
    """With a slot for every run length the learner is Adams & MacKay's recursion exactly (to the
    single-precision exponential of its weights, 1e-7), through a change of mean and of noise."""
    rng = np.random.default_rng(3)
    errors = np.concatenate([rng.normal([1.0, -2.0], 2.0, (6, 3, 2)), rng.normal([6.0, 0.0], 0.3, (6, 3, 2))])
    learner = StudentBOCPD(hazard=0.05, slots=len(errors) + 1, prior_sd=1.5, prior_dof=3.0, noise_sd=1.2)
    got = learner.update_sequence(errors)
    for s in range(3):
        expected = _exact(errors[:, s], 0.05, 1 / 1.5**2, 1.5, 1.2)
        np.testing.assert_allclose(got[:, s], expected, rtol=1e-6, atol=1e-6)


def test_relearns_within_a_few_samples_after_a_change():
    """100 samples of N(0, 1), then a step of 5 σ: before it the spread of the correction is near
    σ/√100 (a long average); 5 samples after it the correction is within 1.5 σ of the new mean on
    both axes on nearly every stream (the mean of 5 samples is with probability 0.998)."""
    rng = np.random.default_rng(6)
    e = rng.normal(0.0, 1.0, (110, REPS, 2))
    e[100:] += 5.0
    learner = StudentBOCPD().reset(REPS)
    trace = learner.update_sequence(e)
    assert np.all(trace[99].std(axis=0, ddof=1) < 1.5 / np.sqrt(100))
    assert (np.abs(trace[104] - 5.0) < 1.5).all(axis=-1).mean() > 0.95
    assert np.median(learner.run_length) < 12 and np.median(learner.run_length) > 8


def test_learns_each_segments_noise():
    """A segment of noise (3, 0.5) then one of (1, 2) (and another mean): the most probable run's
    noise variance ``β/α`` is each segment's, within 15 % (the spread of a variance of n samples is
    √(2/n): 8 % at 300; the prior, centred on the last segment's noise, weighs as 2 of them)."""
    rng = np.random.default_rng(7)
    first = rng.normal([0.0, 0.0], [3.0, 0.5], (300, 200, 2))
    second = rng.normal([8.0, -3.0], [1.0, 2.0], (300, 200, 2))
    learner = StudentBOCPD().reset(200)
    for segment, sd in ((first, [3.0, 0.5]), (second, [1.0, 2.0])):
        learner.update_sequence(segment)
        state = learner._state
        best = state["w"].argmax(axis=0)
        alpha = learner._alpha + 0.5 * (state["n"] - learner._kappa)
        noise = np.take_along_axis(state["b"] / alpha[:, None], best[None, None], axis=0)[0]
        assert np.median(state["n"].max(axis=0)) > 250
        np.testing.assert_allclose(np.median(noise, axis=-1), np.square(sd), rtol=0.15)


@pytest.mark.parametrize("params", [{}, {"slots": 6}, {"noise_sd": 1.5}, {"slots": 2, "prior_dof": 5.0},
                                    {"hazard": 1e-35}],
                         ids=["default", "slots-6", "known-noise", "slots-2", "log-space"])
def test_the_fused_kernel_gives_the_numpy_references_results(params, small_batches_fused):
    """Through steps of mean and of noise, a wild sample, samples 10⁶ and 10¹⁵⁰ off (with a hazard of
    1e-35: in log space) and streams out of step after masked updates: the same corrections."""
    rng = np.random.default_rng(12)
    errors = rng.normal([2.0, -1.0], 1.5, (200, 40, 2))
    errors[100:, :20] = rng.normal([8.0, -4.0], 0.3, (100, 20, 2))
    errors[150, 3] += 40.0
    errors[170, 5] = 1e6
    errors[180, 6] = 1e150
    masks = [None if t % 3 or not 60 < t < 120 else rng.random(40) < 0.7 for t in range(200)]
    out = {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            learner = make_learner("bocpd-t", **params).reset(40)
            out[kernel] = np.array([learner.update(e, mask=m) for e, m in zip(errors, masks)])
    np.testing.assert_allclose(out["numba"], out["numpy"], rtol=1e-12, atol=1e-12)
    assert np.isfinite(out["numba"]).all()


def test_a_new_runs_prior_noise_is_logged_alike_where_its_product_overflows(small_batches_fused):
    """A new run's ``log(β₀_x β₀_y)`` is one logarithm of the product where that is a normal float32
    number, two logarithms where it is not (noise of 10¹¹ on some streams: the product overflows);
    the fused step picks the same per stream, in a group where both occur, and gives the
    reference's corrections to the bit."""
    from driftlab.learners.bocpd_t import _log_product

    b = np.array([[[1e20, 2.0, 1e-30], [1e20, 3.0, 1e-20]]], np.float32)  # overflowing, normal, below normal
    np.testing.assert_allclose(_log_product(b)[0], np.log(b[0, 0].astype(float) * b[0, 1]), rtol=1e-6)
    rng = np.random.default_rng(9)
    errors = rng.normal(0.0, 1.0, (60, 20, 2))
    errors[:, ::3] *= 1e11
    out = {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            learner = make_learner("bocpd-t").reset(20)
            out[kernel] = np.array([learner.update(e) for e in errors])
    np.testing.assert_array_equal(out["numba"].view(np.int64), out["numpy"].view(np.int64))
    assert np.isfinite(out["numba"]).all()


def test_runs_past_the_table_take_the_asymptotic_a_in_both_steps(monkeypatch, small_batches_fused):
    """``A`` is looked up by run length; past ``TABLE_MAX`` samples it is ``a_far``'s.  With a table of 16
    runs the longer runs take it: both steps the same corrections (to the bit), and the full table's
    to 1e-4 (``a_far`` is within 2e-5 of ``A`` from 16 samples on, within a float32 rounding at 2^20)."""
    from driftlab.learners import bocpd_t

    rng = np.random.default_rng(5)
    errors = rng.normal([2.0, -1.0], 1.5, (80, 30, 2))
    errors[40:, :10] += 6.0
    out = {}
    for label, kernel, table_max in (("full", "numba", None), ("short", "numba", 16), ("numpy", "numpy", 16)):
        if table_max is not None:
            monkeypatch.setattr(bocpd_t, "TABLE_MAX", table_max)
        with use_kernel(kernel):
            learner = make_learner("bocpd-t", prior_sd=5.0).reset(30)  # κ₀ = 0.04, not a binary fraction
            out[label] = np.array([learner.update(e) for e in errors])
    np.testing.assert_array_equal(out["short"].view(np.int64), out["numpy"].view(np.int64))
    np.testing.assert_allclose(out["short"], out["full"], rtol=1e-4, atol=1e-4)
    kappa, alpha0 = 0.04, 1.0
    table = bocpd_t.a_table(2**20, kappa, alpha0)
    for j in (16, 1000, 2**20 - 1):
        far = bocpd_t.a_far(np.array([kappa + j], np.float32), np.float32(kappa), np.float32(alpha0))
        assert abs(float(far[0]) - float(table[j])) < (2e-5 if j == 16 else 4 * np.spacing(np.float32(table[j])))


def test_the_fused_step_grows_the_table_of_a_as_the_runs_grow(small_batches_fused):
    """The table of ``A`` starts at 256 runs; the fused step asks for more when a stream's count
    passes it (nothing done until it is grown): after 300 steps it holds 512, and the corrections
    are the reference's all along."""
    errors = np.random.default_rng(8).normal([1.0, -2.0], 1.0, (300, 20, 2))
    out, tables = {}, {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            learner = make_learner("bocpd-t").reset(20)
            out[kernel] = np.array([learner.update(e) for e in errors])
            tables[kernel] = learner._run_table.size
    np.testing.assert_array_equal(out["numba"].view(np.int64), out["numpy"].view(np.int64))
    assert tables == {"numpy": 512, "numba": 512}


def test_the_logarithms_are_within_an_ulp_and_the_fused_ones_the_references_bit_for_bit():
    """Cephes' single-precision ``logf`` and the ``log1p`` from it: within an ulp or two of NumPy's,
    and the fused step's vector forms the same operations, to the bit."""
    import numba

    from driftlab import simd
    from driftlab.learners.bocpd_t_kernel import log1p32v, log32v
    from driftlab.learners.logf import log1p32, log32

    @numba.njit
    def vector(x32, t32, out32, out1p):
        for i in range(0, x32.size, simd.LANES):
            simd.store(out32, i, log32v(simd.load(x32, i)))
            simd.store(out1p, i, log1p32v(simd.load(t32, i)))

    rng = np.random.default_rng(17)
    size = 500 * simd.LANES
    x32 = np.concatenate([np.exp(rng.uniform(-80.0, 80.0, size - 1000)), 1.0 + rng.random(1000) * 1e-5])
    x32 = x32.astype(np.float32)
    x32[:5] = [1.0, 2.0, np.inf, np.float32(np.sqrt(0.5)), np.nextafter(np.float32(np.sqrt(0.5)), np.float32(1.0))]
    t32 = (10.0 ** rng.uniform(-12.0, 32.0, size)).astype(np.float32)
    t32[:3] = [0.0, 1e-30, np.inf]
    got32, got1p = np.empty_like(x32), np.empty_like(t32)
    vector(x32, t32, got32, got1p)
    np.testing.assert_array_equal(got32.view(np.int32), log32(x32).view(np.int32))
    np.testing.assert_array_equal(got1p.view(np.int32), log1p32(t32).view(np.int32))
    finite = np.isfinite(x32)
    exact = np.log(x32[finite].astype(np.float64))
    assert np.all(np.abs(log32(x32[finite]) - exact) <= np.spacing(np.abs(exact).astype(np.float32)))
    assert log32(np.array([np.inf], np.float32))[0] == np.float32(128 * np.log(2.0))
    small = t32 < 1e30
    exact = np.log1p(t32[small].astype(np.float64))
    assert np.all(np.abs(log1p32(t32[small]) - exact) <= 1.6 * np.spacing(exact.astype(np.float32)))
