"""The ``sphero_main`` node (thesis §6.1.1): loads the trajectory and publishes its targets.

``~trajectory`` is ``default`` (:func:`driftlab.arena.default_trajectory`, the thesis-like
loop) or the path of a CSV file with columns ``x_px,y_px`` (:meth:`Trajectory.from_csv`,
whose m1 and m2 are ``/m1_px`` and ``/m2_px``).  The targets of one cycle go out once, latched,
on ``/trajectory`` (``geometry_msgs/PoseArray``, frame ``arena_px``).

Which target each robot drives to next is the controller's decision
(:class:`driftlab.controller.Controller` advances a robot's target when it is within r), so
:mod:`~driftlab.ros.sphero_calc` publishes each robot's current target on ``/<ns>/target``.
"""

from __future__ import annotations

import rospy
from geometry_msgs.msg import PoseArray

from driftlab.arena import Trajectory, default_trajectory
from driftlab.ros import node
from driftlab.ros.interface import TRAJECTORY_TOPIC, trajectory_msg


def load_trajectory(source: str) -> Trajectory:
    """``default`` or a CSV file of targets (see the module docstring)."""
    if source == "default":
        return default_trajectory()
    m1_px, m2_px = node.measurement_points()
    return Trajectory.from_csv(source, m1_px, m2_px)


class SpheroMain:
    def __init__(self) -> None:
        trajectory = load_trajectory(str(node.param("~trajectory", "default")))
        self._publisher = rospy.Publisher(TRAJECTORY_TOPIC, PoseArray, queue_size=1, latch=True)
        self._publisher.publish(trajectory_msg(rospy.Time.now(), trajectory.targets_px))
        rospy.loginfo(f"published {len(trajectory.targets_px)} targets on {TRAJECTORY_TOPIC}")


def main() -> None:
    node.run_node("sphero_main", SpheroMain)
