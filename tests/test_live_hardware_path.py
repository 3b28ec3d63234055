"""The live loop on the real-robot path: spherov2's client code over its TCP relay to virtual
Sphero Minis, a camera image rendered from the emulated robots, the OpenCV tracker."""

from __future__ import annotations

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

NAMES, BLUETOOTH = ["GPR", "WBR"], ["SM-0000", "SM-0001"]
DT = 1 / 15


@pytest.fixture
def robots(tmp_path):
    path = tmp_path / "robots.toml"
    path.write_text("".join(f'[[robot]]\nname = "{n}"\ncolour = "{c}"\nbluetooth = "{b}"\nstart_px = [{x}, 790]\n\n'
                            for n, c, b, x in zip(NAMES, ("#00ff00", "#ff0000"), BLUETOOTH, (470, 530))))
    return path


class Emulated:
    """Two virtual Spheros behind spherov2's TCP relay, seen by a rendered camera."""

    def __init__(self, robots, hide=None, realtime=False):
        rng = np.random.default_rng(3)
        self.specs = load_robots_file(robots)
        camera = CameraModel(frame_rate_hz=15.0, drop_probability=0.0, reflection_probability=0.0)
        start = np.array([s.start_px for s in self.specs], dtype=float)
        self.model = SpheroModel([get_robot(n) for n in NAMES], [get_floor(n, "carpet") for n in NAMES], rng,
                                 position_cm=camera.px_to_cm(start), heading_rad=np.array([0.5, -2.0]))
        self.fleet = VirtualSpheroFleet(self.model, BLUETOOTH)
        self.server = TcpRelayServer(self.fleet)
        self.renderer = FootageRenderer(np.array([s.colour_rgb for s in self.specs]), camera, rng)
        self.camera, self.hide, self.realtime = camera, hide, realtime
        self.driver = Spherov2Driver(BLUETOOTH, adapter=self.server.url)

    def frames(self):
        k, start = 0, time.monotonic()
        while True:
            k += 1
            self.fleet.step(DT)
            t = k * DT
            # real time when latency matters; otherwise ~3x faster, pausing for the senders
            time.sleep(max(0.0, start + t - time.monotonic()) if self.realtime else 0.003)
            visible = np.ones(2, bool)
            if self.hide and self.hide[0] <= t < self.hide[1]:
                visible[0] = False
            yield t, self.renderer.render(self.camera.cm_to_px(self.model.position_cm), visible).image

    def world(self):
        return CameraWorld(self.specs, self.frames(), self.driver)

    def drives(self, i):
        return [c for c in self.fleet.toy(BLUETOOTH[i]).received("drive_with_heading")]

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


def test_a_run_over_spherov2_calibrates_learns_and_stops(tmp_path, robots, emulated):
    e = emulated(realtime=True)  # the link's real latency against the robots' real time
    result = run_drive(config(tmp_path, robots, 0.5), world=e.world())
    assert (result.samples > 10).all()
    for name in NAMES:  # the emulated robots drove, as the camera saw them: over 50 cm of the arena
        seen = np.array([(m["x_px"], m["y_px"]) for topic, m in read_run_log(tmp_path / "run")
                         if topic == f"/{name}/tracking" and m["status"] == "ok"])
        assert np.ptp(seen, axis=0).max() > 200
    for i in range(2):
        drives = e.drives(i)
        assert len(drives) > 20 and max(d.args["speed"] for d in drives) > 0
        assert drives[-1].args["speed"] == 0  # stopped when the run ended
    leds = e.fleet.toy(BLUETOOTH[0]).received("set_all_leds_with_16_bit_mask")
    assert len(leds) >= 2  # the robot's colour, and the back LED on for the calibration


def test_lost_track_sends_a_stop_within_the_timeout(tmp_path, robots, emulated):
    """In real time: GPR is hidden from the camera at 7 s (last seen in the frame before)."""
    e = emulated(hide=(7.0, 11.0), realtime=True)
    run_drive(config(tmp_path, robots, 0.2), world=e.world())
    commanded = [(m["t"], m["speed"]) for topic, m in read_run_log(tmp_path / "run") if topic == "/GPR/command"]
    assert any(speed > 0 for t, speed in commanded if 4.5 <= t < 7.0)
    first = next(t for t, speed in commanded if t >= 7.0 and speed == 0)
    assert first <= 7.0 + 0.6 + DT  # the loop stops it once it has been lost for 0.6 s
    assert all(speed == 0 for t, speed in commanded if first <= t < 11.0)
    drives = e.drives(0)
    # a command reaches the robot no earlier than the loop sent it: the first stop at or after
    # the loop's decision is that decision
    received = next(d for d in drives if d.time_s >= first and d.args["speed"] == 0)
    assert received.time_s <= first + 0.3  # and the stop reaches the robot over spherov2's link
    assert all(d.args["speed"] == 0 for d in drives if received.time_s <= d.time_s < 11.0)


def test_sigterm_stops_every_robot(tmp_path, robots, emulated):
    e = emulated()
    timer = threading.Timer(6.0, lambda: os.kill(os.getpid(), signal.SIGTERM))
    timer.start()
    try:
        result = run_drive(config(tmp_path, robots, 30.0), world=e.world())
    finally:
        timer.cancel()
    assert result.stopped_by == "SIGTERM"
    for i in range(2):
        drives = e.drives(i)
        assert max(d.args["speed"] for d in drives) > 0 and drives[-1].args["speed"] == 0


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # spherov2's writer dies with the link
def test_a_dropped_link_is_retried_and_the_run_goes_on(tmp_path, robots, emulated):
    e = emulated(realtime=True)  # the link's timeouts in the robots' own time
    toy = e.fleet.toy(BLUETOOTH[0])
    dropped_at = []

    def drop():
        dropped_at.append(e.model.time_s)
        toy.drop_link()

    timer = threading.Timer(10.0, drop)  # after both calibrations, while driving
    timer.start()
    try:
        result = run_drive(config(tmp_path, robots, 0.5), world=e.world())
    finally:
        timer.cancel()
    assert result.stopped_by == "time" and dropped_at
    after = [d for d in e.drives(0) if d.time_s > dropped_at[0] + 1.0]
    assert any(d.args["speed"] > 0 for d in after)  # reconnected and driving again
    assert e.drives(0)[-1].args["speed"] == 0 and e.drives(1)[-1].args["speed"] == 0
