"""The plant's fused kernels (random streams, robot model, camera) against their NumPy references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from driftlab.camera.model import CameraModel
from driftlab.errors import DriftlabError
from driftlab.experiments.run_streams import RunStreams, run_entropy
from driftlab.kernel import use_kernel
from driftlab.noise import counter
from driftlab.robot.model import SpheroModel
from driftlab.robot.params import RobotParams, Surface

KINDS = ("uniform", "normal", "exponential")


def keys(n: int, seed: int = 0) -> list[list[int]]:
    return [run_entropy(seed + i, ("plant", i % 3)) for i in range(n)]


@pytest.mark.parametrize("kind", KINDS)
def test_the_counter_generator_gives_numpy_and_numba_the_same_numbers(kind):
    from driftlab.noise import counter_kernel

    stream = counter.stream_keys(counter.run_hashes(keys(2000)), counter.site_hash("test"))
    for frame in (0, 1, 12345, 2**39):
        want = counter.draw(kind, stream, frame, 3)
        got = np.empty((2000, 3))
        counter_kernel.fill(KINDS.index(kind), stream, frame, got)
        assert np.array_equal(got, want) or np.allclose(got, want, rtol=1e-15, atol=0)
    words = np.empty((2000, 3), dtype=np.uint64)
    counter_kernel.words(stream, 7, words)
    assert np.array_equal(words, counter.bits(stream, 7, 3))  # the integer stage is bit-identical


def test_the_counter_uniforms_and_normals_pass_basic_statistics():
    stream = counter.stream_keys(counter.run_hashes(keys(1000)), counter.site_hash("stats"))
    u = counter.draw("uniform", stream, 3, 1000)  # 10⁶ numbers: 1,000 runs × 1,000 columns
    assert abs(u.mean() - 0.5) < 5 * np.sqrt(1 / 12 / u.size)
    assert abs(u.var() - 1 / 12) < 5 * np.sqrt(1 / 180 / u.size)
    assert stats.kstest(u.ravel(), "uniform").pvalue > 1e-3
    counts = np.bincount(np.floor(u.ravel() * 100).astype(int), minlength=100)
    assert stats.chisquare(counts).pvalue > 1e-3
    for a, b in ((u[:, :-1], u[:, 1:]), (u[:-1], u[1:])):  # neighbouring columns, neighbouring runs
        assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 5 / np.sqrt(a.size)
    nxt = counter.draw("uniform", stream, 4, 1000)  # the next frame
    assert abs(np.corrcoef(u.ravel(), nxt.ravel())[0, 1]) < 5 / np.sqrt(u.size)
    z = counter.draw("normal", stream, 3, 1000).ravel()
    assert abs(z.mean()) < 5e-3 and abs(z.std() - 1) < 5e-3
    assert stats.kstest(z, "norm").pvalue > 1e-3
    tail = np.abs(z)[np.abs(z) > 2.5]  # the ziggurat's wedges and tail
    assert stats.kstest(tail, lambda x: 1 - stats.norm.sf(x) / stats.norm.sf(2.5)).pvalue > 1e-3
    e = counter.draw("exponential", stream, 3, 300).ravel()
    assert stats.kstest(e, "expon").pvalue > 1e-3


def test_the_models_cosine_and_sine_are_within_two_ulp_of_numpys():
    from driftlab.robot.trig import cos_sin

    x = np.concatenate([np.random.default_rng(2).uniform(-50, 50, 200_000), np.linspace(-7, 7, 20_001),
                        np.random.default_rng(3).uniform(-1e5, 1e5, 10_000), [0.0, -0.0, np.pi / 4, np.pi]])
    cos, sin = cos_sin(x)
    for got, want in ((cos, np.cos(x)), (sin, np.sin(x))):
        assert np.all(np.abs(got - want) <= np.maximum(2 * np.spacing(np.abs(want)), 2.3e-16))
        assert np.mean(got == want) > 0.7


def test_the_kernels_angle_wrap_is_pythons_modulo_bit_for_bit():
    import numba

    from driftlab.robot.model_kernel import mod360

    @numba.njit
    def wrap(x, out):
        for i in range(x.shape[0]):
            out[i] = mod360(x[i])

    rng = np.random.default_rng(5)
    turns = np.arange(-3000, 3000) * 360.0
    x = np.concatenate([rng.uniform(-1e7, 1e7, 100_000), rng.uniform(-720, 720, 100_000), turns,
                        np.nextafter(turns, np.inf), np.nextafter(turns, -np.inf),
                        [0.0, -0.0, 5e-324, -5e-324, -1e-17, 1e-17, np.nextafter(360.0, 0), -np.nextafter(360.0, 0)]])
    got = np.empty_like(x)
    wrap(x, got)
    assert np.array_equal(got.view(np.int64), (x % 360.0).view(np.int64))  # the signs of zeros too


def test_a_run_draws_the_same_alone_in_a_batch_and_when_frames_are_skipped():
    batch = keys(1000)
    alone, crowd = RunStreams([batch[417]]), RunStreams(batch)
    seen = []
    for frame in range(40):
        a = alone.standard_normal((1, 2), site="s")
        if frame % 13 == 5:  # the crowd draws only now and then
            seen.append((a[0], crowd.standard_normal((1000, 2), site="s")[417]))
        alone.tick()
        crowd.tick()
    assert len(seen) == 3 and all(np.array_equal(a, b) for a, b in seen)
    with use_kernel("numpy"):
        again = RunStreams(batch)
        for _ in range(5):
            again.tick()
        assert np.array_equal(again.standard_normal((1000, 2), site="s")[417], seen[0][0])


def plant(n: int = 60):
    """Robots with every effect: latency (two values), kicks, grip delay, slip, drift (scaled on one floor), heading
    and position noise, the battery's speed sag."""
    robots = [RobotParams(wheel_mismatch=0.03, command_latency_s=0.1, rcs_drift_sd_deg_min=0.5,
                          rcs_random_walk_deg_sqrt_min=0.3, position_noise_cm_sqrt_m=0.5, battery_runtime_min=0.1,
                          battery_speed_sag=0.3),
              RobotParams(wheel_mismatch=-0.02, command_latency_s=0.1, rcs_drift_deg_min=1.0,
                          position_noise_cm_sqrt_m=1.0, battery_runtime_min=3.0)]
    floors = [Surface("rough", 0.9, stiction_speed_cm_s=5.0, grip_delay_s=0.1, slip_sd=0.05, slip_correlation_s=2.0,
                      heading_noise_deg_sqrt_s=20.0, start_kick_deg=20.0, heading_noise_saturation_cm_s=14.0,
                      rcs_drift_scale=0.6),
              Surface("plain")]
    return [robots[i % 2] for i in range(n)], [floors[(i // 2) % 2] for i in range(n)]


def drive(kernel: str, frames: int = 300, uniform_latency: bool = True) -> list[np.ndarray]:
    n = 60
    params, floors = plant(n)
    if not uniform_latency:
        params = [p if i % 3 else RobotParams(command_latency_s=0.2) for i, p in enumerate(params)]
    camera = CameraModel(frame_rate_hz=15.0, reflection_probability=0.05, drop_probability=0.1)
    spotted = CameraModel(frame_rate_hz=15.0, reflection_probability=0.1, reflection_spots_px=[(10, 10), (500, 40)])
    seen = []
    with use_kernel(kernel):
        streams = RunStreams(keys(n))
        start = streams.uniform(0, 400, (n, 2), site="start")
        model = SpheroModel(params, floors, streams, position_cm=start, heading_rad=streams.uniform(-3, 3, n))
        for frame in range(frames):
            streams.tick()
            observed, valid = camera.observe(model.position_cm, streams)
            other, _ = spotted.observe(model.position_cm, streams)
            seen += [observed, valid, other]
            if frame % 40 == 0:  # start and stop again (grip delay, kicks)
                model.stop(np.arange(n) % 2 == 0)
            else:
                model.roll(np.full(n, 7.0 * frame % 360), np.full(n, 20.0 + frame % 90))
            if frame == 150:
                model.reset_heading(np.arange(n) < 10)
            model.step(1 / 15)
            seen += [model.position_cm, model.heading_rad, model.rcs_offset_rad, model.speed_cm_s,
                     model.battery_fraction, model.battery_alive]
    return seen


@pytest.mark.parametrize("uniform_latency", [True, False])
def test_model_and_camera_kernels_equal_the_numpy_reference(uniform_latency):
    numpy_, numba_ = drive("numpy", uniform_latency=uniform_latency), drive("numba", uniform_latency=uniform_latency)
    assert len(numpy_) == len(numba_)
    for a, b in zip(numpy_, numba_):
        assert np.array_equal(np.isnan(a), np.isnan(b)) if a.dtype == float else np.array_equal(a, b)
        if a.dtype == float:
            assert np.allclose(a, b, rtol=1e-9, atol=1e-9, equal_nan=True)
    final = numpy_[-6:]
    assert not final[-1].all() and final[-1].any()  # some batteries died (the short ones), others drive on
    assert np.isnan(numpy_[0]).any()  # drops


def test_the_kernel_path_rejects_what_the_reference_rejects():
    params, floors = plant(4)
    with use_kernel("numba"):
        streams = RunStreams(keys(4))
        model = SpheroModel(params, floors, streams)
        with pytest.raises(DriftlabError, match="speed"):
            model.roll(np.zeros(4), np.array([10.0, 300.0, 0.0, 0.0]))
        streams.tick()
        model.step(0.1)
        with pytest.raises(DriftlabError, match="twice in one frame"):
            model.step(0.1)
        with pytest.raises(DriftlabError, match="NaN"):
            CameraModel().observe(np.full((4, 2), np.nan), streams)


def test_the_models_import_without_numba():
    import subprocess
    import sys

    code = ("import sys, driftlab.robot.model, driftlab.camera.model, driftlab.experiments.run_streams; "
            "print('numba' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() \
        == "False"
