"""Benchmark: driftlab's arena kernel side by side with IR-SIM, N robots following a waypoint loop.

Runs, in one process and one run, the same scenario in IR-SIM (``ir-sim`` on PyPI, module
``irsim``; ``pip install -e '.[bench]'``) and in driftlab's simulated arena
(:func:`driftlab.experiments.arena_sim.simulate_arena`, the public path, so whichever kernel
:func:`driftlab.kernel.kernel_name` picks runs), at N = 10, 100 and 1,000 robots, and prints
robot-steps per second of each and their ratio (target: driftlab ≥ 300 × IR-SIM at N = 1,000).

The scenario, the same in both:

- **robots**: N differential-drive robots, no obstacles, nothing rendered, no collisions
  (IR-SIM: ``collision_mode: unobstructed`` and every robot ``unobstructed``; driftlab has none);
- **waypoints**: the 40 targets of driftlab's default arena loop
  (:func:`driftlab.arena.trajectory.default_trajectory`, thesis §6.2), driven in order, straight
  from one to the next, and from the last back to the first, for ever
  (driftlab: :meth:`Trajectory.from_targets`; IR-SIM: the list as each robot's ``goal`` with
  ``behavior: {name: dash, loop: true}``); px → m at 4 px/cm (IR-SIM's y axis points up, so its
  loop is the mirror image: the same lengths and turns);
- **arrival**: within 50 px = 12.5 cm of a waypoint (driftlab's target radius r, Table 6.1;
  IR-SIM's ``goal_threshold``);
- **speed**: at most driftlab's controller's ``max_speed`` 60 (≈ 47 cm/s, Eq. 6.1) — IR-SIM's
  ``vel_max`` [0.47 m/s, 3 rad/s];
- **start**: every robot at the first waypoint (m1) plus N(0, 2 cm) per axis, uniform heading;
- **time step**: 1/15 s (driftlab's camera and control rate); driftlab ``--seconds`` × 15 steps;
  IR-SIM as many, but at most ``--irsim-robot-steps`` / N steps (so the run stays at a couple of
  minutes; both are reported per robot-step, which is what they cost: each IR-SIM step is a Python
  loop over its robots, each driftlab step vectorised over them).

What is timed.  IR-SIM: its stepping loop only (``env.step()``, headless: ``headless=True``, no
``render()``, no animation, no saving); building the world from the YAML file (written to a
temporary directory) is timed apart.  IR-SIM is timed twice: as configured (``env.step()``: the
``dash`` behaviour picks each robot's velocity; on the way, each robot's behaviour step builds the
list of all other objects, O(N²) per step) and with the same ``dash`` computed per robot by
IR-SIM's own behaviour function and passed as actions (``env.step(actions)``: the same states,
checked at every N, without the O(N²) list).  The ratio is taken to the faster of the two.
driftlab: the stepping rate is ``N·(S − 1) / (t(S steps) − t(1 step))`` of two calls, so setup
(building the robots, camera, controller, learners: the ``t(1 step)`` call) is reported apart;
the kernels are compiled (or loaded from numba's cache) by a warm-up call before any timing, and
IR-SIM is warmed up likewise (a few steps of a small world).  With ``--repeats K`` each
simulator is measured K times and the fastest kept (both alike; the machine may be shared).

What each step does.  driftlab's step does far more than IR-SIM's: a Sphero plant (battery,
bounded acceleration, breakaway dead time and heading kick, rolling slip, RCS heading drift,
a yaw controller, wheel mismatch, floor heading noise, command latency), a camera (noise,
dropped detections, reflections), the thesis's waypoint controller (calibration of the RCS
offset at the start, Eq. 6.1's speed law, the learned correction), a learner (IAM) fed an error
sample every u = 50 px, pass detection between m1 and m2, a heat map and orbit detection.
IR-SIM's step does what driftlab's does not: a shapely geometry per robot per step, a
spatial-index (STRtree) collision query over all robots (robots start bunched, so at N = 1,000
its candidate pairs are many), and a per-step state history per robot.  Its kinematics are
ideal (unicycle, noise off).

    pip install -e '.[bench]' && python benchmarks/bench_swarm.py [--seconds 60] [--irsim-robot-steps 30000]
        [--sizes 10,100,1000] [--repeats 1]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from driftlab.arena.trajectory import Trajectory, default_trajectory
from driftlab.controller import ControllerParams
from driftlab.experiments.arena_sim import ArenaRun, simulate_arena
from driftlab.kernel import kernel_name
from driftlab.sphero import ARENA_PX_PER_CM, CM_S_PER_SPEED_UNIT, SHELL_DIAMETER_CM

SIZES = (10, 100, 1000)
DT_S = 1.0 / 15.0
RADIUS_PX = 50.0
#: One robot's configuration (every robot its own seed): GPR on carpet, no periodic
#: recalibration (it drives the loop throughout), u = r = 50 px, the IAM learner.
RUN = ArenaRun("GPR", "carpet", False, 50.0, RADIUS_PX, "iam")
TOP_SPEED_M_S = ControllerParams().max_speed * CM_S_PER_SPEED_UNIT / 100.0
TURN_RATE_RAD_S = 3.0
START_SD_CM = 2.0
ARENA_HEIGHT_PX = 1200.0


def waypoint_loop() -> Trajectory:
    """The default loop's 40 targets as a waypoint loop (straight lines between them)."""
    return Trajectory.from_targets(default_trajectory().targets_px)


# --- driftlab -------------------------------------------------------------------------------


def driftlab_call_s(loop: Trajectory, n: int, steps: int) -> float:
    """Wall time of one ``simulate_arena`` call of ``steps`` frames with ``n`` robots."""
    t0 = time.perf_counter()
    result = simulate_arena([RUN] * n, run_seeds=range(n), trajectory=loop,
                            max_minutes=(steps + 0.5) * DT_S / 60.0)
    wall = time.perf_counter() - t0
    assert result.frames == steps, (result.frames, steps)  # no battery died
    return wall


def driftlab_rate(loop: Trajectory, n: int, steps: int) -> tuple[float, float]:
    """(setup s, stepping robot-steps/s): a 1-frame call (setup) against a ``steps``-frame one."""
    setup = driftlab_call_s(loop, n, 1)
    whole = driftlab_call_s(loop, n, steps)
    return setup, n * (steps - 1) / max(whole - setup, 1e-9)


# --- IR-SIM ---------------------------------------------------------------------------------


def import_irsim():
    """``irsim`` and its dash behaviour, imported quietly (it prints the GUI backends it tries)."""
    with contextlib.redirect_stdout(io.StringIO()):
        import irsim
        from irsim.lib.behavior.behavior_methods import beh_diff_dash
    return irsim, beh_diff_dash


def irsim_world(directory: Path, loop: Trajectory, n: int, rng: np.random.Generator) -> Path:
    """The scenario as an IR-SIM world file (metres, y up): ``n`` robots on the waypoint loop."""
    import yaml  # IR-SIM's own dependency

    px_per_m = ARENA_PX_PER_CM * 100.0
    goals = [[float(x / px_per_m), float((ARENA_HEIGHT_PX - y) / px_per_m), 0.0] for x, y in loop.targets_px]
    start = np.array(goals[0][:2]) + rng.normal(0.0, START_SD_CM / 100.0, (n, 2))
    heading = rng.uniform(-np.pi, np.pi, n)
    world = {
        "world": {"width": 4.0, "height": 3.0, "step_time": DT_S, "sample_time": DT_S,
                  "collision_mode": "unobstructed"},
        "robot": [{
            "number": n, "distribution": {"name": "manual"}, "kinematics": {"name": "diff"},
            "shape": {"name": "circle", "radius": SHELL_DIAMETER_CM / 200.0},
            "state": [[float(x), float(y), float(h)] for (x, y), h in zip(start, heading)],
            "goal": [goals] * n, "goal_threshold": RADIUS_PX / px_per_m,
            "vel_max": [TOP_SPEED_M_S, TURN_RATE_RAD_S], "behavior": {"name": "dash", "loop": True},
            "unobstructed": True,
        }],
    }
    path = directory / f"swarm_{n}.yaml"
    path.write_text(yaml.safe_dump(world), encoding="utf-8")
    return path


def irsim_rates(irsim, dash, world: Path, n: int, steps: int) -> tuple[float, float, float, np.ndarray, np.ndarray]:
    """(build s, behaviour robot-steps/s, actions robot-steps/s, final states of each) of ``steps``."""
    def make():
        t0 = time.perf_counter()
        env = irsim.make(str(world), display=False, headless=True, log_level="ERROR")
        return env, time.perf_counter() - t0

    env, build = make()
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step()
    behaviour = n * steps / (time.perf_counter() - t0)
    behaviour_states = env.get_robot_state().copy()

    def dash_action(robot):
        robot.pre_process()  # as its step does before the behaviour: a finished loop starts again
        return dash(robot, [])

    env, _ = make()
    robots = env.robot_list
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step([dash_action(robot) for robot in robots], action_id=0)  # actions for robots 0, 1, … in order
    actions = n * steps / (time.perf_counter() - t0)
    return build, behaviour, actions, behaviour_states, env.get_robot_state().copy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds of driftlab's runs")
    ap.add_argument("--irsim-robot-steps", type=int, default=30_000,
                    help="IR-SIM runs at most this many robot-steps per measurement (steps = this / N)")
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)), help="robot counts, comma-separated")
    ap.add_argument("--repeats", type=int, default=1,
                    help="measure each simulator this many times and keep the fastest (a shared machine)")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    steps = max(2, round(args.seconds / DT_S))
    loop = waypoint_loop()
    irsim, dash = import_irsim()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} CPUs")
    print(f"driftlab kernel: {kernel_name()} (driftlab.kernel.kernel_name())   IR-SIM {irsim.__version__}")
    print(f"scenario: {len(loop.targets_px)}-waypoint loop, dt = 1/15 s, arrival 12.5 cm, top speed "
          f"{TOP_SPEED_M_S * 100:.0f} cm/s, headless, no obstacles, no collisions")
    simulate_arena([RUN] * 2, run_seeds=range(2), trajectory=loop, max_minutes=10 * DT_S / 60.0)  # compile/warm

    print(f"{'N':>5} | {'IR-SIM build':>12} {'steps':>5} {'dash behaviour':>15} {'dash as actions':>16} | "
          f"{'driftlab setup':>14} {'steps':>5} {'stepping':>12} | {'ratio':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        irsim_rates(irsim, dash, irsim_world(Path(tmp), loop, 2, np.random.default_rng(0)), 2, 20)  # warm up
        for n in sizes:
            irsim_steps = max(2, min(steps, args.irsim_robot_steps // n))
            world = irsim_world(Path(tmp), loop, n, np.random.default_rng(n))
            runs = [irsim_rates(irsim, dash, world, n, irsim_steps) for _ in range(max(1, args.repeats))]
            build, behaviour, actions = (min(r[0] for r in runs), max(r[1] for r in runs), max(r[2] for r in runs))
            if not np.allclose(runs[0][3], runs[0][4]):
                print(f"  warning: IR-SIM's two modes ended in different states at N = {n}")
            ours = [driftlab_rate(loop, n, steps) for _ in range(max(1, args.repeats))]
            setup, rate = min(r[0] for r in ours), max(r[1] for r in ours)
            best = max(behaviour, actions)
            target = "  (target >= 300 x)" if n == 1000 else ""
            print(f"{n:5d} | {build:10.2f} s {irsim_steps:5d} {behaviour:15,.0f} {actions:16,.0f} | "
                  f"{setup:12.3f} s {steps:5d} {rate:12,.0f} | {rate / best:6.1f} x{target}", flush=True)
    print("robot-steps/s; ratio = driftlab stepping / the faster IR-SIM mode; setup and build are not in the rates")
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
