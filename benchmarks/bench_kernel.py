"""Benchmark: the simulated arena's per-frame step with the fused kernels and with the NumPy reference.

Prints, in one run, robot-steps per second of the whole step of
:func:`~driftlab.experiments.arena_sim.simulate_arena` (robot model, camera, controller,
learners, pass detection, the orbit and calibration bookkeeping) at 1,000 and 10,000 robots,
with the numba kernels (``DRIFTLAB_KERNEL=numba``) and with the NumPy reference (the baseline,
same run), and their ratio; the same fused step with the per-run heat map on (what ``reproduce
arena`` draws its position figures from; a sweep, ``fit-sim`` and ``bench learners`` run
without it) and what the map costs — each the median of ``--repeats`` measurements, interleaved
(the best fused one besides); the setup time of 10,000 robots (after a warm-up call, so numba's
compilation is excluded; the compilation itself is timed in a fresh process with an empty numba
cache); and the memory per robot (tracemalloc peak of a whole run / N: the state, the heat map, the
per-frame temporaries and the passes found).  Targets (issue 9): >= 3 M robot-steps/s at
10,000 robots and >= 1.6 M at 1,000 on one core; setup < 0.2 s.

    python benchmarks/bench_kernel.py [--robots 1000 10000] [--seconds 30] [--repeats 3] [--grid] [--breakdown]
        [--no-compile]

``--grid`` runs the ``thesis`` grid's mix of robots, floors and learners (repeated up to N)
instead of one configuration; ``--breakdown`` also prints where the step's time goes, stage by
stage (in the frame-by-frame loop, whose Python between the stages the fused loop does without).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc
from unittest import mock

import numpy as np

from driftlab.experiments.arena import grid_runs
from driftlab.experiments.arena_sim import ArenaRun, simulate_arena
from driftlab.kernel import use_kernel

SCENARIO = ArenaRun("GPR", "carpet", True, 50.0, 50.0, "aia")
TARGET_10K = 3e6
TARGET_1K = 1.6e6
TARGET_SETUP_S = 0.2


def scenario(n: int, grid: bool) -> list[ArenaRun]:
    if not grid:
        return [SCENARIO] * n
    runs = grid_runs("thesis")
    return (runs * (n // len(runs) + 1))[:n]


#: The clock of every figure: this process's CPU time (on a shared, loaded machine the wall time
#: also counts the waits for a core; ``--wall`` uses it instead).
clock = time.process_time


def timed(runs: list[ArenaRun], seconds: float, heat_map: bool = False) -> tuple[float, int]:
    t0 = clock()
    result = simulate_arena(runs, 0, max_minutes=seconds / 60, run_seeds=range(len(runs)), heat_map=heat_map)
    return clock() - t0, result.frames


def setup_s(runs: list[ArenaRun], repeat: int = 3) -> float:
    """The best of ``repeat`` calls that simulate no frame: everything before the first frame."""
    return min(timed(runs, 0.0)[0] for _ in range(repeat))


def rate(runs: list[ArenaRun], seconds: float, heat_map: bool = False) -> float:
    """Robot-steps per second of the frames alone (the setup subtracted)."""
    setup = setup_s(runs, 1)
    wall, frames = timed(runs, seconds, heat_map)
    return len(runs) * frames / max(wall - setup, 1e-9)


def compile_s() -> float:
    """The first call of a fresh process with an empty numba cache, less the same call once compiled."""
    code = ("import time\nfrom driftlab.experiments.arena_sim import ArenaRun, simulate_arena\n"
            "r = [ArenaRun('GPR', 'carpet', True, 50.0, 50.0, 'aia'),\n"
            "     ArenaRun('PGW', 'pvc', False, 20.0, 20.0, 'atc')]\n"
            "t0 = time.process_time(); simulate_arena(r, 0, max_minutes=0.2); t1 = time.process_time()\n"
            "simulate_arena(r, 0, max_minutes=0.2); t2 = time.process_time()\n"
            "print((t1 - t0) - (t2 - t1))\n")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, DRIFTLAB_KERNEL="numba")
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.split()[-1])


def memory_per_robot(runs: list[ArenaRun], seconds: float, heat_map: bool) -> float:
    tracemalloc.start()
    simulate_arena(runs, 0, max_minutes=seconds / 60, run_seeds=range(len(runs)), heat_map=heat_map)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / len(runs)


def breakdown(runs: list[ArenaRun], seconds: float) -> None:
    """Time per part of the step: the frame-by-frame loop with the same kernels, each call
    wrapped (the fused loop runs them in one kernel call per span of frames, without the Python
    between them: what "the rest" holds here, less the setup)."""
    from driftlab.camera.model import CameraModel
    from driftlab.experiments import arena_sim
    from driftlab.robot.model import SpheroModel
    from driftlab.session import Session

    spent: dict[str, float] = {}

    def wrap(owner, name: str, label: str):
        original = getattr(owner, name)

        def timed_call(*args, **kwargs):
            t0 = clock()
            try:
                return original(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + clock() - t0
        setattr(owner, name, timed_call)
        return original

    parts = [(SpheroModel, "step", "robot model step"), (SpheroModel, "roll", "robot model roll"),
             (CameraModel, "observe", "camera"), (Session, "step", "session (controller, learners, passes)"),
             (arena_sim, "_tally_fused", "bookkeeping (heat, orbits, calibrations)")]
    originals = [wrap(owner, name, label) for owner, name, label in parts]
    try:
        with mock.patch.object(arena_sim._FusedLoop, "of", classmethod(lambda cls, *args: None)):
            wall, frames = timed(runs, seconds)
    finally:
        for (owner, name, _), original in zip(parts, originals):
            setattr(owner, name, original)
    steps = len(runs) * frames
    print(f"  where the step's time goes at {len(runs):,} robots, frame by frame ({frames} frames, {wall:.2f} s "
          f"in all: {steps / wall / 1e6:.2f} M robot-steps/s):")
    for label, s in spent.items():
        print(f"    {label:45s} {s / steps * 1e9:7.1f} ns per robot-step")
    rest = wall - sum(spent.values())
    print(f"    {'the rest (setup, streams, the frame loop)':45s} {rest / steps * 1e9:7.1f} ns per robot-step")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[1000, 10000], help="batch sizes")
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per measurement")
    ap.add_argument("--repeats", type=int, default=3, help="measurements of each rate (the median is printed)")
    ap.add_argument("--grid", action="store_true", help="the thesis grid's mix instead of one configuration")
    ap.add_argument("--breakdown", action="store_true", help="print where the fused step's time goes")
    ap.add_argument("--no-compile", action="store_true", help="skip timing the cold compilation")
    ap.add_argument("--wall", action="store_true", help="wall-clock time instead of this process's CPU time")
    args = ap.parse_args()
    global clock
    if args.wall:
        clock = time.perf_counter
    print(f"simulated arena, {args.seconds:g} s at 15 frames/s per measurement, "
          f"{'thesis grid mix' if args.grid else SCENARIO}; {'wall' if args.wall else 'CPU'} time")
    if not args.no_compile:
        print(f"  numba compilation (fresh process, empty cache): {compile_s():.1f} s")
    with use_kernel("numba"):
        timed(scenario(20, True), 5.0)  # warm-up: load the compiled kernels
    for n in args.robots:
        runs = scenario(n, args.grid)
        rates: dict[str, list[float]] = {"reference": [], "fused": [], "heat": []}
        for _ in range(args.repeats):  # interleaved: a shared machine's slow spells fall on all three
            with use_kernel("numpy"):
                rates["reference"].append(rate(runs, args.seconds))
            with use_kernel("numba"):
                rates["fused"].append(rate(runs, args.seconds))
                rates["heat"].append(rate(runs, args.seconds, heat_map=True))
        reference, fused, heat = (float(np.median(rates[k])) for k in ("reference", "fused", "heat"))
        target = TARGET_10K if n >= 10000 else TARGET_1K
        verdict = "met" if fused >= target else "not met"
        print(f"  {n:6,d} robots: fused {fused / 1e6:6.2f} M robot-steps/s ({1e9 / fused:6.0f} ns each; best "
              f"{max(rates['fused']) / 1e6:.2f} M), NumPy reference {reference / 1e6:6.2f} M ({1e9 / reference:6.0f} "
              f"ns): {fused / reference:5.1f} x;  target >= {target / 1e6:.1f} M ({verdict})")
        print(f"  {n:6,d} robots with the heat map: fused {heat / 1e6:6.2f} M robot-steps/s ({1e9 / heat:6.0f} ns "
              f"each: the map costs {1e9 / heat - 1e9 / fused:4.0f} ns)")
        if args.breakdown:
            with use_kernel("numba"):
                breakdown(runs, args.seconds)
    n_setup = max(args.robots)
    runs = scenario(n_setup, args.grid)
    with use_kernel("numba"):
        setup = setup_s(runs)
        print(f"  setup of {n_setup:,} robots (no frame simulated): {setup:.3f} s   target < {TARGET_SETUP_S} s "
              f"({'met' if setup < TARGET_SETUP_S else 'not met'})")
        seconds = min(args.seconds, 20.0)
        for heat_map in (True, False):
            per_robot = memory_per_robot(runs, seconds, heat_map)
            print(f"  memory per robot (tracemalloc peak / N, {n_setup:,} robots, {seconds:g} s, "
                  f"heat map {'on' if heat_map else 'off'}): {per_robot / 1024:.1f} kB")


if __name__ == "__main__":
    main()
