"""Tests of the simulated overhead camera (thesis §6.1.1, §6.3).

Rates are checked against binomial tolerances and the noise against the standard errors
of a sample mean and standard deviation, at 5 standard errors with fixed seeds.
"""

import math

import numpy as np
import pytest

from driftlab.camera import PX_PER_CM, CameraModel
from driftlab.errors import DriftlabError

N = 200_000
Z = 5.0  # standard errors allowed
CENTRE_CM = (200.0, 150.0)  # the middle of the 4 x 3 m arena


def at_centre(n: int = N) -> np.ndarray:
    return np.tile(CENTRE_CM, (n, 1))


def binomial_tolerance(n: int, p: float) -> float:
    return Z * math.sqrt(n * p * (1 - p))


def test_mapping_is_4_px_per_cm_from_the_top_left_corner() -> None:
    camera = CameraModel()
    assert PX_PER_CM == 4.0
    cm = [[0, 0], [400, 300], [12.5, 7.25]]
    px = [[0, 0], [1600, 1200], [50, 29]]
    np.testing.assert_array_equal(camera.cm_to_px(cm), px)
    np.testing.assert_array_equal(camera.px_to_cm(px), cm)
    assert camera.cm_to_px(20.0) == 80.0  # a length


def test_frame_interval_is_the_inverse_frame_rate() -> None:
    assert CameraModel().frame_interval_s == pytest.approx(1 / 30)
    assert CameraModel(frame_rate_hz=60.0).frame_interval_s == pytest.approx(1 / 60)


def test_noiseless_camera_reports_the_exact_pixels() -> None:
    camera = CameraModel(noise_std_px=0.0, reflection_probability=0.0, drop_probability=0.0)
    true_cm = np.array([[10.0, 20.0], [399.0, 1.5], [0.0, 300.0]])
    positions_px, valid = camera.observe(true_cm, np.random.default_rng(0))
    np.testing.assert_array_equal(positions_px, true_cm * 4)
    np.testing.assert_array_equal(valid, True)


def test_noise_is_gaussian_with_the_given_std_per_axis() -> None:
    sigma = 2.0
    camera = CameraModel(noise_std_px=sigma, reflection_probability=0.0, drop_probability=0.0)
    positions_px, valid = camera.observe(at_centre(), np.random.default_rng(1))
    assert valid.all()
    error = positions_px - camera.cm_to_px(CENTRE_CM)
    np.testing.assert_allclose(error.mean(axis=0), 0.0, atol=Z * sigma / math.sqrt(N))
    # Standard error of a sample standard deviation of a normal: sigma / sqrt(2 (N - 1)).
    sd_se = sigma / math.sqrt(2 * (N - 1))
    np.testing.assert_allclose(error.std(axis=0, ddof=1), sigma, atol=Z * sd_se)
    # Independent axes: correlation within its standard error 1 / sqrt(N).
    assert abs(np.corrcoef(error.T)[0, 1]) < Z / math.sqrt(N)


def test_drop_rate_and_dropped_frames_are_nan() -> None:
    p = 0.2
    camera = CameraModel(drop_probability=p, reflection_probability=0.0)
    positions_px, valid = camera.observe(at_centre(), np.random.default_rng(2))
    assert abs((~valid).sum() - N * p) < binomial_tolerance(N, p)
    assert np.all(np.isnan(positions_px[~valid]))
    assert np.all(np.isfinite(positions_px[valid]))


def test_reflections_land_on_the_fixed_spot_at_their_rate() -> None:
    p, spot_px = 0.05, (100.0, 100.0)
    camera = CameraModel(
        reflection_probability=p, reflection_spots_px=[spot_px], drop_probability=0.1
    )
    positions_px, valid = camera.observe(at_centre(), np.random.default_rng(3))
    # With 1 px noise every detection is within 10 px of either the robot or the spot.
    near_spot = np.linalg.norm(positions_px - spot_px, axis=1) < 10
    near_robot = np.linalg.norm(positions_px - camera.cm_to_px(CENTRE_CM), axis=1) < 10
    np.testing.assert_array_equal(near_spot | near_robot, valid)
    assert np.all(valid[near_spot])  # reflections look valid
    n_valid = int(valid.sum())  # reflections happen on detected (not dropped) frames
    assert abs(near_spot.sum() - n_valid * p) < binomial_tolerance(n_valid, p)


def test_reflections_without_spots_are_uniform_over_the_image() -> None:
    camera = CameraModel(noise_std_px=0.0, reflection_probability=1.0, drop_probability=0.0)
    positions_px, valid = camera.observe(at_centre(), np.random.default_rng(4))
    assert valid.all()
    size_px = np.array([camera.width_px, camera.height_px])
    assert np.all((positions_px >= 0) & (positions_px <= size_px))
    # Uniform on [0, w]: mean w/2 and standard deviation w / sqrt(12); the sample standard
    # deviation of a uniform (kurtosis 9/5) has relative standard error sqrt((9/5 - 1) / 4N).
    sd_px = size_px / math.sqrt(12)
    assert np.all(np.abs(positions_px.mean(axis=0) - size_px / 2) < Z * sd_px / math.sqrt(N))
    relative_se = math.sqrt((9 / 5 - 1) / (4 * N))
    assert np.all(np.abs(positions_px.std(axis=0, ddof=1) / sd_px - 1) < Z * relative_se)


def test_robots_outside_the_image_are_not_detected() -> None:
    camera = CameraModel(drop_probability=0.0, reflection_probability=0.0)
    true_cm = [[-1.0, 50.0], [200.0, 301.0], [200.0, 150.0]]
    _, valid = camera.observe(true_cm, np.random.default_rng(5))
    np.testing.assert_array_equal(valid, [False, False, True])


def test_a_whole_recording_at_once_and_same_seed_same_output() -> None:
    camera = CameraModel(reflection_probability=0.01, drop_probability=0.05)
    track_cm = np.random.default_rng(6).uniform((0, 0), (400, 300), (3, 500, 2))  # (N, T, 2)
    first = camera.observe(track_cm, np.random.default_rng(7))
    second = camera.observe(track_cm, np.random.default_rng(7))
    assert first[0].shape == (3, 500, 2) and first[1].shape == (3, 500)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    other = camera.observe(track_cm, np.random.default_rng(8))
    assert not np.array_equal(first[1], other[1])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"width_px": 0}, "width_px"),
        ({"height_px": 12.5}, "height_px"),
        ({"px_per_cm": -4.0}, "px_per_cm"),
        ({"frame_rate_hz": 0.0}, "frame_rate_hz"),
        ({"frame_rate_hz": math.inf}, "frame_rate_hz"),
        ({"noise_std_px": -1.0}, "noise_std_px"),
        ({"noise_std_px": math.nan}, "noise_std_px"),
        ({"reflection_probability": 1.5}, "reflection_probability"),
        ({"drop_probability": -0.1}, "drop_probability"),
        ({"drop_probability": math.nan}, "drop_probability"),
        ({"reflection_spots_px": []}, "reflection_spots_px"),
        ({"reflection_spots_px": [(1.0, 2.0, 3.0)]}, "reflection_spots_px"),
        ({"reflection_spots_px": [(1700.0, 100.0)]}, "inside"),
    ],
)
def test_invalid_parameters_are_rejected(kwargs: dict, name: str) -> None:
    with pytest.raises(DriftlabError, match=name):
        CameraModel(**kwargs)


@pytest.mark.parametrize(
    ("positions_cm", "message"),
    [(np.zeros((3, 3)), "shape"), (np.zeros(()), "shape"), ([[np.nan, 1.0]], "NaN")],
)
def test_invalid_positions_are_rejected(positions_cm, message: str) -> None:
    with pytest.raises(DriftlabError, match=message):
        CameraModel().observe(positions_cm, np.random.default_rng(0))


def test_spots_are_stored_as_a_hashable_tuple() -> None:
    camera = CameraModel(reflection_spots_px=np.array([[10, 20], [30, 40]]))
    assert camera.reflection_spots_px == ((10.0, 20.0), (30.0, 40.0))
    assert hash(camera) == hash(CameraModel(reflection_spots_px=[(10, 20), (30, 40)]))
