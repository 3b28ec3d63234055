"""The learners beyond the thesis's (Kalman, Huber, CUSUM, BOCPD, heading): the contract in their
non-default configurations, their equivalences with the thesis's learners, cross-checks against
well-kept libraries (river, filterpy), and the behaviour each is for.

Tolerances are standard errors with fixed seeds: a mean of R values of spread s has standard
error s/√R, a proportion p of R has √(p(1−p)/R).
"""

from __future__ import annotations

import numpy as np
import pytest

from driftlab.errors import DriftlabError
from driftlab.learners import (
    ATC,
    BOCPD,
    IAM,
    Cusum,
    Heading,
    HeadingDrift,
    Huber,
    Kalman,
    KalmanAR1,
    StudentBOCPD,
    make_learner,
)
from driftlab.learners.checks import check_learner

# -- the contract, in the configurations the registry's defaults do not reach ---------------------


@pytest.mark.parametrize("learner", [
    Kalman(noise_sd=1.0), Kalman(noise_sd=1.0, drift_sd=0.3, initial_sd=2.0), Kalman(drift_sd=0.2),
    Kalman(drift_sd=0.0), Kalman(jump_probability=0.05, jump_persistence=0.9), Kalman(noise_sd=1.0, jump_sd=10.0),
    Huber(noise_sd=1.0, drift_sd=0.0), Huber(clip=1.0),
    Cusum(threshold=1.5), Cusum(noise_sd=1.0, threshold=1.0, min_samples=3), BOCPD(slots=2), BOCPD(slots=8),
    BOCPD(noise_sd=0.5),
    Heading(forgetting=1.0), Heading(reference_length=20.0),
    KalmanAR1(correlation=0.5), KalmanAR1(drift_ratio=0.0), KalmanAR1(memory=3, max_correlation=0.5),
    KalmanAR1(shrink=0.25), KalmanAR1(shrink=1.0, correlation=0.5),
], ids=repr)
def test_new_learner_keeps_the_contract(learner):
    check_learner(learner)


def test_initial_sd_needs_a_known_noise():
    with pytest.raises(DriftlabError, match="initial_sd needs noise_sd"):
        Kalman(initial_sd=1.0)


# -- the thesis's learners as special cases of the Kalman filter -----------------------------------

STREAM = np.random.default_rng(1).normal([3.0, -2.0], [2.0, 0.5], size=(120, 5, 2))


@pytest.mark.parametrize("alpha", [0.5, 0.1, 0.3])
def test_iam_and_aia_are_the_kalman_filter_in_its_steady_state(alpha):
    """q/r = α²/(1 − α) started at the steady-state variance P = α r is IAM (AIA at α = 0.5), exactly."""
    sigma = 2.0
    kalman = Kalman(noise_sd=sigma, drift_sd=sigma * alpha / np.sqrt(1 - alpha), initial_sd=sigma * np.sqrt(alpha))
    np.testing.assert_allclose(kalman.update_sequence(STREAM), IAM(alpha=alpha).update_sequence(STREAM),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.5, 0.1])
def test_a_diffuse_kalman_filter_settles_into_iam(alpha):
    """From a diffuse start the gain converges to α: the two differ by a transient that decays."""
    kalman = Kalman(noise_sd=1.0, drift_sd=alpha / np.sqrt(1 - alpha))
    k, i = kalman.update_sequence(STREAM), IAM(alpha=alpha).update_sequence(STREAM)
    assert np.abs(k[-1] - i[-1]).max() < 1e-5 * np.abs(STREAM).max()
    assert np.abs(k[0] - i[0]).max() > 0.1  # the diffuse filter takes its first sample whole


def test_atc_is_the_static_kalman_filter_frozen_after_its_training():
    size = 30
    static = Kalman(noise_sd=1.0, drift_sd=0.0).update_sequence(STREAM[:size])
    atc = ATC(training_size=size).update_sequence(STREAM)
    np.testing.assert_allclose(static[-1], atc[size - 1], rtol=1e-12)
    np.testing.assert_allclose(atc[size:], np.broadcast_to(static[-1], atc[size:].shape))


# -- cross-checks against well-kept libraries ------------------------------------------------------


@pytest.mark.parametrize("name", ["aia", "iam"])
def test_aia_and_iam_against_rivers_exponentially_weighted_mean(name):
    """river's EWMean takes its first value whole; fed 0 first it is the thesis's μ_c starting at 0."""
    stats = pytest.importorskip("river.stats")
    learner = make_learner(name)
    values = STREAM[:, 0, 0]
    ours = learner.update_sequence(STREAM[:, 0])[:, 0]
    mean = stats.EWMean(fading_factor=learner.alpha)
    mean.update(0.0)
    theirs = []
    for v in values:
        mean.update(float(v))
        theirs.append(mean.get())
    np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("shift", [3.0, -3.0, 1.5])
def test_cusum_detects_where_rivers_page_hinkley_does(shift):
    """With σ = 1, k = δ, h = λ the CUSUM is river's two-sided Page–Hinkley test without fading:
    the same first alarm on the same stream (and none before it)."""
    drift = pytest.importorskip("river.drift")
    rng = np.random.default_rng(7)
    values = np.concatenate([rng.normal(0.0, 1.0, 80), rng.normal(shift, 1.0, 80)])
    ph = drift.PageHinkley(min_instances=30, delta=0.3, threshold=6.0, alpha=1.0, mode="both")
    cusum = Cusum(drift=0.3, threshold=6.0, min_samples=30, noise_sd=1.0)
    first_theirs = first_ours = None
    for t, v in enumerate(values):
        ph.update(float(v))
        cusum.update([[v, 0.0]])
        if first_theirs is None and ph.drift_detected:
            first_theirs = t
        if first_ours is None and cusum.changes[0, 0] > 0:
            first_ours = t
    assert first_theirs is not None and 80 <= first_theirs < 100
    assert first_ours == first_theirs


def test_fixed_noise_kalman_against_filterpy():
    filterpy = pytest.importorskip("filterpy.kalman")
    sigma, drift, prior = 1.5, 0.4, 3.0
    ours = Kalman(noise_sd=sigma, drift_sd=drift, initial_sd=prior)
    kf = filterpy.KalmanFilter(dim_x=1, dim_z=1)
    kf.x, kf.P = np.zeros((1, 1)), np.array([[prior**2]])
    kf.F, kf.H = np.eye(1), np.eye(1)
    kf.Q, kf.R = np.array([[drift**2]]), np.array([[sigma**2]])
    for v in STREAM[:60, 0, 0]:
        kf.predict()
        kf.update(np.array([[v]]))
        c = ours.update([[v, 0.0]])
        assert c[0, 0] == pytest.approx(kf.x[0, 0], rel=1e-12, abs=1e-12)
        assert ours.covariance[0, 0, 0] == pytest.approx(kf.P[0, 0], rel=1e-12)


# -- what each is for ---------------------------------------------------------------------------

REPS = 2000


def test_the_kalman_filter_knows_how_sure_it_is():
    """A static filter's standard error is σ/√n; the adaptive one's grows after a jump (a guess) and
    shrinks again as it averages (confident)."""
    static = Kalman(noise_sd=2.0, drift_sd=0.0)
    for n in range(1, 11):
        static.update([[1.0, -1.0]])
        np.testing.assert_allclose(static.std, [[2.0 / np.sqrt(n)] * 2], rtol=1e-12)
    rng = np.random.default_rng(2)
    adaptive = Kalman().reset(REPS)
    for e in rng.normal(0.0, 1.0, (100, REPS, 2)):
        adaptive.update(e)
    settled = adaptive.std.mean()
    adaptive.update(rng.normal(8.0, 1.0, (REPS, 2)))
    guess = adaptive.std.mean()
    for e in rng.normal(8.0, 1.0, (50, REPS, 2)):
        adaptive.update(e)
    assert settled < 0.3 < 0.8 < guess and adaptive.std.mean() < 0.4
    assert np.isinf(Kalman().reset(1).covariance[0, 0, 0])


def test_the_adaptive_kalman_filter_averages_a_constant_bias_long():
    """After 200 samples of a constant bias its spread over repetitions is close to the running mean's σ/√200."""
    rng = np.random.default_rng(4)
    e = rng.normal(5.0, 2.0, (200, REPS, 2))
    final = Kalman().update_sequence(e)[-1]
    spread = final.std(axis=0, ddof=1)
    assert np.all(spread < 1.5 * 2.0 / np.sqrt(200))
    assert np.all(np.abs(final.mean(axis=0) - 5.0) < 4 * spread / np.sqrt(REPS))


def test_one_wild_sample_moves_huber_by_a_bounded_step_and_the_kalman_filter_far():
    rng = np.random.default_rng(3)
    e = rng.normal(0.0, 1.0, (200, REPS, 2))
    moves = {}
    for learner in (Kalman(), Huber()):
        learner.update_sequence(e)
        before = learner.correction
        moves[learner.name] = np.abs(learner.update(np.tile([10.0, 0.0], (REPS, 1))) - before)[:, 0]
    assert moves["huber"].max() < 0.1 * 10.0 < 5.0 < moves["kalman"].mean()


def test_huber_averages_ordinary_samples_as_the_kalman_filter():
    e = np.random.default_rng(5).uniform(-2.0, 2.0, (50, 3, 2))  # every sample within c = 2.5 σ of the mean
    np.testing.assert_allclose(Huber(noise_sd=1.0, drift_sd=0.0).update_sequence(e),
                               Kalman(noise_sd=1.0, drift_sd=0.0).update_sequence(e), rtol=1e-12)


@pytest.mark.parametrize(("name", "samples"), [("cusum", 8), ("bocpd", 5)])
def test_change_aware_learners_average_long_and_relearn_within_a_few_samples(name, samples):
    """100 samples of N(0, 1), then a step of 5 σ: before it the spread is near σ/√100 (a long
    average), and a few samples after it the correction is within 1.5 σ of the new mean on both
    axes (re-learnt: the mean of 3 samples is within 1.5 σ with probability 0.98, of 5 with
    0.998).  CUSUM takes longer: its segment restarts where its sum was last 0, which may be a
    few samples before the change."""
    rng = np.random.default_rng(6)
    e = rng.normal(0.0, 1.0, (110, REPS, 2))
    e[100:] += 5.0
    trace = make_learner(name).update_sequence(e)
    assert np.all(trace[99].std(axis=0, ddof=1) < 1.5 / np.sqrt(100))
    relearnt = (np.abs(trace[99 + samples] - 5.0) < 1.5).all(axis=-1).mean()
    assert relearnt > 0.95
    # the thesis's IAM is still far from it: (1 − 0.1)^samples of the step is left
    iam = make_learner("iam").update_sequence(e)[99 + samples]
    assert (np.abs(iam - 5.0) < 1.5).all(axis=-1).mean() < 0.05


def test_bocpd_knows_when_its_segment_began():
    rng = np.random.default_rng(8)
    learner = BOCPD().reset(REPS)
    for e in rng.normal(0.0, 1.0, (60, REPS, 2)):
        learner.update(e)
    assert np.median(learner.run_length) > 50 and learner.change_probability.mean() < 0.1
    for e in rng.normal(6.0, 1.0, (3, REPS, 2)):
        learner.update(e)
    assert np.median(learner.run_length) < 5 and learner.change_probability.mean() > 0.9


@pytest.mark.parametrize(("name", "params"), [("kalman", {}), ("bocpd", {}), ("bocpd-t", {"hazard": 1e-35})])
def test_a_sample_off_every_hypothesis_is_weighed_in_log_space_and_leaves_the_others_alike(name, params):
    """A sample 10⁶ σ off underflows every drift level's (run length's) likelihood: the step then
    weighs them by log-likelihoods less their maximum, which gives the other streams the same
    corrections as the direct likelihoods (up to rounding) and the far stream a finite one that
    follows the sample.  (bocpd-t's Student-t predictives have heavy tails: with a hazard of 1e-35
    the runs that could predict such a sample are improbable enough for its total to under-flow.)"""
    stream = np.random.default_rng(9).normal(0.0, 1.0, (150, 4, 2))
    plain, far = make_learner(name, **params), make_learner(name, **params)
    plain.update_sequence(stream)
    far.update_sequence(stream)
    sample = np.random.default_rng(10).normal(0.0, 1.0, (4, 2))
    jumped = sample.copy()
    jumped[0] = 1e6
    expected, got = plain.update(sample), far.update(jumped)
    np.testing.assert_allclose(got[1:], expected[1:], rtol=1e-9, atol=1e-12)
    assert np.isfinite(got[0]).all() and (got[0] > 0.5e6).all()


def test_cusum_counts_its_changes():
    learner = Cusum(noise_sd=1.0)
    for e in [0.0, 0.1, -0.1] * 5 + [6.0, 6.1, 5.9] * 5:
        learner.update([[e, e]])
    assert learner.changes.tolist() == [[1, 1]]
    assert learner.segment_samples[0, 0] <= 15


# -- the heading learner --------------------------------------------------------------------------


def _turned(command: np.ndarray, gain: float, angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    g = gain * np.array([np.cos(a), np.sin(a)])
    return np.stack([g[0] * command[..., 0] - g[1] * command[..., 1],
                     g[0] * command[..., 1] + g[1] * command[..., 0]], axis=-1)


def test_heading_learns_a_turn_and_a_gain_from_any_direction():
    rng = np.random.default_rng(9)
    command = rng.normal(0.0, 50.0, (40, 3, 2))
    observed = _turned(command, 1.08, -6.0)
    learner = Heading(prior_samples=0.0)  # noise-free: the first sample gives g exactly
    learner.update_sequence(command - observed, command=command)
    np.testing.assert_allclose(np.degrees(learner.heading_offset_rad), -6.0, rtol=1e-9)
    np.testing.assert_allclose(learner.speed_gain, 1.08, rtol=1e-9)
    # applied: the command that makes the robot go where it is sent
    wanted = rng.normal(0.0, 50.0, (3, 2))
    np.testing.assert_allclose(_turned(learner.apply_transform(wanted), 1.08, -6.0), wanted, rtol=1e-9)
    # as an offset, it turns with the command: the error expected on the way back is the reverse
    np.testing.assert_allclose(learner.offset_for(-wanted), -learner.offset_for(wanted), rtol=1e-12)


def test_heading_averages_noise_and_loses_to_an_offset_where_the_error_does_not_turn():
    """A tilted floor pushes both legs of a straight the same way: an offset learns it, a turn cannot."""
    rng = np.random.default_rng(10)
    sign = np.where((np.arange(160) // 8) % 2 == 0, 1.0, -1.0)
    command = np.broadcast_to((sign[:, None] * [50.0, 0.0])[:, None], (160, REPS, 2))
    tilt = np.array([0.0, 3.0])
    errors = -(tilt + rng.normal(0.0, 1.0, (160, REPS, 2)))
    heading = Heading().reset(REPS)
    heading.update_sequence(errors, command=command)
    offset = Kalman().update_sequence(errors)[-1]
    assert np.abs(offset + tilt).max(axis=-1).mean() < 0.3
    assert np.abs(heading.offset_for(command[-1]) + tilt).max(axis=-1).mean() > 2.0


def test_heading_takes_its_command_per_stream_with_a_mask():
    learner = Heading(prior_samples=0.0).reset(2)
    command = np.array([[50.0, 0.0], [0.0, 50.0]])
    learner.update(command - _turned(command, 1.0, 10.0), mask=np.array([True, False]), command=command)
    np.testing.assert_allclose(np.degrees(learner.heading_offset_rad), [10.0, 0.0], atol=1e-12)
    with pytest.raises(DriftlabError, match="command must have"):
        learner.update(np.zeros((2, 2)), command=np.zeros((3, 2)))


def test_heading_update_sequence_with_commands_equals_updates():
    rng = np.random.default_rng(11)
    command, errors = rng.normal(0, 50, (12, 4, 2)), rng.normal(0, 3, (12, 4, 2))
    stepped = Heading().reset(4)
    expected = np.array([stepped.update(e, command=c) for e, c in zip(errors, command)])
    np.testing.assert_allclose(Heading().reset(4).update_sequence(errors, command=command), expected, rtol=1e-12)


def test_one_wild_sample_moves_the_heading_learner_by_a_bounded_step():
    """A sample that went off at right angles (a robot still turning after its calibration) gets
    Huber's weight clip/|ρ| ≈ 0.18: the learnt gain ĝ hardly moves, where plain least squares
    lurches by about 1/(the samples it remembers)."""
    command = np.tile([50.0, 0.0], (20, 1, 1))
    errors = command - _turned(command, 1.0, 3.0)
    moves = {}
    for clip in (0.25, 1e9):
        learner = Heading(clip=clip)
        learner.update_sequence(errors, command=command)
        before = learner.gain[0]
        learner.update(np.array([[50.0, -50.0]]), command=command[0])  # observed (0, 50): sideways
        moves[clip] = np.linalg.norm(learner.gain[0] - before)
    assert moves[0.25] < 0.02 < 0.05 < moves[1e9]


# -- the fused kernels against the NumPy references (driftlab.kernel) ------------------------------


@pytest.fixture
def small_batches_fused(monkeypatch):
    """The kernels run from the first stream on (by default only from FUSED_MIN_STREAMS)."""
    from driftlab.learners import noise_scale

    monkeypatch.setattr(noise_scale, "FUSED_MIN_STREAMS", 1)


def _kernel_runs(make, errors, masks):
    """The corrections after each step with each kernel: ``{kernel: (T,) + batch + (2,)}``."""
    from driftlab.kernel import use_kernel

    out = {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            learner = make().reset(errors.shape[1:-1])
            out[kernel] = np.array([learner.update(e, mask=m) for e, m in zip(errors, masks)])
    return out


@pytest.mark.parametrize("make", [Kalman, Huber, lambda: Kalman(noise_sd=1.5), BOCPD, lambda: BOCPD(slots=6),
                                  lambda: BOCPD(noise_sd=1.5), Cusum, lambda: Cusum(noise_sd=1.5, threshold=3.0),
                                  lambda: Cusum(min_samples=4), KalmanAR1, lambda: KalmanAR1(correlation=0.6),
                                  lambda: KalmanAR1(shrink=0.25), lambda: KalmanAR1(shrink=1.0, correlation=0.6)],
                         ids=["kalman", "huber", "kalman-known-noise", "bocpd", "bocpd-6", "bocpd-known-noise", "cusum",
                              "cusum-known-noise", "cusum-min-samples", "kalman-ar1", "kalman-ar1-known-correlation",
                              "kalman-ar1-shrink", "kalman-ar1-shrink-known-correlation"])
def test_the_fused_kernels_give_the_numpy_references_results(make, small_batches_fused):
    """Past the warm-ups (where the kernels run), through steps, a wild sample, a sample 10⁶ off
    (BOCPD's log space) and streams out of step after masked updates: the same corrections."""
    rng = np.random.default_rng(12)
    errors = rng.normal([2.0, -1.0], 1.5, (260, 40, 2))
    errors[150:, :20] += [6.0, -4.0]
    errors[200, 3] += 40.0
    errors[230, 5] = 1e6
    masks = [None] * 260
    for t in range(120, 180, 3):
        masks[t] = rng.random(40) < 0.7
    out = _kernel_runs(make, errors, masks)
    np.testing.assert_allclose(out["numba"], out["numpy"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("make", [BOCPD, lambda: StudentBOCPD(hazard=1e-35)], ids=["bocpd", "bocpd-t-log-space"])
def test_the_fused_bocpd_steps_take_the_streams_in_groups(make, small_batches_fused):
    """BOCPD's and bocpd-t's fused steps take the streams sixteen at a time (``simd.LANES``), the last
    ``N mod 16`` on padded copies; 43 streams — two groups of sixteen and eleven, masked steps of
    other sizes — give the same corrections as the references', also for streams weighed in log
    space in the first group and in the last."""
    from driftlab import simd

    assert 43 % simd.LANES
    rng = np.random.default_rng(21)
    errors = rng.normal([2.0, -1.0], 1.5, (200, 43, 2))
    errors[120:, 10:30] += [6.0, -4.0]
    errors[150, [3, 41]] = 1e6
    errors[160, 42] += 40.0
    masks = [rng.random(43) < 0.7 if t % 4 == 0 else None for t in range(200)]
    out = _kernel_runs(make, errors, masks)
    np.testing.assert_allclose(out["numba"], out["numpy"], rtol=1e-12, atol=1e-12)
    assert np.isfinite(out["numba"]).all()


@pytest.mark.parametrize("make", [lambda: Heading(prior_samples=0.0), HeadingDrift,
                                  lambda: HeadingDrift(prior_samples=0.0, rate_prior=0.0)],
                         ids=["heading", "heading-drift", "heading-drift-no-priors"])
@pytest.mark.parametrize("with_command", [False, True])
def test_the_fused_heading_step_gives_the_references_results(small_batches_fused, with_command, make):
    """Commands in every direction (the arctangent in all four quadrants), a first sample with no
    prior, a wild sample, and masked steps: the same turn and gain as the NumPy reference."""
    from driftlab.kernel import use_kernel

    rng = np.random.default_rng(15)
    command = rng.normal(0.0, 50.0, (80, 30, 2))
    errors = command - _turned(command, 1.05, 170.0) + rng.normal(0.0, 2.0, (80, 30, 2))
    errors[40, 2] += 300.0
    masks = [None if t % 7 else rng.random(30) < 0.5 for t in range(80)]
    out = {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            learner = make().reset(30)
            out[kernel] = np.array([learner.update(e, mask=m, command=c if with_command else None)
                                    for e, c, m in zip(errors, command, masks)])
    np.testing.assert_allclose(out["numba"], out["numpy"], rtol=1e-13, atol=1e-13)


def test_the_fused_arctangent_is_numpys():
    from driftlab.geometry_kernel import atan2

    rng = np.random.default_rng(16)
    points = np.concatenate([rng.normal(0.0, 1.0, (2000, 2)), rng.normal(0.0, 1.0, (200, 2)) * 1e-8,
                             [[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [-0.0, -1.0],
                              [1.0, 1.0], [-1.0, -1.0], [1.0, 0.66], [0.66, 1.0]]])
    ours = np.array([atan2.py_func(y, x) for x, y in points])
    np.testing.assert_allclose(ours, np.arctan2(points[:, 1], points[:, 0]), rtol=4e-16, atol=1e-300)
    from driftlab.learners.heading_kernel import _cos_sin

    turns = np.concatenate([np.linspace(-2 * np.pi, 2 * np.pi, 401), rng.normal(0.0, 1e-3, 200)])
    cos_sin = np.array([_cos_sin.py_func(x) for x in turns])
    np.testing.assert_allclose(cos_sin, np.stack([np.cos(turns), np.sin(turns)], axis=-1), rtol=0, atol=1e-14)


def test_the_fused_single_precision_exponential_is_the_references_bit_for_bit():
    """BOCPD's Cephes expf: the same float32 operations in both forms (down to the sub-normals and
    the clamp below −104), within 1e-7 of e^x where float32 is normal."""
    import numba

    from driftlab import simd
    from driftlab.learners.bocpd_kernel import exp32v
    from driftlab.learners.expf import exp32

    @numba.njit
    def fused(x, out):
        for i in range(0, x.size, simd.LANES):
            simd.store(out, i, exp32v(simd.load(x, i)))

    rng = np.random.default_rng(17)
    x = np.concatenate([[0.0, -0.0, -1e-30, -200.0], np.linspace(-120.0, 0.0, 4001), -rng.chisquare(2, 2003) / 2])
    x = x[: x.size - x.size % simd.LANES].astype(np.float32)
    got = np.empty_like(x)
    fused(x, got)
    np.testing.assert_array_equal(got.view(np.int32), exp32(x.copy()).view(np.int32))
    normal = x > -87.0
    np.testing.assert_allclose(got[normal], np.exp(x[normal].astype(float)), rtol=1e-7)
    assert got[x < -104.0].max() < 1e-44 and got.dtype == np.float32


def test_the_fused_noise_estimate_is_the_reference_bit_for_bit(small_batches_fused):
    from driftlab.kernel import use_kernel
    from driftlab.learners.noise_scale import update_noise_scale

    streams = 19  # a group of sixteen (the fused loop's vectors) and three one by one
    errors = np.random.default_rng(13).standard_t(3, size=(300, 2, streams)) * 2.0
    got = {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            last, dvar, seen = np.zeros((2, streams)), np.zeros((2, streams)), []
            for t, e in enumerate(errors):
                count = np.full(streams, t) if t < 150 else np.arange(streams) * 30 + t  # in step, then out of step
                seen.append(update_noise_scale(e, count, last, dvar, 100).copy())
            got[kernel] = np.array(seen)
    np.testing.assert_array_equal(got["numba"], got["numpy"])



def test_the_noise_estimate_of_errors_taken_as_rows_is_the_same():
    """``update_rows`` (errors ``(N, 2)``, as the BOCPD steps take them) computes what ``update`` does
    on the same errors axis-first, to the bit, for the groups of sixteen up to ``stop``."""
    from driftlab.learners import noise_scale_kernel

    streams, stop = 40, 32
    rng = np.random.default_rng(23)
    state = {form: (np.zeros((2, streams)), np.zeros((2, streams))) for form in ("axes", "rows")}
    for t, e in enumerate(rng.standard_t(3, size=(60, streams, 2))):
        count = np.full(streams, t) if t < 30 else np.arange(streams) + t
        by_axes, by_rows = np.empty((2, streams)), np.full((2, streams), np.nan)
        noise_scale_kernel.update(np.ascontiguousarray(e.T), count, *state["axes"], 20, by_axes)
        noise_scale_kernel.update_rows(e, count, *state["rows"], 20, by_rows, stop)
        np.testing.assert_array_equal(by_rows[:, :stop], by_axes[:, :stop])
        assert np.isnan(by_rows[:, stop:]).all()  # the streams past stop are left to the caller
        for a, b in zip(state["rows"], state["axes"]):
            np.testing.assert_array_equal(a[:, :stop], b[:, :stop])

# -- the adaptive Kalman filter's jumps (GPB1) -------------------------------------------------------


def test_the_kalman_filter_knows_when_the_error_jumped():
    """In the steady state the probability of a jump stays near its prior; a jump of 8 σ on both
    axes is recognised at the sample it happens, and the filter follows it within that sample."""
    rng = np.random.default_rng(14)
    learner = Kalman().reset(REPS)
    for e in rng.normal(0.0, 1.0, (150, REPS, 2)):
        learner.update(e)
    assert np.median(learner.jump_posterior) < 0.01
    after = learner.update(rng.normal(8.0, 1.0, (REPS, 2)))
    assert np.median(learner.jump_posterior) > 0.99
    assert np.median(np.abs(after - 8.0)) < 1.5  # the sample taken nearly whole: within a sample's noise


# -- the heading learner for a drifting reference ----------------------------------------------------


def test_heading_drift_follows_a_drifting_heading_where_the_heading_learner_lags():
    """The heading drifts by 0.05° a sample from 3° (a reference drifting ~1°/min), noise of 2 cm on
    50 cm commands: after 200 samples the drift learner's rate is within 20 % of the drift and its
    prediction of the next heading within 0.3°; the heading learner (forgetting 0.98) lags by
    about the drift times its memory, ~2.5°."""
    rng = np.random.default_rng(17)
    steps = 200
    angle = 3.0 + 0.05 * np.arange(steps + 1)
    command = np.broadcast_to([50.0, 0.0], (steps, REPS, 2))
    observed = np.stack([_turned(command[t], 1.02, angle[t]) for t in range(steps)])
    errors = command - observed + rng.normal(0.0, 2.0, (steps, REPS, 2))
    drift, plain = HeadingDrift().reset(REPS), Heading().reset(REPS)
    drift.update_sequence(errors, command=command)
    plain.update_sequence(errors, command=command)
    rate = np.degrees(np.median(drift.drift_rate_rad))
    assert abs(rate - 0.05) < 0.2 * 0.05
    assert abs(np.median(np.degrees(drift.heading_offset_rad)) - angle[steps]) < 0.3
    assert np.median(np.degrees(plain.heading_offset_rad)) < angle[steps] - 1.5
    assert abs(np.median(drift.speed_gain) - 1.02) < 0.005
    # applied: the predicted gain turns and scales the command, as the heading learner's
    wanted = np.tile([30.0, 40.0], (REPS, 1))
    np.testing.assert_allclose(drift.offset_for(wanted), wanted - _turned_by(drift.gain, wanted), rtol=1e-12)


def _turned_by(gain: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([gain[..., 0] * v[..., 0] - gain[..., 1] * v[..., 1],
                     gain[..., 0] * v[..., 1] + gain[..., 1] * v[..., 0]], axis=-1)


def test_heading_drift_is_the_heading_learner_where_nothing_drifts():
    """A fixed turn and gain, noise-free, no priors: the first sample gives them exactly, and the
    rate stays 0."""
    command = np.random.default_rng(18).normal(0.0, 50.0, (30, 3, 2))
    learner = HeadingDrift(prior_samples=0.0, rate_prior=0.0)
    learner.update_sequence(command - _turned(command, 0.95, 7.0), command=command)
    np.testing.assert_allclose(np.degrees(learner.heading_offset_rad), 7.0, rtol=1e-9)
    np.testing.assert_allclose(learner.speed_gain, 0.95, rtol=1e-9)
    np.testing.assert_allclose(learner.drift_rate_rad, 0.0, atol=1e-12)


def test_a_cusum_alarm_on_a_masked_step_starts_a_new_segment():
    """A masked update hands the step copies of the selected streams (not contiguous in general):
    the alarm must still restart the segment — the NumPy reference once lost it there."""
    from driftlab.kernel import use_kernel

    stream = np.concatenate([np.zeros(30), np.full(10, 8.0)])
    mask = np.array([True, True, False, True, False, True])
    with use_kernel("numpy"):
        alone, masked = Cusum(noise_sd=1.0).reset(1), Cusum(noise_sd=1.0).reset(6)
        for e in stream:
            alone.update([[e, -e]])
            masked.update(np.tile([e, -e], (6, 1)), mask=mask)
    assert alone.changes.tolist() == [[1, 1]] and masked.changes[mask].tolist() == [[1, 1]] * 4
    np.testing.assert_allclose(masked.correction[mask], np.broadcast_to(alone.correction, (4, 2)))
    np.testing.assert_allclose(masked.segment_samples[mask], np.broadcast_to(alone.segment_samples, (4, 2)))


# -- the Kalman filter of AR(1) noise ---------------------------------------------------------------


def _ar1_noise(phi: float, shape: tuple[int, ...], seed: int) -> np.ndarray:
    """``(T,) + batch + (2,)`` stationary AR(1) noise of unit variance and lag-1 correlation ``phi``."""
    rng = np.random.default_rng(seed)
    out = np.empty(shape)
    out[0] = rng.normal(0.0, 1.0, shape[1:])
    for t in range(1, shape[0]):
        out[t] = phi * out[t - 1] + rng.normal(0.0, np.sqrt(1.0 - phi**2), shape[1:])
    return out


def test_kalman_ar1_of_white_noise_is_the_random_walk_kalman_filter():
    """φ = 0: the augmented filter is Kalman(noise_sd=σ, drift_sd=σ √λ), sample for sample."""
    ar1 = KalmanAR1(correlation=0.0, drift_ratio=0.3).update_sequence(STREAM)
    kalman = Kalman(noise_sd=2.0, drift_sd=2.0 * np.sqrt(0.3)).update_sequence(STREAM)
    np.testing.assert_allclose(ar1, kalman, rtol=1e-12, atol=1e-12)


def test_kalman_ar1_of_white_noise_settles_into_iam():
    """The drift ratio 1/90 is IAM's α = 0.1 once the diffuse start has decayed."""
    k, i = KalmanAR1(correlation=0.0, drift_ratio=1 / 90).update_sequence(STREAM), IAM().update_sequence(STREAM)
    assert np.abs(k[-1] - i[-1]).max() < 1e-5 * np.abs(STREAM).max()


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.8])
def test_kalman_ar1_learns_the_noise_correlation(phi):
    learner = KalmanAR1()
    learner.update_sequence(np.array([3.0, -2.0]) + 4.0 * _ar1_noise(phi, (1500, 40, 2), seed=5))
    assert abs(learner.noise_correlation.mean() - phi) < 0.05
    fixed = KalmanAR1(correlation=0.3).reset(2)
    assert (fixed.noise_correlation == 0.3).all()
    with pytest.raises(DriftlabError, match="no state"):
        _ = KalmanAR1().noise_correlation


def test_kalman_ar1_takes_correlated_noise_for_less_evidence_than_the_kalman_filter():
    """On AR(1) noise (φ = 0.8) around a constant bias the Kalman filter's noise estimate (from
    first differences) sees a fifth of the variance, so ordinary runs of noise pass for jumps;
    the AR(1) filter's correction stays closer to the bias, and follows a step of 3 s."""
    noise = 5.0 * _ar1_noise(0.8, (1000, 40, 2), seed=6)
    bias = np.where(np.arange(1000)[:, None, None] < 700, np.array([3.0, -2.0]), np.array([18.0, -2.0]))
    rmse = {}
    for learner in (KalmanAR1(), Kalman()):
        err = learner.update_sequence(bias + noise) - bias
        rmse[learner.name] = np.sqrt(np.mean(np.sum(err[200:700] ** 2, axis=-1)))
        if learner.name == "kalman-ar1":
            assert abs(err[740, :, 0].mean()) < 0.1 * 15.0  # within 10 % of the step 40 samples on
    assert rmse["kalman-ar1"] < 0.85 * rmse["kalman"]


@pytest.mark.parametrize("correlation", [None, 0.8])
def test_kalman_ar1_shrinks_only_the_correction_the_evidence_does_not_support(correlation):
    """The shrinkage leaves the filter alone (its b̂ is the unshrunk correction, bit for bit) and
    scales the correction by b̂² / (b̂² + k Var(b̂)): around no bias it is mostly shrunk away, a bias
    of 8 s and 6 s (AR(1) noise, φ = 0.8, s = 5) is kept nearly whole."""
    noise = 5.0 * _ar1_noise(0.8, (600, 40, 2), seed=7)
    for bias, low, high in (([0.0, 0.0], 0.0, 0.65), ([40.0, -30.0], 0.97, 1.0)):
        plain = KalmanAR1(correlation=correlation, shrink=0.0).update_sequence(bias + noise)
        learner = KalmanAR1(correlation=correlation, shrink=1.0)
        shrunk = learner.update_sequence(bias + noise)
        np.testing.assert_array_equal(np.moveaxis(learner._state["filter"][0], 0, -1), plain[-1])
        size = np.sqrt(np.mean(shrunk[200:] ** 2, axis=(0, 1)) / np.mean(plain[200:] ** 2, axis=(0, 1)))
        assert ((low < size) & (size <= high)).all(), (bias, size)
        assert (np.abs(shrunk) <= np.abs(plain)).all()  # toward 0, never past it


@pytest.mark.parametrize("name", ["bocpd", "bocpd-t"])
def test_a_copied_or_pickled_bocpd_goes_on_as_the_original(name, small_batches_fused):
    """The fused steps keep flat views of the learner's state between steps; a copy's (deep copy,
    pickle: a Dask worker's) are copies of the views, which it must not write to instead of its state."""
    import copy
    import pickle

    from driftlab.kernel import use_kernel

    errors = np.random.default_rng(23).normal(1.0, 1.0, (60, 40, 2))
    with use_kernel("numba"):
        original = make_learner(name).reset(40)
        for e in errors[:30]:
            original.update(e)
        copies = [copy.deepcopy(original), pickle.loads(pickle.dumps(original))]
        for e in errors[30:]:
            expected = original.update(e)
            for learner in copies:
                np.testing.assert_array_equal(learner.update(e), expected)
        for learner in copies:  # its state, too (what a masked step, a save, a reference step reads)
            for key, values in original._extra_state().items():
                np.testing.assert_array_equal(learner._extra_state()[key], values)
    assert np.abs(expected).max() > 0.5
