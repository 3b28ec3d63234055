"""``driftlab fit-sim``: fleet files, the targets, recovery of known parameters, bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from driftlab.arena.passes import PASS_COLUMNS
from driftlab.errors import DriftlabError
from driftlab.experiments.arena import SETTINGS
from driftlab.experiments.arena_sim import simulate_arena
from driftlab.experiments.fit_sim import (
    FitParameter,
    cells_from_run_dirs,
    fit_sim,
    load_cells_csv,
    thesis_cells_path,
)
from driftlab.robot.fleet import DEFAULT_FLEET, Fleet


def driftlab(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "driftlab", *args], capture_output=True, text=True, cwd=cwd)


def test_the_shipped_targets_are_tables_6_3_6_4_and_6_7():
    cells = load_cells_csv(thesis_cells_path())
    assert len(cells) == 28
    assert {c.table for c in cells} == {"6.3", "6.4", "6.7"}
    gpr = next(c for c in cells if (c.table, c.robot, c.learner) == ("6.7", "GPR", "default"))
    assert (gpr.mu_d, gpr.sigma_d, gpr.mae, gpr.samples, gpr.periodic, gpr.u, gpr.r) == (404, 18, 0, 107, True, 20, 50)


def test_a_fleet_file_round_trips_and_drives_the_simulation(tmp_path):
    fleet = DEFAULT_FLEET.with_robots(GPR=replace(DEFAULT_FLEET.robot("GPR"), battery_runtime_min=1.0))
    path = tmp_path / "fleet.json"
    fleet.save(path)
    loaded = Fleet.load(path)
    assert loaded == fleet and json.loads(path.read_text())["robots"]["GPR"]["battery_runtime_min"] == 1.0
    run = SETTINGS[4].run("GPR", "default")
    short = simulate_arena([run], max_minutes=3.0, fleet=loaded)
    normal = simulate_arena([run], max_minutes=3.0)
    assert short.duration_s[0] < 90.0 < normal.duration_s[0]  # a 1-minute battery at idle draw 0.9


@pytest.mark.parametrize("content, message", [
    ("{", "not JSON"),
    ('{"format": "other"}', "not a fleet file"),
    ('{"format": "driftlab-fleet", "version": 1, "robots": {}}', "no robots"),
    ('{"format": "driftlab-fleet", "version": 1, "robots": {"GPR": {"wheel_mismatch": 5}}}', "wheel_mismatch"),
    ('{"format": "driftlab-fleet", "version": 1, "robots": {"GPR": {"wings": 2}}}', "unknown parameter 'wings'"),
])
def test_bad_fleet_files_are_one_line_errors(tmp_path, content, message):
    path = tmp_path / "fleet.json"
    path.write_text(content)
    with pytest.raises(DriftlabError, match=message):
        Fleet.load(path)
    proc = driftlab("reproduce", "arena", "--fleet", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()


def write_run_dir(folder, runs, result):
    folder.mkdir()
    with (folder / "passes.csv").open("w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(PASS_COLUMNS)
        for run, p in zip(runs, result.passes):
            for k in np.flatnonzero(~p["impossible"]):
                out.writerow([*run.key(), int(p["index"][k]), p["direction"][k], p["d_px"][k], p["duration_s"][k]])
    (folder / "state.json").write_text("{}")


TRUE_NOISE = 40.0
TOLERANCE = 8.0  # deg/√s: the recovered carpet heading noise is within this of the truth


def test_fit_sim_recovers_a_known_parameter_from_passes(tmp_path):
    """A fleet whose carpet turns the shell with a known heading noise generates passes (six
    seeds, written as a run directory); fitting from a start far off recovers the noise within
    TOLERANCE, on the same seeds (common random numbers: the loss is near 0 at the truth).  The
    carpet's noise saturates at 10 cm/s here, so that it shapes these short runs strongly (the
    shipped carpet's saturates near 20 cm/s: a weaker effect that a few minutes do not pin down).
    The loss of a few short runs is rugged: with two seeds of 6 min at r = 50 and r = 20 its lowest
    point was near 17 deg/√s for a truth of 30, and in this setting (r = 50, six seeds of 10 min) a
    truth of 30 cannot be told from 22 (loss 0.03 against 0.05), while 20 and 40 are recovered
    within TOLERANCE by optimiser seeds 0–3."""
    carpet = replace(DEFAULT_FLEET.floors["carpet"], heading_noise_saturation_cm_s=10.0)
    truth = replace(DEFAULT_FLEET, floors={**DEFAULT_FLEET.floors,
                                           "carpet": replace(carpet, heading_noise_deg_sqrt_s=TRUE_NOISE)})
    settings = (SETTINGS[5], SETTINGS[4])  # periodic calibration, r = 50; u = 50 and u = 20
    fit_seeds = list(range(6))
    runs = [s.run("PGW", "default") for s in settings for _ in fit_seeds]
    seeds = fit_seeds * len(settings)
    minutes = 10.0
    result = simulate_arena(runs, run_seeds=seeds, max_minutes=minutes, fleet=truth)
    write_run_dir(tmp_path / "run", runs, result)
    cells = cells_from_run_dirs([tmp_path / "run"])
    assert len(cells) == 2 and all(c.samples >= 4 for c in cells)
    start = replace(DEFAULT_FLEET, floors={**DEFAULT_FLEET.floors,
                                           "carpet": replace(carpet, heading_noise_deg_sqrt_s=5.0)})
    progress = []
    fit = fit_sim(cells, fleet=start, space=[FitParameter("heading_noise_deg_sqrt_s", 0.0, 60.0, floor="carpet")],
                  seeds=fit_seeds, minutes=minutes, max_evals=18, popsize=6, on_progress=progress.append)
    found = fit.fleet.floors["carpet"].heading_noise_deg_sqrt_s
    assert abs(found - TRUE_NOISE) <= TOLERANCE, found
    assert fit.loss < fit.start_loss
    assert progress and progress[-1] == 1.0 and fit.evaluations >= 18
    assert fit.fleet.robots == start.robots  # only the floor was fitted


@pytest.mark.parametrize("content, message", [
    ("", "missing column 'robot'"),
    ("robot,floor,periodic,u,r,learner,mu_d,sigma_d,mae,samples\n", "no cells"),
    ("robot,floor,periodic,u,r,learner,mu_d,sigma_d,mae,samples\nGPR,carpet,true,20,50,default,abc,1,0,5\n",
     "line 2: mu_d 'abc' is not a number"),
    ("robot,floor,periodic,u,r,learner,mu_d,sigma_d,mae,samples\nXYZ,carpet,true,20,50,default,400,10,0,5\n",
     "unknown robot 'XYZ'"),
    ("robot,floor,periodic,u,r,learner,mu_d,sigma_d,mae,samples\nGPR,carpet,maybe,20,50,default,400,10,0,5\n",
     "periodic 'maybe'"),
])
def test_fit_sim_bad_cells_are_one_line_errors(tmp_path, content, message):
    cells = tmp_path / "cells.csv"
    cells.write_text(content)
    proc = driftlab("fit-sim", "--cells", str(cells), "--out", str(tmp_path / "fleet.json"), "--max-evals", "1")
    assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "fleet.json").exists()


def test_fit_sim_run_without_passes_is_an_error(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "passes.csv").write_text(",".join(PASS_COLUMNS) + "\n")
    proc = driftlab("fit-sim", "--run", str(run), "--out", str(tmp_path / "fleet.json"))
    assert proc.returncode == 2 and "no passes" in proc.stderr and proc.stderr.count("\n") == 1
    proc = driftlab("fit-sim", "--param", "wings=0:1", "--out", str(tmp_path / "fleet.json"))
    assert proc.returncode == 2 and "unknown robot parameter 'wings'" in proc.stderr


def test_fit_sim_cli_prints_every_cell_and_writes_a_fleet_file(tmp_path):
    cells = tmp_path / "cells.csv"
    cells.write_text("robot,floor,periodic,u,r,learner,mu_d,sigma_d,mae,samples\n"
                     "PGW,carpet,true,50,50,default,410,15,0,20\n")
    out = tmp_path / "fleet.json"
    proc = driftlab("fit-sim", "--cells", str(cells), "--param", "command_latency_s=0.05:0.15", "--seeds", "2",
                    "--minutes", "1.5", "--max-evals", "2", "--popsize", "2", "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("cell") and "mu_d target" in lines[0]
    assert lines[1].startswith("PGW carpet cal u50 r50 default") and "±" in lines[1]
    assert "command_latency_s = " in proc.stdout and f"wrote {out}" in proc.stdout
    assert 0.05 <= Fleet.load(out).robot("PGW").command_latency_s <= 0.15


def test_virtual_drive_takes_a_fleet_file(tmp_path):
    from driftlab.arena import default_trajectory
    from driftlab.live.world import VirtualWorld
    from driftlab.robots_file import load_robots_file

    robots = tmp_path / "robots.toml"
    robots.write_text('[[robot]]\nname = "GPR"\ncolour = "#00ff00"\nvirtual = "GPR"\n')
    fleet = DEFAULT_FLEET.with_robots(GPR=replace(DEFAULT_FLEET.robot("GPR"), battery_runtime_min=0.01))
    fleet.save(tmp_path / "fleet.json")
    loaded = Fleet.load(tmp_path / "fleet.json")
    world = VirtualWorld(load_robots_file(robots), "carpet", default_trajectory(), fleet=loaded)
    for _ in range(30):
        world.model.step(0.1)
    assert not world.model.battery_alive[0]  # the fleet file's battery, not the shipped one
    bad = tmp_path / "bad.json"
    bad.write_text("[]")
    proc = driftlab("drive", "--robots", str(robots), "--out", str(tmp_path / "run"), "--fleet", str(bad),
                    "--minutes", "0.1")
    assert proc.returncode == 2 and "not a fleet file" in proc.stderr and proc.stderr.count("\n") == 1
    assert not (tmp_path / "run").exists()
