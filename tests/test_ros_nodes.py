"""driftlab's ROS nodes: the driver contract, the store, and the graph on a real ROS master
(Debian's rosmaster) with simulated Spheros.

Needs ROS 1 (``sudo bash tools/install-ros.sh``); without it these tests fail, unless
``DRIFTLAB_SKIP_ROS=1`` is set.  Each test starts its own master on a free port.

Topics are watched by a *probe*: this file run as a script (``python test_ros_nodes.py probe
TOPIC=TYPE …``) in a subprocess, printing every message as a JSON line, which the tests read.
``… publish MESSAGES COUNT`` publishes messages (a JSON list of ``[topic, type, fields]``) the
way a foreign node would.

Every wait is for an event — a message, a file, a node's exit — in the graph's simulated time
where time matters, bounded only against a hang (``WAIT_S``); nothing is asserted to happen
within some time, and a negative assertion looks only at what came before a later event.
"""

from __future__ import annotations

import _thread
import csv
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
import xmlrpc.client
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from driftlab.arena import Track, default_trajectory, detect_passes
from driftlab.errors import DriftlabError
from driftlab.learners import learner_from_dict
from waiting import wait_until

WAIT_S = 120.0  # a safety net against a hung graph (tens of simulated seconds), not a speed limit
TIME_SCALE = 4.0
WARN = 4  # rosgraph_msgs/Log level
#: A robot is at rest when its camera positions over this many simulated seconds lie within
#: ``STILL_PX`` of each other (the simulated camera's noise: 1 px per axis; 0 without noise).
STILL_WINDOW_S, STILL_PX = 2.0, 8.0
#: At rest: the medians of its first and last second of frames differ by less than this (each a median
#: of 30 frames of 1 px noise: their difference has a standard deviation of 0.32 px, so 1.5 px is
#: 4.7 σ), and no frame lies farther than this from the median of all (6 σ).
DRIFT_PX, OUTLIER_PX = 1.5, 6.0


def saved_model(models, robot, floor):
    """The learner ``sphero_calc`` saved for ``robot`` on ``floor`` (the CLI's model store)."""
    from driftlab.model_store import ModelStore

    stored = ModelStore(models / "models.sqlite").get(robot, floor)
    assert stored is not None, f"no model of {robot} on {floor} in {models}"
    return stored.state


def saved_count(models, robot, floor) -> int:
    """How many samples the saved learner of ``robot`` has, 0 while there is none (yet)."""
    try:
        return int(sum(learner_from_dict(saved_model(models, robot, floor)).count))
    except (AssertionError, sqlite3.Error, DriftlabError):  # no model yet, or the store is being created
        return 0


def _ros():
    try:
        import driftlab.ros
    except DriftlabError as error:
        if os.environ.get("DRIFTLAB_SKIP_ROS") == "1":
            pytest.skip(f"DRIFTLAB_SKIP_ROS=1: {error}")
        pytest.fail(f"{error} (or set DRIFTLAB_SKIP_ROS=1 to skip the ROS tests)", pytrace=False)
    return driftlab.ros


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Master:
    uri: str
    process: subprocess.Popen


@pytest.fixture
def master(tmp_path, monkeypatch):
    """A real ROS master on a free port; ROS_MASTER_URI and ROS_HOME point the subprocesses at it."""
    ros = _ros()
    uri = f"http://127.0.0.1:{_free_port()}"
    monkeypatch.setenv("ROS_MASTER_URI", uri)
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "ros_home"))
    process = ros.start_master(uri, tmp_path / "rosmaster.log")
    yield Master(uri, process)
    ros.stop_master(process)


class Probe:
    """Watches topics from a subprocess node; ``messages(topic)`` are the ``data`` dicts so far."""

    def __init__(self, topics: dict[str, str]) -> None:
        args = [f"{name}={kind}" for name, kind in topics.items()]
        self._process = subprocess.Popen([sys.executable, __file__, "probe", *args], stdout=subprocess.PIPE,
                                         text=True, env=dict(os.environ))
        self._lines: list[dict] = []
        self._ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        assert self._ready.wait(WAIT_S), "the probe did not start"

    def _read(self) -> None:
        for line in self._process.stdout:
            if line.strip() == "ready":
                self._ready.set()
            else:
                self._lines.append(json.loads(line))

    def messages(self, topic: str, publisher: str | None = None) -> list[dict]:
        """The messages on ``topic`` so far (from the node ``publisher`` only, if given)."""
        return [m["data"] for m in list(self._lines) if m["topic"] == topic and publisher in (None, m["from"])]

    def stop(self) -> None:
        self._process.send_signal(signal.SIGINT)
        self._process.wait(WAIT_S)


def wait_for(condition, what: str) -> None:
    assert wait_until(condition, WAIT_S), f"timed out waiting for {what}"


#: How long roslaunch gets to stop its nodes after SIGINT: it escalates to SIGTERM after 15 s and
#: to SIGKILL 2 s later, per node, with three killer threads (roslaunch.pmon), so it always ends
#: by then.  Whether a node needed more than SIGINT is told by its log (:func:`stop_roslaunch`).
ROSLAUNCH_STOP_S = 60.0


def stop_roslaunch(launch: subprocess.Popen, log_path: Path) -> None:
    """Ctrl-C roslaunch and check that it ended cleanly, the nodes that command robots on their SIGINT."""
    ros = _ros()
    status = ros.launch.stop_process(launch, ROSLAUNCH_STOP_S)
    log = log_path.read_text(errors="replace")
    tail = "\n".join(log.splitlines()[-30:])
    assert status == 0, f"roslaunch ended with status {status}; its log ends:\n{tail}"
    # the nodes that command robots must stop on SIGINT (sphero_calc sends the stops first); the
    # simulated robots' node has needed SIGKILL once on a loaded machine (not diagnosed): not asserted
    stuck = [line for line in log.splitlines() if "escalating to SIGTERM" in line
             and ("sphero_calc" in line or "sphero_driver" in line)]
    assert not stuck, f"a node that commands robots did not stop on SIGINT; roslaunch's log ends:\n{tail}"


class Publisher:
    """A foreign node publishing each ``(topic, type, fields)`` every 0.1 s, ``count`` times (or,
    with ``count=None``, until it is stopped).

    It starts once every subscriber the master knows of is connected, and it stays up until
    :meth:`stop` (the end of the ``with`` block), so that nothing it published is lost when it exits.
    """

    def __init__(self, *messages: tuple[str, str, dict], count: int | None = 3) -> None:
        self._process = subprocess.Popen([sys.executable, __file__, "publish", json.dumps(messages), str(count or 0)],
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                         env=dict(os.environ))

    def wait_published(self) -> None:
        """Block until all ``count`` rounds were published."""
        assert self._process.stdout.readline().strip() == "published", "the publisher failed"

    def stop(self) -> None:
        self._process.stdin.close()
        assert self._process.wait(WAIT_S) == 0, "the publisher failed"

    def __enter__(self) -> Publisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def master_publishers(master: Master, topic: str) -> list[str]:
    """The nodes the master lists as publishing ``topic``."""
    _, _, (publishers, _, _) = xmlrpc.client.ServerProxy(master.uri).getSystemState("/test")
    return next((nodes for name, nodes in publishers if name == topic), [])


def warnings(probe: Probe, node: str) -> list[str]:
    return [m["msg"] for m in probe.messages("/rosout") if m["level"] == WARN and m["name"] == node]


def xy(messages: list[dict]) -> np.ndarray:
    return np.array([(m["point"]["x"], m["point"]["y"]) for m in messages]).reshape(-1, 2)


def published(probe: Probe, topic: str) -> int:
    """How many messages the publisher of ``topic`` has sent, by the newest one the probe has:
    rospy numbers a publisher's messages in their headers' ``seq`` from 1.  (Not how many the probe
    has: one that lags under load loses some to the publisher's queue, which is ROS's, not a lost
    sample of the node's.)"""
    return max((m["header"]["seq"] for m in probe.messages(topic)), default=0)


def sim_track(probe: Probe, ns: str) -> tuple[np.ndarray, np.ndarray]:
    """The simulated camera's frames of one robot: times (T,) and positions (T, 2)."""
    poses = [m for m in probe.messages("/sim_sphero/pose") if m["header"]["frame_id"] == ns]
    return np.array([m["header"]["stamp"] for m in poses]), xy(poses)


def at_rest_from(probe: Probe, ns: str, after_s: float, still_px: float = STILL_PX) -> float | None:
    """The simulated time from which robot ``ns`` has been at rest, if the camera's last
    ``STILL_WINDOW_S`` all came after ``after_s`` and show it at rest; else None."""
    time_s, position = sim_track(probe, ns)
    if len(time_s) == 0 or time_s[-1] - STILL_WINDOW_S <= after_s:
        return None
    start = time_s[-1] - STILL_WINDOW_S
    return start if np.ptp(position[time_s >= start], axis=0).max() < still_px else None


def assert_still(time_s: np.ndarray, position: np.ndarray, from_s: float) -> None:
    """The robot did not move from ``from_s`` on, but for the camera's noise (1 px per axis): the
    medians of its first and its last simulated second of frames agree to :data:`DRIFT_PX` (a robot
    creeping by more than that shows), and no frame is more than :data:`OUTLIER_PX` from the median
    of them all (a jump).

    Not the range of every frame: the probe records until the graph has stopped, often a thousand
    frames after the rest began, and the range of a thousand 1 px Gaussian samples exceeds 8 px in
    about one run in two hundred per axis (it once failed CI so)."""
    still = position[time_s >= from_s]
    t = time_s[time_s >= from_s]
    assert t[-1] - t[0] >= STILL_WINDOW_S, f"only {t[-1] - t[0]:.1f} s at rest"  # wait_at_rest waits 3
    first, last = still[t <= t[0] + 1.0], still[t >= t[-1] - 1.0]
    drift_px = np.abs(np.median(last, axis=0) - np.median(first, axis=0)).max()
    assert drift_px < DRIFT_PX, f"moved {drift_px:.2f} px while at rest"
    off_px = np.abs(still - np.median(still, axis=0)).max()
    assert off_px < OUTLIER_PX, f"a frame {off_px:.2f} px off the rest position"


def wait_at_rest(probe: Probe, ns: str, after_s: float, still_px: float = STILL_PX) -> float:
    """Wait until robot ``ns`` is at rest after ``after_s`` and a further simulated second has
    passed; the time from which it was at rest."""
    wait_for(lambda: at_rest_from(probe, ns, after_s, still_px) is not None, f"{ns} to come to rest")
    rest_s = at_rest_from(probe, ns, after_s, still_px) or after_s
    wait_for(lambda: sim_track(probe, ns)[0][-1] > rest_s + STILL_WINDOW_S + 1.0, "a further simulated second")
    return rest_s


def read_passes(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# -------------------------------------------------------------- without a master: the pieces

def test_driftlab_ros_appends_debians_ros_packages_to_the_path_last():
    ros = _ros()
    code = ("import sys, driftlab\n"
            f"assert {str(ros.DEBIAN_DIST_PACKAGES)!r} not in sys.path\n"
            "import driftlab.ros, rospy\n"
            "print(sys.path.index(str(driftlab.ros.DEBIAN_DIST_PACKAGES)) == len(sys.path) - 1, rospy.__file__)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", str(ros.DEBIAN_DIST_PACKAGES / "rospy" / "__init__.py")]


def test_a_node_held_by_a_leftover_thread_exits_after_the_grace_time():
    """A thread that is not a daemon and never ends (as rospy's queued publisher connection can be,
    writing to a subscriber that does not read) keeps the interpreter from exiting; once a node
    has shut down, exit_when_stuck ends the process with status 0 and says so on stderr."""
    _ros()
    code = ("import threading, time, driftlab.ros\n"
            "from driftlab.ros.node import exit_when_stuck\n"
            "threading.Thread(target=time.sleep, args=(600,)).start()\n"
            "exit_when_stuck(0.5)\n")
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=WAIT_S)
    assert done.returncode == 0 and "still running 0.5 s after shutdown: exiting" in done.stderr, done.stderr
    assert time.monotonic() - start < WAIT_S / 2
    clean = subprocess.run([sys.executable, "-c", "import driftlab.ros\nfrom driftlab.ros.node import exit_when_stuck\n"
                            "exit_when_stuck(60)\nprint('done')"], capture_output=True, text=True, timeout=WAIT_S)
    assert clean.returncode == 0 and clean.stdout == "done\n" and "exiting" not in clean.stderr  # no wait, no word


@pytest.mark.parametrize("heading_deg_cw", [0, 1, 45, 90, 179, 180, 270, 359])
@pytest.mark.parametrize("speed", [0.5, 25.5, 60.5, 255.0])
def test_cmd_vel_round_trips_through_the_drivers_reading(heading_deg_cw, speed):
    _ros()
    from driftlab.ros.interface import command_from_twist, twist_from_command

    # The driver truncates both to integers.
    assert command_from_twist(twist_from_command(heading_deg_cw + 0.5, speed)) == (heading_deg_cw, int(speed))
    assert command_from_twist(twist_from_command(heading_deg_cw, 0.0)) == (0, 0)  # a stop


@pytest.mark.parametrize("x, y, message", [
    (255.0, 1.0, "speed 255.002 is above 255"),
    (float("nan"), 0.0, "is not finite"),
    (0.0, float("inf"), "is not finite"),
])
def test_bad_cmd_vel_values_raise(x, y, message):
    _ros()
    from geometry_msgs.msg import Twist

    from driftlab.ros.interface import command_from_twist

    msg = Twist()
    msg.linear.x, msg.linear.y = x, y
    with pytest.raises(DriftlabError, match=message):
        command_from_twist(msg)


# ------------------------------------------------------------------------------- the tests

# GPR with the largest wheel mismatch RobotParams allows (0.2; the fleet's is 0.03): a large
# systematic error, which the calibration roll only partly absorbs (it absorbs most of a small
# one); WBR as the fleet has it.
ROBOTS = ("GPR", "WBR")
# GPR with a large wheel mismatch, and without the fleet's heading-reference drift and latency
# (which make the error it learns change through a run), so that what it learns is its mismatch.
ROBOT_PARAMS = {"GPR": {"wheel_mismatch": 0.2, "rcs_drift_deg_min": 0.0, "rcs_drift_sd_deg_min": 0.0,
                        "command_latency_s": 0.0, "heading_gain_per_s": 2.0}}
NO_REFLECTIONS = {"reflection_probability": 0.0}  # a jump of the camera would look like motion
ALPHA = 0.05  # IAM's step: a long memory, so the final correction is a precise estimate
SAMPLES = 120
SKIPPED_SAMPLES = 10  # the approach from the start position


def test_graph_learns_saves_and_stops_when_the_controller_is_killed(master, tmp_path):
    from driftlab.ros.interface import namespace

    ros = _ros()
    topics = {"/sim_sphero/pose": "geometry_msgs/PointStamped"}
    for r in ROBOTS:
        ns = namespace(r)
        topics |= {f"/{ns}/target": "geometry_msgs/PointStamped", f"/{ns}/cmd_vel": "geometry_msgs/Twist",
                   f"/{ns}/position": "geometry_msgs/PointStamped",
                   f"/{ns}/raw_error": "geometry_msgs/Vector3Stamped",
                   f"/{ns}/correction": "geometry_msgs/Vector3Stamped"}
    probe = Probe(topics)
    models = tmp_path / "models"
    graph = ros.RosGraph(ROBOTS, "carpet", "iam", alpha=ALPHA, model_dir=models, time_scale=TIME_SCALE,
                         sim={"robot_params": ROBOT_PARAMS, "camera": NO_REFLECTIONS},
                         master_uri=master.uri, log_dir=tmp_path / "logs").start()
    try:
        passes_csv = models / "passes.csv"

        def enough() -> bool:
            rows = read_passes(passes_csv) if passes_csv.exists() else []
            return all(sum(row["robot"] == r for row in rows) >= 2
                       and len(probe.messages(f"/{namespace(r)}/correction")) >= SAMPLES for r in ROBOTS)

        wait_for(enough, f"two passes and {SAMPLES} error samples per robot")
        assert graph.exited() == {}
        graph.processes["sphero_calc"].send_signal(signal.SIGKILL)
        graph.processes["sphero_calc"].wait()
        # the camera's last frame the probe had at the kill: the kill came at or after it
        killed_at = {r: sim_track(probe, namespace(r))[0][-1] for r in ROBOTS}
        # the robots stop without a controller (the driver's cmd_vel timeout; how fast is not
        # asserted here: benchmarks/bench_ros_latency.py)
        rest_from = {r: wait_at_rest(probe, namespace(r), killed_at[r]) for r in ROBOTS}
        # every sample saved before the kill was published, and the probe sees the last of them
        # (saved before published: at most a sample or two were saved but not published when it
        # was killed)
        saved_samples = {r: saved_count(models, r, "carpet") for r in ROBOTS}
        sent = {r: lambda r=r: published(probe, f"/{namespace(r)}/correction") for r in ROBOTS}
        if not wait_until(lambda: all(sent[r]() >= saved_samples[r] - 2 for r in ROBOTS), WAIT_S):
            pytest.fail(f"samples saved {saved_samples}, published {({r: sent[r]() for r in ROBOTS})}")
    finally:
        graph.stop()
        probe.stop()

    trajectory = default_trajectory()
    for robot in ROBOTS:
        ns = namespace(robot)
        # Targets, forward vectors and positions flowed.
        targets = {tuple(p) for p in xy(probe.messages(f"/{ns}/target")).tolist()}
        assert len(targets) >= 3 and targets <= {tuple(p) for p in trajectory.targets_px.tolist()}
        commands = np.array([(m["linear"]["x"], m["linear"]["y"]) for m in probe.messages(f"/{ns}/cmd_vel")])
        speeds = np.hypot(commands[:, 0], commands[:, 1])
        assert len(commands) > 100 and np.isfinite(commands).all() and speeds.max() <= 60 + 1e-9
        assert len(probe.messages(f"/{ns}/position")) > 100

        # The robot came to rest after the kill and stayed at rest (camera noise: 1 px per axis).
        time_s, position = sim_track(probe, ns)
        assert_still(time_s, position, rest_from[robot])

        # Nothing published was lost: the saved learner holds every published sample ...
        saved = learner_from_dict(saved_model(models, robot, "carpet"))
        sent = published(probe, f"/{ns}/correction")
        # (saved before published: at most a sample or two saved but not yet published at the kill)
        assert sent <= int(saved.count[0]) <= sent + 2
        # ... and passes.csv every pass completed before the kill, which came between the
        # probe's last frame at the kill and the robot's coming to rest.
        saved_passes = [row for row in read_passes(models / "passes.csv") if row["robot"] == robot]
        before = time_s <= killed_at[robot]
        at_least = detect_passes(Track(time_s[before], position[before]), trajectory, 50.0)
        expected = detect_passes(Track(time_s, position), trajectory, 50.0)
        assert len(saved_passes) >= 2
        assert [int(row["index"]) for row in saved_passes] == list(range(len(saved_passes)))
        assert len(at_least) - 1 <= len(saved_passes) <= len(expected)
        for row, d_px, duration_s, direction in zip(saved_passes, expected.d_px, expected.duration_s,
                                                     expected.direction):
            assert row["direction"] == direction
            assert float(row["d_px"]) == pytest.approx(d_px, rel=1e-5)
            assert float(row["duration_s"]) == pytest.approx(duration_s, rel=1e-5, abs=1e-6)

    # The correction moved toward the robot's drift: the mean raw error (the error without the
    # correction's effect, docs/decisions.md, decision 5) over the run.  Its standard error comes from
    # batch means, since consecutive samples along the loop are strongly correlated.
    raw = np.array([(m["vector"]["x"], m["vector"]["y"]) for m in probe.messages("/sphero_gpr/raw_error")])
    raw = raw[SKIPPED_SAMPLES:]
    drift = raw.mean(axis=0)
    batches = np.array([b.mean(axis=0) for b in np.array_split(raw, 8)])
    standard_error = batches.std(axis=0, ddof=1) / np.sqrt(len(batches))
    correction = probe.messages("/sphero_gpr/correction")[-1]["vector"]
    # A real systematic error across the aim (which side depends on the heading controller's
    # response to the wheel mismatch on the fleet's carpet, not on the learner).  Its size is the
    # run's: the calibration roll's heading error adds to the mismatch's or takes from it (8–28 px
    # in ten runs here, 3 px in one CI run); when it cancels it there is nothing to learn, and the
    # learning is not judged (everything above was).
    if abs(drift[1]) <= 3 * standard_error[1]:
        pytest.skip(f"this run's systematic error, {drift[1]:.2f} ± {standard_error[1]:.2f} px, is within 3 "
                    "standard errors of 0: the calibration cancelled the wheel mismatch")
    # Without periodic calibration the fleet's heading reference drifts through the run, so the
    # drift IAM tracks is the recent one: the mean over its memory, the last 2/α samples.
    recent = raw[-int(2 / ALPHA):].mean(axis=0)
    assert np.sign(recent[1]) == np.sign(drift[1])
    assert abs(correction["y"] - recent[1]) < abs(recent[1]) / 2  # more than half of it learned, same side


def test_stopping_the_master_stops_the_robots_and_keeps_every_sample(master, tmp_path):
    ros = _ros()
    probe = Probe({"/sim_sphero/pose": "geometry_msgs/PointStamped",
                   "/sphero_gpr/correction": "geometry_msgs/Vector3Stamped"})
    models = tmp_path / "models"
    graph = ros.RosGraph(["GPR"], learner="aia", model_dir=models, time_scale=TIME_SCALE, master_uri=master.uri,
                         sim={"camera": NO_REFLECTIONS}, log_dir=tmp_path / "logs").start()
    try:
        wait_for(lambda: len(probe.messages("/sphero_gpr/correction")) >= 5, "5 error samples")
        ros.stop_master(master.process)
        wait_for(lambda: {"tracking", "sphero_main", "sphero_calc"} <= set(graph.exited()),
                       "the nodes to notice that the master is gone")
        assert "sim_sphero" not in graph.exited()  # a driver keeps serving (and timing out)
        stopped_at = sim_track(probe, "sphero_gpr")[0][-1]
        rest_from = wait_at_rest(probe, "sphero_gpr", stopped_at)
        saved = saved_model(models, "GPR", "carpet")  # sphero_calc has exited: its last save
        wait_for(lambda: published(probe, "/sphero_gpr/correction") >= saved["state"]["count"][0],
                 "the last saved sample on the probe")
    finally:
        graph.stop()
        probe.stop()
    assert graph.exited()["sphero_calc"] == 0
    time_s, position = sim_track(probe, "sphero_gpr")
    assert_still(time_s, position, rest_from)  # still, but for camera noise
    assert saved["state"]["count"] == [published(probe, "/sphero_gpr/correction")]


def test_sim_sphero_honours_the_driver_contract_and_rejects_bad_commands(master, tmp_path):
    ros = _ros()
    probe = Probe({"/sim_sphero/pose": "geometry_msgs/PointStamped", "/rosout": "rosgraph_msgs/Log"})
    camera = {"noise_std_px": 0.0, "drop_probability": 0.0, "reflection_probability": 0.0}
    # the ideal floor: this is the driver contract, not the carpet, whose heading noise would bend the line
    graph = ros.RosGraph(["GPR"], "ideal", nodes=["sim_sphero"], time_scale=TIME_SCALE, master_uri=master.uri,
                         sim={"camera": camera, "start_px": [[800.0, 600.0]], "heading_deg": [0.0]}).start()

    def moved_since(t0: float) -> np.ndarray:
        time_s, position = sim_track(probe, "sphero_gpr")
        return position[-1] - position[time_s >= t0][0]

    rejections = ("speed 300 is above 255", "is not finite", "set_color (2.0, 0.0, 0.0)", "set_back_led 1000.0")

    def rejected() -> bool:
        text = "\n".join(warnings(probe, "/sim_sphero"))
        return all(expected in text for expected in rejections)

    try:
        wait_for(lambda: len(sim_track(probe, "sphero_gpr")[0]) > 10, "the simulated camera")
        t0 = sim_track(probe, "sphero_gpr")[0][-1]
        with Publisher(("/sphero_gpr/cmd_vel", "geometry_msgs/Twist", {"linear": {"x": 300.0, "y": 0.0}}),
                       ("/sphero_gpr/cmd_vel", "geometry_msgs/Twist", {"linear": {"x": float("nan"), "y": 10.0}}),
                       ("/sphero_gpr/set_color", "std_msgs/ColorRGBA", {"r": 2.0, "g": 0.0, "b": 0.0}),
                       ("/sphero_gpr/set_back_led", "std_msgs/Float32", {"data": 1000.0})) as publisher:
            publisher.wait_published()
            wait_for(rejected, "a warning for each bad message")
        # what the bad commands did shows in the camera's frames after the warnings
        warned_s = max(m["header"]["stamp"] for m in probe.messages("/rosout") if m["name"] == "/sim_sphero")
        wait_for(lambda: sim_track(probe, "sphero_gpr")[0][-1] > warned_s + 1.0, "a simulated second more")
        assert np.abs(moved_since(t0)).max() == 0.0  # none of them reached the robot

        # A good command, every 0.1 s: linear (50, 0) is RCS heading atan2(50, 0) = 90° clockwise,
        # which is arena +y (down the image) for a robot that faced +x at power-on.  Sent until the
        # robot has turned there and rolled 100 px down the image, then 100 px more; then no more
        # commands, and no stop either.
        t1 = sim_track(probe, "sphero_gpr")[0][-1]
        with Publisher(("/sphero_gpr/cmd_vel", "geometry_msgs/Twist", {"linear": {"x": 50.0, "y": 0.0}}), count=None):
            wait_for(lambda: moved_since(t1)[1] > 100.0, "the robot to roll 100 px down the image")
            turned = sim_track(probe, "sphero_gpr")[0][-1]
            wait_for(lambda: moved_since(turned)[1] > 100.0, "the robot to roll 100 px more")
        rest_from = wait_at_rest(probe, "sphero_gpr", turned, still_px=1e-6)  # stopped by the cmd_vel timeout
    finally:
        graph.stop()
        probe.stop()
    dx, dy = moved_since(turned)
    assert dy > 100.0 and abs(dx) < dy / 3  # once turned, it rolled down the image
    time_s, position = sim_track(probe, "sphero_gpr")
    assert np.ptp(position[time_s >= rest_from], axis=0).max() < 1e-6  # and stayed at rest


def test_bad_positions_and_unknown_robots_are_rejected_with_a_warning(master, tmp_path):
    ros = _ros()
    probe = Probe({"/rosout": "rosgraph_msgs/Log", "/sphero_gpr/position": "geometry_msgs/PointStamped",
                   "/sphero_xyz/position": "geometry_msgs/PointStamped", "/sphero_gpr/cmd_vel": "geometry_msgs/Twist"})
    graph = ros.RosGraph(["GPR"], model_dir=tmp_path / "models", time_scale=TIME_SCALE, master_uri=master.uri).start()
    try:
        wait_for(lambda: len(probe.messages("/sphero_gpr/cmd_vel")) > 10, "commands")
        nan_point = {"x": float("nan"), "y": 100.0}
        expected = {"/sphero_calc": ["position (nan, 100.0) px is not finite"],
                    "/tracking": ["position (nan, 100.0) px is not finite", "unknown robot namespace 'sphero_xyz'"]}
        with Publisher(("/sphero_gpr/position", "geometry_msgs/PointStamped",
                        {"header": {"stamp": "now"}, "point": nan_point}),
                       ("/sim_sphero/pose", "geometry_msgs/PointStamped",
                        {"header": {"stamp": "now", "frame_id": "sphero_gpr"}, "point": nan_point}),
                       ("/sim_sphero/pose", "geometry_msgs/PointStamped",
                        {"header": {"stamp": "now", "frame_id": "sphero_xyz"}, "point": {"x": 10.0, "y": 10.0}})
                       ) as publisher:
            publisher.wait_published()
            wait_for(lambda: all(text in "\n".join(warnings(probe, node)) for node, texts in expected.items()
                                 for text in texts), "the warnings")
        # a publisher for an unknown robot would be registered with the master before its first message
        assert master_publishers(master, "/sphero_xyz/position") == []
    finally:
        graph.stop()
        probe.stop()
    assert "position (nan, 100.0) px is not finite" in "\n".join(warnings(probe, "/sphero_calc"))
    tracking = "\n".join(warnings(probe, "/tracking"))
    assert "position (nan, 100.0) px is not finite" in tracking
    assert "unknown robot namespace 'sphero_xyz'" in tracking
    assert probe.messages("/sphero_xyz/position") == []
    tracked = xy(probe.messages("/sphero_gpr/position", publisher="/tracking"))
    assert len(tracked) > 10 and np.isfinite(tracked).all()
    commands = [(m["linear"]["x"], m["linear"]["y"]) for m in probe.messages("/sphero_gpr/cmd_vel")]
    assert np.isfinite(commands).all()


def test_roslaunch_runs_the_simulated_graph(master, tmp_path):
    ros = _ros()
    probe = Probe({"/sphero_gpr/correction": "geometry_msgs/Vector3Stamped",
                   "/sphero_obo/cmd_vel": "geometry_msgs/Twist"})
    env = {**os.environ, "ROS_PACKAGE_PATH": str(ros.PACKAGE_DIR), "DRIFTLAB_PYTHON": sys.executable}
    models = tmp_path / "models"
    with open(tmp_path / "roslaunch.log", "wb") as log:
        launch = subprocess.Popen(["roslaunch", "driftlab", "sim.launch", "robots:=[GPR, OBO]", "learner:=aia",
                                   f"time_scale:={TIME_SCALE}", f"model_dir:={models}"],
                                  env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_for(lambda: len(probe.messages("/sphero_gpr/correction")) >= 3
                       and probe.messages("/sphero_obo/cmd_vel"), "samples and commands")
    finally:
        try:
            stop_roslaunch(launch, tmp_path / "roslaunch.log")
        finally:
            probe.stop()
    saved = saved_model(models, "GPR", "carpet")
    assert saved["name"] == "aia" and saved["state"]["count"][0] >= 3


def test_run_graph_starts_its_own_master_and_stops_everything(tmp_path, monkeypatch):
    ros = _ros()
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "ros_home"))
    uri = f"http://127.0.0.1:{_free_port()}"
    assert not ros.launch.master_online(uri)
    learned = []

    def ctrl_c_once_learned() -> None:  # Ctrl-C once the first sample is saved
        try:
            learned.append(wait_until(lambda: saved_count(tmp_path / "models", "GPR", "pvc") > 0, WAIT_S))
        except Exception as error:  # reading the store failed: the test fails on it, the graph still ends
            learned.append(error)
        if learned[0] is True:
            _thread.interrupt_main()
        else:  # a hang: end the graph by its master, which run_graph reports
            xmlrpc.client.ServerProxy(uri).shutdown("/test", "no sample in time")

    threading.Thread(target=ctrl_c_once_learned, daemon=True).start()
    started = time.monotonic()
    # the duration only bounds a hang of this test (no Ctrl-C reached run_graph): it ends the graph as well
    models = ros.run_graph(["GPR"], "pvc", "atc", time_scale=TIME_SCALE, master_uri=uri,
                           model_dir=tmp_path / "models", log_dir=tmp_path / "logs", duration_s=2 * WAIT_S)
    assert learned == [True]
    assert time.monotonic() - started < 2 * WAIT_S, "the Ctrl-C did not end run_graph (its duration did)"
    assert not ros.launch.master_online(uri)  # the master it started is gone again
    assert saved_model(models, "GPR", "pvc")["state"]["count"][0] > 0


def test_run_graph_reports_bad_arguments_and_a_node_that_fails(master, tmp_path):
    ros = _ros()
    with pytest.raises(DriftlabError, match="unknown robot 'XYZ'"):
        ros.run_graph(["XYZ"], duration_s=1.0, master_uri=master.uri)
    with pytest.raises(DriftlabError, match="unknown learner 'best'"):
        ros.run_graph(["GPR"], learner="best", duration_s=1.0, master_uri=master.uri)
    with pytest.raises(DriftlabError, match=r"ROS node sphero_calc ended with status 2 \(see .*sphero_calc.log\)"):
        ros.run_graph(["GPR"], controller={"radius": -1.0}, duration_s=WAIT_S, master_uri=master.uri,
                      model_dir=tmp_path / "models", log_dir=tmp_path / "logs")
    assert "radius_px (r) must be a number > 0, got -1.0" in (tmp_path / "logs" / "sphero_calc.log").read_text()


# ----------------------------------------------------------------------------- the probe

def test_tracking_node_publishes_the_opencv_tracker_on_recorded_footage(master, tmp_path):
    """The tracking node's camera source: OpenCV on a folder of rendered frames, positions
    within a pixel of the ground truth, one topic per robot."""
    from driftlab.camera import CameraModel
    from driftlab.camera.render import FootageRenderer, wandering_tracks, write_footage

    ros = _ros()
    rng = np.random.default_rng(8)
    camera = CameraModel(frame_rate_hz=15.0, drop_probability=0.0, reflection_probability=0.0)
    colours = [(0, 255, 0), (255, 0, 0)]
    truth = wandering_tracks(rng, 60, 2, camera)
    write_footage(FootageRenderer(np.array(colours), camera, rng).render_footage(truth), tmp_path / "footage",
                  frame_rate_hz=15.0, names=["GPR", "OBO"])
    robots = tmp_path / "robots.toml"
    robots.write_text("".join(f'[[robot]]\nname = "{n}"\ncolour = [{c[0]}, {c[1]}, {c[2]}]\nbluetooth = "SM-{n}"\n\n'
                              for n, c in zip(["GPR", "OBO"], colours)))
    probe = Probe({"/sphero_gpr/position": "geometry_msgs/PointStamped",
                   "/sphero_obo/position": "geometry_msgs/PointStamped"})
    graph = ros.RosGraph(["GPR", "OBO"], nodes=["tracking"], master_uri=master.uri, model_dir=tmp_path / "m",
                         tracking={"source": "camera", "camera": str(tmp_path / "footage" / "frames"),
                                   "robots_file": str(robots), "fps": 15.0})
    try:
        graph.start()
        wait_for(lambda: all(len(probe.messages(f"/sphero_{n}/position")) >= 50 for n in ("gpr", "obo")),
                 "tracked positions")
    finally:
        graph.stop()
        probe.stop()
    for k, name in enumerate(("gpr", "obo")):
        got = xy(probe.messages(f"/sphero_{name}/position"))
        error = np.linalg.norm(got[:, None, :] - truth[None, :, k, :], axis=2).min(axis=1)
        assert np.median(error) < 1.0 and error.max() < 2.0


def _plain(value):
    import genpy

    if isinstance(value, genpy.Message):
        return {slot: _plain(getattr(value, slot)) for slot in value.__slots__}
    if isinstance(value, genpy.TVal):
        return value.to_sec()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _fill(msg, fields: dict) -> None:
    import rospy

    for key, value in fields.items():
        if value == "now":
            setattr(msg, key, rospy.Time.now())
        elif isinstance(value, dict):
            _fill(getattr(msg, key), value)
        else:
            setattr(msg, key, value)


def _main(argv: list[str]) -> None:
    import driftlab.ros  # noqa: F401  (first: it finds Debian's ROS packages for the imports below)

    # isort: split
    import roslib.message
    import rospy

    mode, args = argv[0], argv[1:]
    rospy.init_node(f"test_{mode}", anonymous=True, disable_signals=mode == "publish")
    if mode == "probe":
        lock = threading.Lock()

        def on_message(msg, name: str) -> None:
            line = json.dumps({"topic": name, "data": _plain(msg), "from": msg._connection_header["callerid"]})
            with lock:
                print(line, flush=True)

        for arg in args:
            name, kind = arg.split("=")
            rospy.Subscriber(name, roslib.message.get_message_class(kind), on_message, callback_args=name,
                             queue_size=1000)
        print("ready", flush=True)
        rospy.spin()
    else:
        import rosgraph

        messages, count = json.loads(args[0]), int(args[1])
        publishers = [rospy.Publisher(name, roslib.message.get_message_class(kind), queue_size=10)
                      for name, kind, _ in messages]
        master = rosgraph.Master(rospy.get_name())

        def subscribers(topic: str) -> list[str]:
            _, subscriptions, _ = master.getSystemState()
            return next((nodes for name, nodes in subscriptions if name == topic), [])

        def connected() -> bool:
            return all(p.get_num_connections() >= max(1, len(subscribers(p.resolved_name))) for p in publishers)

        deadline = time.monotonic() + WAIT_S
        while not connected():
            if time.monotonic() > deadline:
                sys.exit("the subscribers did not connect")
            time.sleep(0.05)
        stopped = threading.Event()
        threading.Thread(target=lambda: (sys.stdin.read(), stopped.set()), daemon=True).start()
        rounds = 0
        while not stopped.is_set() and (count == 0 or rounds < count):
            for publisher, (_, kind, fields) in zip(publishers, messages):
                msg = roslib.message.get_message_class(kind)()
                _fill(msg, fields)
                publisher.publish(msg)
            rounds += 1
            stopped.wait(0.1)
        print("published", flush=True)
        stopped.wait()  # until the test is done with what was published


if __name__ == "__main__":
    _main(sys.argv[1:])
