"""The thesis's robot experiments in simulation (§4.1 motion analysis, §6.2 arena, Table 6.2).

``reproduce_arena`` runs, on the virtual fleet:

1. the **motion analysis** (§4.1): PGW and YRB drive straight at speed 32 for 2 s / 3.2 s,
   30 runs per setting, on the floors of Table 4.3 (the first run is the reference);
2. the **arena grid** (Table 6.2): each robot/setting pair with Default, ATC, AIA and IAM,
   every run until its battery is empty;
3. the **closed-loop ablation**: the same pairs with ATC, AIA and IAM fed the residual error.

Table 6.2's exact assignment of robots to settings is not in our copy of the thesis; the
``thesis`` grid is our reconstruction with the same shape: the seven settings below, 24
robot/setting pairs over the seven arena robots, 96 runs.  ``full`` runs every fleet robot in
every setting.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from driftlab.arena.metrics import PassMetrics, metrics_of
from driftlab.arena.passes import PASS_COLUMNS
from driftlab.errors import DriftlabError
from driftlab.experiments.arena_sim import ArenaResult, ArenaRun, simulate_arena
from driftlab.output import write_results
from driftlab.robot.fleet import FLEET, get_floor, get_robot
from driftlab.robot.straight_drive import straight_drive
from driftlab.tables import Table
from driftlab.validate import check_int

#: Table 6.2's settings: (floor, periodic calibration, u px, r px).
SETTINGS: tuple[tuple[str, bool, float, float], ...] = (
    ("carpet", False, 20.0, 20.0),
    ("carpet", False, 50.0, 50.0),
    ("carpet", True, 20.0, 20.0),
    ("carpet", True, 50.0, 20.0),
    ("carpet", True, 20.0, 50.0),
    ("carpet", True, 50.0, 50.0),
    ("pvc", True, 50.0, 50.0),
)
#: The robots of the arena experiment (§6.2); YRB took part in the motion analysis only.
ARENA_ROBOTS = ("GPR", "PGW", "WBR", "GGY", "GWP", "OBO", "OOP")
#: Our reconstruction of Table 6.2: the robots run in each setting (24 pairs).
THESIS_PAIRS: tuple[tuple[str, ...], ...] = (
    ("GPR", "PGW", "WBR"),
    ("GPR", "PGW", "WBR"),
    ("GGY", "GWP", "OBO"),
    ("GGY", "GWP", "OBO", "OOP"),
    ("GPR", "PGW", "WBR"),
    ("GGY", "GWP", "OBO", "OOP"),
    ("GPR", "PGW", "WBR", "GGY"),
)
LEARNERS = ("default", "atc", "aia", "iam")
GRIDS = ("thesis", "full")
#: The motion analysis (§4.1, Table 4.3): robot, floor, distance (cm).
MOTION_SETTINGS = (("PGW", "ideal", 50), ("PGW", "pvc", 50), ("PGW", "pvc", 100), ("PGW", "mat", 50),
                   ("PGW", "mat", 100), ("YRB", "pvc", 50), ("YRB", "pvc", 100), ("YRB", "mat", 50),
                   ("YRB", "mat", 100))

ARENA_COLUMNS = ["robot", "floor", "periodic", "u", "r", "learner", "feed", "samples", "removed",
                 "mu_d", "sigma_d", "mae", "mu_t"]
MOTION_COLUMNS = ["robot", "floor", "distance_cm", "n", "mu_x", "mu_y", "sigma_x", "sigma_y",
                  "median_x", "median_y"]


def pairs(grid: str) -> list[tuple[str, tuple[str, bool, float, float]]]:
    """The (robot, setting) pairs of a grid: ``thesis`` (24) or ``full`` (every robot × setting)."""
    if grid == "thesis":
        return [(robot, s) for s, robots in zip(SETTINGS, THESIS_PAIRS) for robot in robots]
    if grid == "full":
        return [(robot, s) for s in SETTINGS for robot in FLEET]
    raise DriftlabError(f"unknown grid {grid!r}; expected one of {', '.join(GRIDS)}")


def grid_runs(grid: str, ablation: bool = True) -> list[ArenaRun]:
    """Every run of a grid: each pair with the four learners (raw feed), and with
    ``ablation`` the three learners again fed residuals."""
    runs = []
    for robot, (floor, periodic, u, r) in pairs(grid):
        runs += [ArenaRun(robot, floor, periodic, u, r, learner) for learner in LEARNERS]
        if ablation:
            runs += [ArenaRun(robot, floor, periodic, u, r, learner, "residual") for learner in LEARNERS[1:]]
    return runs


@dataclass
class ArenaStudy:
    """The tables of the robot experiments and the simulation behind them."""

    grid: str
    seed: int
    motion: Table
    motion_errors: dict[tuple[str, str, int], np.ndarray]
    arena: Table
    passes: Table
    result: ArenaResult
    metrics: list[PassMetrics]


def run_motion_analysis(seed: int) -> tuple[Table, dict[tuple[str, str, int], np.ndarray]]:
    """§4.1: the straight-drive experiment of PGW and YRB on the floors of Table 4.3."""
    table = Table(MOTION_COLUMNS)
    errors = {}
    for k, (robot, floor, distance) in enumerate(MOTION_SETTINGS):
        e = straight_drive(get_robot(robot), get_floor(robot, floor), distance,
                           np.random.default_rng([seed, 10, k]))
        errors[(robot, floor, distance)] = e
        mean, std, median = e.mean(axis=0), e.std(axis=0, ddof=1), np.median(e, axis=0)
        table.add(robot=robot, floor=floor, distance_cm=distance, n=len(e), mu_x=mean[0], mu_y=mean[1],
                  sigma_x=std[0], sigma_y=std[1], median_x=median[0], median_y=median[1])
    return table, errors


def run_arena_study(grid: str = "thesis", seed: int = 0, *, max_minutes: float = 90.0,
                    frame_rate_hz: float = 15.0,
                    on_stage: Callable[[str], None] | None = None) -> ArenaStudy:
    """The motion analysis, the arena grid and the closed-loop ablation (module docstring)."""
    seed = check_int("seed", seed, 0)
    runs = grid_runs(grid)
    stage = on_stage or (lambda _: None)
    stage("motion analysis (§4.1)")
    motion, motion_errors = run_motion_analysis(seed)
    stage(f"arena: {len(runs)} runs")
    result = simulate_arena(runs, seed, max_minutes=max_minutes, frame_rate_hz=frame_rate_hz,
                            on_progress=lambda minutes, alive: stage(
                                f"arena: {len(runs)} runs, {minutes:.0f} simulated min, {alive} still running"))
    arena, passes, metrics = Table(ARENA_COLUMNS), Table(PASS_COLUMNS), []
    reference = result.trajectory.reference_distance_px
    for run, p in zip(result.runs, result.passes):
        keep = ~p["impossible"]
        m = metrics_of(p["d_px"][keep], p["duration_s"][keep], run.r, reference)
        metrics.append(m)
        keys = dict(zip(PASS_COLUMNS[:7], run.key()))
        arena.add(**keys, samples=m.samples, removed=int((~keep).sum()), mu_d=m.mu_d_px, sigma_d=m.sigma_d_px,
                  mae=m.mae_px, mu_t=m.mu_t_s)
        for i in np.flatnonzero(keep):
            passes.add(**keys, index=int(p["index"][i]), direction=str(p["direction"][i]),
                       d_px=float(p["d_px"][i]), duration_s=float(p["duration_s"][i]))
    return ArenaStudy(grid, seed, motion, motion_errors, arena, passes, result, metrics)


def reproduce_arena(out_dir: str | Path, *, grid: str = "thesis", seed: int = 0, figures: bool = True,
                    max_minutes: float = 90.0,
                    on_stage: Callable[[str], None] | None = None) -> Path:
    """``driftlab reproduce arena``: write motion_analysis.csv, arena.csv, passes.csv, report.md
    and figures/ into ``out_dir`` (nothing is written unless everything succeeds)."""
    from driftlab.reports.arena_report import render_arena_report

    pairs(grid)  # validate before the long work
    study = run_arena_study(grid, seed, max_minutes=max_minutes, on_stage=on_stage)
    draw = None
    if figures:
        from driftlab.reports.arena_figures import write_arena_figures

        draw = lambda folder: write_arena_figures(study, folder)  # noqa: E731
    tables = {"motion_analysis": study.motion, "arena": study.arena, "passes": study.passes}
    return write_results(out_dir, tables, lambda names: render_arena_report(study, names), draw, on_stage)
