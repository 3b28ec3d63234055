"""The real-robot ROS path: ``sphero.launch`` and ``real.launch`` on a real master, with only the
Bluetooth layer replaced — driftlab's ``sphero_driver`` node drives virtual Spheros that speak
spherov2's protocol, reached through the TCP relay (``adapter:=tcp://…``, a ROS parameter).

Needs ROS 1 (``sudo bash tools/install-ros.sh``), or ``DRIFTLAB_SKIP_ROS=1`` to skip.  Waits
are for events (a command reaching the emulated toy, a message), bounded only against a hang.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator

import numpy as np
import pytest

from driftlab.drivers.tcp_relay import TcpRelayServer
from driftlab.drivers.virtual_sphero import VirtualSpheroFleet
from driftlab.robot.fleet import get_floor, get_robot
from driftlab.robot.model import SpheroModel
from test_ros_nodes import WAIT_S, Probe, Publisher, _ros, master, stop_roslaunch, wait_for, warnings  # noqa: F401

ROBOTS = """
[[robot]]
name = "GPR"
colour = "#ff00ff"
bluetooth = "SM-0000"

[[robot]]
name = "WBR"
colour = "#00ffff"
bluetooth = "SM-0001"
"""
MAGENTA, CYAN = (255, 0, 255), (0, 255, 255)


@pytest.fixture
def toys(tmp_path) -> Iterator[tuple[VirtualSpheroFleet, str]]:
    """Two virtual Spheros (GPR's and WBR's motion) moving in real time behind a TCP relay."""
    model = SpheroModel([get_robot("GPR"), get_robot("WBR")], [get_floor("GPR", "carpet"), get_floor("WBR", "carpet")],
                        np.random.default_rng(0), position_cm=np.array([[100.0, 100.0], [200.0, 100.0]]),
                        heading_rad=np.zeros(2))
    with VirtualSpheroFleet(model, ["SM-0000", "SM-0001"]) as fleet, TcpRelayServer(fleet) as relay:
        fleet.start_clock()
        yield fleet, relay.url


@pytest.fixture
def robots_file(tmp_path):
    path = tmp_path / "robots.toml"
    path.write_text(ROBOTS)
    return path


def roslaunch(tmp_path, *args: str) -> subprocess.Popen:
    ros = _ros()
    env = {**os.environ, "ROS_PACKAGE_PATH": str(ros.PACKAGE_DIR), "DRIFTLAB_PYTHON": sys.executable}
    with open(tmp_path / "roslaunch.log", "ab") as log:
        return subprocess.Popen(["roslaunch", "driftlab", *args], env=env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)


def wait_running(launch: subprocess.Popen, condition, what: str) -> None:
    """Wait for ``condition`` while roslaunch runs (a node that died ends it: fail at once, not at the bound)."""
    wait_for(lambda: launch.poll() is not None or condition(), what)
    assert launch.poll() is None, f"roslaunch ended (status {launch.returncode}) before {what}: see roslaunch.log"


def drives(toy) -> list[tuple[int, int]]:
    """``(heading, speed)`` of every roll the toy received, oldest first."""
    return [(c.args["heading"], c.args["speed"]) for c in toy.received("drive_with_heading")]


@pytest.mark.usefixtures("master")
def test_sphero_launch_drives_the_robot_on_cmd_vel_in_its_robots_file_colour(tmp_path, toys, robots_file):
    fleet, url = toys
    gpr = fleet.toys[0]
    probe = Probe({"/rosout": "rosgraph_msgs/Log"})
    launch = roslaunch(tmp_path, "sphero.launch", "robot:=gpr", f"robots_file:={robots_file}", f"adapter:={url}")
    try:
        wait_running(launch, lambda: gpr.main_led == MAGENTA, "the robots file's colour at connect")
        start_cm = gpr.position_cm.copy()
        # heading 90 (RCS, clockwise) at speed 50: linear = (50 sin 90°, 50 cos 90°); and one bad command
        with Publisher(("/sphero_gpr/cmd_vel", "geometry_msgs/Twist", {"linear": {"x": 50.0, "y": 0.0}}),
                       ("/sphero_gpr/cmd_vel", "geometry_msgs/Twist", {"linear": {"x": 300.0, "y": 0.0}}),
                       count=None):
            wait_running(launch, lambda: np.linalg.norm(gpr.position_cm - start_cm) > 10.0, "the robot to roll 10 cm")
            wait_running(launch, lambda: warnings(probe, "/sphero_gpr/sphero_driver"), "the bad command's warning")
        rolls = drives(gpr)
        assert {roll for roll in rolls if roll[1] > 0} == {(90, 50)}  # every roll is the cmd_vel's
        # no more cmd_vel: sphero_ros's cmd_vel timeout stops it
        wait_running(launch, lambda: drives(gpr)[-1][1] == 0, "the cmd_vel timeout's stop")
        with Publisher(("/sphero_gpr/set_color", "std_msgs/ColorRGBA", {"r": 0.0, "g": 0.0, "b": 1.0}), count=1) as p:
            p.wait_published()
            wait_running(launch, lambda: gpr.main_led == (0, 0, 255), "set_color to reach the LED")
    finally:
        try:
            stop_roslaunch(launch, tmp_path / "roslaunch.log")
        finally:
            probe.stop()
    assert drives(gpr)[-1][1] == 0  # stopped at shutdown
    wait_for(lambda: not gpr.connected, "the driver to disconnect")
    assert "speed 300 is above 255" in " ".join(warnings(probe, "/sphero_gpr/sphero_driver"))
    assert fleet.toys[1].connection_attempts == 0  # WBR's toy: not this launch's robot


@pytest.mark.usefixtures("master")
def test_real_launch_connects_every_robot_in_its_colour_and_drives_them(tmp_path, toys, robots_file):
    fleet, url = toys
    launch = roslaunch(tmp_path, "real.launch", "robots:=[GPR, WBR]", "track:=false", f"robots_file:={robots_file}",
                       f"adapter:={url}", f"model_dir:={tmp_path / 'models'}")
    try:
        wait_running(launch, lambda: [toy.main_led for toy in fleet.toys] == [MAGENTA, CYAN], "both LEDs set")
        # a tracker's positions: sphero_calc calibrates GPR first (turn, then roll 1 s at speed 40)
        with Publisher(("/sphero_gpr/position", "geometry_msgs/PointStamped",
                        {"header": {"stamp": "now", "frame_id": "arena_px"}, "point": {"x": 400.0, "y": 400.0}}),
                       count=None):
            wait_running(launch, lambda: any(speed > 0 for _, speed in drives(fleet.toys[0])), "a roll")
    finally:
        stop_roslaunch(launch, tmp_path / "roslaunch.log")
    assert all(drives(toy)[-1][1] == 0 for toy in fleet.toys if drives(toy))  # every robot stopped at the end
    wait_for(lambda: not any(toy.connected for toy in fleet.toys), "the drivers to disconnect")


def test_a_master_started_from_a_script_is_stopped_by_sigterm(tmp_path):
    """A script started without a terminal inherits SIGINT ignored, and rosmaster keeps it so."""
    _ros()
    script = ("import signal, socket\n"
              "signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a non-interactive shell starts a job\n"
              "from driftlab.ros.launch import RosGraph, start_master, stop_master\n"
              "s = socket.socket(); s.bind(('127.0.0.1', 0)); port = s.getsockname()[1]; s.close()\n"
              "master = start_master(f'http://127.0.0.1:{port}')\n"
              "print(stop_master(master))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=WAIT_S)
    assert result.returncode == 0, result.stderr
    assert int(result.stdout) == -signal.SIGTERM  # ended by the SIGTERM, not by the SIGKILL after the timeout
