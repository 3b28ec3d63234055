"""The other commands: noise list, learners, simulate; their bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "driftlab", *args], capture_output=True, text=True)


def test_noise_list_shows_every_preset_labelled():
    proc = run_cli("noise", "list")
    assert proc.returncode == 0
    for name in ("pgw-ideal-50", "yrb-mat-100", "file1", "file2", "file3"):
        assert name in proc.stdout
    assert "Gaussian reconstruction" in proc.stdout


def test_learners_lists_the_registry():
    proc = run_cli("learners")
    assert proc.returncode == 0
    assert [line.split()[0] for line in proc.stdout.splitlines()] == ["default", "atc", "aia", "iam"]


def test_simulate_summarises_and_writes_csv(tmp_path):
    out = tmp_path / "final.csv"
    proc = run_cli("simulate", "--noise", "normal:-5,1", "--learner", "atc", "--reps", "200",
                   "--steps", "30", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    line = next(l for l in proc.stdout.splitlines() if l.strip().startswith("muc"))
    muc = [float(v) for v in line.split("(")[1].rstrip(")").split(",")]
    assert all(abs(m - 5.0) < 4 / (30 * 200) ** 0.5 for m in muc)
    assert out.read_text().splitlines()[0] == "rep,muc_x,muc_y" and len(out.read_text().splitlines()) == 201


def test_simulate_closed_loop_residual_halves(tmp_path):
    proc = run_cli("simulate", "--noise", "normal:10,0.5", "--learner", "iam", "--loop", "closed",
                   "--feed", "residual", "--steps", "200", "--reps", "200")
    line = next(l for l in proc.stdout.splitlines() if l.strip().startswith("muc"))
    assert abs(float(line.split("(")[1].split(",")[0]) + 5.0) < 0.1


def test_simulate_with_recorded_errors_and_a_schedule(tmp_path):
    data = tmp_path / "errors.csv"
    data.write_text("x,y\n1,2\n3,4\n2,3\n")
    proc = run_cli("simulate", "--noise", "normal:0,0", "--noise", str(data), "--change-every", "20",
                   "--steps", "60", "--learner", "atc", "--periodic", "--training-size", "10")
    assert proc.returncode == 0, proc.stderr
    assert "mu = (2.000, 3.000)" in proc.stdout


@pytest.mark.parametrize("args, message", [
    (["simulate", "--noise", "normal:0,-1"], "sigma must be >= 0"),
    (["simulate", "--noise", "nosuch"], "unknown noise preset 'nosuch'"),
    (["simulate", "--noise", "normal:0,1", "--learner", "magic"], "unknown learner 'magic'"),
    (["simulate", "--noise", "normal:0,1", "--reps", "0"], "n_reps must be an integer >= 1"),
    (["simulate", "--noise", "normal:0,1", "--learner", "aia", "--alpha", "3"], "alpha must be"),
    (["simulate", "--noise", "normal:0,1", "--training-size", "0"], "training_size must be"),
    (["simulate", "--noise", "missing.csv"], "missing.csv: cannot read"),
    (["simulate"], "Missing option '--noise'"),
])
def test_bad_input_is_one_line_and_status_2(args, message):
    proc = run_cli(*args)
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stderr.count("\n") == 1


def test_malformed_csv_names_the_line(tmp_path):
    data = tmp_path / "bad.csv"
    data.write_text("x,y\n1,2\n3,oops\n")
    out = tmp_path / "out.csv"
    proc = run_cli("simulate", "--noise", str(data), "--out", str(out))
    assert proc.returncode == 2 and "line 3: y = 'oops' is not a number" in proc.stderr
    assert not out.exists()
