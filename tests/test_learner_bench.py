"""The learner benchmark (``driftlab bench learners``): its scenarios, metrics, determinism,
output and bad input.  Statistical checks use standard errors over seeds."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from click.testing import CliRunner

from driftlab.cli import cli
from driftlab.errors import DriftlabError
from driftlab.experiments.learner_bench import (
    N_STEPS,
    SCENARIOS,
    draw_scenarios,
    learner_offsets,
    paired_difference,
    recovery_samples,
    run_learner_bench,
)
from driftlab.learners import make_learner
from driftlab.reproduce import bench_learners


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_each_scenario_draws_noise_around_its_systematic_error(name):
    """Over seeds and steps, ε − m averages to 0 within 4 standard errors (heavy tails: the jumps
    point in uniformly random directions, so they average to 0 too)."""
    draw = draw_scenarios([name], 50)[name]
    assert draw.disturbance.shape == draw.systematic.shape == draw.command.shape == (N_STEPS, 50, 2)
    noise = (draw.disturbance - draw.systematic).reshape(-1, 2)
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * noise.std(axis=0) / np.sqrt(len(noise)))


def test_every_scenario_and_seed_has_its_own_stream():
    a = draw_scenarios(["constant", "ramp"], 3, seed=0)
    b = draw_scenarios(["ramp"], 3, seed=0)
    np.testing.assert_array_equal(a["ramp"].disturbance, b["ramp"].disturbance)  # the others do not shift it
    assert not np.allclose(a["ramp"].disturbance[:, 0], a["ramp"].disturbance[:, 1])
    assert not np.allclose(draw_scenarios(["ramp"], 3, seed=1)["ramp"].disturbance, b["ramp"].disturbance)


def test_the_step_scenario_is_the_changing_environment_of_section_5_2_4():
    from driftlab.experiments.simulation import environment_schedule

    draw = draw_scenarios(["step"], 2)["step"]
    for k, model in enumerate(environment_schedule().models):
        np.testing.assert_allclose(draw.systematic[50 * k: 50 * (k + 1), 0], np.broadcast_to(model.mean_cm, (50, 2)))
    assert SCENARIOS["step"].changes == (50, 100, 150)


def test_iam_settles_where_theory_says():
    """IAM's stationary error on a constant bias: ‖·‖² has mean (σx² + σy²) α/(2 − α)."""
    bench = run_learner_bench(seeds=40, learners=["iam"], scenarios=["constant"])
    steady = bench.values[("constant", "open", "iam", "steady")]
    expected = np.sqrt((7.0**2 + 2.5**2) * 0.1 / 1.9)
    se = steady.std(ddof=1) / np.sqrt(len(steady))
    assert abs(steady.mean() - expected) < 4 * se + 0.05 * expected  # + the finite-window bias of a √mean


def test_recovery_counts_the_samples_until_the_bias_is_within_ten_percent():
    bias = np.array([[10.0, 0.0], [5.0, 0.0], [0.9, 0.0], [0.5, 0.0], [0.2, 0.0], [0.1, 0.0], [0.0, 0.0],
                     [0.0, 0.0]])[:, None]  # (L, 1, 2), a change of size 10
    assert recovery_samples(bias, 10.0).tolist() == [3.0]
    flicker = bias.copy()
    flicker[4] = 2.0  # leaves 10 % within the 5 samples it must hold
    assert recovery_samples(flicker, 10.0).tolist() == [6.0]
    assert recovery_samples(np.full((8, 1, 2), 3.0), 10.0).tolist() == [8.0]  # never: the segment's length


def test_a_transform_learner_is_judged_by_its_offset_for_each_command():
    draw = draw_scenarios(["two-way"], 4)["two-way"]
    after, before = learner_offsets(make_learner("heading"), -draw.disturbance, draw.command)
    np.testing.assert_array_equal(before[0], 0.0)  # nothing learnt before the first step
    # on the way back the learnt offset turns with the command
    assert np.all(np.sign(after[20, :, 1]) == -np.sign(after[12, :, 1]))
    assert np.abs(after[-1] + draw.systematic[-1]).max() < 1.0


def test_the_benchmark_ranks_and_judges_with_paired_intervals():
    bench = run_learner_bench(seeds=12, learners=["aia", "iam", "kalman", "bocpd"], scenarios=["constant", "step"])
    assert {r[0] for r in bench.leaderboard.rows} == {"constant", "step"}
    metrics = {(r[0], r[3]) for r in bench.leaderboard.rows}
    assert ("step", "recovery") in metrics and ("constant", "recovery") not in metrics
    for row in bench.leaderboard.rows:
        mean, low, high = row[4:]
        assert low <= mean <= high or row[3] == "recovery"
    verdict = {(r[0], r[1]): r for r in bench.verdicts.rows}
    assert set(verdict) == {(s, loop) for s in ("constant", "step") for loop in ("open", "closed")}
    constant = dict(zip(bench.verdicts.columns, verdict[("constant", "open")]))
    assert constant["best_thesis"] == "iam" and constant["best_new"] in ("kalman", "bocpd")
    assert constant["reduction_low"] <= constant["reduction"] <= constant["reduction_high"]


def test_bad_names_are_one_line_errors():
    with pytest.raises(DriftlabError, match="unknown learner 'nope'"):
        run_learner_bench(seeds=2, learners=["nope"])
    with pytest.raises(DriftlabError, match="unknown scenario 'flat'; expected one of constant, step"):
        run_learner_bench(seeds=2, scenarios=["flat"])
    with pytest.raises(DriftlabError, match="seeds must be an integer >= 2"):
        run_learner_bench(seeds=1)


def test_same_seeds_write_the_same_csv(tmp_path):
    kwargs = dict(seeds=5, learners=["iam", "cusum", "heading"], scenarios=["two-way", "heavy-tails"], figures=False)
    bench_learners(tmp_path / "a", **kwargs)
    bench_learners(tmp_path / "b", **kwargs)
    for name in ("leaderboard.csv", "verdicts.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    with open(tmp_path / "a" / "leaderboard.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["scenario", "loop", "learner", "metric", "mean", "ci_low", "ci_high"]
    assert "## two-way" in (tmp_path / "a" / "report.md").read_text()


def test_seeds_are_a_count_a_range_or_a_list(tmp_path):
    common = ["bench", "learners", "--learners", "iam", "--scenarios", "constant", "--no-figures", "--quiet"]
    for name, seeds in (("count", "4"), ("range", "0:4"), ("list", "0,3,7")):
        assert run(*common, "--seeds", seeds, "--out", tmp_path / name).exit_code == 0
    count, range_ = ((tmp_path / name / "leaderboard.csv").read_bytes() for name in ("count", "range"))
    assert count == range_
    assert "--seeds 4 --seed 0" in (tmp_path / "range" / "report.md").read_text()
    assert "--seeds 0,3,7 --seed 0" in (tmp_path / "list" / "report.md").read_text()
    some, all_ = (run_learner_bench(seeds=s, learners=["iam"], scenarios=["constant"]) for s in ((7, 0, 3), 8))
    assert some.seeds == 3 and some.seed_list == (0, 3, 7)
    for key, values in some.values.items():
        np.testing.assert_allclose(values, all_.values[key][[0, 3, 7]], rtol=1e-12)


def test_cli_writes_the_report_and_figures(tmp_path):
    result = run("bench", "learners", "--seeds", 3, "--learners", "IAM,kalman", "--scenarios", "step",
                 "--out", tmp_path / "out", "--quiet")
    assert result.exit_code == 0, result.output
    out = tmp_path / "out"
    assert {p.name for p in out.iterdir()} == {"leaderboard.csv", "verdicts.csv", "report.md", "figures"}
    assert {p.name for p in (out / "figures").iterdir()} == {"error_traces.png", "pareto.png"}
    report = (out / "report.md").read_text()
    assert "| step | open | kalman |" in report and "--learners iam,kalman" in report


@pytest.mark.parametrize(("args", "message"), [
    (["--seeds", 0], "Invalid value for '--seeds': seeds must be an integer >= 2, got 0"),
    (["--seeds", "5:2"], "'5:2' is an empty range"),
    (["--seeds", "3:4"], "1 seed(s) given: expected at least 2"),
    (["--seeds", "many"], "Invalid value for '--seeds'"),
    (["--learners", "iam,xyz"], "unknown learner 'xyz'"),
    (["--learners", "iam,,aia"], "is not a comma-separated list of learner names"),
    (["--scenarios", "ramp,ramp"], "names a scenario twice"),
    (["--scenarios", "slope"], "unknown scenario 'slope'"),
])
def test_cli_bad_input_is_one_line_and_status_2(tmp_path, args, message):
    result = run("bench", "learners", *args, "--out", tmp_path / "out")
    assert result.exit_code == 2, result.output
    assert message in result.stderr and result.stderr.count("\n") == 1, result.stderr
    assert not (tmp_path / "out").exists()


def test_common_numbers_give_runs_that_differ_only_in_the_learner_the_same_draws():
    """With common random numbers two learners' runs start from the same calibration (drawn before either
    learns) and differ only once a correction is applied; without, each run has its own draws."""
    from driftlab.experiments.arena import ArenaSetting
    from driftlab.experiments.arena_sim import simulate_arena

    setting = ArenaSetting("carpet", True, 50.0, 50.0)
    runs = [setting.run("GPR", "default"), setting.run("GPR", "iam")]
    paired = simulate_arena(runs, 0, max_minutes=0.3, common_numbers=True, heat_map=False)
    apart = simulate_arena(runs, 0, max_minutes=0.3, heat_map=False)
    assert paired.calibrations[0] == paired.calibrations[1]
    assert apart.calibrations[0] != apart.calibrations[1]
    assert apart.calibrations[0] != paired.calibrations[0]  # the learner-free key is a stream of its own
    assert not np.array_equal(paired.passes[0]["d_px"], paired.passes[1]["d_px"])  # the learners then differ


def test_a_floor_schedule_moves_the_robots_and_tells_a_memory_learner():
    """Carpet, then PVC from 0.2 min: the robot's floor changes and FloorMemory gets a PVC model."""
    from driftlab.experiments.arena import ArenaSetting
    from driftlab.experiments.arena_sim import simulate_arena

    setting = ArenaSetting("carpet", False, 50.0, 50.0)
    runs = [setting.run("GPR", "memory"), setting.run("GPR", "iam")]
    seen = {}
    from driftlab.learners import memory as memory_module

    original = memory_module.FloorMemory.set_floor

    def spy(self, label, mask=None):
        seen.setdefault("labels", []).append(list(np.broadcast_to(np.asarray(label, dtype=object), self.batch_shape)))
        return original(self, label, mask)

    memory_module.FloorMemory.set_floor = spy
    try:
        simulate_arena(runs, 0, max_minutes=0.4, floor_schedule=[(0.2, ["pvc", None])])
    finally:
        memory_module.FloorMemory.set_floor = original
    assert seen["labels"] == [["carpet"], ["pvc"]]


def test_sphero_model_set_surfaces_changes_only_the_masked_robots():
    from driftlab.robot.model import SpheroModel
    from driftlab.robot.params import RobotParams, Surface

    model = SpheroModel([RobotParams()] * 2, Surface("a", 1.0), np.random.default_rng(0))
    model.set_surfaces(Surface("b", 0.5, heading_noise_deg_sqrt_s=2.0), np.array([False, True]))
    assert model._floor["heading_noise_deg_sqrt_s"].tolist() == [0.0, 2.0] and model._wobbly


def test_the_arena_bench_writes_its_tables_and_states_the_paired_difference(tmp_path):
    """A short arena bench (2 seeds, 3 simulated minutes): its tables, and the report's verdict from
    the difference paired by seed, which is the difference of the two learners' own counts."""
    from driftlab.experiments.learner_bench import run_arena_bench

    out = tmp_path / "bench"
    result = run("bench", "learners", "--seeds", "3", "--learners", "iam,kalman-ar1", "--scenarios", "constant",
                 "--arena", "--arena-seeds", "2", "--max-minutes", "3", "--no-figures", "-q", "--out", str(out))
    assert result.exit_code == 0, result.output
    with open(out / "arena_pairs.csv") as fh:
        pairs = {(r["scenario"], r["learner"]): r for r in csv.DictReader(fh)}
    assert set(pairs) == {("arena-grid", "iam"), ("arena-grid", "kalman-ar1"), ("arena-floors", "iam"),
                          ("arena-floors", "kalman-ar1"), ("arena-floors", "memory")}
    assert pairs[("arena-grid", "iam")]["pairs"] == "24"
    report = (out / "report.md").read_text()
    assert report.count("Paired by seed") == 2
    arena = run_arena_bench(seeds=2, learners=["iam", "kalman-ar1"], floor_change=False, max_minutes=3.0)
    assert arena.improved[("arena-grid", "iam")].mean() == float(pairs[("arena-grid", "iam")]["improved"])
    diff, low, high = paired_difference(arena, "arena-grid", "kalman-ar1", "iam")
    assert diff == pytest.approx(arena.improved[("arena-grid", "kalman-ar1")].mean()
                                 - arena.improved[("arena-grid", "iam")].mean())
    assert low <= diff <= high and f"the difference is {diff:+.2f} pairs [{low:+.2f}, {high:+.2f}]" in report
    assert paired_difference(arena, "arena-grid", "iam", "iam") == (0.0, 0.0, 0.0)
