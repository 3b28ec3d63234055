"""One frame of a driving session for N robots: the controller and the pass detector on the
same detections — the step shared by the simulated arena, ``driftlab drive`` and the ROS
``sphero_calc`` node, so a rule about samples or passes is written once.

Each frame::

    step = session.step(time_s, positions_px, valid)
    step.command   # ControlStep: headings, speeds, completed error samples, corrections (thesis §6.1)
    step.passes    # CompletedPasses: the passes between m1 and m2 completed now (thesis §6.2)

What a sample is: :mod:`driftlab.controller.waypoint`; what a pass is and when one is
impossible: :mod:`driftlab.arena.passes`, :mod:`driftlab.arena.outliers` and ``docs/arena.md``.
A pass's ``index`` counts every pass of the robot, kept or not, from ``pass_counts`` (the
passes of earlier sessions of the run) on.  Every completed pass, kept or not (the robot drove
it either way), is also reported to the controller (:meth:`Controller.record_passes`): the
periodic recalibration counts passes, the thesis's samples (§6.1.3: every six, three cycles).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from driftlab.arena.outliers import OutlierFilter
from driftlab.arena.stream import CompletedPasses, PassStream
from driftlab.arena.trajectory import Trajectory
from driftlab.controller import Controller, ControllerParams
from driftlab.controller.waypoint import DRIVING, ControlStep
from driftlab.errors import DriftlabError


@dataclass(frozen=True)
class SessionStep:
    """What one frame decided and completed (arrays over the N robots, or the k passes)."""

    command: ControlStep
    passes: CompletedPasses


class Session:
    """The controller and the pass stream of N robots, stepped together.

    Args:
        params: the controller's parameters, one for all robots or one per robot; each robot's
            pass regions have its ``radius_px``.
        trajectory: the targets and the measurement points m1, m2.
        learner: the learner (or :class:`~driftlab.learners.bank.LearnerBank`) of the N robots.
        n_robots: N.
        one_at_a_time: calibrate one robot at a time (a shared arena, thesis §6.1.3).
        pass_counts: ``(N,)`` passes completed in earlier sessions (the numbering goes on).
        outlier_filter: what makes a pass impossible (default: :class:`OutlierFilter`'s defaults).
    """

    def __init__(self, params: ControllerParams | Sequence[ControllerParams], trajectory: Trajectory, learner,
                 n_robots: int, *, one_at_a_time: bool = False, pass_counts: Sequence[int] | None = None,
                 outlier_filter: OutlierFilter | None = None) -> None:
        self.controller = Controller(params, trajectory, learner, n_robots, one_at_a_time=one_at_a_time)
        n = self.controller.n
        radius = np.array([p.radius_px for p in self.controller.params])
        self.stream = PassStream(trajectory, radius, n, outlier_filter or OutlierFilter())
        if pass_counts is not None:
            counts = np.asarray(pass_counts, dtype=int)
            if counts.shape != (n,) or (counts < 0).any():
                raise DriftlabError(f"pass_counts must be {n} counts >= 0, got {list(pass_counts)!r}")
            self.stream.count[:] = counts
        self.last_pass_px = np.full(n, np.nan)

    @property
    def n(self) -> int:
        return self.controller.n

    @property
    def samples(self) -> np.ndarray:
        """``(N,)`` error samples fed to the learner in this session."""
        return self.controller.samples

    @property
    def pass_counts(self) -> np.ndarray:
        """``(N,)`` passes completed, kept or not, earlier sessions included."""
        return self.stream.count.copy()

    @property
    def calibrating(self) -> np.ndarray:
        """``(N,)`` True while a robot turns, rolls or settles for its calibration."""
        return self.controller.phase < DRIVING

    def step(self, time_s: float, positions_px: np.ndarray, valid: np.ndarray | None = None) -> SessionStep:
        """Take one camera frame: ``(N, 2)`` positions (px) and ``valid`` (N,) where detected."""
        command = self.controller.update(time_s, positions_px, valid)
        passes = self.stream.update(time_s, positions_px, valid)
        if len(passes):
            self.controller.record_passes(passes.robot)
            kept = ~passes.impossible
            self.last_pass_px[passes.robot[kept]] = passes.d_px[kept]
        return SessionStep(command, passes)
