"""The ``sphero_calc`` node (thesis §6.1.1): the controller and the learners.

A thin shell over :class:`driftlab.controller.Controller`.  It waits for the targets on
``/trajectory``, then, for every position on ``/<ns>/position``, updates the controller with
that robot's detection and publishes the robot's forward vector on ``/<ns>/cmd_vel`` — one
command per position, so a robot the camera has lost gets none and the driver's
``cmd_vel`` timeout stops it.  Each robot has its own learner (a
:class:`~driftlab.learners.bank.LearnerBank` of one learner per robot).

Each position is one frame of a :class:`~driftlab.session.Session` (the controller and the
pass detector that ``driftlab drive`` and the simulated arena use) in which only that robot
was seen.  After every error sample the robot's learner is saved in the model store, and
every completed pass (thesis §6.2, impossible ones removed) is appended to ``passes.csv``, both
in the model directory (a :class:`~driftlab.run_directory.RunDirectory`), *before* anything
about them is published: a sample that was published is on disk, whenever the node is
killed.  On shutdown (SIGINT, the master gone) it first commands every robot to stop.

Parameters (private, ``~name``), with the thesis's defaults (Table 6.1):

- ``update_distance`` (u, 50 px), ``radius`` (r, 50 px), ``min_speed`` (10), ``max_speed``
  (60), and every other field of :class:`~driftlab.controller.ControllerParams` by its name
  (``periodic_calibration``, ``feed``, ``lost_timeout_s``, …);
- ``learner`` (``atc``; or ``default``, ``aia``, ``iam``), ``alpha`` and ``training_size``
  (the learner's own defaults when unset: α 0.5 / 0.1, |M| 30);
- ``model_dir`` (``$ROS_HOME/driftlab``): where learners (``models.sqlite``) and
  ``passes.csv`` are kept; a robot starts from its saved learner on this floor by the model
  store's policy (:meth:`driftlab.model_store.ModelStore.learner_for`: the same learner with
  the same parameters continues, another one is an error) unless ``replace_model`` (false)
  is set; ``resume`` (true): false starts every robot afresh, as ``replace_model`` does.

Global: ``/robots``, ``/floor`` (the saved learners are per floor), ``/m1_px``, ``/m2_px``.
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from pathlib import Path

import numpy as np
import rospkg
import rospy
from geometry_msgs.msg import PointStamped, PoseArray, Twist, Vector3Stamped

from driftlab.arena import Track, Trajectory, detect_passes
from driftlab.controller import ControllerParams
from driftlab.errors import DriftlabError
from driftlab.learners import Learner, make_learner
from driftlab.learners.bank import LearnerBank
from driftlab.model_store import ModelStore
from driftlab.ros import node
from driftlab.ros.interface import (
    TRAJECTORY_TOPIC,
    position_from_msg,
    position_msg,
    targets_from_msg,
    topic,
    twist_from_command,
    vector_msg,
)
from driftlab.run_directory import RunDirectory
from driftlab.session import Session

#: ROS parameter names of the ControllerParams fields that the thesis names differently.
ROS_NAMES = {"update_distance_px": "update_distance", "radius_px": "radius"}
#: Time given to the stop commands to leave before the node goes down, s (wall clock).
STOP_FLUSH_S = 0.2


def controller_params() -> ControllerParams:
    """The controller's parameters from ``~update_distance``, ``~radius``, ``~<field>``."""
    values = {}
    for field in dataclasses.fields(ControllerParams):
        name = "~" + ROS_NAMES.get(field.name, field.name)
        if rospy.has_param(name):
            values[field.name] = rospy.get_param(name)
    return ControllerParams(**values)


class SpheroCalc:
    def __init__(self) -> None:
        self.robots = node.robots()
        self.floor = node.floor()
        self.params = controller_params()
        self.m1_px, self.m2_px = node.measurement_points()
        self.model_dir = Path(node.param("~model_dir", os.path.join(rospkg.get_ros_home(), "driftlab")))
        self.model_dir.mkdir(parents=True, exist_ok=True)
        self.run = RunDirectory(self.model_dir)
        self.store = ModelStore(self.model_dir / "models.sqlite")
        self.bank = LearnerBank(self._learners(), np.arange(len(self.robots)))
        self.session: Session | None = None
        self._lock = threading.Lock()
        self._stopped = False
        self._last_stamp = [rospy.Time()] * len(self.robots)
        self._target = [None] * len(self.robots)
        self._passes = self.run.open_passes([self.floor, self.params.periodic_calibration,
                                             self.params.update_distance_px, self.params.radius_px,
                                             self.bank.learners[0].name, self.params.feed])

        def publishers(name: str, kind: type, latch: bool = False) -> list[rospy.Publisher]:
            return [rospy.Publisher(topic(r, name), kind, queue_size=10, latch=latch) for r in self.robots]

        self._cmd_vel = publishers("cmd_vel", Twist)
        self._target_pub = publishers("target", PointStamped, latch=True)
        self._raw_pub = publishers("raw_error", Vector3Stamped)
        self._residual_pub = publishers("residual_error", Vector3Stamped)
        self._correction_pub = publishers("correction", Vector3Stamped)
        rospy.on_shutdown(self._stop_robots)
        rospy.Subscriber(TRAJECTORY_TOPIC, PoseArray, self._on_trajectory, queue_size=1)
        for i, robot in enumerate(self.robots):
            rospy.Subscriber(topic(robot, "position"), PointStamped, self._on_position, callback_args=i,
                             queue_size=100)

    def _learners(self) -> list[Learner]:
        """One learner per robot, by the model store's policy (module docstring)."""
        name = str(node.param("~learner", "atc"))
        options = {k: node.param(f"~{k}", None) for k in ("alpha", "training_size")}
        options = {k: v for k, v in options.items() if v is not None}
        replace = bool(node.param("~replace_model", False)) or not bool(node.param("~resume", True))
        learners = [self.store.learner_for(robot, self.floor, make_learner(name, **options), replace=replace)
                    for robot in self.robots]
        summary = ", ".join(f"{r} {learner!r} ({int(learner.count[0])} samples)"
                            for r, learner in zip(self.robots, learners))
        rospy.loginfo(f"learners: {summary}")
        return learners

    def _on_trajectory(self, msg: PoseArray) -> None:
        try:
            targets = targets_from_msg(msg)
            trajectory = Trajectory(targets, targets, targets, self.m1_px, self.m2_px)
            detect_passes(Track([0.0], [self.m1_px]), trajectory, self.params.radius_px)  # checks r against m1–m2
        except DriftlabError as error:
            node.reject(TRAJECTORY_TOPIC, error)
            return
        with self._lock:
            self.session = Session(self.params, trajectory, self.bank, len(self.robots),
                                   pass_counts=self.run.pass_counts(self.robots))
        rospy.loginfo(f"driving {len(targets)} targets")

    def _on_position(self, msg: PointStamped, i: int) -> None:
        source = topic(self.robots[i], "position")
        try:
            stamp, x_px, y_px = position_from_msg(msg)
            with self._lock:
                if stamp <= self._last_stamp[i]:
                    raise DriftlabError(f"position at {stamp.to_sec():.3f} s is not after the previous one")
                if self.session is not None and not self._stopped:
                    self._last_stamp[i] = stamp
                    self._control(i, stamp, x_px, y_px)
        except DriftlabError as error:
            node.reject(source, error)

    def _control(self, i: int, stamp: rospy.Time, x_px: float, y_px: float) -> None:
        n = len(self.robots)
        time_s = stamp.to_sec()
        positions = np.full((n, 2), np.nan)
        positions[i] = x_px, y_px
        valid = np.arange(n) == i
        frame = self.session.step(time_s, positions, valid)
        step = frame.command
        if not self._stopped:  # else the shutdown's stops went out while this frame was computed
            self._cmd_vel[i].publish(twist_from_command(float(step.heading_deg_cw[i]), float(step.speed[i])))

        target = tuple(self.session.controller.targets_px[i])
        if target != self._target[i]:
            self._target[i] = target
            self._target_pub[i].publish(position_msg(stamp, *target))

        self._passes.write(self.robots, frame.passes)  # impossible ones (a tracking jump, §6.2) are left out
        if step.sampled[i]:
            self.store.save(self.robots[i], self.floor, self.bank.learners[i])
            self._raw_pub[i].publish(vector_msg(stamp, *step.raw_error_px[i]))
            self._residual_pub[i].publish(vector_msg(stamp, *step.residual_error_px[i]))
            self._correction_pub[i].publish(vector_msg(stamp, *step.correction_px[i]))

    def _stop_robots(self) -> None:
        """Command every robot to stop, before the node goes down.

        It does not wait for the lock: a position callback that is busy (numba compiling a
        kernel on its first call takes seconds on a loaded machine) would hold the stop back.
        The flag is set first and :meth:`_control` reads it again before it publishes; the stops
        are sent again after the flush, past a command that had read the flag just before."""
        self._stopped = True
        for _ in range(2):
            for publisher in self._cmd_vel:
                publisher.publish(Twist())
            time.sleep(STOP_FLUSH_S / 2)


def main() -> None:
    node.run_node("sphero_calc", SpheroCalc)
