"""Benchmark: the live loop's own processing time per frame (``driftlab drive``).

Runs the drive loop on 7 virtual robots whose camera frames are rendered and tracked
beforehand, so the time measured per frame is what the loop itself adds on top of the camera
and the tracker: the controller, the learners, the driver calls, the pass detector, the run
log (MCAP) and the state file.  Printed beside it, in the same run: rendering and tracking one
1600 x 1200 frame of the same robots (windowed), the loop's other costs.

    python benchmarks/bench_live.py [--frames 1500]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from driftlab.arena.trajectory import default_trajectory
from driftlab.live.drive import DriveConfig, run_drive
from driftlab.live.world import VirtualWorld
from driftlab.robots_file import default_colours, load_robots_file

FLEET = ["GPR", "PGW", "WBR", "GGY", "GWP", "OBO", "YRB"]


class Replay:
    """A world that replays observations recorded from a virtual world (no rendering, no tracking)."""

    def __init__(self, driver, observations):
        self.driver, self._observations = driver, observations

    def frames(self):
        yield from self._observations


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1500)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        robots = Path(tmp) / "robots.toml"
        robots.write_text("".join(f'[[robot]]\nname = "{n}"\ncolour = [{c[0]}, {c[1]}, {c[2]}]\nvirtual = "{n}"\n\n'
                                  for n, c in zip(FLEET, default_colours(len(FLEET)))))
        specs = load_robots_file(robots)
        world = VirtualWorld(specs, "carpet", default_trajectory(), seed=0)
        t0 = time.perf_counter()
        observations = []
        for obs in world.frames():  # robots standing still: the camera and tracker cost only
            observations.append(obs)
            if len(observations) == 200:
                break
        camera_ms = (time.perf_counter() - t0) / len(observations) * 1e3

        # Observations of robots that do drive: record a run, then replay it through the loop.
        world = VirtualWorld(specs, "carpet", default_trajectory(), seed=0)
        recorded = []
        inner = world.frames

        def recording():
            for obs in inner():
                recorded.append(obs)
                yield obs

        world.frames = recording
        cfg = DriveConfig(robots_file=str(robots), out_dir=str(Path(tmp) / "rec"), models_path=str(Path(tmp) / "m"),
                          minutes=args.frames / 15 / 60)
        run_drive(cfg, world=world)
        replay = VirtualWorld(specs, "carpet", default_trajectory(), seed=0)
        cfg = DriveConfig(robots_file=str(robots), out_dir=str(Path(tmp) / "replay"),
                          models_path=str(Path(tmp) / "m2"), minutes=1e6)
        t0 = time.perf_counter()
        result = run_drive(cfg, world=Replay(replay.driver, recorded))
        loop_ms = (time.perf_counter() - t0) / len(recorded) * 1e3
    print(f"live loop, {len(FLEET)} robots, {len(recorded)} frames, {int(result.samples.sum())} samples:")
    print(f"  loop processing per frame (controller, learners, driver, passes, MCAP log, state): {loop_ms:6.2f} ms")
    print(f"  baseline in the same run: rendering + tracking one 1600x1200 frame:             {camera_ms:6.2f} ms")
    print(f"  the loop adds {loop_ms / camera_ms:.2f} x the camera's cost; at 15 frames/s the budget is 66.7 ms")


if __name__ == "__main__":
    main()
