"""The ``tracking`` node (thesis §6.1.1): each robot's position in px on ``/<ns>/position``.

Where positions come from is pluggable: a *source* (``~source``, a key of :data:`SOURCES`) is
a class whose ``start(emit, reject)`` arranges for ``emit(namespace, stamp, x_px, y_px)`` to be
called for every detection (and ``reject(where, error)`` for one it cannot read).  This node
checks each detection — a known robot, finite coordinates, a time after the robot's previous
one — before publishing it; a bad one is logged (``rospy.logwarn``) and dropped.

Sources:

- ``sim``: the simulated camera of :mod:`~driftlab.ros.sim_sphero`, its
  ``/sim_sphero/pose`` topic (``~sim_topic``);
- an OpenCV tracker on the camera's frames is the next one to plug in here.
"""

from __future__ import annotations

from collections.abc import Callable

import rospy
from geometry_msgs.msg import PointStamped

from driftlab.errors import DriftlabError
from driftlab.ros import node
from driftlab.ros.interface import SIM_POSE_TOPIC, namespace, position_from_msg, position_msg, topic

Emit = Callable[[str, rospy.Time, float, float], None]


class SimPoseSource:
    """Detections from sim_sphero's camera: ``header.frame_id`` names the robot's namespace."""

    def __init__(self) -> None:
        self.topic = node.param("~sim_topic", SIM_POSE_TOPIC)

    def start(self, emit: Emit, reject: Callable[[str, DriftlabError], None]) -> None:
        def on_pose(msg: PointStamped) -> None:
            try:
                emit(msg.header.frame_id, *position_from_msg(msg))
            except DriftlabError as error:
                reject(self.topic, error)

        rospy.Subscriber(self.topic, PointStamped, on_pose, queue_size=100)


SOURCES: dict[str, type] = {"sim": SimPoseSource}


class Tracking:
    """Checks every detection of a source and publishes it on its robot's ``position`` topic."""

    def __init__(self) -> None:
        names = node.robots()
        self._publishers = {namespace(r): rospy.Publisher(topic(r, "position"), PointStamped, queue_size=100)
                            for r in names}
        self._last_stamp = dict.fromkeys(self._publishers, rospy.Time())
        source = node.param("~source", "sim")
        if source not in SOURCES:
            raise DriftlabError(f"~source must be one of {', '.join(SOURCES)}, got {source!r}")
        SOURCES[source]().start(self._emit, node.reject)

    def _emit(self, ns: str, stamp: rospy.Time, x_px: float, y_px: float) -> None:
        if ns not in self._publishers:
            raise DriftlabError(f"unknown robot namespace {ns!r}, expected one of {', '.join(self._publishers)}")
        if stamp <= self._last_stamp[ns]:
            raise DriftlabError(f"{ns} detection at {stamp.to_sec():.3f} s is not after the previous one")
        self._last_stamp[ns] = stamp
        self._publishers[ns].publish(position_msg(stamp, x_px, y_px))


def main() -> None:
    node.run_node("tracking", Tracking)
