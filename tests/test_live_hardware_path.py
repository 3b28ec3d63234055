"""The live loop on the real-robot path: spherov2's client code over its TCP relay to virtual
Sphero Minis, a camera image rendered from the emulated robots, the OpenCV tracker.

Every test orders on events (what reached the emulated robots, the run directory's files),
never on the wall clock: how fast a stop travels over the link is measured by
``benchmarks/bench_link.py``, not asserted here.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from driftlab.camera import CameraModel
from driftlab.camera.render import FootageRenderer
from driftlab.drivers.spherov2_driver import Spherov2Driver
from driftlab.drivers.tcp_relay import TcpRelayServer
from driftlab.drivers.virtual_sphero import VirtualSpheroFleet
from driftlab.live.drive import DriveConfig, run_drive
from driftlab.live.runlog import read_run_log
from driftlab.live.world import CameraWorld
from driftlab.robot.fleet import get_floor, get_robot
from driftlab.robot.model import SpheroModel
from driftlab.robots_file import load_robots_file
from waiting import wait_until

NAMES, BLUETOOTH = ["GPR", "WBR"], ["SM-0000", "SM-0001"]
DT = 1 / 15
#: Camera seconds after which the footage ends whatever happened: only a hung run reaches it.
HANG_S = 600.0


@pytest.fixture
def robots(tmp_path):
    path = tmp_path / "robots.toml"
    path.write_text("".join(f'[[robot]]\nname = "{n}"\ncolour = "{c}"\nbluetooth = "{b}"\nstart_px = [{x}, 790]\n\n'
                            for n, c, b, x in zip(NAMES, ("#00ff00", "#ff0000"), BLUETOOTH, (470, 530))))
    return path


class Emulated:
    """Two virtual Spheros behind spherov2's TCP relay, seen by a rendered camera.

    The tests steer the footage on events, never on a clock: ``on_frame`` hooks run before
    every frame (they may hide a robot from the camera or end the footage, which ends the run),
    and :meth:`driving` tells, from what reached the emulated robot, that a robot has finished
    its calibration and is being driven.  The footage also ends after ``HANG_S`` seconds of
    camera time, so a run that never reaches its event fails instead of hanging.
    """

    def __init__(self, robots, realtime=False):
        rng = np.random.default_rng(3)
        self.specs = load_robots_file(robots)
        camera = CameraModel(frame_rate_hz=15.0, drop_probability=0.0, reflection_probability=0.0)
        start = np.array([s.start_px for s in self.specs], dtype=float)
        self.model = SpheroModel([get_robot(n) for n in NAMES], [get_floor(n, "carpet") for n in NAMES], rng,
                                 position_cm=camera.px_to_cm(start), heading_rad=np.array([0.5, -2.0]))
        self.fleet = VirtualSpheroFleet(self.model, BLUETOOTH)
        self.server = TcpRelayServer(self.fleet)
        self.renderer = FootageRenderer(np.array([s.colour_rgb for s in self.specs]), camera, rng)
        self.camera, self.realtime = camera, realtime
        self.driver = Spherov2Driver(BLUETOOTH, adapter=self.server.url)
        self.visible = np.ones(2, bool)  # what the camera sees this frame
        self.on_frame = []  # hooks called with the frame's time before each frame
        self.ended = False  # set by a hook: the footage (and so the run) ends
        self._lit = np.zeros(2, bool)  # the back LED has been on (the calibration)
        self._driving_from = [None, None]  # how many drives robot i had received when its back LED went off

    def frames(self):
        k, start = 0, time.monotonic()
        while not self.ended and k * DT < HANG_S:
            k += 1
            self.fleet.step(DT)
            t = k * DT
            # real time when the link's own timing matters; otherwise ~3x faster, pausing for the senders
            time.sleep(max(0.0, start + t - time.monotonic()) if self.realtime else 0.003)
            self._watch_back_leds()
            for hook in list(self.on_frame):
                hook(t)
            if self.ended:
                return
            yield t, self.renderer.render(self.camera.cm_to_px(self.model.position_cm), self.visible).image

    def _watch_back_leds(self):
        for i, toy in enumerate(self.fleet.toys):
            with self.fleet.lock:
                lit = toy.back_led > 0
            self._lit[i] |= lit
            if self._lit[i] and not lit and self._driving_from[i] is None:
                self._driving_from[i] = len(self.drives(i))

    def driving(self, i):
        """Robot ``i`` was calibrated (its back LED went on, then off) and has since received a roll."""
        n = self._driving_from[i]
        return n is not None and any(d.args["speed"] > 0 for d in self.drives(i)[n:])

    def world(self):
        return CameraWorld(self.specs, self.frames(), self.driver)

    def drives(self, i):
        return self.fleet.toy(BLUETOOTH[i]).received("drive_with_heading")

    def at_rest(self, i):
        """Robot ``i``'s last received drive is a stop and its wheels have stopped."""
        drives = self.drives(i)
        with self.fleet.lock:
            moving = bool(self.model.moving[i])
        return bool(drives) and drives[-1].args["speed"] == 0 and not moving

    def close(self):
        self.server.close()


@pytest.fixture
def emulated(robots):
    made = []

    def make(**kw):
        made.append(Emulated(robots, **kw))
        return made[-1]

    yield make
    for e in made:
        e.close()


def config(tmp_path, robots, minutes):
    return DriveConfig(robots_file=str(robots), out_dir=str(tmp_path / "run"), camera="unused",
                       models_path=str(tmp_path / "m.sqlite"), minutes=minutes)


def samples_so_far(run):
    """Each robot's error samples, from the run's state.json (rewritten atomically after each sample)."""
    try:
        return json.loads((run / "state.json").read_text())["samples"]
    except FileNotFoundError:
        return [0, 0]


def test_a_run_over_spherov2_calibrates_learns_and_stops(tmp_path, robots, emulated):
    e = emulated(realtime=True)  # the link's real latency against the robots' real time
    run = tmp_path / "run"

    def end_when_both_learned(t):  # the footage ends once every robot has 11 error samples
        if round(t / DT) % 15 == 0 and min(samples_so_far(run)) > 10:
            e.ended = True

    e.on_frame.append(end_when_both_learned)
    result = run_drive(config(tmp_path, robots, HANG_S / 60), world=e.world())
    assert result.stopped_by == "footage-ended" and (result.samples > 10).all(), (result.stopped_by, result.samples)
    for name in NAMES:  # the emulated robots drove, as the camera saw them: over 50 cm of the arena
        seen = np.array([(m["x_px"], m["y_px"]) for topic, m in read_run_log(run)
                         if topic == f"/{name}/tracking" and m["status"] == "ok"])
        assert np.ptp(seen, axis=0).max() > 200
    for i in range(2):
        drives = e.drives(i)
        assert len(drives) > 20 and max(d.args["speed"] for d in drives) > 0
        assert drives[-1].args["speed"] == 0  # stopped when the run ended
    leds = e.fleet.toy(BLUETOOTH[0]).received("set_all_leds_with_16_bit_mask")
    assert len(leds) >= 2  # the robot's colour, and the back LED on for the calibration


def test_lost_track_sends_a_stop_and_holds_it_until_the_robot_is_seen(tmp_path, robots, emulated):
    """GPR is hidden from the camera 1 s (camera time) after it is driving; seen again once the
    stop has reached it, it has come to rest and a further second has passed."""
    e = emulated(realtime=True)
    at = {}  # camera times of the events, in order: driving, hidden, at_rest, shown
    moving_while_hidden = []

    def hide_gpr(t):
        if "driving" not in at:
            if e.driving(0):
                at["driving"] = t
        elif "hidden" not in at:
            if t >= at["driving"] + 1.0:
                at["hidden"], e.visible[0] = t, False  # this frame is the first without GPR
        elif "at_rest" not in at:
            if t > at["hidden"] + 0.6 + DT and e.at_rest(0):  # after the loop's stop deadline
                at["at_rest"], at["drives_at_rest"] = t, len(e.drives(0))
        elif "shown" not in at:
            with e.fleet.lock:
                moving_while_hidden.append(bool(e.model.moving[0]))
            if t >= at["at_rest"] + 1.0:
                at["shown"], e.visible[0] = t, True
                at["drives_at_shown"] = len(e.drives(0))
        elif any(d.args["speed"] > 0 for d in e.drives(0)[at["drives_at_shown"]:]):
            e.ended = True  # driving again once seen

    e.on_frame.append(hide_gpr)
    result = run_drive(config(tmp_path, robots, HANG_S / 60), world=e.world())
    assert result.stopped_by == "footage-ended" and e.ended, f"the run reached only {list(at)}"
    hidden, shown = at["hidden"], at["shown"]
    commanded = [(m["t"], m["speed"]) for topic, m in read_run_log(tmp_path / "run") if topic == "/GPR/command"]
    assert all(speed > 0 for t, speed in commanded if hidden - 0.5 <= t < hidden)  # driving when hidden
    first = next(t for t, speed in commanded if t >= hidden and speed == 0)
    # the loop stops it once it has been lost for 0.6 s (camera time: it was last seen a frame before)
    assert first <= hidden + 0.6 + DT + 1e-9
    assert all(speed == 0 for t, speed in commanded if first <= t < shown)
    assert any(speed > 0 for t, speed in commanded if t >= shown)
    # At the robot: the stop arrived over spherov2's link (its last drive was a stop and it came to
    # rest), and nothing moved it before it was seen again.
    drives = e.drives(0)
    assert drives[at["drives_at_rest"] - 1].args["speed"] == 0
    assert all(d.args["speed"] == 0 for d in drives[at["drives_at_rest"]:at["drives_at_shown"]])
    assert moving_while_hidden and not any(moving_while_hidden)


def test_sigterm_stops_every_robot(tmp_path, robots, emulated):
    """SIGTERM is sent once both robots are driving, as seen at the emulated robots."""
    e = emulated()
    sent = []

    def terminate():
        sent.append(wait_until(lambda: e.driving(0) and e.driving(1)))
        os.kill(os.getpid(), signal.SIGTERM)  # also on a timeout: the run must end either way

    sender = threading.Thread(target=terminate, daemon=True)
    sender.start()
    result = run_drive(config(tmp_path, robots, HANG_S / 60), world=e.world())
    sender.join()
    assert sent == [True], "the robots were not both driving before the wait's bound"
    assert result.stopped_by == "SIGTERM"
    for i in range(2):
        drives = e.drives(i)
        assert max(d.args["speed"] for d in drives) > 0 and drives[-1].args["speed"] == 0


# spherov2's writer thread dies with the link
@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_dropped_link_is_retried_and_the_run_goes_on(tmp_path, robots, emulated):
    """GPR's link drops once both robots are driving; the run ends 1 s after GPR drives again."""
    e = emulated(realtime=True)  # the link's timeouts in the robots' own time
    toy = e.fleet.toy(BLUETOOTH[0])
    at = {}

    def drop_gpr(t):
        if "dropped" not in at:
            if e.driving(0) and e.driving(1):
                at["dropped"], at["drives_at_drop"] = t, len(e.drives(0))
                toy.drop_link()
        elif "again" not in at:
            # a roll that arrived after the drop came over a new link
            if any(d.args["speed"] > 0 for d in e.drives(0)[at["drives_at_drop"]:]):
                at["again"] = t
        elif t >= at["again"] + 1.0:
            e.ended = True

    e.on_frame.append(drop_gpr)
    result = run_drive(config(tmp_path, robots, HANG_S / 60), world=e.world())
    assert result.stopped_by == "footage-ended" and e.ended, f"the run reached only {list(at)}"
    assert toy.connection_attempts >= 2  # connected, dropped, connected again
    assert any(d.args["speed"] > 0 for d in e.drives(1) if d.time_s >= at["dropped"])  # WBR drove on
    assert e.drives(0)[-1].args["speed"] == 0 and e.drives(1)[-1].args["speed"] == 0


# -- SIGKILL: nothing is left to send a stop; the toys' own motion timeout stops them ---------------


@pytest.mark.parametrize("bluetooth", ["SK-00C0", "SM-00C1"])  # a SPRK+ (API v1) and a Mini (API v2)
def test_after_sigkill_the_emulated_robot_stops_itself(tmp_path, bluetooth):
    """``driftlab drive`` in its own process drives a virtual toy over spherov2's TCP relay; it is
    SIGKILLed once the toy rolls.  No stop is sent (the process is gone); the motion timeout the
    driver armed at connect stops the toy.  (How long that takes is measured by
    ``benchmarks/bench_stop_latency.py``.)"""
    import subprocess
    import sys

    import cv2

    robots = tmp_path / "robots.toml"
    robots.write_text(f'[[robot]]\nname = "GPR"\ncolour = "#00ff00"\nbluetooth = "{bluetooth}"\n'
                      'start_px = [400, 300]\n')
    camera = CameraModel(frame_rate_hz=15.0, drop_probability=0.0, reflection_probability=0.0)
    frame = FootageRenderer(np.array([[0, 255, 0]]), camera, np.random.default_rng(0)).render([[800.0, 600.0]])
    footage = tmp_path / "footage"
    footage.mkdir()
    # half size: the loop tracks it faster than real time, so the calibration roll comes soon
    cv2.imwrite(str(footage / "still.png"), cv2.resize(frame.image, (800, 600), interpolation=cv2.INTER_AREA))
    for k in range(5000):  # the same frame, long enough that the run is still going when killed
        os.symlink(footage / "still.png", footage / f"f{k:05d}.png")
    model = SpheroModel([get_robot("GPR")], [get_floor("GPR", "carpet")], np.random.default_rng(0),
                        position_cm=camera.px_to_cm(np.array([[800.0, 600.0]])))
    with VirtualSpheroFleet(model, [bluetooth]) as fleet, TcpRelayServer(fleet) as server:
        fleet.start_clock(0.01)
        toy = fleet.toys[0]
        proc = subprocess.Popen([sys.executable, "-m", "driftlab", "drive", "--robots", str(robots), "--out",
                                 str(tmp_path / "run"), "--camera", str(footage), "--adapter", server.url, "--quiet"],
                                env={**os.environ, "DRIFTLAB_HOME": str(tmp_path)},
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            def driving() -> bool:  # rolling under a moving command (not in the instant a stop arrives)
                drives = [c for c in toy.received() if c.name in ("roll", "drive_with_heading")]
                return bool(model.moving[0]) and bool(drives) and drives[-1].args["speed"] > 0

            rolling = wait_until(lambda: driving() or proc.poll() is not None)
        finally:
            proc.kill()
            _, stderr = proc.communicate()
        assert rolling and proc.returncode == -signal.SIGKILL, stderr
        assert toy.motion_timeout_s == 0.6  # armed by the driver at connect
        assert wait_until(lambda: not model.moving[0])
        drives = [c for c in toy.received() if c.name in ("roll", "drive_with_heading")]
        assert drives[-1].args["speed"] > 0  # the last command was a moving one: the toy stopped itself
        assert len(toy.self_stops) == 1 and toy.self_stops[0] >= drives[-1].time_s + 0.6 - 1e-9
