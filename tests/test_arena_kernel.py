"""The fused kernels of the control side (controller, pass stream, arena bookkeeping) compute what
the NumPy reference computes, on seeded scenarios (driftlab.kernel)."""

from __future__ import annotations

import numpy as np
import pytest

from driftlab.arena.stream import PassStream
from driftlab.arena.trajectory import Trajectory, default_trajectory
from driftlab.controller import Controller, ControllerParams
from driftlab.experiments.arena_sim import ArenaRun, simulate_arena
from driftlab.kernel import use_kernel
from driftlab.learners import make_learner
from driftlab.learners.bank import LearnerBank
from driftlab.session import Session

DT = 1 / 15
RECTANGLE = Trajectory.from_control_points([[300, 300], [1300, 300], [1300, 900], [300, 900]] * 2,
                                           m1_px=(300, 300), m2_px=(1300, 300))
#: Every controller setting and several learners, one of them a transform (heading) learner.
PARAMS = [ControllerParams(update_distance_px=u, radius_px=r, periodic_calibration=periodic, feed=feed,
                           recalibration_samples=2)
          for u, r, periodic, feed in ((50.0, 50.0, True, "raw"), (20.0, 20.0, False, "raw"),
                                       (20.0, 50.0, True, "residual"), (50.0, 20.0, False, "residual"),
                                       (50.0, 50.0, True, "raw"), (20.0, 20.0, True, "raw"))]


def bank(n: int) -> LearnerBank:
    names = ["aia", "heading", "atc"]
    return LearnerBank([make_learner(name) for name in names], np.arange(n) % len(names))


def drive(controller_or_session, seconds: float, seed: int) -> list:
    """A seeded point-mass plant driven by the controller: each robot rolls along its command
    (its RCS turned by a hidden offset) with noise; some frames are dropped or glitch."""
    n = controller_or_session.n
    rng = np.random.default_rng(seed)
    offset = rng.uniform(-np.pi, np.pi, n)
    p = np.array(RECTANGLE.m1_px, dtype=float) + rng.normal(0, 5, (n, 2))
    heading, speed = np.zeros(n), np.zeros(n)
    out = []
    for k in range(int(seconds / DT)):
        observed = p + rng.normal(0, 0.5, (n, 2))
        valid = rng.random(n) > 0.05
        observed[rng.random(n) < 0.01] += 300.0  # a reflection: a jump
        observed[~valid & (rng.random(n) < 0.5)] = np.nan
        step = controller_or_session.update(k * DT, observed, valid) if isinstance(controller_or_session, Controller) \
            else controller_or_session.step(k * DT, observed, valid)
        out.append(step)
        command = step if isinstance(controller_or_session, Controller) else step.command
        heading, speed = command.heading_deg_cw, command.speed
        angle = np.radians(heading) + offset + rng.normal(0, 0.05, n)
        p = p + (2.5 * speed * DT)[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    return out


STEP_FIELDS = ("heading_deg_cw", "speed", "sampled", "residual_error_px", "raw_error_px", "correction_px", "lost")
PASS_FIELDS = ("robot", "index", "direction", "d_px", "duration_s", "impossible")


def assert_same(a: list, b: list, names: tuple[str, ...]) -> None:
    """The frames' records ``a`` and ``b`` hold equal arrays (NaN where NaN), field by field."""
    assert len(a) == len(b)
    for name in names:
        np.testing.assert_array_equal(np.concatenate([np.ravel(getattr(x, name)) for x in a]),
                                      np.concatenate([np.ravel(getattr(y, name)) for y in b]), err_msg=name)


@pytest.mark.parametrize(("frame", "one_at_a_time"), [("path", False), ("arena", True)])
def test_the_fused_controller_decides_what_the_reference_decides(frame, one_at_a_time):
    params = [ControllerParams(**{**p.__dict__, "correction_frame": frame}) for p in PARAMS]
    runs = {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            controller = Controller(params, RECTANGLE, bank(len(params)), len(params), one_at_a_time=one_at_a_time)
            runs[kernel] = (drive(controller, 80.0, seed=3), controller)
    (steps_a, a), (steps_b, b) = runs["numpy"], runs["numba"]
    assert sum(int(s.sampled.sum()) for s in steps_a) > 100 and a.calibrations.min() >= 1
    assert_same(steps_a, steps_b, STEP_FIELDS)
    for name in ("phase", "target_index", "samples", "calibrations", "gamma_rad", "passes_since_calibration"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.learner.correction, b.learner.correction)


def test_the_fused_session_finds_the_passes_the_reference_finds():
    runs = {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            session = Session(PARAMS, RECTANGLE, bank(len(PARAMS)), len(PARAMS), pass_counts=[3, 0, 1, 0, 0, 2])
            runs[kernel] = (drive(session, 120.0, seed=5), session)
    (steps_a, a), (steps_b, b) = runs["numpy"], runs["numba"]
    assert sum(len(s.passes) for s in steps_a) >= 10
    assert a.controller.calibrations.max() >= 2  # periodic recalibration counted the passes
    assert_same([s.command for s in steps_a], [s.command for s in steps_b], STEP_FIELDS)
    assert_same([s.passes for s in steps_a], [s.passes for s in steps_b], PASS_FIELDS)
    np.testing.assert_array_equal(a.pass_counts, b.pass_counts)
    np.testing.assert_array_equal(a.last_pass_px, b.last_pass_px)


def test_the_fused_pass_stream_matches_the_reference_on_a_wandering_track():
    """Robots wander between m1 and m2 (regions of several radii) with dropped frames and jumps;
    every other frame comes without ``valid`` (NaN rows only)."""
    trajectory = default_trajectory()
    n, rng = 20, np.random.default_rng(7)
    m1, m2 = np.array(trajectory.m1_px, float), np.array(trajectory.m2_px, float)
    radius = np.linspace(20.0, 60.0, n)
    reference, fused = PassStream(trajectory, radius, n), PassStream(trajectory, radius, n)
    phase = rng.uniform(0, 2 * np.pi, n)
    out_a, out_b = [], []
    for k in range(3000):
        t = k * DT
        s = 0.5 + 0.5 * np.sin(0.3 * t + phase)
        p = m1 + s[:, None] * (m2 - m1) + rng.normal(0, 15, (n, 2))
        p[rng.random(n) < 0.01] += 200.0
        p[rng.random(n) < 0.05] = np.nan
        valid = None if k % 2 else rng.random(n) > 0.1
        with use_kernel("numpy"):
            out_a.append(reference.update(t, p, valid))
        with use_kernel("numba"):
            out_b.append(fused.update(t, p, valid))
    assert sum(len(a) for a in out_a) > 50
    assert_same(out_a, out_b, PASS_FIELDS)
    np.testing.assert_array_equal(reference.count, fused.count)


def test_the_bank_updates_the_running_means_as_the_learners_do():
    """Default, AIA, IAM and ATC (kept and periodic) fed through a bank on random masks: the
    fused update leaves each learner in the state its own update does."""
    def learners():
        return [make_learner("default"), make_learner("aia"), make_learner("iam"), make_learner("atc", training_size=4),
                make_learner("atc", training_size=3, periodic=True), make_learner("huber")]

    n, rng = 30, np.random.default_rng(11)
    group = rng.integers(0, 6, n)
    banks = {}
    for kernel in ("numpy", "numba"):
        banks[kernel] = LearnerBank(learners(), group).reset(n)
    for _ in range(40):
        errors, mask = rng.normal(0, 5, (n, 2)), rng.random(n) < 0.4
        for kernel, b in banks.items():
            with use_kernel(kernel):
                b.learn(np.where(mask[:, None], errors, 0.0), mask=mask)
    for a, b in zip(banks["numpy"].learners, banks["numba"].learners):
        np.testing.assert_array_equal(a.correction, b.correction, err_msg=a.name)
        np.testing.assert_array_equal(a.count, b.count, err_msg=a.name)
    assert np.abs(banks["numpy"].correction).max() > 0


MIXED = [ArenaRun("GPR", "carpet", True, 50.0, 50.0, "aia"),
         ArenaRun("PGW", "carpet", False, 20.0, 20.0, "atc"),
         ArenaRun("WBR", "pvc", True, 20.0, 50.0, "iam", "residual"),
         ArenaRun("GGY", "carpet", True, 50.0, 20.0, "default"),
         ArenaRun("OBO", "carpet", False, 50.0, 50.0, "heading"),
         ArenaRun("OOP", "pvc", True, 50.0, 50.0, "memory"),
         ArenaRun("GPR", "carpet", True, 20.0, 20.0, "heading", "residual"),
         ArenaRun("PGW", "pvc", False, 50.0, 50.0, "aia")]


def test_a_mixed_arena_simulation_gives_the_same_results_with_either_kernel():
    schedule = [(1.0, ["pvc", None, "carpet", None, None, "carpet", None, None])]
    results = {}
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            results[kernel] = simulate_arena(MIXED, 4, max_minutes=2.0, floor_schedule=schedule)
    a, b = results["numpy"], results["numba"]
    assert sum(len(p["index"]) for p in a.passes) >= 8 and a.heat.dtype == np.int32
    for p, q in zip(a.passes, b.passes):
        for name in ("index", "direction", "impossible"):
            np.testing.assert_array_equal(p[name], q[name])
        for name in ("d_px", "duration_s"):
            np.testing.assert_allclose(p[name], q[name], rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_allclose(a.correction_px, b.correction_px, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(a.heat, b.heat)
    np.testing.assert_allclose(a.orbit_s, b.orbit_s, rtol=1e-12)
    np.testing.assert_array_equal(a.duration_s, b.duration_s)
    assert [[(t, round(g, 9)) for t, g, _ in c] for c in a.calibrations] == \
        [[(t, round(g, 9)) for t, g, _ in c] for c in b.calibrations]
    assert sum(len(c) for c in a.calibrations) > len(MIXED)  # the periodic runs recalibrated


def test_the_heat_map_is_optional_and_changes_nothing_else():
    with use_kernel("numba"):
        full = simulate_arena(MIXED[:3], 1, max_minutes=0.5)
        bare = simulate_arena(MIXED[:3], 1, max_minutes=0.5, heat_map=False)
    assert bare.heat is None and full.heat.shape == (3, 30, 40)
    assert full.heat.sum() > 0
    np.testing.assert_array_equal(full.samples, bare.samples)
    np.testing.assert_array_equal(full.orbit_s, bare.orbit_s)


#: Only the bank's running means (the fused frame loop's batches): every thesis learner, both
#: feeds, both floors, periodic and not.
BANK_ONLY = [ArenaRun("GPR", "carpet", True, 50.0, 50.0, "aia"),
             ArenaRun("PGW", "carpet", False, 20.0, 20.0, "atc"),
             ArenaRun("WBR", "pvc", True, 20.0, 50.0, "iam", "residual"),
             ArenaRun("GGY", "carpet", True, 50.0, 20.0, "default"),
             ArenaRun("OOP", "pvc", False, 50.0, 50.0, "aia"),
             ArenaRun("PGW", "pvc", True, 20.0, 20.0, "atc")]


@pytest.mark.parametrize("batteries", ["full", "dying"])
def test_the_fused_frame_loop_runs_the_frames_the_frame_by_frame_loop_runs(monkeypatch, batteries):
    """The whole loop in one kernel (arena_sim._FusedLoop) against the same kernels called frame
    by frame from Python: the same results to the bit, progress reports included — through
    floor changes, batteries that die one by one until none is left, and the NumPy reference."""
    from dataclasses import replace

    from driftlab.experiments import arena_sim
    from driftlab.robot.fleet import FLEET
    from driftlab.robot.params import SURFACES

    schedule = [(0.5, ["pvc", None, "carpet", None, None, "carpet"]), (1.2, ["carpet", "pvc", None, None, None, None])]
    extra = {}
    if batteries == "dying":
        extra = {"robot_params": [replace(FLEET[r.robot], battery_runtime_min=m)
                                  for r, m in zip(BANK_ONLY, (0.6, 1.1, 2.0, 0.9, 1.4, 1.7))],
                 "surfaces": [SURFACES[r.floor] for r in BANK_ONLY]}
    spans = []
    run = arena_sim._FusedLoop.run

    def simulate(kernel: str, loop: bool):
        reports = []
        with monkeypatch.context() as patch:
            if loop:  # count the spans
                patch.setattr(arena_sim._FusedLoop, "run", lambda self, *span: spans.append(span) or run(self, *span))
            else:  # the frame-by-frame loop
                patch.setattr(arena_sim._FusedLoop, "of", classmethod(lambda cls, *args: None))
            with use_kernel(kernel):
                result = simulate_arena(BANK_ONLY, 3, max_minutes=3.0, floor_schedule=schedule,
                                        on_progress=lambda *report: reports.append(report), **extra)
        return result, reports

    (a, reports_a), (b, reports_b), (c, _) = simulate("numba", True), simulate("numba", False), simulate("numpy", False)
    assert len(spans) >= 3  # the floor changes and the progress reports end spans
    assert a.frames == b.frames and reports_a == reports_b and len(reports_a) >= 2
    for p, q in zip(a.passes, b.passes):
        for name in p:
            np.testing.assert_array_equal(p[name], q[name], err_msg=name)
    for name in ("samples", "correction_px", "duration_s", "heat", "orbit_s"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.calibrations == b.calibrations and sum(map(len, a.calibrations)) > len(BANK_ONLY)
    assert sum(len(p["index"]) for p in a.passes) >= 20
    if batteries == "dying":
        assert a.frames < 3 * 60 * 15 and np.ptp(a.duration_s) > 30  # one by one, then all: the loop stopped
    np.testing.assert_array_equal(a.samples, c.samples)  # and the NumPy reference (last bits of exp/log aside)
    np.testing.assert_allclose(a.duration_s, c.duration_s)
    for p, q in zip(a.passes, c.passes):
        np.testing.assert_allclose(p["d_px"], q["d_px"], rtol=1e-9)


def test_small_batches_run_the_reference_unless_a_kernel_is_named(monkeypatch):
    """A step over a few robots (a live drive) runs NumPy: no kernel to load or compile mid-drive;
    a kernel named by use_kernel (in this thread only) or DRIFTLAB_KERNEL runs at every size."""
    import threading

    from driftlab.kernel import FUSED_MIN_BATCH, fused

    monkeypatch.delenv("DRIFTLAB_KERNEL", raising=False)
    assert fused() and fused(FUSED_MIN_BATCH) and not fused(2)
    seen = []
    with use_kernel("numba"):
        assert fused(2)
        thread = threading.Thread(target=lambda: seen.append(fused(2)))
        thread.start()
        thread.join()
    assert seen == [False] and not fused(2)
    monkeypatch.setenv("DRIFTLAB_KERNEL", "numba")
    assert fused(2)
    monkeypatch.setenv("DRIFTLAB_KERNEL", "numpy")
    assert not fused() and not fused(10**6)


def test_a_live_session_of_a_few_robots_loads_no_kernel():
    import os
    import subprocess
    import sys

    script = ("import sys, numpy as np\n"
              "from driftlab.arena.trajectory import default_trajectory\n"
              "from driftlab.controller import ControllerParams\n"
              "from driftlab.learners import make_learner\n"
              "from driftlab.learners.bank import LearnerBank\n"
              "from driftlab.session import Session\n"
              "n = 3\n"
              "bank = LearnerBank([make_learner('aia')], np.zeros(n, int))\n"
              "s = Session(ControllerParams(), default_trajectory(), bank, n)\n"
              "start = np.array(default_trajectory().m1_px, float) + np.arange(n)[:, None]\n"
              "steps = [s.step(k / 15, start + [3.0 * k, 0.0], None) for k in range(300)]\n"
              "samples = sum(int(step.command.sampled.sum()) for step in steps)\n"
              "print(samples, ','.join(sorted(m.rpartition('.')[2] for m in sys.modules if m.endswith('_kernel'))))\n")

    def run(**kernel: str) -> tuple[int, str]:
        env = {k: v for k, v in os.environ.items() if k != "DRIFTLAB_KERNEL"} | kernel
        out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True)
        samples, _, modules = out.stdout.strip().partition(" ")
        return int(samples), modules

    samples, modules = run()
    assert samples > 0 and modules == ""  # the learners were fed, by the NumPy reference
    samples_named, modules = run(DRIFTLAB_KERNEL="numba")  # the same samples, by the kernels
    assert samples_named == samples and {"bank_kernel", "stream_kernel", "waypoint_kernel"} <= set(modules.split(","))


def test_the_written_out_atan2_is_the_kernels_to_the_bit_and_libms_to_two_ulp():
    import numba

    from driftlab.geometry import atan2
    from driftlab.geometry_kernel import atan2 as fused_atan2

    @numba.njit
    def fused(y, x, out):
        for i in range(y.shape[0]):
            out[i] = fused_atan2(y[i], x[i])

    rng = np.random.default_rng(7)
    special = np.array([0.0, -0.0, 1.0, -1.0, 3.0, -3.0, 1e-300, -1e300, np.nan])
    sx, sy = (a.ravel() for a in np.meshgrid(special, special))
    scale = 10.0 ** rng.uniform(-6, 6, (2, 200_000))
    x = np.concatenate([rng.normal(size=200_000) * scale[0], sx, np.linspace(-1, 1, 2001)])
    y = np.concatenate([rng.normal(size=200_000) * scale[1], sy, np.linspace(1, -1, 2001)])  # (|y| = |x| too)
    got, want, numpy = np.empty_like(x), np.arctan2(y, x), atan2(y, x)
    fused(y, x, got)
    assert np.array_equal(got.view(np.int64), numpy.view(np.int64))  # NaN where an argument is NaN, signed zeros
    assert np.all(np.abs(numpy - want) <= 2 * np.spacing(np.abs(want)), where=~np.isnan(want))
    nan = np.isnan(want)
    assert np.array_equal(np.isnan(numpy), nan) and np.array_equal(np.signbit(numpy[~nan]), np.signbit(want[~nan]))


def test_the_kernels_radius_test_is_the_square_roots_on_the_edge():
    import numba

    from driftlab.geometry_kernel import length, within

    @numba.njit
    def both(x, y, r, fast, slow):
        for i in range(x.shape[0]):
            fast[i] = within(x[i], y[i], r[i])
            slow[i] = length(x[i], y[i]) <= r[i]

    rng = np.random.default_rng(8)
    r = np.concatenate([rng.uniform(0, 200, 300_000), rng.choice([0.0, -1.0, np.nan, np.inf, 50.0], 20_000)])
    angle = rng.uniform(0, 2 * np.pi, r.size)
    size = np.where(np.isfinite(r), r, 10.0) * (1 + rng.integers(-30, 30, r.size) * 2.0**-52)  # the edge, ulps apart
    x, y = size * np.cos(angle), size * np.sin(angle)
    x[::97] = np.nan
    fast, slow = np.empty(r.size, bool), np.empty(r.size, bool)
    both(x, y, r, fast, slow)
    assert np.array_equal(fast, slow) and 0.3 < fast.mean() < 0.7
