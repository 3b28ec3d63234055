"""``driftlab reproduce arena`` on short simulated runs: files, columns, determinism, bad input."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest

from driftlab.experiments.arena import ARENA_COLUMNS, MOTION_COLUMNS, PASS_COLUMNS, grid_runs, pairs
from driftlab.reproduce import reproduce_arena

MINUTES = 3.0


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("arena") / "res"
    reproduce_arena(out, seed=5, max_minutes=MINUTES)
    return out


def read(path):
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_grid_shapes():
    assert len(pairs("thesis")) == 24 and len(grid_runs("thesis", ablation=False)) == 96
    assert len(grid_runs("thesis")) == 96 + 72
    assert len(pairs("full")) == 8 * 7


def test_files_and_columns(results):
    for name, columns in (("arena", ARENA_COLUMNS), ("passes", PASS_COLUMNS), ("motion_analysis", MOTION_COLUMNS)):
        assert (results / f"{name}.csv").read_text().splitlines()[0] == ",".join(columns)
    arena = read(results / "arena.csv")
    assert len(arena) == 168
    passes = read(results / "passes.csv")
    counted = sum(int(r["samples"]) for r in arena)
    assert counted == len(passes) > 168  # every run produced passes in three minutes
    for r in arena:
        if int(r["samples"]) > 1:
            assert float(r["mae"]) >= 0 and float(r["mu_d"]) > 0
    motion = read(results / "motion_analysis.csv")
    assert len(motion) == 9 and all(int(r["n"]) == 30 for r in motion)
    report = (results / "report.md").read_text()
    assert "Table 6.10" in report and "of 24" in report
    for png in (results / "figures").iterdir():
        assert f"(figures/{png.name})" in report


def test_passes_match_the_metrics(results):
    arena = read(results / "arena.csv")
    passes = read(results / "passes.csv")
    keys = PASS_COLUMNS[:7]
    for r in arena[:12]:
        d = np.array([float(p["d_px"]) for p in passes if all(p[k] == r[k] for k in keys)])
        assert len(d) == int(r["samples"])
        if len(d) > 1:
            assert float(r["mu_d"]) == pytest.approx(d.mean(), rel=1e-5)
            assert float(r["sigma_d"]) == pytest.approx(d.std(ddof=1), rel=1e-3, abs=1e-3)
            mae = max(np.mean(np.abs(d - 400)) - 2 * float(r["r"]), 0)
            assert float(r["mae"]) == pytest.approx(mae, abs=1e-3)  # CSV values carry 6 digits


def test_same_seed_same_csv(tmp_path, results):
    again = tmp_path / "again"
    reproduce_arena(again, seed=5, max_minutes=MINUTES, figures=False)
    for name in ("arena", "passes", "motion_analysis"):
        assert (again / f"{name}.csv").read_bytes() == (results / f"{name}.csv").read_bytes()


@pytest.mark.parametrize("args, message", [
    (["--grid", "huge"], "'huge' is not one of thesis, full"),
    (["--seed", "-2"], "'--seed': -2 is not in the range x>=0"),
    (["--max-minutes", "0"], "'--max-minutes': 0.0 is not in the range x>0"),
])
def test_bad_input(tmp_path, args, message):
    proc = subprocess.run([sys.executable, "-m", "driftlab", "reproduce", "arena", "--out", str(tmp_path / "o"), *args],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_a_pair_is_won_by_the_lowest_mae_then_sigma_among_runs_with_enough_passes():
    from driftlab.experiments.winners import MIN_PASSES, pair_winner

    def run(mae, sigma=5.0, samples=MIN_PASSES):
        return {"mae": mae, "sigma_d": sigma, "samples": samples}

    assert pair_winner({"default": run(3.0), "atc": run(2.0), "iam": run(2.5)}) == "atc"
    assert pair_winner({"default": run(2.02), "atc": run(1.98, 4.0)}) == "atc"  # MAE ties at 0.1 px: σ_d decides
    assert pair_winner({"default": run(2.0), "atc": run(2.0)}) == "default"  # a full tie: Default stays
    assert pair_winner({"default": run(3.0), "atc": run(0.0, samples=MIN_PASSES - 1), "iam": run(2.0)}) == "iam"
    assert pair_winner({"default": run(3.0, samples=MIN_PASSES - 1), "atc": run(0.0)}) is None  # undecided
    assert pair_winner({"default": run(3.0), "atc": run(0.0, float("nan"))}) is None
