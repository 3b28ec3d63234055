"""Simulated arena runs (thesis §6.2): robots, camera, controller and learners in one loop.

Every run of a grid — robot, floor, calibration setting, learner, feed — is one robot of a
single vectorised batch: one :class:`~driftlab.robot.model.SpheroModel` (each run with its
robot's parameters and its floor), one :class:`~driftlab.camera.CameraModel`, and one
:class:`~driftlab.session.Session` (the controller, one parameter set per run, whose learner
is a :class:`~driftlab.learners.bank.LearnerBank`, and the pass stream).  Each frame::

    observed, valid = camera.observe(robots.position_cm)     # what the tracker reports
    step = session.step(t, observed, valid)                  # calibration, speed law, learning, passes
    robots.roll(step.command.heading_deg_cw, step.command.speed); robots.step(dt)

then the frame's bookkeeping — the passes found, the calibrations, the heat map, the orbits
(:func:`_tally`; fused in :mod:`driftlab.experiments.arena_sim_kernel` unless
``DRIFTLAB_KERNEL=numpy``, :mod:`driftlab.kernel`).  What is kept grows with the passes and
calibrations, not with the frames.  When every part of a batch has a kernel (bank learners
only), the loop itself runs in one: :func:`driftlab.experiments.arena_sim_kernel.run_frames`,
frame for frame the same (docs/decisions.md, decision 27).

A run ends when its robot's battery is empty (§6.2: "each run until the battery died"); the
batch ends when every battery is empty or at ``max_minutes``.

A run's results do not depend on the batch it is simulated in: each run draws from its own
streams (:class:`~driftlab.experiments.run_streams.RunStreams`, keyed by the run's seed and
configuration), and what a run reports — passes, samples, correction, heat map,
calibrations — stops at the frame its battery died, whatever the others still do.  So a grid
gives the same numbers simulated whole, in chunks, or batched with other seeds' grids.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from driftlab.arena.passes import DIRECTIONS
from driftlab.arena.trajectory import Trajectory, default_trajectory
from driftlab.camera.model import CameraModel
from driftlab.controller import ControllerParams
from driftlab.controller.waypoint import DRIVING
from driftlab.errors import DriftlabError
from driftlab.experiments.run_streams import RunStreams, run_entropy
from driftlab.geometry import atan2, length
from driftlab.kernel import at_every_size, fused
from driftlab.learners import make_learner
from driftlab.learners.bank import LearnerBank
from driftlab.robot.fleet import DEFAULT_FLEET, Fleet
from driftlab.robot.model import SpheroModel
from driftlab.robot.params import RobotParams, Surface
from driftlab.session import Session
from driftlab.validate import check_int

#: Heat-map cell size, px (40 × 30 cells over the 1600 × 1200 px arena).
HEAT_CELL_PX = 40.0
_DIRECTIONS = np.array(DIRECTIONS)
#: A robot is *orbiting* its target once the direction to that target has turned by more than
#: this (a full circle) since the robot came within :data:`ORBIT_NEAR_PX` of it, until it
#: reaches the target (thesis §6.3: "a circular path around a target point").
ORBIT_TURN_DEG = 360.0
ORBIT_NEAR_PX = 150.0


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

    def key_without_learner(self) -> tuple:
        """The run's key with its learner left out: the streams of runs that differ only in the learner
        (common random numbers, ``simulate_arena(..., common_numbers=True)``)."""
        return (self.robot, self.floor, self.periodic, self.u, self.r, self.feed)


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
        heat: ``(N, 30, 40)`` int32, frames observed in each 40 px cell (``None`` without ``heat_map``).
        frames: frames simulated.
        orbit_s: ``(N,)`` time spent orbiting a target (:data:`ORBIT_TURN_DEG`), s.
    """

    runs: list[ArenaRun]
    passes: list[dict[str, np.ndarray]]
    samples: np.ndarray
    correction_px: np.ndarray
    duration_s: np.ndarray
    calibrations: list[list[tuple[float, float, float]]]
    heat: np.ndarray | None
    frames: int
    trajectory: Trajectory = field(default_factory=default_trajectory)
    orbit_s: np.ndarray | None = None


@at_every_size
def simulate_arena(runs: Sequence[ArenaRun], seed: int = 0, *, frame_rate_hz: float = 15.0,
                   max_minutes: float = 90.0, trajectory: Trajectory | None = None,
                   camera: CameraModel | None = None,
                   on_progress: Callable[[float, int, float], None] | None = None,
                   run_seeds: Sequence[int] | None = None, fleet: Fleet | None = None,
                   robot_params: Sequence[RobotParams] | None = None,
                   surfaces: Sequence[Surface] | None = None,
                   floor_schedule: Sequence[tuple[float, Sequence[str | None]]] | None = None,
                   heat_map: bool = True, common_numbers: bool = False) -> ArenaResult:
    """Run every configuration of ``runs`` in one vectorised batch (module docstring).

    Args:
        runs: the configurations; robots from :data:`driftlab.robot.fleet.FLEET`, floors from
            :data:`driftlab.robot.params.SURFACES`, learners by registry name.
        seed: seeds the robots and the camera.  Run *i* draws from its own streams, keyed by
            (its seed, ``runs[i].key()``): the same run with the same seed gives the same
            numbers in any batch (module docstring).
        frame_rate_hz: camera and control rate.
        max_minutes: the longest a batch may last (simulated time).
        trajectory, camera: defaults: the thesis-like trajectory, the default camera at
            ``frame_rate_hz``.
        on_progress: called about once a simulated minute with (simulated minutes, runs still
            alive, fraction done): the batch ends when the last battery is empty or at
            ``max_minutes``, so the fraction is the larger of the time used and the charge spent
            by the fullest battery.
        run_seeds: one seed per run instead of ``seed`` for all (a batch of several seeds' grids).
        fleet: the robots and floors the runs name (default: the shipped fleet,
            :data:`driftlab.robot.fleet.DEFAULT_FLEET`; ``--fleet FILE``).
        robot_params, surfaces: one :class:`RobotParams` / :class:`Surface` per run, instead
            of the fleet's for the run's robot and floor (``driftlab fit-sim`` batches a whole
            population of candidate robots this way; a run's random numbers depend on its seed
            and configuration only, so every candidate sees the same draws: common random
            numbers).
        floor_schedule: floor changes during the runs: ``(minute, floors)`` entries, ``floors``
            one floor name per run (``None``: unchanged), each applied from that simulated minute
            on (a run driven from carpet onto PVC and back).  A learner that keeps a model per
            floor (``set_floor``, :class:`~driftlab.learners.memory.FloorMemory`) is told each
            run's floor, at the start and at every change.
        heat_map: count the frames each run is seen in each cell (:attr:`ArenaResult.heat`,
            4.8 kB per run); ``False`` leaves it ``None``.
        common_numbers: key each run's streams without its learner
            (:meth:`ArenaRun.key_without_learner`), so that runs differing only in the learner
            draw the same numbers — the same camera noise, grip delays, slips and drifts frame by
            frame, until their paths part — and a comparison of learners is paired (the learner
            benchmark's arena scenarios).  ``False`` (``reproduce arena``): every run its own
            streams, as every run of the thesis was its own drive.
    """
    runs = list(runs)
    n = check_int("number of runs", len(runs), 1)
    trajectory = trajectory or default_trajectory()
    camera = camera or CameraModel(frame_rate_hz=frame_rate_hz)
    if run_seeds is None:
        seeds = [check_int("seed", seed, 0)] * n
    else:
        given = np.asarray(list(run_seeds))
        checked = given.ndim == 1 and given.dtype.kind in "iu" and bool((given >= 0).all())  # all at once
        seeds = given.tolist() if checked else [check_int("seed", s, 0) for s in run_seeds]
    if len(seeds) != n:
        raise DriftlabError(f"run_seeds has {len(seeds)} seeds for {n} runs; expected one per run")
    streams = RunStreams([run_entropy(s, run.key_without_learner() if common_numbers else run.key())
                          for s, run in zip(seeds, runs)])
    rng_robots = rng_camera = rng_start = streams

    fleet = fleet or DEFAULT_FLEET
    robot_of = {name: fleet.robot(name) for name in {run.robot for run in runs}} if robot_params is None else {}
    floor_of = {key: fleet.floor(*key) for key in {(run.robot, run.floor) for run in runs}} if surfaces is None else {}
    params = [robot_of[run.robot] for run in runs] if robot_params is None else list(robot_params)
    floors = [floor_of[run.robot, run.floor] for run in runs] if surfaces is None else list(surfaces)
    if len(params) != n or len(floors) != n:
        raise DriftlabError(f"robot_params and surfaces need one entry per run ({n}), got {len(params)} and "
                            f"{len(floors)}")
    start_cm = camera.px_to_cm(np.asarray(trajectory.m1_px, dtype=float)) + rng_start.normal(0, 2.0, (n, 2))
    robots = SpheroModel(params, floors, rng_robots, position_cm=start_cm,
                         heading_rad=rng_start.uniform(-np.pi, np.pi, n))
    names = sorted({run.learner for run in runs})
    index_of = {name: k for k, name in enumerate(names)}
    bank = LearnerBank([make_learner(name) for name in names], np.array([index_of[run.learner] for run in runs]))
    changes = sorted((float(minute) * 60.0, list(later)) for minute, later in (floor_schedule or ()))
    if any(len(later) != n for _, later in changes):
        raise DriftlabError(f"every floor_schedule entry needs one floor (or None) per run ({n})")
    on_floor = [run.floor for run in runs]

    def tell_floors() -> None:
        for learner, members in zip(bank.learners, bank.members):
            if hasattr(learner, "set_floor") and learner.batch_shape is not None:
                learner.set_floor(np.array([on_floor[i] for i in members], dtype=object))

    configs: dict[tuple, ControllerParams] = {}  # one validated parameter set per distinct configuration
    for run in runs:
        if (run.u, run.r, run.periodic, run.feed) not in configs:
            configs[(run.u, run.r, run.periodic, run.feed)] = ControllerParams(
                update_distance_px=run.u, radius_px=run.r, periodic_calibration=run.periodic, feed=run.feed)
    session = Session([configs[(run.u, run.r, run.periodic, run.feed)] for run in runs], trajectory, bank, n)
    controller = session.controller

    rows, cols = int(camera.height_px // HEAT_CELL_PX), int(camera.width_px // HEAT_CELL_PX)
    heat = np.zeros((n, rows, cols) if heat_map else (n, 0, 0), dtype=np.int32)
    book = _Book(n, controller.samples.dtype)
    dt = camera.frame_interval_s
    frames = int(max_minutes * 60 / dt)
    every = int(60 / dt) if on_progress else 0  # frames between progress reports
    orbit = _Orbit(n, controller.target_index)
    tally = _tally_fused if fused() else _tally
    loop = _FusedLoop.of(robots, camera, streams, session, orbit, heat, book, dt) if fused() else None

    def python_frame(frame: int) -> bool:
        """One frame in Python (the reference, and every batch the fused loop does not take);
        False if every run has ended at it."""
        t = frame * dt
        streams.tick()
        observed, valid = camera.observe(robots.position_cm, rng_camera)
        step = session.step(t, observed, valid)
        command, done = step.command, step.passes
        if len(done):
            book.add_passes(done.robot, done.index, done.direction, done.d_px, done.duration_s, done.impossible)
        new = tally(dt, observed, valid, book.ended, heat, controller, orbit, book.calibrated)
        if len(new):
            book.add_calibrations(np.full(len(new), t), new, controller.gamma_rad[new], robots.rcs_offset_rad[new])
        alive = robots.battery_alive
        if not book.record_deaths(t, alive, controller.samples, lambda: bank.correction):
            return False
        if every and frame % every == 0:
            book.alive_seen[:] = alive
        robots.roll(command.heading_deg_cw, command.speed)
        robots.step(dt)
        return True

    frame, last = 0, 0  # the next frame to simulate, the last one simulated
    tell_floors()
    while frame < frames:
        t = frame * dt
        while changes and t >= changes[0][0]:
            _, later = changes.pop(0)
            moved = np.array([f is not None and f != on_floor[i] for i, f in enumerate(later)])
            on_floor = [f if f is not None else on_floor[i] for i, f in enumerate(later)]
            robots.set_surfaces([fleet.floor(run.robot, f) for run, f in zip(runs, on_floor)], moved)
            tell_floors()
        if loop is None:
            going, last = python_frame(frame), frame
        else:  # to the next floor change at most
            stop = frames if not changes else min(frames, _first_frame_at(changes[0][0], dt, frame + 1))
            going, last = loop.run(frame, stop, every)
        frame = last + 1
        if not going:
            break
        if every and last % every == 0:
            alive = book.alive_seen
            spent = 1.0 - float(robots.battery_fraction[alive].max())
            on_progress(last * dt / 60, int(alive.sum()), min(1.0, max(last * dt / (frames * dt), spent)))
    if heat_map and orbit.heat_run[1].any():
        import driftlab.experiments.arena_sim_kernel as arena_sim_kernel

        arena_sim_kernel.flush_heat(heat.reshape(n, -1), orbit.heat_run)
    still = np.isnan(book.duration)
    book.duration[still] = (last + 1) * dt
    book.samples[still], book.correction[still] = controller.samples[still], bank.correction[still]
    return ArenaResult(runs, _passes_per_run(book.found, n), book.samples, book.correction, book.duration,
                       _calibrations_per_run(book.calibrated_at, n), heat if heat_map else None, last + 1, trajectory,
                       orbit.seconds)


def _first_frame_at(time_s: float, dt: float, frame: int) -> int:
    """The first frame from ``frame`` on whose time ``frame · dt`` is at least ``time_s`` (the
    loop's own test, so a floor change falls on the frame the frame-by-frame loop applies it)."""
    k = max(frame, int(np.ceil(time_s / dt)) - 1)
    while k * dt < time_s:
        k += 1
    return k


class _Book:
    """What the loop keeps of each run: the passes and calibrations found (per frame, or per
    span of fused frames, in order), the calibrations counted, and — frozen at the frame its
    battery died — its duration, samples and correction.  A run that has ended reports nothing
    more."""

    def __init__(self, n: int, samples_dtype: np.dtype) -> None:
        self.n = n
        self.found: list[tuple[np.ndarray, ...]] = []  # (robot, index, direction, d, duration, bad)
        self.merged = 0  # the first ``merged`` records of found each hold 1024 records' passes
        self.calibrated_at: list[tuple[np.ndarray, ...]] = []  # (t, robots, γ, true offset)
        self.calibrated = np.zeros(n, dtype=np.int64)
        self.duration = np.full(n, np.nan)
        self.ended = np.zeros(n, dtype=bool)
        self.n_alive = n
        self.samples, self.correction = np.zeros(n, dtype=samples_dtype), np.zeros((n, 2))
        self.alive_seen = np.ones(n, dtype=bool)  # the runs alive at the last frame a progress report was due

    def add_passes(self, *record: np.ndarray) -> None:
        """A frame's passes ``(robot, index, direction, d, duration, bad)``; those of ended runs are dropped."""
        if self.n_alive != self.n:
            record = tuple(a[~self.ended[record[0]]] for a in record)
        self.found.append(record)
        if len(self.found) - self.merged >= 1024:  # the latest records in one: memory per pass, not per frame
            self.found[self.merged:] = [tuple(np.concatenate(c) for c in zip(*self.found[self.merged:]))]
            self.merged += 1

    def add_calibrations(self, *record: np.ndarray) -> None:
        """Calibrations ``(t, robots, γ, true offset)``."""
        self.calibrated_at.append(record)

    def record_deaths(self, t: float, alive: np.ndarray, samples: np.ndarray, correction: Callable[[], np.ndarray],
                      ) -> bool:
        """End the runs whose battery died (``alive`` False); False once none is left."""
        if np.count_nonzero(alive) != self.n_alive:
            died = ~alive & ~self.ended
            self.duration[died] = t
            self.samples[died], self.correction[died] = samples[died], correction()[died]
            self.ended |= died
            self.n_alive = self.n - int(self.ended.sum())
        return self.n_alive > 0


class _FusedLoop:
    """Spans of frames in :func:`driftlab.experiments.arena_sim_kernel.run_frames`: the loop of
    :func:`simulate_arena` without returning to Python between frames, for a batch whose every
    part has a kernel — counter streams, the controller's own phases (no transform learner),
    bank learners only (Default, ATC, AIA, IAM); :meth:`of` gives None otherwise.  The frames it
    runs are the frame-by-frame loop's to the bit (tests/test_arena_kernel.py)."""

    def __init__(self, robots: SpheroModel, streams: RunStreams, parts: tuple, dt: float) -> None:
        self.robots, self.streams, self.dt = robots, streams, dt
        self.camera, self.control, self.learners, self.stream, self.book_state, self.book = parts
        n = robots.n_robots
        size = max(4 * n, 1024)  # room for the passes and calibrations of a few frames; drained after each span
        self.out = (np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size),
                    np.empty(size), np.empty(size, np.bool_), np.empty(size), np.empty(size, np.int64),
                    np.empty(size), np.empty(size))

    @classmethod
    def of(cls, robots: SpheroModel, camera: CameraModel, streams: RunStreams, session: Session, orbit: _Orbit,
           heat: np.ndarray, book: _Book, dt: float) -> _FusedLoop | None:
        n = robots.n_robots
        bank = session.controller.learner
        states = (camera.frame_kernel_state(streams, n), session.controller.frame_kernel_state(),
                  bank.frame_kernel_state() if isinstance(bank, LearnerBank) else None,
                  robots.frame_kernel_state(dt))
        if any(state is None for state in states):
            return None
        camera_state, control, learners, _ = states
        observed, valid = np.empty((n, 2)), np.empty(n, dtype=bool)
        control = (*control, session.last_pass_px, np.array(bank.correction, dtype=float))
        book_state = (heat.reshape(n, -1), heat.shape[1], heat.shape[2], HEAT_CELL_PX, orbit.seconds, orbit.turned,
                      orbit.last_bearing, orbit.last_target, ORBIT_NEAR_PX, float(np.radians(ORBIT_TURN_DEG)),
                      orbit.heat_run, book.calibrated, book.ended, book.duration, book.samples, book.correction,
                      book.alive_seen)
        parts = ((*camera_state, observed, valid), control, learners, session.stream.frame_kernel_state(), book_state,
                 book)
        return cls(robots, streams, parts, dt)

    def run(self, first: int, stop: int, every: int) -> tuple[bool, int]:
        """Frames ``first`` … ``stop − 1``, or to the next progress report (``every`` frames;
        0: none); ``(some run still going, the last frame simulated)``."""
        import driftlab.experiments.arena_sim_kernel as kernel

        robots, streams = self.robots, self.streams
        plant = robots.frame_kernel_state(self.dt)  # (the floor's arrays change with set_surfaces)
        frame = first
        while True:
            clock = (streams.frame, *robots.frame_kernel_clock())
            status, frame, (stream_frame, time_s, head, applied_t), n_pass, n_cal = kernel.run_frames(
                frame, stop, every, self.dt, clock, plant, self.camera, self.control, self.learners,
                self.stream, self.book_state, self.out)
            streams.tick(stream_frame - clock[0])
            stepped = stream_frame - (status in (kernel.SPAN_ALL_ENDED, kernel.SPAN_BAD_COMMAND))
            robots.frame_kernel_done(time_s, head, applied_t, stepped if stepped > clock[0] else None)
            self._drain(n_pass, n_cal)
            if status == kernel.SPAN_BAD_POSITION:
                raise DriftlabError("positions_cm contains NaN or infinity: expected finite positions")
            if status == kernel.SPAN_BAD_COMMAND:
                raise DriftlabError("the controller gave a heading that is not finite or a speed outside 0-255")
            if status == kernel.SPAN_ALL_ENDED:
                self.book.n_alive = 0
                return False, frame
            if status != kernel.SPAN_FULL:
                self.book.n_alive = self.book.n - int(self.book.ended.sum())
                return True, frame - 1

    def _drain(self, n_pass: int, n_cal: int) -> None:
        """The span's passes and calibrations into the book."""
        robot, index, code, d_px, duration, bad, cal_t, cal_robot, cal_gamma, cal_offset = self.out
        if n_pass:
            self.book.found.append((robot[:n_pass].copy(), index[:n_pass].copy(), _DIRECTIONS[code[:n_pass]],
                                    d_px[:n_pass].copy(), duration[:n_pass].copy(), bad[:n_pass].copy()))
        if n_cal:
            self.book.add_calibrations(cal_t[:n_cal].copy(), cal_robot[:n_cal].copy(), cal_gamma[:n_cal].copy(),
                                       cal_offset[:n_cal].copy())


class _Orbit:
    """What the orbit tracking keeps per run (:data:`ORBIT_TURN_DEG`): time orbiting, how far the
    direction to the target turned while near it (rad), its last bearing and target.  The fused
    bookkeeping also keeps each run's heat-map cell of its latest frames and their count
    (``heat_run``), added to the map when the run leaves the cell and at the end: the same counts
    with a write to the (large) map every few cells instead of every frame."""

    def __init__(self, n: int, target_index: np.ndarray) -> None:
        self.seconds = np.zeros(n)
        self.turned = np.zeros(n)
        self.last_bearing = np.full(n, np.nan)
        self.last_target = target_index.copy()
        self.heat_run = np.zeros((2, n), dtype=np.int64)  # (flat cell, frames), fused kernel only


def _tally(dt: float, observed: np.ndarray, valid: np.ndarray, ended: np.ndarray, heat: np.ndarray,
           controller, orbit: _Orbit, calibrated: np.ndarray) -> np.ndarray:
    """One frame's bookkeeping of the runs not ``ended``: the heat map (if ``heat`` has cells),
    the orbits and the calibrations; returns the runs that completed a calibration now (NumPy
    reference of :func:`driftlab.experiments.arena_sim_kernel.tally`)."""
    new = np.flatnonzero((controller.calibrations > calibrated) & ~ended)
    calibrated[new] = controller.calibrations[new]
    rows, cols = heat.shape[1:]
    if rows:
        cell = np.floor(np.where(valid[:, None], observed, -1.0) / HEAT_CELL_PX).astype(int)
        inside = valid & ~ended & (cell[:, 0] >= 0) & (cell[:, 0] < cols) & (cell[:, 1] >= 0) & (cell[:, 1] < rows)
        np.add.at(heat, (np.flatnonzero(inside), cell[inside, 1], cell[inside, 0]), 1)
    # orbiting: the bearing to the target turning round while the robot is near it
    to_target = controller.targets_px - controller.positions_px
    bearing = atan2(to_target[:, 1], to_target[:, 0])
    near = (length(to_target) <= ORBIT_NEAR_PX) & (controller.phase == DRIVING)
    same = near & (controller.target_index == orbit.last_target) & np.isfinite(orbit.last_bearing)
    step = (bearing - np.where(same, orbit.last_bearing, bearing) + np.pi) % (2 * np.pi) - np.pi
    orbit.turned[:] = np.where(same, orbit.turned + np.abs(step), 0.0)
    orbit.seconds += np.where((orbit.turned > np.radians(ORBIT_TURN_DEG)) & ~ended, dt, 0.0)
    orbit.last_bearing[:] = np.where(near, bearing, np.nan)
    orbit.last_target[:] = controller.target_index
    return new


def _tally_fused(dt: float, observed: np.ndarray, valid: np.ndarray, ended: np.ndarray, heat: np.ndarray,
                 controller, orbit: _Orbit, calibrated: np.ndarray) -> np.ndarray:
    """:func:`_tally` with the fused kernel."""
    import driftlab.experiments.arena_sim_kernel as arena_sim_kernel

    return arena_sim_kernel.tally(dt, np.ascontiguousarray(observed, dtype=float), np.ascontiguousarray(valid, bool),
                                  ended, heat.reshape(len(heat), -1), heat.shape[1], heat.shape[2], HEAT_CELL_PX,
                                  controller.trajectory.targets_px, controller.target_index,
                                  controller.positions_px, controller.phase, controller.calibrations, calibrated,
                                  orbit.seconds, orbit.turned, orbit.last_bearing, orbit.last_target, ORBIT_NEAR_PX,
                                  float(np.radians(ORBIT_TURN_DEG)), orbit.heat_run)


def _passes_per_run(found: list[tuple[np.ndarray, ...]], n: int) -> list[dict[str, np.ndarray]]:
    """Each run's passes, in order, from the frames' ``(robot, index, direction, d, duration, bad)``."""
    names = ("index", "direction", "d_px", "duration_s", "impossible")
    if not found:
        robot, columns = np.zeros(0, dtype=int), [np.zeros(0, dtype=int), np.zeros(0, dtype=str),
                                                  np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool)]
    else:
        robot, *columns = (np.concatenate(c) for c in zip(*found))
    order = np.argsort(robot, kind="stable")
    bounds = np.searchsorted(robot[order], np.arange(n + 1))
    columns = [c[order] for c in columns]
    empty = {"index": np.zeros(0, dtype=int), "direction": np.array([], dtype=str), "d_px": np.zeros(0),
             "duration_s": np.zeros(0), "impossible": np.zeros(0, dtype=bool)}
    return [{name: c[a:b] for name, c in zip(names, columns)} if b > a else dict(empty)
            for a, b in zip(bounds[:-1], bounds[1:])]


def _calibrations_per_run(found: list[tuple[np.ndarray, ...]], n: int) -> list[list[tuple[float, float, float]]]:
    """Each run's ``(time_s, gamma_rad, true_offset_rad)`` calibrations, from the records ``(t,
    robots, γ, true offset)`` of the frames (or spans of frames), in order."""
    out: list[list[tuple[float, float, float]]] = [[] for _ in range(n)]
    for t, robots, gamma, offset in found:
        for ti, i, g, o in zip(t.tolist(), robots.tolist(), gamma.tolist(), offset.tolist()):
            out[i].append((ti, g, o))
    return out
