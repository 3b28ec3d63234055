"""What every driftlab node shares: start-up, the graph's parameters, rejecting bad messages,
the master watchdog, and a bounded exit."""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import rosgraph
import rospy

from driftlab.arena import M1_PX, M2_PX
from driftlab.errors import DriftlabError
from driftlab.ros.interface import namespace

#: How often the watchdog asks the master whether it is alive, and how many misses end the node.
WATCHDOG_PERIOD_S = 0.5
WATCHDOG_MISSES = 2
#: How long a node may take to exit once its spin has returned (its shutdown hooks have run by
#: then), s: :func:`exit_when_stuck`.
EXIT_GRACE_S = 5.0
#: The thesis's arena floor (§6.2), the default of ``/floor``.
DEFAULT_FLOOR = "carpet"


def run_node(name: str, build: Callable[[], object], watch_master: bool = True) -> None:
    """Start the node ``name``, build it, and spin until shutdown (its own ``spin()`` if it has one).

    A :class:`DriftlabError` while building (a bad parameter, an unreadable file) is logged
    as one fatal line and ends the process with status 2.  With ``watch_master`` the node
    shuts down when the master has been unreachable for ``WATCHDOG_MISSES`` checks: its
    connections to other nodes would outlive the master, but nothing could join or restart.
    """
    rospy.init_node(name, argv=sys.argv)
    try:
        node = build()
    except DriftlabError as error:
        rospy.logfatal(str(error))
        sys.exit(2)
    if watch_master:
        threading.Thread(target=_watch_master, name="master-watchdog", daemon=True).start()
    getattr(node, "spin", rospy.spin)()
    exit_when_stuck(EXIT_GRACE_S)


def exit_when_stuck(grace_s: float) -> None:
    """End the process ``grace_s`` seconds from now if it is still alive then.

    Called once a node has shut down (its spin returned, rospy's shutdown hooks — the stop
    commands to the robots among them — have run).  rospy leaves threads that are not daemons
    behind (a publisher's queued connection writes from one, and blocks while the subscriber at
    the other end does not read); the interpreter waits for them at exit, and rospy's own SIGINT
    and SIGTERM handlers do nothing once shutdown has begun, so roslaunch had to SIGKILL such a
    node.  A daemon thread (it runs while the interpreter waits) ends it with status 0 instead,
    after a warning on stderr.
    """
    def end() -> None:
        time.sleep(grace_s)
        sys.stderr.write(f"[{rospy.get_name()}] library threads still running {grace_s:g} s after shutdown: "
                         "exiting\n")
        sys.stderr.flush()
        sys.stdout.flush()
        os._exit(0)

    threading.Thread(target=end, name="exit-when-stuck", daemon=True).start()


def _watch_master() -> None:
    misses = 0
    while not rospy.is_shutdown():
        time.sleep(WATCHDOG_PERIOD_S)
        misses = 0 if rosgraph.is_master_online() else misses + 1
        if misses >= WATCHDOG_MISSES:
            rospy.logerr("the ROS master is gone: shutting down")
            rospy.signal_shutdown("the ROS master is gone")


def reject(source: str, error: DriftlabError) -> None:
    """Log a message that was dropped because of a bad value (identical lines at most once a second)."""
    rospy.logwarn_throttle_identical(1.0, f"rejected a message on {source}: {error}")


def param(name: str, default: Any) -> Any:
    """A parameter (``~name`` private, ``/name`` global), or ``default``."""
    return rospy.get_param(name, default)


def robots() -> list[str]:
    """The robots of the graph, ``/robots`` (a non-empty list of names, e.g. ``[GPR, WBR]``)."""
    names = param("/robots", None)
    if not isinstance(names, list) or not names:
        raise DriftlabError(f"/robots must be a non-empty list of robot names, got {names!r}")
    for name in names:
        namespace(name)
    if len(set(n.upper() for n in names)) != len(names):
        raise DriftlabError(f"/robots names a robot twice: {names!r}")
    return [n.upper() for n in names]


def floor() -> str:
    """The floor the robots drive on, ``/floor``."""
    return str(param("/floor", DEFAULT_FLOOR))


def measurement_points() -> tuple[tuple[float, float], tuple[float, float]]:
    """``(m1_px, m2_px)`` from ``/m1_px`` and ``/m2_px`` (default: the thesis's, §6.2)."""
    return tuple(param("/m1_px", list(M1_PX))), tuple(param("/m2_px", list(M2_PX)))
