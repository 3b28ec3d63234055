"""Tests of the arena trajectory (thesis §6.2): the default loop, spline sampling, CSV."""

from pathlib import Path

import numpy as np
import pytest

from driftlab.arena import (
    DEFAULT_CONTROL_POINTS_PX,
    M1_PX,
    M2_PX,
    Trajectory,
    default_trajectory,
)
from driftlab.camera import CameraModel
from driftlab.errors import DriftlabError

M1 = np.array(M1_PX)
M2 = np.array(M2_PX)
LARGEST_RADIUS_PX = 50.0  # Table 6.1
ROBOT_RADIUS_PX = 7.62 / 2 * 4  # 7.62 cm sphere at 4 px/cm


def rows_equal(points: np.ndarray, point: np.ndarray) -> np.ndarray:
    return np.all(points == point, axis=1)


def cyclic_steps(points: np.ndarray) -> np.ndarray:
    """(P, 2) steps from each sample to the next, the last one back to the first."""
    return np.roll(points, -1, axis=0) - points


# --- the default, thesis-like loop -------------------------------------------------


def test_default_has_8_control_points_and_50_samples() -> None:
    trajectory = default_trajectory()
    assert trajectory.control_points_px.shape == (8, 2)
    assert trajectory.points_px.shape == (50, 2)
    np.testing.assert_array_equal(trajectory.control_points_px, DEFAULT_CONTROL_POINTS_PX)
    np.testing.assert_array_equal(trajectory.m1_px, M1)
    np.testing.assert_array_equal(trajectory.m2_px, M2)
    assert trajectory.reference_distance_px == 400.0


def test_default_loop_is_closed_and_point_symmetric() -> None:
    # The control points are symmetric under a half turn about (700, 700), which maps the
    # cycle onto itself shifted by half (m1 <-> m2, right curve <-> left curve).  A closed,
    # periodic spline sampled arc by arc keeps that symmetry exactly: sample k + 25 is the
    # image of sample k, so the wrap-around from the last sample back to m1 looks exactly
    # like the middle of the list (sample 24 -> m2), with no gap and no kink.
    points = default_trajectory().points_px
    centre = (M1 + M2) / 2
    np.testing.assert_allclose(np.roll(points, -25, axis=0), 2 * centre - points, atol=1e-9)
    steps = cyclic_steps(points)
    np.testing.assert_allclose(steps[-1], -steps[24], atol=1e-9)
    # The samples go m1 -> m2 (eastward straight) ... m2 -> m1 (westward straight) ...
    visits = [
        "m1" if np.array_equal(p, M1) else "m2"
        for p in points
        if np.array_equal(p, M1) or np.array_equal(p, M2)
    ]
    assert visits == ["m1", "m2", "m2", "m1"]
    # No gaps: no step is more than twice the mean step.
    lengths = np.linalg.norm(steps, axis=1)
    assert lengths.max() < 2 * lengths.mean()


def test_default_stays_inside_the_arena() -> None:
    camera = CameraModel()
    points = default_trajectory().points_px
    assert np.all(points >= ROBOT_RADIUS_PX)
    assert np.all(points <= np.array([camera.width_px, camera.height_px]) - ROBOT_RADIUS_PX)


def test_default_targets_are_m1_m2_and_the_curves_only() -> None:
    trajectory = default_trajectory()
    points, targets = trajectory.points_px, trajectory.targets_px
    on_curves = (targets[:, 0] < M1[0]) | (targets[:, 0] > M2[0])
    is_m = rows_equal(targets, M1) | rows_equal(targets, M2)
    assert np.all(on_curves | is_m)
    # The samples left out are exactly those strictly between m1 and m2 in x.
    between = (points[:, 0] > M1[0]) & (points[:, 0] < M2[0])
    assert between.sum() > 0
    assert len(targets) == len(points) - between.sum()
    np.testing.assert_array_equal(targets, points[~between])


def test_default_cycle_drives_the_straight_once_each_way() -> None:
    targets = default_trajectory().targets_px
    np.testing.assert_array_equal(targets[0], M1)  # the cycle starts at m1
    following = np.roll(targets, -1, axis=0)
    east = rows_equal(targets, M1) & rows_equal(following, M2)
    west = rows_equal(targets, M2) & rows_equal(following, M1)
    assert east.sum() == 1 and west.sum() == 1
    assert np.flatnonzero(east)[0] < np.flatnonzero(west)[0]  # m1->m2, later m2->m1
    assert rows_equal(targets, M1).sum() == 2 and rows_equal(targets, M2).sum() == 2


def test_default_other_targets_lie_outside_every_target_region() -> None:
    targets = default_trajectory().targets_px
    is_m = rows_equal(targets, M1) | rows_equal(targets, M2)
    for m in (M1, M2):
        distances = np.linalg.norm(targets[~is_m] - m, axis=1)
        assert distances.min() > LARGEST_RADIUS_PX


def test_default_is_frozen() -> None:
    trajectory = default_trajectory()
    with pytest.raises(ValueError):
        trajectory.targets_px[0, 0] = 0.0


# --- spline sampling on a shape with a known answer --------------------------------


def octagon(radius_px: float = 300.0) -> np.ndarray:
    angle = np.arange(8) * np.pi / 4
    return np.column_stack([800 + radius_px * np.cos(angle), 600 + radius_px * np.sin(angle)])


def test_spline_through_a_regular_octagon_is_nearly_its_circle() -> None:
    control = octagon()
    trajectory = Trajectory.from_control_points(
        control, m1_px=control[0], m2_px=control[4], n_points=40
    )
    offset = trajectory.points_px - [800, 600]
    # A periodic cubic through 8 points of a circle stays within 1 % of its radius ...
    np.testing.assert_allclose(np.linalg.norm(offset, axis=1), 300.0, rtol=0.01)
    # ... and, sampled evenly in arc length, its samples are evenly spread in angle: the
    # 1 % radial wobble changes each arc-length step's angle by about 1 %.
    angle_step = np.diff(np.unwrap(np.arctan2(offset[:, 1], offset[:, 0])))
    np.testing.assert_allclose(angle_step, 2 * np.pi / 40, rtol=0.02)
    # m1 and m2 are not adjacent, so there is no straight: every sample is a target.
    np.testing.assert_array_equal(trajectory.targets_px, trajectory.points_px)
    # Two arcs of equal length share the 40 samples equally, starting on m1 and m2.
    np.testing.assert_array_equal(trajectory.points_px[[0, 20]], control[[0, 4]])


def test_adjacent_measurement_points_make_a_straight_without_targets() -> None:
    control = octagon()
    trajectory = Trajectory.from_control_points(
        control, m1_px=control[0], m2_px=control[1], n_points=40
    )
    # The straight control[0] -> control[1] is 1/8 of the loop, so of the 40 - 2 samples
    # left after one per arc it gets 38/8 = 4.75, rounded to 5 (the larger remainder):
    # 6 samples, of which the first (m1) is a target and the 5 interior ones are not.
    assert len(trajectory.points_px) - len(trajectory.targets_px) == 5
    np.testing.assert_array_equal(trajectory.targets_px[:2], control[:2])


@pytest.mark.parametrize(
    ("control", "n_points", "message"),
    [
        (DEFAULT_CONTROL_POINTS_PX[:2], 50, "shape"),
        ([M1_PX, M2_PX, M2_PX, (100.0, 100.0)], 50, "consecutive"),
        ([(0.0, 0.0), M2_PX, (100.0, 900.0)], 50, "m1_px"),
        ([M1_PX, (0.0, 0.0), (100.0, 900.0)], 50, "m2_px"),
        (DEFAULT_CONTROL_POINTS_PX, 3, "n_points"),
        (DEFAULT_CONTROL_POINTS_PX, 50.0, "n_points"),
        ([M1_PX, M2_PX, (np.nan, 0.0)], 50, "NaN"),
    ],
)
def test_bad_control_points_are_rejected(control, n_points, message) -> None:
    with pytest.raises(DriftlabError, match=message):
        Trajectory.from_control_points(control, n_points=n_points)


def test_measurement_points_must_be_distinct_targets() -> None:
    points = [M1_PX, M2_PX, (100.0, 100.0)]
    with pytest.raises(DriftlabError, match="distinct"):
        Trajectory(points, points, points, M1_PX, M1_PX)
    with pytest.raises(DriftlabError, match="m2_px"):
        Trajectory(points, points, [M1_PX, (100.0, 100.0)], M1_PX, M2_PX)
    with pytest.raises(DriftlabError, match="m1_px"):
        Trajectory(points, points, points, (1.0, 2.0, 3.0), M2_PX)


# --- loading targets from CSV -------------------------------------------------------


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "targets.csv"
    path.write_text(text, encoding="utf-8")
    return path


def test_csv_targets_load_in_order(tmp_path: Path) -> None:
    path = write(tmp_path, "x_px,y_px,note\n500,700,m1\n\n900,700,m2\n1200.5,400,curve\n")
    trajectory = Trajectory.from_csv(path)
    expected = [[500, 700], [900, 700], [1200.5, 400]]
    np.testing.assert_array_equal(trajectory.targets_px, expected)
    np.testing.assert_array_equal(trajectory.points_px, expected)
    np.testing.assert_array_equal(trajectory.control_points_px, expected)
    assert trajectory.reference_distance_px == 400.0


def test_waypoint_loop_from_targets_drives_them_in_order(tmp_path: Path) -> None:
    square = [[500, 700], [900, 700], [900, 300], [500, 300]]
    trajectory = Trajectory.from_targets(square)
    for points in (trajectory.targets_px, trajectory.points_px, trajectory.control_points_px):
        np.testing.assert_array_equal(points, square)
    from_csv = Trajectory.from_csv(write(tmp_path, "x_px,y_px\n" + "".join(f"{x},{y}\n" for x, y in square)))
    np.testing.assert_array_equal(from_csv.targets_px, trajectory.targets_px)
    with pytest.raises(DriftlabError, match="m2_px"):
        Trajectory.from_targets(square[:1] + square[2:])


def test_csv_with_custom_measurement_points(tmp_path: Path) -> None:
    path = write(tmp_path, "x_px,y_px\n100,100\n700,100\n")
    trajectory = Trajectory.from_csv(path, m1_px=(100, 100), m2_px=(700, 100))
    assert trajectory.reference_distance_px == 600.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x_px,z\n500,700\n900,700\n", r"targets\.csv:1: .*lacks y_px"),
        ("", r"targets\.csv: empty file"),
        ("x_px,y_px\n500,700\n900,abc\n", r"targets\.csv:3: y_px = 'abc': expected a number"),
        ("x_px,y_px\n500,700\n900\n", r"targets\.csv:3: y_px = None: expected a number"),
        ("x_px,y_px\n500,700\nnan,700\n", r"targets\.csv:3: x_px = 'nan': expected a finite"),
        ("x_px,y_px\n500,700\n", r"targets\.csv: 1 target row\(s\): expected at least 2"),
        ("x_px,y_px\n500,700\n901,700\n", r"targets\.csv: m2_px = \[900\.0, 700\.0\] is not"),
    ],
)
def test_bad_csv_names_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(DriftlabError, match=message):
        Trajectory.from_csv(write(tmp_path, text))


def test_missing_csv_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(DriftlabError, match=r"nowhere\.csv: cannot read"):
        Trajectory.from_csv(tmp_path / "nowhere.csv")
