"""The thesis's robot experiments in simulation (§4.1 motion analysis, §6.2 arena, Table 6.2).

:func:`run_arena_study` runs, on the virtual fleet:

1. the **motion analysis** (§4.1): PGW and YRB drive straight at speed 32 for 2 s / 3.2 s,
   30 runs per setting, on the floors of Table 4.3 (the first run is the reference);
2. the **arena grid** (Table 6.2): each robot/setting pair with Default, ATC, AIA and IAM,
   every run until its battery is empty;
3. the **closed-loop ablation**: the same pairs with ATC, AIA and IAM fed the residual error.

The ``thesis`` grid runs the robots of each setting as the columns of the thesis's
per-setting result tables name them (Tables 6.3–6.9; docs/model.md, Table 6.2;
docs/decisions.md, decision 13): 24 robot/setting pairs over the seven arena robots, 96 runs.
``full`` runs every fleet robot in every setting.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from driftlab.arena.metrics import PassMetrics, metrics_of
from driftlab.arena.passes import PASS_COLUMNS
from driftlab.errors import DriftlabError
from driftlab.experiments.arena_sim import ArenaResult, ArenaRun, simulate_arena
from driftlab.robot.fleet import DEFAULT_FLEET, FLEET, Fleet
from driftlab.robot.straight_drive import straight_drive, straight_drive_experiments
from driftlab.tables import Table
from driftlab.validate import check_int


@dataclass(frozen=True)
class ArenaSetting:
    """One setting of Table 6.2: the floor, periodic calibration (§6.1.3) and the controller's
    ``u`` and ``r`` (Table 6.1, px)."""

    floor: str
    periodic: bool
    update_distance_px: float
    radius_px: float

    @property
    def label(self) -> str:
        """How the report names the setting, e.g. ``carpet, periodic calibration, u = 20, r = 50``."""
        return (f"{self.floor}, {'periodic' if self.periodic else 'no periodic'} calibration, "
                f"u = {self.update_distance_px:g}, r = {self.radius_px:g}")

    def run(self, robot: str, learner: str, feed: str = "raw") -> ArenaRun:
        """The run of ``robot`` with ``learner`` in this setting."""
        return ArenaRun(robot, self.floor, self.periodic, self.update_distance_px, self.radius_px, learner, feed)


#: Table 6.2's settings, in the order of Tables 6.3–6.9.
SETTINGS: tuple[ArenaSetting, ...] = (
    ArenaSetting("carpet", False, 20.0, 20.0),
    ArenaSetting("carpet", False, 50.0, 50.0),
    ArenaSetting("carpet", True, 20.0, 20.0),
    ArenaSetting("carpet", True, 50.0, 20.0),
    ArenaSetting("carpet", True, 20.0, 50.0),
    ArenaSetting("carpet", True, 50.0, 50.0),
    ArenaSetting("pvc", True, 50.0, 50.0),
)
#: The robots of the arena experiment (§6.2); YRB took part in the motion analysis only.
ARENA_ROBOTS = ("GPR", "PGW", "WBR", "GGY", "GWP", "OBO", "OOP")
#: Table 6.2: the robots run in each setting, as Tables 6.3–6.9 name them (24 pairs).
THESIS_PAIRS: tuple[tuple[str, ...], ...] = (
    ("GPR", "PGW"),                                       # Table 6.3
    ("GPR", "WBR"),                                       # Table 6.4
    ("GPR", "PGW", "WBR", "GGY", "GWP", "OBO", "OOP"),    # Table 6.5
    ("GPR", "PGW", "WBR"),                                # Table 6.6
    ("GPR", "PGW", "WBR"),                                # Table 6.7
    ("GPR", "PGW", "WBR", "GGY"),                         # Table 6.8
    ("GPR", "PGW", "WBR"),                                # Table 6.9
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


def pairs(grid: str) -> list[tuple[str, ArenaSetting]]:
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
    for robot, setting in pairs(grid):
        runs += [setting.run(robot, learner) for learner in LEARNERS]
        if ablation:
            runs += [setting.run(robot, learner, "residual") for learner in LEARNERS[1:]]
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
    motion_intervals: dict[tuple[str, str, int], MotionInterval] | None = None
    spread: dict[tuple, dict[str, np.ndarray]] | None = None


def run_motion_analysis(seed: int, fleet: Fleet | None = None) -> tuple[Table, dict[tuple[str, str, int], np.ndarray]]:
    """§4.1: the straight-drive experiment of PGW and YRB on the floors of Table 4.3."""
    fleet = fleet or DEFAULT_FLEET
    table = Table(MOTION_COLUMNS)
    errors = {}
    for k, (robot, floor, distance) in enumerate(MOTION_SETTINGS):
        e = straight_drive(fleet.robot(robot), fleet.floor(robot, floor), distance,
                           np.random.default_rng([seed, 10, k]))
        errors[(robot, floor, distance)] = e
        mean, std, median = e.mean(axis=0), e.std(axis=0, ddof=1), np.median(e, axis=0)
        table.add(robot=robot, floor=floor, distance_cm=distance, n=len(e), mu_x=mean[0], mu_y=mean[1],
                  sigma_x=std[0], sigma_y=std[1], median_x=median[0], median_y=median[1])
    return table, errors


#: Repetitions of the whole motion analysis behind :class:`MotionInterval` (thesis Table 4.3
#: "in expectation": the published means are one draw each, decision 6).  200, not 40: the
#: 2.5th and 97.5th percentiles of 40 simulated means moved a published mean in or out of its
#: interval from one seed to the next (14–17 of 18 inside over seeds 0–9); of 200 the count is
#: the same in every seed checked (0–4), and it costs about 7 s.
MOTION_SEEDS = 200


@dataclass(frozen=True)
class MotionInterval:
    """What the motion analysis of one Table 4.3 setting gives over many repetitions (cm):
    the central 95 % interval of the published mean ``(low, high)`` per axis, and the mean of
    the published standard deviation per axis."""

    low: np.ndarray
    high: np.ndarray
    sigma: np.ndarray
    repetitions: int


def motion_intervals(seed: int, fleet: Fleet | None = None,
                     repetitions: int = MOTION_SEEDS) -> dict[tuple[str, str, int], MotionInterval]:
    """The 95 % interval of each Table 4.3 mean and the expected σ over ``repetitions`` whole
    repetitions of the 30-run experiment (thesis §4.1; docs/decisions.md, decision 6)."""
    fleet = fleet or DEFAULT_FLEET
    repetitions = check_int("repetitions", repetitions, 2)
    out = {}
    for k, (robot, floor, distance) in enumerate(MOTION_SETTINGS):
        e = straight_drive_experiments(fleet.robot(robot), fleet.floor(robot, floor), distance,
                                       np.random.default_rng([seed, 11, k]), experiments=repetitions)
        means, stds = e.mean(axis=1), e.std(axis=1, ddof=1)
        low, high = np.percentile(means, [2.5, 97.5], axis=0)
        out[(robot, floor, distance)] = MotionInterval(low, high, stds.mean(axis=0), repetitions)
    return out


def seed_spread(grid: str, seed: int, seeds: int, *, max_minutes: float = 90.0, frame_rate_hz: float = 15.0,
                fleet: Fleet | None = None) -> dict[tuple, dict[str, np.ndarray]]:
    """Each raw-feed run of ``grid`` again with ``seeds`` further seeds (``seed + 1`` …), in one
    batch: per run key, ``(seeds,)`` arrays of ``samples``, ``mu_d``, ``sigma_d``, ``mae``,
    ``long`` (passes longer than twice |m2 − m1|) and ``orbit_min`` (minutes spent orbiting)."""
    seeds = check_int("seeds", seeds, 1)
    runs = grid_runs(grid, ablation=False)
    batch = [run for _ in range(seeds) for run in runs]
    run_seeds = [seed + 1 + k for k in range(seeds) for _ in runs]
    result = simulate_arena(batch, max_minutes=max_minutes, frame_rate_hz=frame_rate_hz, run_seeds=run_seeds,
                            fleet=fleet, heat_map=False)
    reference = result.trajectory.reference_distance_px
    out: dict[tuple, dict[str, list]] = {}
    for i, (run, p) in enumerate(zip(batch, result.passes)):
        keep = ~p["impossible"]
        m = metrics_of(p["d_px"][keep], p["duration_s"][keep], run.r, reference)
        row = out.setdefault(run.key(), {k: [] for k in ("samples", "mu_d", "sigma_d", "mae", "long", "orbit_min")})
        for name, value in (("samples", m.samples), ("mu_d", m.mu_d_px), ("sigma_d", m.sigma_d_px), ("mae", m.mae_px),
                            ("long", int((p["d_px"][keep] > 2 * reference).sum())),
                            ("orbit_min", result.orbit_s[i] / 60)):
            row[name].append(value)
    return {key: {name: np.array(v, dtype=float) for name, v in row.items()} for key, row in out.items()}


def run_arena_study(grid: str = "thesis", seed: int = 0, *, max_minutes: float = 90.0,
                    frame_rate_hz: float = 15.0, on_stage: Callable[[str], None] | None = None,
                    on_progress: Callable[[float], None] | None = None, fleet: Fleet | None = None) -> ArenaStudy:
    """The motion analysis, the arena grid and the closed-loop ablation (module docstring).

    ``on_stage`` gets a line on what runs now; ``on_progress`` the fraction of the arena
    simulation done (about once a simulated minute); ``fleet`` the robots and floors
    (default: the shipped fleet; ``reproduce arena --fleet FILE``)."""
    seed = check_int("seed", seed, 0)
    runs = grid_runs(grid)
    stage = on_stage or (lambda _: None)
    stage("motion analysis (§4.1)")
    motion, motion_errors = run_motion_analysis(seed, fleet)
    stage(f"arena: {len(runs)} runs")

    def progress(minutes: float, alive: int, fraction: float) -> None:
        stage(f"arena: {len(runs)} runs, {minutes:.0f} simulated min, {alive} still running")
        if on_progress:
            on_progress(fraction)

    result = simulate_arena(runs, seed, max_minutes=max_minutes, frame_rate_hz=frame_rate_hz, on_progress=progress,
                            fleet=fleet)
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
    intervals = motion_intervals(seed, fleet)
    return ArenaStudy(grid, seed, motion, motion_errors, arena, passes, result, metrics, intervals)
