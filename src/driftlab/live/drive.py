"""The live loop: calibrate, drive the trajectory, learn online, log, keep the model (thesis §6).

``run_drive`` runs real robots under a camera, or virtual robots under the simulator's
rendered footage, with the same controller and learners as the simulated arena::

    for each frame:   tracked positions → Controller.update → driver.roll
                      error samples → learner (per robot) → run log, state.json
                      passes between m1 and m2 → passes.csv, run log

Safety: speeds are clamped to ``max_speed`` (the controller), a robot whose track is lost
for more than 0.6 s or whose link is down is sent a stop, and every robot is stopped when
the loop ends — normally, on Ctrl-C or SIGTERM, or on any exception (the driver is closed in
a ``finally``).  A robot whose battery reports empty is stopped and left.

The run directory holds ``log-NNN.mcap`` (one segment per session), ``passes.csv`` (the
arena's columns, appended pass by pass), and ``state.json`` (the configuration and every
robot's learner, rewritten atomically after every sample), so a run killed at any moment
keeps every completed sample and ``--resume`` continues with the learned state.  At the end
each robot's learner is saved in the model store (:mod:`driftlab.live.models`) and is
loaded at the next run of that robot on that floor.  A resumed session calibrates again
(the heading frame of a robot that was switched off is gone); resumed virtual robots start
afresh at the trajectory's start, with their learned state.
"""

from __future__ import annotations

import csv
import json
import signal
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from driftlab.arena.passes import PASS_COLUMNS
from driftlab.arena.stream import PassStream
from driftlab.arena.trajectory import Trajectory, default_trajectory
from driftlab.controller import Controller, ControllerParams
from driftlab.controller.waypoint import DRIVING
from driftlab.errors import DriftlabError
from driftlab.learners import learner_from_dict, make_learner
from driftlab.learners.bank import LearnerBank
from driftlab.live.models import ModelStore
from driftlab.live.runlog import RunLog
from driftlab.output import write_text_atomic
from driftlab.robots_file import load_robots_file
from driftlab.tables import format_value

STATUS_INTERVAL_S = 0.5


@dataclass(frozen=True)
class DriveConfig:
    """What ``driftlab drive`` was asked to do (saved in ``state.json``)."""

    robots_file: str
    out_dir: str
    learner: str = "aia"
    floor: str = "carpet"
    camera: str | None = None
    update_distance_px: float = 50.0
    radius_px: float = 50.0
    periodic_calibration: bool = False
    minutes: float = 60.0
    trajectory_file: str | None = None
    seed: int = 0
    realtime: bool = False
    models_path: str | None = None
    feed: str = "raw"
    adapter: str | None = None


@dataclass
class DriveResult:
    """What a session did, per robot."""

    robots: list[str]
    samples: np.ndarray
    passes: np.ndarray
    correction_px: np.ndarray
    elapsed_s: float
    stopped_by: str = "time"
    extra: dict[str, Any] = field(default_factory=dict)


class _Stop(Exception):
    pass


def load_state(run_dir: Path) -> dict[str, Any]:
    path = Path(run_dir) / "state.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError:
        raise DriftlabError(f"{run_dir} is not a run to resume: no readable state.json") from None
    except json.JSONDecodeError as exc:
        raise DriftlabError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None


def resume_config(run_dir: str | Path, **overrides: Any) -> DriveConfig:
    """The configuration of the run in ``run_dir``, with ``overrides`` (e.g. more minutes)."""
    state = load_state(Path(run_dir))
    return replace(DriveConfig(**state["config"]), out_dir=str(run_dir), **overrides)


def _open_world(cfg: DriveConfig, specs, trajectory: Trajectory):
    from driftlab.live.world import CameraWorld, VirtualWorld

    if all(spec.virtual is not None for spec in specs):
        if cfg.camera is not None:
            raise DriftlabError("virtual robots are seen by the simulated camera: drop --camera")
        return VirtualWorld(specs, cfg.floor, trajectory, seed=cfg.seed, realtime=cfg.realtime)
    if cfg.camera is None:
        raise DriftlabError("real robots need --camera (a camera index, a video file or a folder of images)")
    if any(spec.bluetooth is None for spec in specs):
        raise DriftlabError("robots under a camera need their bluetooth name in the robots file (or all `virtual`)")
    from driftlab.drivers.spherov2_driver import Spherov2Driver
    from driftlab.tracking import open_source

    frames = open_source(cfg.camera)  # a missing camera or file fails before any robot connects
    driver = Spherov2Driver([spec.bluetooth for spec in specs], adapter=cfg.adapter)
    try:
        return CameraWorld(specs, frames, driver)
    except BaseException:
        driver.close()
        raise


def run_drive(cfg: DriveConfig, resume: bool = False,
              on_status: Callable[[list[str]], None] | None = None, world=None) -> DriveResult:
    """Run one session (module docstring); ``resume`` continues the run in ``cfg.out_dir``.

    ``world`` replaces the camera-and-driver (or simulator) the configuration names: anything
    with a ``driver`` and a ``frames()`` iterator of ``(time_s, positions_px, status)``.
    """
    run_dir = Path(cfg.out_dir)
    specs = load_robots_file(cfg.robots_file)
    names = [spec.name for spec in specs]
    trajectory = Trajectory.from_csv(cfg.trajectory_file) if cfg.trajectory_file else default_trajectory()
    params = ControllerParams(update_distance_px=cfg.update_distance_px, radius_px=cfg.radius_px,
                              periodic_calibration=cfg.periodic_calibration, feed=cfg.feed)
    if not cfg.minutes > 0:
        raise DriftlabError(f"--minutes must be > 0, got {cfg.minutes!r}")
    store = ModelStore(cfg.models_path)
    offset_s, pass_offset = 0.0, np.zeros(len(specs), dtype=int)
    if resume:
        state = load_state(run_dir)
        if state["robots"] != names:
            raise DriftlabError(f"the run in {run_dir} has robots {state['robots']}, the robots file {names}")
        learners = [learner_from_dict(d) for d in state["learners"]]
        offset_s, pass_offset = float(state["elapsed_s"]), np.array(state["passes"], dtype=int)
    else:
        if (run_dir / "state.json").exists():
            raise DriftlabError(f"{run_dir} already holds a run: use --resume {run_dir} or another --out")
        learners = []
        for name in names:
            stored = store.get(name, cfg.floor)
            if stored is not None and stored.learner == cfg.learner and stored.state.get("state") is not None:
                learners.append(stored.learner_object())
            else:
                learners.append(make_learner(cfg.learner).reset(1))
    bank = LearnerBank(learners, np.arange(len(specs)))

    world = world or _open_world(cfg, specs, trajectory)
    driver = world.driver
    n = len(specs)
    controller = Controller(params, trajectory, bank, n, one_at_a_time=True)
    stream = PassStream(trajectory, cfg.radius_px, n)
    run_dir.mkdir(parents=True, exist_ok=True)
    log = RunLog(run_dir, names)
    passes_path = run_dir / "passes.csv"
    new_file = not passes_path.exists()
    passes_fh = passes_path.open("a", newline="", encoding="utf-8")
    writer = csv.writer(passes_fh, lineterminator="\n")
    if new_file:
        writer.writerow(PASS_COLUMNS)
        passes_fh.flush()
    keys = [cfg.floor, cfg.periodic_calibration, cfg.update_distance_px, cfg.radius_px, cfg.learner, cfg.feed]
    passes = pass_offset.copy()
    last_d = np.full(n, np.nan)
    t = 0.0

    def save_state() -> None:
        write_text_atomic(run_dir / "state.json", json.dumps({
            "version": 1, "config": asdict(cfg), "robots": names,
            "learners": [learner.to_dict() for learner in learners],
            "samples": [int(learner.count.sum()) for learner in learners],
            "passes": passes.tolist(), "elapsed_s": offset_s + t}, indent=1))

    stopped_by = "time"
    previous_handlers = {}

    def on_signal(signum, _frame):
        raise _Stop(signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGINT):
        previous_handlers[sig] = signal.signal(sig, on_signal)
    try:
        save_state()
        log.event(offset_s, "start", resume=resume, config=asdict(cfg))
        driver.set_main_led(np.array([spec.colour_rgb for spec in specs]))
        back_on = np.zeros(n, dtype=bool)
        last_status = -np.inf
        for t, positions, status in world.frames():
            if t >= cfg.minutes * 60:
                break
            now = offset_s + t
            charged = driver.battery_charged()
            if not charged.any():
                stopped_by = "battery"
                break
            link = driver.link_ok()
            valid = (np.asarray(status) == "ok") & link
            step = controller.update(t, positions, valid)
            speed = np.where(link & charged, step.speed, 0.0)
            driver.roll(step.heading_deg_cw, speed)
            calibrating = controller.phase < DRIVING
            if (calibrating != back_on).any():
                driver.set_back_led(np.where(calibrating, 255, 0))
                back_on = calibrating
            log.frame(now, names, positions, list(np.where(valid, "ok", "lost")))
            for i in range(n):
                log.command(now, names[i], step.heading_deg_cw[i], speed[i])
            for i in np.flatnonzero(step.sampled):
                log.sample(now, names[i], step.residual_error_px[i], step.raw_error_px[i], step.correction_px[i])
            done = stream.update(t, positions, valid)
            for k in range(len(done)):
                i = done.robot[k]
                log.passed(now, names[i], passes[i], done.direction[k], done.d_px[k], done.duration_s[k],
                           done.impossible[k])
                if not done.impossible[k]:
                    writer.writerow([format_value(v) for v in (names[i], *keys, int(passes[i]), done.direction[k],
                                                               float(done.d_px[k]), float(done.duration_s[k]))])
                    passes_fh.flush()
                    last_d[i] = done.d_px[k]
                passes[i] += 1
            if step.sampled.any() or len(done):
                save_state()
            if on_status and now - last_status >= STATUS_INTERVAL_S:
                last_status = now
                on_status(_status_lines(names, controller, bank, last_d, charged, link, valid))
    except _Stop as stop:
        stopped_by = str(stop)
    finally:
        driver.close()  # every robot stops, whatever ended the loop
        signal_restore(previous_handlers)
        try:
            save_state()
            log.event(offset_s + t, "stop", reason=stopped_by)
        finally:
            log.close()
            passes_fh.close()
    for name, learner in zip(names, learners):
        store.save(name, cfg.floor, learner)
    store.close()
    return DriveResult(names, np.array([int(l.count.sum()) for l in learners]), passes.copy(),
                       bank.correction, offset_s + t, stopped_by)


def signal_restore(handlers: dict) -> None:
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


def _status_lines(names, controller: Controller, bank: LearnerBank, last_d, charged, link, valid) -> list[str]:
    from driftlab.controller.waypoint import PHASES

    c = bank.correction
    lines = []
    for i, name in enumerate(names):
        state = PHASES[controller.phase[i]] if valid[i] else "lost"
        d = "–" if np.isnan(last_d[i]) else f"{last_d[i]:.0f}px"
        lines.append(f"{name:<6} {state:<11} samples {controller.samples[i]:5d}  last d {d:>6}  "
                     f"correction ({c[i, 0]:+6.2f}, {c[i, 1]:+6.2f})  battery {'ok' if charged[i] else 'EMPTY'}"
                     f"{'' if link[i] else '  LINK DOWN'}")
    return lines
