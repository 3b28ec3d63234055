"""The waypoint controller of thesis §6.1, vectorised over robots — the same for simulated
and real Spheros.

Each robot, independently:

1. **Calibrates** (§6.1.3): turns in place to RCS heading 0 (``align_time_s``), rolls at
   RCS heading 0 and ``calibration_speed`` for ``calibration_time_s``, stops, waits
   ``settle_time_s``, and takes ``γ`` from the camera (:mod:`driftlab.controller.heading`).
   Turning first matters when recalibrating: a robot that arrives heading elsewhere and
   turns while rolling draws a curve, not the direction of RCS 0.  A roll that moved less
   than ``min_calibration_px`` is repeated.
2. **Drives** the trajectory's targets in order: the aim is the unit vector ``a`` from the
   robot's position ``p`` to its target; a target counts as reached within ``radius_px``
   (Table 6.1, r).  The **forward vector** is ``f = u·a + R(a)·μ_c`` (px): the learner's
   correction ``μ_c`` (per ``u`` px travelled) is added to it (§6.1.1), expressed in the path
   frame of ``a`` (``correction_frame="path"``, driftlab's default) or in the arena frame
   (``"arena"``, the literal reading), and capped at ``u`` (45° off the aim).  A learner whose
   ``correction_kind`` is ``"transform"`` (:class:`~driftlab.learners.heading.Heading`) turns and
   scales the aim instead, ``f = u·a / ĝ`` (``ĝ = k e^{iδθ}``, the same in either frame), and is
   fed with each error the displacement it was measured against (``command=``).  The command is
   the RCS heading of ``f`` (``β = θ − γ``) and the speed of Eq. 6.1 for the distance to the
   target, clamped to ``max_speed``.
3. **Samples an error** after every ``update_distance_px`` (u) travelled, and feeds it to the
   learner (below).
4. With ``periodic_calibration`` it calibrates again at the start of the trajectory once
   ``recalibration_samples`` *samples of the experiment* — passes between m1 and m2, two per
   cycle — have been completed since the last calibration (§6.1.3: "after every six samples",
   i.e. three cycles).  The controller does not detect passes itself: whoever does
   (:class:`driftlab.session.Session`, through its pass stream) reports them with
   :meth:`Controller.record_passes`.  Its own error samples (one per ``u`` px) are not what
   the thesis counts here (docs/arena.md, "Periodic calibration").
5. A robot whose track is lost for more than ``lost_timeout_s`` is commanded to stop until
   it is seen again.

**What one error sample is.**  Along the path the camera positions are taken in sub-steps of
at least ``substep_px``.  For a sub-step from ``p_k`` to ``p_{k+1}`` (length ``ℓ``) during
which the robot was aimed along ``a`` and commanded along ``c = f/|f|``:

- residual (what the camera sees against the aim):     ``R(a)ᵀ(ℓ·a − (p_{k+1} − p_k))``
- raw (against what was commanded, i.e. without the correction's effect):
  ``R(a)ᵀ(ℓ·c − (p_{k+1} − p_k))``

Both are summed over the sub-steps of one sample and scaled to ``u`` px of travel; ``x`` is
along the aim, ``y`` to its right (``driftlab.geometry``).  Worked example: ``u = 50``, a
robot aimed east (``a = (1, 0)``) with ``μ_c = (0, −5)`` is commanded along
``c ∝ (50, −5)``; if it actually moves 50 px along ``(49.5, 7.0)``, the residual error is
``(0.5, −7.0)`` (it went 7 px right of the aim) and the raw error is
``(50·c − (49.5, 7.0)) ≈ (0.25, −12.0)`` (12 px right of where it was sent): the robot's
own drift, which the correction of −5 px only partly cancelled.  The raw error equals
``e_residual + μ_c(applied)`` of docs/decisions.md, decision 5, to first order, and is what the learner
gets with ``feed="raw"`` (default); ``feed="residual"`` is the naive ablation.

**Two implementations.**  The NumPy phases below are the definition; unless
``DRIFTLAB_KERNEL=numpy`` (:mod:`driftlab.kernel`) :meth:`Controller.update` runs the same in
:mod:`driftlab.controller.waypoint_kernel`, two loops over the robots split around the learner's
update, on the controller's state packed in three arrays (the public attributes are views).
Lengths are ``sqrt(x² + y²)`` (:func:`driftlab.geometry.length`), which both compute alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from driftlab.arena.trajectory import Trajectory
from driftlab.controller.heading import command_heading_deg_cw, heading_offset_rad
from driftlab.controller.speed import speed_law
from driftlab.controller.state import (  # noqa: F401 (re-exported: driftlab.controller.waypoint.PHASES)
    ALIGNING,
    CALIBRATING,
    DRIVING,
    FLOAT_ROWS,
    INT_ROWS,
    KERNEL_PARAMS,
    PAIR_ROWS,
    PHASES,
    SETTLING,
)
from driftlab.errors import DriftlabError
from driftlab.geometry import atan2, direction, from_path_frame, length, to_path_frame
from driftlab.kernel import fused
from driftlab.learners.bank import LearnerBank
from driftlab.sphero import SPEED_MAX
from driftlab.validate import check_choice, check_int, check_number

FEEDS = ("raw", "residual")
FRAMES = ("path", "arena")


@dataclass(frozen=True)
class ControllerParams:
    """Parameters of the controller (thesis Table 6.1 and §6.1.3–§6.1.4); validated.

    Attributes:
        update_distance_px: ``u``, px travelled between two error samples (thesis: 20 or 50).
        radius_px: ``r``, a target counts as reached within this distance (20 or 50).
        min_speed, max_speed: Eq. 6.1's ``minSpeed`` 10 and ``maxSpeed`` 60 (speed values 0–255).
        dis_max_px: Eq. 6.1's ``disMax``, 200 px.
        periodic_calibration: recalibrate at the trajectory's start every
            ``recalibration_samples`` passes (§6.1.3: 6 passes = three cycles), as reported
            through :meth:`Controller.record_passes`.
        align_time_s: time to turn in place to RCS 0 before the calibration roll.
        calibration_speed, calibration_time_s: the calibration roll (speed value, s).
        settle_time_s: wait after the calibration roll before reading its end point.
        min_calibration_px: a calibration roll shorter than this is repeated.
        lost_timeout_s: stop a robot whose track has been lost for longer than this.
        feed: ``"raw"`` (reconstructed uncorrected error) or ``"residual"`` (ablation).
        correction_frame: ``"path"`` (along/right of the aim) or ``"arena"``.
        substep_px: the error is accumulated over camera sub-steps at least this long
            (limits the bias of camera noise on the measured path length).
        straight_tolerance_deg: a sub-step counts toward a sample only if the aim turned by
            less than this during it: errors are measured while the robot is sent straight,
            as in the thesis's motion analysis (§4.1), so that the lag of the robot's heading
            controller on curves and around targets is not learned as a drive error.
    """

    update_distance_px: float = 50.0
    radius_px: float = 50.0
    min_speed: float = 10.0
    max_speed: float = 60.0
    dis_max_px: float = 200.0
    periodic_calibration: bool = False
    recalibration_samples: int = 6
    align_time_s: float = 1.5
    calibration_speed: float = 40.0
    calibration_time_s: float = 1.0
    settle_time_s: float = 0.5
    min_calibration_px: float = 10.0
    lost_timeout_s: float = 0.6
    feed: str = "raw"
    correction_frame: str = "path"
    substep_px: float = 8.0
    straight_tolerance_deg: float = 10.0

    def __post_init__(self) -> None:
        positive = {"low": 0.0, "low_open": True}
        check_number("update_distance_px (u)", self.update_distance_px, **positive)
        check_number("radius_px (r)", self.radius_px, **positive)
        check_number("min_speed", self.min_speed, low=0.0, high=SPEED_MAX)
        check_number("max_speed", self.max_speed, high=SPEED_MAX, **positive)
        if self.min_speed > self.max_speed:
            raise DriftlabError(f"min_speed {self.min_speed!r} is above max_speed {self.max_speed!r}")
        check_number("dis_max_px", self.dis_max_px, low=self.max_speed, low_open=True)
        check_number("calibration_speed", self.calibration_speed, high=SPEED_MAX, **positive)
        check_number("straight_tolerance_deg", self.straight_tolerance_deg, high=180.0, **positive)
        for name in ("calibration_time_s", "min_calibration_px", "lost_timeout_s", "substep_px"):
            check_number(name, getattr(self, name), **positive)
        check_number("settle_time_s", self.settle_time_s, low=0.0)
        check_number("align_time_s", self.align_time_s, low=0.0)
        check_int("recalibration_samples", self.recalibration_samples, 1)
        check_choice("feed", self.feed, FEEDS)
        check_choice("correction_frame", self.correction_frame, FRAMES)


@dataclass(frozen=True)
class ControlStep:
    """What :meth:`Controller.update` decided for each of N robots at one frame.

    Attributes:
        heading_deg_cw: ``(N,)`` roll heading, RCS degrees clockwise.
        speed: ``(N,)`` roll speed value (0 = stop).
        sampled: ``(N,)`` True where an error sample was completed at this frame.
        residual_error_px, raw_error_px: ``(N, 2)`` the completed samples (NaN elsewhere).
        correction_px: ``(N, 2)`` the learner's correction after this frame.
        lost: ``(N,)`` True where the robot is stopped because its track is lost.
    """

    heading_deg_cw: np.ndarray
    speed: np.ndarray
    sampled: np.ndarray
    residual_error_px: np.ndarray
    raw_error_px: np.ndarray
    correction_px: np.ndarray
    lost: np.ndarray


class _PerRobot:
    """The fields of N :class:`ControllerParams` as ``(N,)`` arrays (``feed_raw``: feed is raw),
    and :data:`KERNEL_PARAMS` as a ``(16, K)`` float table of the K distinct parameter sets with
    each robot's column ``code``.  Each distinct parameter object is read once (a grid of 10,000
    runs has a handful)."""

    def __init__(self, params: Sequence[ControllerParams]) -> None:
        distinct: dict[int, int] = {}
        code = np.fromiter((distinct.setdefault(id(p), len(distinct)) for p in params), dtype=np.intp,
                           count=len(params))
        unique = list({id(p): p for p in params}.values())
        for f in fields(ControllerParams):
            if f.name not in ("feed", "correction_frame"):
                setattr(self, f.name, np.array([getattr(p, f.name) for p in unique])[code])
        self.feed_raw = np.array([p.feed == "raw" for p in unique])[code]
        self.cos_straight = np.cos(np.radians(self.straight_tolerance_deg))
        # The kernel's table: one column per distinct parameter set; ``code`` (N,) is each robot's column.
        self.code = code
        first = np.unique(code, return_index=True)[1]  # a robot of each distinct set
        self.table = np.array([getattr(self, name)[first] for name in KERNEL_PARAMS], dtype=float).reshape(
            len(KERNEL_PARAMS), len(unique))
        self.frames = {p.correction_frame for p in unique}


class Controller:
    """Calibration, speed law, waypoints, error sampling and correction for N robots.

    Args:
        params: the controller's parameters, for all robots or one per robot (so one
            vectorised controller can run a whole grid of settings); the correction frame
            must be the same for all.
        trajectory: the targets, driven in order, cyclically.
        learner: a learner (or :class:`~driftlab.learners.bank.LearnerBank`) for the N robots;
            one without state is reset, one with state (a saved model) is used as it is.
        n_robots: N.
        one_at_a_time: calibrate one robot at a time, the others waiting stopped (a shared
            arena: a calibration roll must not meet another robot, §6.1.3).
    """

    def __init__(self, params: ControllerParams | Sequence[ControllerParams], trajectory: Trajectory,
                 learner, n_robots: int, one_at_a_time: bool = False) -> None:
        n = int(n_robots)
        per_robot = [params] * n if isinstance(params, ControllerParams) else list(params)
        if len(per_robot) != n:
            raise DriftlabError(f"need one ControllerParams or {n} (one per robot), got {len(per_robot)}")
        self._prm = _PerRobot(per_robot)
        if len(self._prm.frames) > 1:
            raise DriftlabError("every robot of one controller must use the same correction_frame")
        self.params = per_robot
        self.one_at_a_time = bool(one_at_a_time)
        self.trajectory = trajectory
        self.learner = learner
        if learner.batch_shape is None:
            learner.reset(n)
        elif learner.batch_shape != (n,):
            raise DriftlabError(f"the learner holds {learner.batch_shape} streams, not ({n},)")
        self.n = n
        self._targets = np.asarray(trajectory.targets_px, dtype=float)
        self._ints = np.zeros((len(INT_ROWS), n), dtype=np.int64)
        self._floats = np.zeros((len(FLOAT_ROWS), n))
        self._pairs = np.zeros((len(PAIR_ROWS), n, 2))
        for rows, block in ((INT_ROWS, self._ints), (FLOAT_ROWS, self._floats), (PAIR_ROWS, self._pairs)):
            for k, name in enumerate(rows):
                setattr(self, name, block[k])
        self.phase[:] = ALIGNING
        self._phase_start_s[:] = np.nan  # NaN: the phase has not begun
        self._position[:] = np.nan
        self._last_seen_s[:] = -np.inf
        self._anchor[:] = np.nan
        self._aim[:] = [1.0, 0.0]
        self._command[:] = [1.0, 0.0]
        self._path = per_robot[0].correction_frame == "path"
        # A transform learner (driftlab.learners.heading) turns and scales the command instead of
        # adding to it, and learns from the displacement each error was measured against.
        self._transform = getattr(learner, "correction_kind", "offset") != "offset"
        self._transform_streams = getattr(learner, "transform_streams", np.ones(n, bool)) if self._transform else None
        self._all_valid = np.ones(n, bool)

    @property
    def positions_px(self) -> np.ndarray:
        """``(N, 2)`` each robot's last seen position (NaN before it was first seen)."""
        return self._position

    @property
    def targets_px(self) -> np.ndarray:
        """``(N, 2)`` each robot's current target."""
        return self._targets[self.target_index]

    def update(self, time_s: float, positions_px: np.ndarray, valid: np.ndarray | None = None) -> ControlStep:
        """Take one camera frame (``(N, 2)`` px, ``valid`` (N,) where detected) and decide.

        The phases, in this order (each a private method): note which robots are seen and which
        are lost; advance the calibration; on the driving robots, accumulate the error sub-steps,
        complete the samples and feed the learner, and move on to the next target; then compute
        every robot's command.
        """
        if fused(self.n):
            return self._update_fused(time_s, positions_px, valid)
        seen, lost = self._observe(time_s, positions_px, valid)
        calibrated = self._calibrate(time_s, seen)
        driving = (self.phase == DRIVING) & seen & ~calibrated
        self._accumulate(driving)
        sampled, residual, raw = self._sample(driving)
        self._advance_targets(driving)
        heading, speed, correction = self._roll_commands(lost)
        return ControlStep(heading, speed, sampled, residual, raw, correction, lost)

    def _update_fused(self, time_s: float, positions_px: np.ndarray, valid: np.ndarray | None) -> ControlStep:
        """:meth:`update` with the fused kernel (:mod:`driftlab.controller.waypoint_kernel`): the
        phases up to the targets in one loop, the learner fed as in :meth:`_sample`, the
        commands in a second loop."""
        import driftlab.controller.waypoint_kernel as waypoint_kernel

        pos = np.ascontiguousarray(positions_px, dtype=float)
        if pos.shape != (self.n, 2):
            raise DriftlabError(f"positions_px must have shape ({self.n}, 2), got {pos.shape}")
        ok = self._all_valid if valid is None else np.ascontiguousarray(valid, dtype=bool)
        prm = self._prm
        n_sampled, sampled, residual, raw, errors, command, lost, u_aim = waypoint_kernel.observe_to_targets(
            float(time_s), pos, ok, prm.table, prm.code, self._targets, self._ints, self._floats, self._pairs,
            self.one_at_a_time, self._path, self._transform)
        if n_sampled:
            # a bank learns without gathering the correction it would return (read just below)
            learn = self.learner.learn if isinstance(self.learner, LearnerBank) else self.learner.update
            if self._transform:
                learn(errors, mask=sampled, command=command)
            else:
                learn(errors, mask=sampled)
        correction = self.learner.correction
        if self._transform:
            transformed = self.learner.apply_transform(u_aim)
            streams = self._transform_streams
        else:
            transformed, streams = u_aim, self._all_valid
        heading, speed = waypoint_kernel.roll_commands(prm.table, prm.code, self._targets, self._ints, self._floats,
                                                       self._pairs, correction, transformed, streams, lost,
                                                       self._path, self._transform)
        return ControlStep(heading, speed, sampled, residual, raw, correction, lost)

    def frame_kernel_state(self) -> tuple | None:
        """The controller's packed state for :func:`driftlab.experiments.arena_sim_kernel.run_frames`
        (its own arrays, updated in place): None for what only :meth:`update` does — one robot
        calibrating at a time, a transform learner."""
        if self.one_at_a_time or self._transform:
            return None
        return (self._prm.table, self._prm.code, self._targets, self._ints, self._floats, self._pairs, self._path,
                self._all_valid)

    def record_passes(self, robots: np.ndarray) -> None:
        """Count completed passes (the experiment's samples, thesis §6.2) toward the periodic
        recalibration: ``robots`` holds one robot index per pass (repeats allowed)."""
        np.add.at(self.passes_since_calibration, np.asarray(robots, dtype=int), 1)

    # --- the phases of one update ------------------------------------------------------------

    def _observe(self, time_s: float, positions_px: np.ndarray,
                 valid: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Keep the last position and time each robot was seen; ``(seen, lost)``, both ``(N,)``."""
        pos = np.asarray(positions_px, dtype=float)
        seen = np.isfinite(pos).all(axis=1) if valid is None else np.asarray(valid, bool) & np.isfinite(pos).all(axis=1)
        self._position[seen] = pos[seen]
        self._last_seen_s[seen] = time_s
        lost = time_s - self._last_seen_s > self._prm.lost_timeout_s
        return seen, lost

    def _calibrate(self, time_s: float, seen: np.ndarray) -> np.ndarray:
        """Calibration (§6.1.3): turn to RCS 0, roll, settle, read γ; ``(N,)`` True where it
        completed at this frame (those robots start driving)."""
        prm, p = self._prm, self._position
        begin = (self.phase == ALIGNING) & np.isnan(self._phase_start_s) & seen
        if self.one_at_a_time:
            busy = (self.phase < DRIVING) & ~np.isnan(self._phase_start_s)
            first = np.flatnonzero(begin)[:1]
            begin = np.zeros(self.n, bool)
            if not busy.any() and first.size:
                begin[first] = True
        self._phase_start_s[begin] = time_s
        aligned = (self.phase == ALIGNING) & (time_s - self._phase_start_s >= prm.align_time_s) & seen
        self.phase[aligned] = CALIBRATING
        self._phase_start_s[aligned] = time_s
        self._origin[aligned] = p[aligned]
        rolled = (self.phase == CALIBRATING) & (time_s - self._phase_start_s >= prm.calibration_time_s)
        self.phase[rolled] = SETTLING
        self._phase_start_s[rolled] = time_s
        settled = (self.phase == SETTLING) & (time_s - self._phase_start_s >= prm.settle_time_s) & seen
        moved = length(p - self._origin) >= prm.min_calibration_px
        done = settled & moved
        self.gamma_rad[done] = heading_offset_rad(self._origin[done], p[done])
        self.calibrations += done
        self.phase[done] = DRIVING
        self.samples_since_calibration[done] = 0
        self.passes_since_calibration[done] = 0
        self._start_sample(done, p)
        retry = settled & ~moved
        self.phase[retry] = ALIGNING
        self._phase_start_s[retry] = np.nan
        return done

    def _accumulate(self, driving: np.ndarray) -> None:
        """Add the error of every completed sub-step of the ``driving`` robots (module docstring);
        a sub-step during which the aim turned is skipped."""
        prm, p = self._prm, self._position
        step = p - self._anchor
        size = length(step)
        sub = driving & (size >= prm.substep_px)
        aim_now = direction(self.targets_px - p)
        straight = (self._aim * aim_now).sum(axis=1) >= np.cos(np.radians(prm.straight_tolerance_deg))
        self._anchor[sub & ~straight] = p[sub & ~straight]  # a turn: skip this sub-step
        sub &= straight
        if sub.any():
            a, c, s, ell = self._aim[sub], self._command[sub], step[sub], size[sub, None]
            if self._path:
                self._acc_residual[sub] += to_path_frame(ell * a - s, a)
                self._acc_raw[sub] += to_path_frame(ell * c - s, a)
            else:
                self._acc_residual[sub] += ell * a - s
                self._acc_raw[sub] += ell * c - s
            if self._transform:  # what each error was measured against: the command, or the aim
                self._acc_command_raw[sub] += to_path_frame(ell * c, a) if self._path else ell * c
                self._acc_command_residual[sub] += to_path_frame(ell * a, a) if self._path else ell * a
            self._travelled[sub] += size[sub]
            self._anchor[sub] = p[sub]

    def _sample(self, driving: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Complete the samples of the ``driving`` robots that travelled ``u`` px and feed the
        learner; ``(sampled (N,), residual (N, 2), raw (N, 2))``, NaN where not sampled."""
        prm = self._prm
        residual, raw = np.full((self.n, 2), np.nan), np.full((self.n, 2), np.nan)
        sampled = driving & (self._travelled >= prm.update_distance_px)
        if sampled.any():
            scale = (prm.update_distance_px[sampled] / self._travelled[sampled])[:, None]
            residual[sampled] = self._acc_residual[sampled] * scale
            raw[sampled] = self._acc_raw[sampled] * scale
            feed = np.where(prm.feed_raw[:, None], raw, residual)
            if self._transform:
                command = np.where(prm.feed_raw[:, None], self._acc_command_raw, self._acc_command_residual)
                per_u = (prm.update_distance_px / np.maximum(self._travelled, 1e-12))[:, None]  # scaled to u px
                command = np.where(sampled[:, None], command * per_u, prm.update_distance_px[:, None] * [1.0, 0.0])
                self.learner.update(np.where(sampled[:, None], feed, 0.0), mask=sampled, command=command)
                self._acc_command_raw[sampled] = 0.0
                self._acc_command_residual[sampled] = 0.0
            else:
                self.learner.update(np.where(sampled[:, None], feed, 0.0), mask=sampled)
            self.samples += sampled
            self.samples_since_calibration += sampled
            self._travelled[sampled] = 0.0
            self._acc_residual[sampled] = 0.0
            self._acc_raw[sampled] = 0.0
        return sampled, residual, raw

    def _advance_targets(self, driving: np.ndarray) -> None:
        """Move the ``driving`` robots within ``r`` of their target on to the next one; with
        ``periodic_calibration``, recalibrate at the trajectory's start."""
        prm = self._prm
        reached = driving & (length(self.targets_px - self._position) <= prm.radius_px)
        self.target_index[reached] = (self.target_index[reached] + 1) % len(self._targets)
        again = reached & prm.periodic_calibration & (self.target_index == 0) \
            & (self.passes_since_calibration >= prm.recalibration_samples)
        self.phase[again] = ALIGNING
        self._phase_start_s[again] = np.nan

    def _roll_commands(self, lost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every robot's roll command: ``(heading_deg_cw (N,), speed (N,), correction (N, 2))``."""
        prm, p = self._prm, self._position
        correction = self.learner.correction
        to_target = self.targets_px - p
        aim = direction(to_target)
        mu = from_path_frame(correction, aim) if self._path else correction
        u = prm.update_distance_px[:, None]
        if self._transform:  # turned and scaled: the same in every frame
            streams = getattr(self.learner, "transform_streams", np.ones(self.n, bool))
            mu = np.where(streams[:, None], self.learner.apply_transform(u * aim) - u * aim, mu)
        # A correction as long as the aim itself would send the robot 45° or more off its
        # target; learned from glitches (tracking jumps, a lagging link), it is capped there.
        mu = mu * np.minimum(1.0, u / np.maximum(length(mu)[:, None], 1e-12))
        forward = u * aim + mu
        theta = atan2(forward[:, 1], forward[:, 0])
        heading = command_heading_deg_cw(theta, self.gamma_rad)
        speed = np.minimum(speed_law(length(to_target), prm.min_speed, prm.max_speed, prm.dis_max_px), prm.max_speed)
        drive_now = self.phase == DRIVING
        # The aim and command in force from now on, for the error of the next sub-step.
        self._aim[drive_now] = aim[drive_now]
        self._command[drive_now] = direction(forward)[drive_now]
        heading = np.where(drive_now, heading, 0.0)  # RCS 0 throughout the calibration
        speed = np.where(self.phase == CALIBRATING, prm.calibration_speed, np.where(drive_now, speed, 0.0))
        speed = np.where(lost | ~np.isfinite(p).all(axis=1), 0.0, speed)
        return heading, speed, correction

    def _start_sample(self, mask: np.ndarray, p: np.ndarray) -> None:
        self._anchor[mask] = p[mask]
        self._travelled[mask] = 0.0
        self._acc_residual[mask] = 0.0
        self._acc_raw[mask] = 0.0
        self._acc_command_raw[mask] = 0.0
        self._acc_command_residual[mask] = 0.0
