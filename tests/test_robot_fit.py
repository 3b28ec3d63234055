"""The straight-drive protocol and the fit (driftlab.robot.straight_drive, driftlab.robot.fit; thesis §4.1)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import norm

from driftlab.errors import DriftlabError
from driftlab.robot import (
    FITTED_FLOORS,
    FLEET,
    SURFACES,
    TABLE_4_3,
    Moments,
    RobotParams,
    Surface,
    expected_moments,
    fit_robot,
    fit_robot_from_errors,
    protocol_outliers,
    straight_drive,
    straight_drive_experiments,
    summarize,
    table_4_3,
)
from driftlab.robot.fit import RUNS_IN_OBJECTIVE
from driftlab.robot.fleet import FIT_SEED
from driftlab.robot.model import speed_to_cm_s
from driftlab.robot.straight_drive import DRIVE_DURATION_S, RUN_INTERVAL_S, RUNS

# Repetitions of a 30-run experiment in the objective: its Monte Carlo error is 1/√E sampling
# standard deviations per moment, and √(2/E) between two independent seeds.
REPETITIONS = math.ceil(RUNS_IN_OBJECTIVE / RUNS)


def family_z(moments: int, level: float = 0.05) -> float:
    """Two-sided Bonferroni bound: all of ``moments`` independent z-scores lie within it with prob ≥ 1 − level."""
    return float(norm.ppf(1 - level / (2 * moments)))


# -- the protocol ---------------------------------------------------------------------------------


def test_summarize_gives_mean_sample_std_and_median() -> None:
    errors = np.array([[0.0, 0.0], [1.0, -2.0], [2.0, 4.0], [5.0, 1.0]])
    m = summarize(errors)
    np.testing.assert_allclose(m.mean_cm, [2.0, 0.75])
    np.testing.assert_allclose(m.std_cm, errors.std(axis=0, ddof=1))
    np.testing.assert_allclose(m.median_cm, [1.5, 0.5])
    assert m.n == 4
    with pytest.raises(DriftlabError, match=r"shape \(n, 2\)"):
        summarize(np.zeros((3, 3)))


def test_the_first_run_is_the_reference() -> None:
    errors = straight_drive(FLEET["YRB"], SURFACES["pvc"], 50, np.random.default_rng(0))
    assert errors.shape == (RUNS, 2)
    np.testing.assert_allclose(errors[0], 0.0, atol=1e-12)
    assert np.all(errors[1:].std(axis=0) > 0)


def test_invalid_settings_are_rejected() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(DriftlabError, match=r"distance_cm must be one of \[50, 100\]"):
        straight_drive(RobotParams(), Surface(), 70, rng)
    with pytest.raises(DriftlabError, match="runs"):
        straight_drive(RobotParams(), Surface(), 50, rng, runs=1)
    with pytest.raises(DriftlabError, match="Table 4.3 has no robot"):
        table_4_3("GPR")


def test_a_noise_free_robot_has_zero_error() -> None:
    errors = straight_drive(RobotParams(), Surface(), 100, np.random.default_rng(0), runs=5)
    np.testing.assert_allclose(errors, 0.0, atol=1e-9)


def test_rcs_drift_between_runs_rotates_the_runs_about_the_start() -> None:
    # Without noise every run is the first one rotated by the drift before it, δ_k =
    # radians(rate·k·interval/60): in the first run's frame p_k = L(cos δ_k, sin δ_k), so
    # e_k = (L(1 − cos δ_k), −L sin δ_k).  A counter-clockwise drift (rate < 0) gives e_y > 0.
    rate = -6.0
    errors = straight_drive(RobotParams(rcs_drift_deg_min=rate), Surface(), 50, np.random.default_rng(0), runs=10)
    delta = np.radians(rate * np.arange(10) * RUN_INTERVAL_S / 60.0)
    length = -errors[1:, 1] / np.sin(delta[1:])
    np.testing.assert_allclose(length, length[0], rtol=1e-9)
    assert length[0] == pytest.approx(speed_to_cm_s(32) * DRIVE_DURATION_S[50], rel=1e-3)
    np.testing.assert_allclose(errors[:, 0], length[0] * (1 - np.cos(delta)), atol=1e-9)
    assert np.all(errors[1:, 1] > 0)


def test_a_sagging_battery_makes_the_later_runs_fall_short_of_the_first() -> None:
    # The battery drains through the session (straight_drive.session_charge) and the speed falls
    # with it (battery_speed_sag): run k covers L·(1 − sag·(1 − c_k)) against the first run's L,
    # so e_x,k = L·sag·(1 − c_k) > 0, growing with distance; without sag the runs are identical.
    from driftlab.robot.straight_drive import session_charge

    params = RobotParams(battery_speed_sag=0.3, max_accel_cm_s2=1000.0)
    for distance in (50, 100):
        errors = straight_drive(params, Surface(), distance, np.random.default_rng(0))
        charge = session_charge(params, distance)
        length = speed_to_cm_s(32) * DRIVE_DURATION_S[distance]
        np.testing.assert_allclose(errors[:, 0], length * 0.3 * (1 - charge), rtol=0.02, atol=1e-6)
        np.testing.assert_allclose(errors[:, 1], 0.0, atol=1e-9)
    still = straight_drive(replace(params, battery_speed_sag=0.0), Surface(), 50, np.random.default_rng(0))
    np.testing.assert_allclose(still, 0.0, atol=1e-9)


def test_published_moments_scatter_as_the_protocol_predicts() -> None:
    # For exchangeable runs of std σ, the mean error p_1 − p̄ has std σ√(1 − 1/n) and the
    # sample std of normal errors has std σ/√(2(n − 1)) (Moments.standard_errors).  Check both
    # over E repetitions; the std of E draws has relative standard error 1/√(2(E − 1)).
    experiments = 400
    floor = Surface(slip_sd=0.03, start_kick_deg=5.0)  # both effects small: normal errors
    errors = straight_drive_experiments(RobotParams(), floor, 50, np.random.default_rng(2), experiments=experiments)
    means, stds = errors.mean(axis=1), errors.std(axis=1, ddof=1)
    sigma = np.sqrt((stds**2).mean(axis=0))
    se_mean, se_std = Moments(np.zeros(2), sigma, RUNS).standard_errors()
    tolerance = 4 / math.sqrt(2 * (experiments - 1))
    np.testing.assert_allclose(means.std(axis=0, ddof=1), se_mean, rtol=tolerance)
    np.testing.assert_allclose(stds.std(axis=0, ddof=1), se_std, rtol=tolerance)


def test_table_4_3_has_the_nine_rows_of_the_thesis() -> None:
    assert len(TABLE_4_3) == 9
    assert set(table_4_3("PGW")) == {("ideal", 50), ("pvc", 50), ("pvc", 100), ("mat", 50), ("mat", 100)}
    assert set(table_4_3("yrb")) == {("pvc", 50), ("pvc", 100), ("mat", 50), ("mat", 100)}
    row = table_4_3("YRB")["pvc", 100]
    np.testing.assert_array_equal(row.mean_cm, [-2.03, -2.88])
    np.testing.assert_array_equal(row.std_cm, [3.14, 9.14])


def test_protocol_outliers_of_table_4_3() -> None:
    # Means beyond 2 sampling SDs of 0, and YRB's PVC scatter, which falls from 50 to 100 cm.
    outliers = {robot: set(protocol_outliers(table_4_3(robot))) for robot in ("PGW", "YRB")}
    assert outliers["PGW"] == {(("pvc", 50), "mean", 1), (("pvc", 100), "mean", 0)}
    assert outliers["YRB"] == {
        (("pvc", 50), "mean", 1),
        (("mat", 50), "mean", 1),
        (("pvc", 50), "std", 0),
        (("pvc", 100), "std", 0),
        (("pvc", 50), "std", 1),
        (("pvc", 100), "std", 1),
    }


# -- the stored fits of PGW and YRB ---------------------------------------------------------------


def z_scores(target: Moments, simulated: tuple[np.ndarray, np.ndarray]) -> dict[str, np.ndarray]:
    se_mean, se_std = target.standard_errors()
    return {"mean": (simulated[0] - target.mean_cm) / se_mean, "std": (simulated[1] - target.std_cm) / se_std}


#: What the shipped fleet achieves on Table 4.3 in expectation (issue 10's bar: 16 of 18 means
#: inside the simulated 95 % interval, every σ within ±30 %); see the README and the arena report.
EXPECTED_INSIDE, EXPECTED_SIGMA_OK = 16, 16  # seeds 0–4 give 16 and 16 each (200 repetitions)


def test_the_fleet_reproduces_table_4_3_in_expectation() -> None:
    """Over 200 repetitions of the whole 30-run experiment (decision 6: a published mean is one
    draw), each published mean is compared with the central 95 % of the simulated means and each
    published σ with the expected σ."""
    from driftlab.experiments.arena import motion_intervals

    intervals = motion_intervals(0)
    inside = close = 0
    for key, iv in intervals.items():
        target = TABLE_4_3[key]
        inside += int(((target.mean_cm >= iv.low) & (target.mean_cm <= iv.high)).sum())
        close += int((np.abs(iv.sigma / target.std_cm - 1) <= 0.3).sum())
    assert inside >= EXPECTED_INSIDE and close >= EXPECTED_SIGMA_OK, (inside, close)
    # The published means' side (x > 0, y > 0): the simulated intervals are centred above 0 more
    # often than not, mostly on x, where the battery's sag makes the later runs fall short of the
    # first (the lateral sign is not reproduced: docs/decisions.md, decision 22).
    positive = [np.mean(iv.low + iv.high > 0) for iv in intervals.values()]
    assert np.mean(positive) > 0.5


def test_the_expectation_objective_fits_a_known_robot() -> None:
    """fit_robot(objective="expectation") on targets the true model produces in expectation: the
    fitted moments are inside the bands (|r| ≤ 1 for every moment)."""
    from driftlab.robot.fit import EXPECTATION_SIGMA, expected_moment_spread

    truth = replace(TRUTH, rcs_drift_sd_deg_min=0.5)
    settings = {("mat", 50): RUNS, ("mat", 100): RUNS}
    simulated = expected_moment_spread(truth, {"mat": TRUE_MAT}, settings, seed=7, runs_in_objective=600)
    targets = {s: Moments(mean, std, RUNS) for s, (mean, std, _) in simulated.items()}
    fit = fit_robot(targets, replace(truth, rcs_drift_deg_min=0.0), objective="expectation", runs_in_objective=600)
    again = expected_moment_spread(fit.params, fit.surfaces, settings, seed=0, runs_in_objective=600)
    for s, target in targets.items():
        mean, std, spread = again[s]
        assert np.all(np.abs(mean - target.mean_cm) <= 1.96 * spread)
        assert np.all(np.abs(std / target.std_cm - 1) <= EXPECTATION_SIGMA)
    with pytest.raises(DriftlabError, match="objective 'best'"):
        fit_robot(targets, objective="best")


def test_stored_fit_does_not_depend_on_its_seed() -> None:
    # Expected moments under two independent seeds agree within 4 Monte Carlo standard errors,
    # √(var/E) per seed, with var the spread of one experiment's moment.
    robot = "PGW"
    for floor, distance in table_4_3(robot):
        averages, variances = [], []
        for seed in (FIT_SEED, FIT_SEED + 1):
            errors = straight_drive_experiments(
                FLEET[robot], FITTED_FLOORS[robot][floor], distance, np.random.default_rng(seed),
                experiments=REPETITIONS,
            )
            per_experiment = np.concatenate((errors.mean(axis=1), errors.std(axis=1, ddof=1)), axis=1)
            averages.append(per_experiment.mean(axis=0))
            variances.append(per_experiment.var(axis=0, ddof=1) / REPETITIONS)
        assert np.all(np.abs(averages[0] - averages[1]) <= 4 * np.sqrt(variances[0] + variances[1])), (floor, distance)


# -- fitting a robot of known parameters ----------------------------------------------------------

TRUTH = RobotParams(rcs_drift_deg_min=-1.0, rcs_random_walk_deg_sqrt_min=0.2, position_noise_cm_sqrt_m=0.5)
TRUE_MAT = replace(SURFACES["mat"], start_kick_deg=15.0, grip_delay_s=0.05, slip_sd=0.02)


def test_fit_recovers_known_parameters() -> None:
    # Targets: the true model's expected moments under another seed.  Target and objective each
    # carry a Monte Carlo error of 1/√E sampling SDs per moment, √(2/E) together: the fitted
    # moments must be within 4 of those, and each parameter within 4·√(2/E) of its standard
    # error for one sampling SD per moment, √diag((JᵀJ)⁻¹) (this one floor at two distances is
    # well posed).
    settings = {("mat", 50): RUNS, ("mat", 100): RUNS}
    simulated = expected_moments(TRUTH, {"mat": TRUE_MAT}, settings, seed=7)
    targets = {s: Moments(mean, std, RUNS) for s, (mean, std) in simulated.items()}
    fit = fit_robot(targets, replace(TRUTH, rcs_drift_deg_min=0.0))
    noise = math.sqrt(2 / REPETITIONS)
    for row in fit.rows:
        assert np.all(np.abs(np.concatenate((row.z_mean, row.z_std))) <= 4 * noise)
    fitted = {"rcs_drift_deg_min": fit.params.rcs_drift_deg_min}
    fitted |= {f"mat.{f}": getattr(fit.surfaces["mat"], f) for f in ("start_kick_deg", "grip_delay_s", "slip_sd")}
    true = {"rcs_drift_deg_min": TRUTH.rcs_drift_deg_min}
    true |= {f"mat.{f}": getattr(TRUE_MAT, f) for f in ("start_kick_deg", "grip_delay_s", "slip_sd")}
    standard_errors = dict(zip(fit.parameter_names, np.sqrt(np.diag(np.linalg.inv(fit.jacobian.T @ fit.jacobian)))))
    for name, value in fitted.items():
        assert abs(value - true[name]) <= 4 * noise * standard_errors[name], name


def test_fit_from_recorded_errors() -> None:
    # One recorded experiment per setting of a robot the model describes exactly: its moments are
    # one draw, so the fitted model must put all of them within the Bonferroni bound.
    rng = np.random.default_rng(21)
    recorded = {("mat", d): straight_drive(TRUTH, TRUE_MAT, d, rng) for d in (50, 100)}
    fit = fit_robot_from_errors(recorded, replace(TRUTH, rcs_drift_deg_min=0.0), runs_in_objective=600)
    bound = family_z(4 * len(recorded))
    for row in fit.rows:
        summary = summarize(recorded[row.floor, row.distance_cm])
        np.testing.assert_array_equal(row.target.mean_cm, summary.mean_cm)
        np.testing.assert_array_equal(row.target.std_cm, summary.std_cm)
        assert np.all(np.abs(np.concatenate((row.z_mean, row.z_std))) <= bound)


def test_fit_rejects_bad_targets() -> None:
    target = table_4_3("PGW")["mat", 50]
    with pytest.raises(DriftlabError, match="targets is empty"):
        fit_robot({})
    with pytest.raises(DriftlabError, match="distance_cm"):
        fit_robot({("mat", 70): target})
    with pytest.raises(DriftlabError, match="unknown floor 'sand'"):
        fit_robot({("sand", 50): target})
