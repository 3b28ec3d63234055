"""Simulated arena runs (thesis §6.2): robots, camera, controller and learners in one loop.

Every run of a grid — robot, floor, calibration setting, learner, feed — is one robot of a
single vectorised batch: one :class:`~driftlab.robot.model.SpheroModel` (each run with its
robot's parameters and its floor), one :class:`~driftlab.camera.CameraModel`, one
:class:`~driftlab.controller.Controller` (one parameter set per run) whose learner is a
:class:`~driftlab.learners.bank.LearnerBank`, and one
:class:`~driftlab.arena.stream.PassStream`.  Each frame::

    observed, valid = camera.observe(robots.position_cm)     # what the tracker reports
    command = controller.update(t, observed, valid)          # calibration, speed law, learning
    passes = stream.update(t, observed, valid)               # passes between m1 and m2
    robots.roll(command.heading_deg_cw, command.speed); robots.step(dt)

A run ends when its robot's battery is empty (§6.2: "each run until the battery died"); the
batch ends when every battery is empty or at ``max_minutes``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from driftlab.arena.stream import PassStream
from driftlab.arena.trajectory import Trajectory, default_trajectory
from driftlab.camera.model import CameraModel
from driftlab.controller import Controller, ControllerParams
from driftlab.learners import make_learner
from driftlab.learners.bank import LearnerBank
from driftlab.robot.fleet import get_floor, get_robot
from driftlab.robot.model import SpheroModel
from driftlab.validate import check_int

#: Heat-map cell size, px (40 × 30 cells over the 1600 × 1200 px arena).
HEAT_CELL_PX = 40.0


@dataclass(frozen=True)
class ArenaRun:
    """One run's configuration (the keys of a row of ``arena.csv``)."""

    robot: str
    floor: str
    periodic: bool
    u: float
    r: float
    learner: str
    feed: str = "raw"

    def key(self) -> tuple:
        return (self.robot, self.floor, self.periodic, self.u, self.r, self.learner, self.feed)


@dataclass
class ArenaResult:
    """What the runs produced; arrays have one entry per run (N) unless said otherwise.

    Attributes:
        runs: the N configurations.
        passes: per run, ``(index, direction, d_px, duration_s, impossible)`` arrays.
        samples: ``(N,)`` error samples fed to the learners.
        correction_px: ``(N, 2)`` final learned corrections (path frame).
        duration_s: ``(N,)`` how long each run lasted (until its battery died).
        calibrations: per run, the list of ``(time_s, gamma_rad, true_offset_rad)``.
        heat: ``(N, 30, 40)`` frames observed in each 40 px cell.
        frames: frames simulated.
    """

    runs: list[ArenaRun]
    passes: list[dict[str, np.ndarray]]
    samples: np.ndarray
    correction_px: np.ndarray
    duration_s: np.ndarray
    calibrations: list[list[tuple[float, float, float]]]
    heat: np.ndarray
    frames: int
    trajectory: Trajectory = field(default_factory=default_trajectory)


def simulate_arena(runs: Sequence[ArenaRun], seed: int = 0, *, frame_rate_hz: float = 15.0,
                   max_minutes: float = 90.0, trajectory: Trajectory | None = None,
                   camera: CameraModel | None = None,
                   on_progress: Callable[[float, int], None] | None = None) -> ArenaResult:
    """Run every configuration of ``runs`` in one vectorised batch (module docstring).

    Args:
        runs: the configurations; robots from :data:`driftlab.robot.fleet.FLEET`, floors from
            :data:`driftlab.robot.params.SURFACES`, learners by registry name.
        seed: seeds the robots and the camera.
        frame_rate_hz: camera and control rate.
        max_minutes: the longest a batch may last (simulated time).
        trajectory, camera: defaults: the thesis-like trajectory, the default camera at
            ``frame_rate_hz``.
        on_progress: called with (simulated minutes, runs still alive) about once a minute.
    """
    runs = list(runs)
    n = check_int("number of runs", len(runs), 1)
    trajectory = trajectory or default_trajectory()
    camera = camera or CameraModel(frame_rate_hz=frame_rate_hz)
    seeds = np.random.SeedSequence(seed).spawn(3)
    rng_robots, rng_camera, rng_start = (np.random.default_rng(s) for s in seeds)

    params = [get_robot(run.robot) for run in runs]
    floors = [get_floor(run.robot, run.floor) for run in runs]
    start_cm = camera.px_to_cm(np.asarray(trajectory.m1_px, dtype=float)) + rng_start.normal(0, 2.0, (n, 2))
    robots = SpheroModel(params, floors, rng_robots, position_cm=start_cm,
                         heading_rad=rng_start.uniform(-np.pi, np.pi, n))
    names = sorted({run.learner for run in runs})
    bank = LearnerBank([make_learner(name) for name in names], np.array([names.index(run.learner) for run in runs]))
    controller = Controller([ControllerParams(update_distance_px=run.u, radius_px=run.r,
                                              periodic_calibration=run.periodic, feed=run.feed) for run in runs],
                            trajectory, bank, n)
    stream = PassStream(trajectory, np.array([run.r for run in runs]), n)

    rows, cols = int(camera.height_px // HEAT_CELL_PX), int(camera.width_px // HEAT_CELL_PX)
    heat = np.zeros((n, rows, cols), dtype=np.int64)
    found: list[list[tuple]] = [[] for _ in range(n)]
    calibrations: list[list[tuple[float, float, float]]] = [[] for _ in range(n)]
    calibrated = np.zeros(n, dtype=int)
    duration = np.full(n, np.nan)
    dt = camera.frame_interval_s
    frames = int(max_minutes * 60 / dt)
    index = np.arange(n)
    frame = 0
    for frame in range(frames):
        t = frame * dt
        observed, valid = camera.observe(robots.position_cm, rng_camera)
        command = controller.update(t, observed, valid)
        done = stream.update(t, observed, valid)
        for k in range(len(done)):
            found[done.robot[k]].append((done.index[k], done.direction[k], done.d_px[k],
                                         done.duration_s[k], done.impossible[k]))
        new = np.flatnonzero(controller.calibrations > calibrated)
        for i in new:
            calibrations[i].append((t, float(controller.gamma_rad[i]), float(robots.rcs_offset_rad[i])))
        calibrated[new] = controller.calibrations[new]
        cell = np.floor(np.where(valid[:, None], observed, -1.0) / HEAT_CELL_PX).astype(int)
        inside = valid & (cell[:, 0] >= 0) & (cell[:, 0] < cols) & (cell[:, 1] >= 0) & (cell[:, 1] < rows)
        np.add.at(heat, (index[inside], cell[inside, 1], cell[inside, 0]), 1)
        alive = robots.battery_alive
        duration[~alive & np.isnan(duration)] = t
        if not alive.any():
            break
        robots.roll(command.heading_deg_cw, command.speed)
        robots.step(dt)
        if on_progress and frame % int(60 / dt) == 0:
            on_progress(t / 60, int(alive.sum()))
    duration[np.isnan(duration)] = (frame + 1) * dt
    passes = []
    for rows_ in found:
        index_, direction, d, dur, bad = (list(c) for c in zip(*rows_)) if rows_ else ([], [], [], [], [])
        passes.append({"index": np.array(index_, dtype=int), "direction": np.array(direction, dtype=str),
                       "d_px": np.array(d, dtype=float), "duration_s": np.array(dur, dtype=float),
                       "impossible": np.array(bad, dtype=bool)})
    return ArenaResult(runs, passes, controller.samples.copy(), bank.correction, duration, calibrations,
                       heat, frame + 1, trajectory)
