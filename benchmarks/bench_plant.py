"""Benchmark: the plant side of the simulated arena's frame — random streams, robot model, camera.

Prints CPU nanoseconds per robot-step (the median frame's process time: the figure a shared,
loaded machine distorts least) of the camera (``CameraModel.observe``, its draws included),
the robot model (``SpheroModel.roll`` + ``step``, its draws included) and the random numbers
alone (the plant's nine per robot and frame: seven normals, two uniforms), for the NumPy
reference and the fused numba kernels, at 1,000 and 10,000 robots; and the setup of 10,000
robots (``RunStreams`` + ``SpheroModel``) and of ``simulate_arena``'s first frame.  Target
(issue 9): the plant at most ≈ 100 ns per robot-step fused, setup of 10,000 robots < 0.2 s.

    python benchmarks/bench_plant.py [--frames 300] [--robots 1000,10000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from driftlab.camera.model import CameraModel
from driftlab.experiments.arena_sim import ArenaRun, simulate_arena
from driftlab.experiments.run_streams import RunStreams, run_entropy
from driftlab.kernel import use_kernel
from driftlab.robot.fleet import DEFAULT_FLEET
from driftlab.robot.model import SpheroModel

SCENARIO = ArenaRun("GPR", "carpet", True, 50.0, 50.0, "aia")


def plant(n: int) -> tuple[RunStreams, SpheroModel, CameraModel]:
    streams = RunStreams([run_entropy(i, SCENARIO.key()) for i in range(n)])
    robots = SpheroModel([DEFAULT_FLEET.robot("GPR")] * n, [DEFAULT_FLEET.floor("GPR", "carpet")] * n, streams,
                         position_cm=np.full((n, 2), 150.0) + streams.normal(0, 20.0, (n, 2), site="start"),
                         heading_rad=streams.uniform(-np.pi, np.pi, n, site="heading"))
    return streams, robots, CameraModel(frame_rate_hz=15.0)


def per_step_ns(kernel: str, n: int, frames: int) -> tuple[float, float, float]:
    """Median per-frame CPU time of the draws, the model and the camera, ns per robot."""
    with use_kernel(kernel):
        streams, robots, camera = plant(n)
        heading, speed = np.zeros(n), np.full(n, 40.0)
        cam, model, draws = [], [], []
        for _ in range(frames + 5):
            streams.tick()
            t0 = time.process_time()
            camera.observe(robots.position_cm, streams)
            t1 = time.process_time()
            heading = (heading + 3.0) % 360.0
            robots.roll(heading, speed)
            robots.step(1 / 15)
            t2 = time.process_time()
            cam.append(t1 - t0)
            model.append(t2 - t1)
        for _ in range(frames):
            streams.tick()
            t0 = time.process_time()
            for site in ("a", "b", "c", "d", "e"):
                streams.standard_normal(n, site=site)
            streams.standard_normal((n, 2), site="f")
            streams.random((n, 2), site="g")
            draws.append(time.process_time() - t0)
    scale = 1e9 / n
    return tuple(float(np.median(t[5:] if len(t) > frames else t)) * scale for t in (draws, model, cam))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300, help="frames per measurement")
    ap.add_argument("--robots", default="1000,10000", help="comma-separated batch sizes")
    args = ap.parse_args()
    t0 = time.perf_counter()
    with use_kernel("numba"):
        plant(10)[1].step(0.1)
        camera = CameraModel()
        streams = RunStreams([[0]])
        streams.tick()
        camera.observe(np.zeros((1, 2)), streams)
    print(f"first calls (numba compilation or cache load): {time.perf_counter() - t0:.2f} s")
    print("ns per robot-step      random numbers (9)   robot model   camera   plant total")
    for n in map(int, args.robots.split(",")):
        rows = {kernel: per_step_ns(kernel, n, args.frames) for kernel in ("numpy", "numba")}
        for kernel, (draws, model, cam) in rows.items():
            print(f"  {n:6d} robots, {kernel:5s}   {draws:10.1f}        {model:10.1f}   {cam:7.1f}   "
                  f"{model + cam:8.1f}")
        base, fast = rows["numpy"], rows["numba"]
        print(f"  {n:6d} robots, numba is {(base[1] + base[2]) / (fast[1] + fast[2]):.1f} x the NumPy plant")
    n = 10000
    t0 = time.perf_counter()
    plant(n)
    t1 = time.perf_counter()
    simulate_arena([SCENARIO] * n, 0, max_minutes=1 / 15 / 60 * 1.5, run_seeds=range(n))
    t2 = time.perf_counter()
    print(f"setup of {n} robots (RunStreams + SpheroModel): {t1 - t0:.3f} s   target < 0.2 s")
    print(f"simulate_arena of {n} runs, one frame (setup + a frame): {t2 - t1:.3f} s")


if __name__ == "__main__":
    main()
