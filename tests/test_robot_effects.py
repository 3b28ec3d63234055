"""The real-Sphero effects of the simulated robot (issue 10): command latency, orbiting a small
target under a heading-offset error, heading-reference drift from session to session, and the
floor's heading noise.  Each is a validated parameter with a unit (driftlab.robot.params)."""

from __future__ import annotations

import numpy as np
import pytest

from driftlab.controller import speed_law
from driftlab.errors import DriftlabError
from driftlab.robot.model import SpheroModel
from driftlab.robot.params import RobotParams, Surface
from driftlab.sphero import ARENA_PX_PER_CM as PX_PER_CM

FLOOR = Surface("test", 1.0)


@pytest.mark.parametrize("latency_s, first_moving_step", [(0.0, 0), (0.1, 10), (0.06, 6)])
def test_a_command_acts_after_the_latency(latency_s, first_moving_step):
    model = SpheroModel([RobotParams(command_latency_s=latency_s)], FLOOR, np.random.default_rng(0))
    model.roll(0.0, 50)
    moving = []
    for _ in range(30):
        model.step(0.01)
        moving.append(bool(model.moving[0]))
    assert moving.index(True) == first_moving_step
    for _ in range(100):  # up to speed
        model.step(0.01)
    # A stop given now takes effect after the same latency: the robot brakes only then.
    speed_before = model.speed_cm_s[0]
    model.stop()
    for _ in range(first_moving_step):
        model.step(0.01)
    assert model.speed_cm_s[0] == pytest.approx(speed_before)  # still rolling on the old command
    model.step(0.01)
    assert model.speed_cm_s[0] < speed_before


def test_latency_keeps_the_order_of_commands_and_each_robot_its_own():
    model = SpheroModel([RobotParams(command_latency_s=0.05), RobotParams()], FLOOR, np.random.default_rng(0),
                        heading_rad=[0.0, 0.0])
    headings = []
    for k in range(40):
        model.roll([1.0 * k, 1.0 * k], [40, 40])  # a ramp of 100 deg/s, within the turn rate
        model.step(0.01)
        headings.append(model.rcs_heading_deg.copy())
    headings = np.array(headings)
    # The delayed robot follows the same ramp of commands 5 steps later, never out of order.
    assert np.all(np.diff(headings[:, 0]) >= -1e-9)
    lag = np.argmax(headings[:, 0] > 0.5) - np.argmax(headings[:, 1] > 0.5)
    assert lag == 5


@pytest.mark.parametrize("field, value", [("command_latency_s", -0.01), ("command_latency_s", 0.6),
                                          ("rcs_drift_sd_deg_min", -1.0), ("rcs_drift_sd_deg_min", np.nan)])
def test_bad_effect_parameters_are_rejected(field, value):
    with pytest.raises(DriftlabError, match=field):
        RobotParams(**{field: value})
    with pytest.raises(DriftlabError, match="heading_noise_deg_sqrt_s"):
        Surface(heading_noise_deg_sqrt_s=-1.0)


def pursue(offset_deg: float, radius_px: float, seconds: float = 60.0, latency_s: float = 0.1,
           dt: float = 1 / 15) -> tuple[bool, float, float]:
    """A robot chasing a fixed target with the speed law (Eq. 6.1), its heading reference off by
    ``offset_deg``: (reached within r, how far the bearing to the target turned in turns, the
    largest distance in the last half)."""
    target = np.array([800.0, 600.0])
    model = SpheroModel([RobotParams(command_latency_s=latency_s)], FLOOR, np.random.default_rng(1),
                        position_cm=[(target - [300.0, 0.0]) / PX_PER_CM])
    turned, last_bearing, far = 0.0, None, []
    for k in range(int(seconds / dt)):
        to_target = target - model.position_cm[0] * PX_PER_CM
        distance = float(np.hypot(*to_target))
        if distance <= radius_px:
            return True, turned / (2 * np.pi), 0.0
        bearing = np.arctan2(to_target[1], to_target[0])
        if last_bearing is not None:
            turned += abs(np.angle(np.exp(1j * (bearing - last_bearing))))
        last_bearing = bearing
        if k > seconds / dt / 2:
            far.append(distance)
        model.roll(np.degrees(bearing) + offset_deg, float(speed_law(distance)))
        model.step(dt)
    return False, turned / (2 * np.pi), max(far)


def test_a_heading_offset_error_makes_a_robot_orbit_a_small_target_instead_of_arriving():
    """Pursuit with the heading reference off by δ: the aim turns faster the closer the robot
    gets, the heading controller (gain K) and the command latency lag behind it, and at the
    distance where the lag plus δ reach 90° the robot circles instead of closing in."""
    reached, _, _ = pursue(0.0, 20.0, seconds=10.0)
    assert reached  # no offset: straight in
    reached, turns, farthest = pursue(20.0, 20.0)
    assert not reached and turns > 5  # orbits for a minute, many times round
    assert farthest < 100.0  # close to the target, not wandering off
    reached, _, _ = pursue(20.0, 50.0)
    assert reached  # the same error reaches a large target region (thesis: r = 50 works)
    # The latency is part of it: a 15° error orbits r = 20 with 0.1 s of latency, not without.
    assert not pursue(15.0, 20.0)[0] and pursue(15.0, 20.0, latency_s=0.0)[0]


def test_the_heading_reference_drift_rate_varies_from_session_to_session():
    """Each robot (a session) drifts at rate + sd·Z: the offset's spread grows linearly with
    time (not with √time, as a random walk's would), so a run without recalibration sees its
    heading error grow through the run."""
    n, rate, sd = 4000, -1.0, 2.0
    params = RobotParams(rcs_drift_deg_min=rate, rcs_drift_sd_deg_min=sd)
    model = SpheroModel([params] * n, FLOOR, np.random.default_rng(3))
    start = model.rcs_offset_rad.copy()
    drifted = {}
    for minute in range(1, 21):
        model.step(60.0)
        if minute in (5, 20):
            drifted[minute] = np.degrees(np.angle(np.exp(1j * (model.rcs_offset_rad - start))))
    for minute, d in drifted.items():
        # mean rate·t; spread sd·t, its sampling error sd·t/√(2n) ≈ 1.1 %
        assert d.mean() == pytest.approx(rate * minute, abs=4 * sd * minute / np.sqrt(n))
        assert d.std(ddof=1) == pytest.approx(sd * minute, rel=0.05)
    assert drifted[20].std() / drifted[5].std() == pytest.approx(4.0, rel=0.05)


def test_the_floor_scales_the_heading_reference_drift():
    """On a floor with rcs_drift_scale c the offset drifts c times as far — rate, spread and random
    walk alike (the same draws) — and the straight-drive protocol scales the drift between runs too."""
    from driftlab.robot.straight_drive import straight_drive

    params = RobotParams(rcs_drift_deg_min=-1.0, rcs_drift_sd_deg_min=2.0, rcs_random_walk_deg_sqrt_min=0.5)
    moved = {}
    for scale in (1.0, 0.5, 0.0):
        model = SpheroModel([params] * 50, Surface(rcs_drift_scale=scale), np.random.default_rng(4))
        start = model.rcs_offset_rad.copy()
        for _ in range(5):
            model.step(60.0)
        moved[scale] = model.rcs_offset_rad - start
    assert np.abs(moved[1.0]).max() > np.radians(5)
    np.testing.assert_allclose(moved[0.5], 0.5 * moved[1.0], rtol=1e-12, atol=1e-15)
    assert not moved[0.0].any()
    lateral = {scale: straight_drive(params, Surface(rcs_drift_scale=scale), 50, np.random.default_rng(5))[:, 1].std()
               for scale in (1.0, 0.0)}
    assert lateral[0.0] < 0.1 * lateral[1.0]
    with pytest.raises(DriftlabError, match="rcs_drift_scale"):
        Surface(rcs_drift_scale=-0.1)


def test_the_floors_heading_noise_wobbles_a_slow_robot_more_than_a_fast_one():
    """The heading noise is stated at 20 cm/s and scales as (20/v)²: under the heading controller
    (gain K) the heading wobbles with a standard deviation of noise·(20/v)²/√(2K)."""
    noise, gain = 10.0, 2.0
    floor = Surface("pile", 1.0, heading_noise_deg_sqrt_s=noise)
    wobble = {}
    for speed in (26, 51):  # about 20 and 40 cm/s
        model = SpheroModel([RobotParams(heading_gain_per_s=gain, max_accel_cm_s2=1000.0)] * 400, floor,
                            np.random.default_rng(4))
        model.roll(0.0, speed)
        samples = []
        for k in range(1500):
            model.step(0.02)
            if k >= 300 and k % 25 == 0:
                samples.append(np.degrees(np.angle(np.exp(1j * model.heading_rad))))
        v = float(model.speed_cm_s.mean())
        wobble[speed] = (np.std(samples), noise * (20.0 / v) ** 2 / np.sqrt(2 * gain))
    for measured, expected in wobble.values():
        assert measured == pytest.approx(expected, rel=0.15)
    assert wobble[26][0] > 3 * wobble[51][0]


def test_the_heading_noise_saturates_below_its_saturation_speed():
    """Below ``heading_noise_saturation_cm_s`` the noise stops growing: at 7.8 cm/s its scale is
    (20/10)² = 4 with the default saturation of 10 cm/s and 1 at 20 cm/s, so the heading wobble
    noise·scale/√(2K) is four times smaller; a one-second roll from rest (the calibration roll of
    thesis §6.1.3) then ends closer to the heading it was sent along."""
    noise, gain = 10.0, 2.0
    wobble, roll_error = {}, {}
    for saturation in (10.0, 20.0):
        floor = Surface("pile", 1.0, heading_noise_deg_sqrt_s=noise, heading_noise_saturation_cm_s=saturation)
        model = SpheroModel([RobotParams(heading_gain_per_s=gain, max_accel_cm_s2=1000.0)] * 400, floor,
                            np.random.default_rng(5))
        model.roll(0.0, 10)  # 7.8 cm/s, below both saturation speeds
        samples = []
        for k in range(1500):
            model.step(0.02)
            if k >= 300 and k % 25 == 0:
                samples.append(np.degrees(np.angle(np.exp(1j * model.heading_rad))))
        scale = (20.0 / saturation) ** 2
        wobble[saturation] = (np.std(samples), noise * scale / np.sqrt(2 * gain))
        carpet = Surface("carpet-like", 0.85, stiction_speed_cm_s=8.0, heading_noise_deg_sqrt_s=27.0,
                         heading_noise_saturation_cm_s=saturation)
        model = SpheroModel([RobotParams()] * 400, carpet, np.random.default_rng(6))
        model.roll(0.0, 40)
        for _ in range(50):
            model.step(0.02)
        model.stop()
        while model.moving.any():
            model.step(0.02)
        p = model.position_cm
        roll_error[saturation] = np.degrees(np.arctan2(p[:, 1], p[:, 0])).std()
    for measured, expected in wobble.values():
        assert measured == pytest.approx(expected, rel=0.15)
    assert roll_error[20.0] < 0.7 * roll_error[10.0]
    with pytest.raises(DriftlabError, match="heading_noise_saturation_cm_s"):
        Surface(heading_noise_saturation_cm_s=0.5)


def test_a_sagging_battery_slows_the_robot_as_it_discharges():
    """``battery_speed_sag``: the speed a command gives is ∝ 1 − sag·(1 − charge), so at half
    charge a sag of 0.2 rolls 10 % slower; without sag the speed does not depend on the charge
    (above the fade fraction)."""
    speeds = {}
    for sag in (0.0, 0.2):
        model = SpheroModel([RobotParams(battery_speed_sag=sag, max_accel_cm_s2=1000.0)] * 2, FLOOR,
                            np.random.default_rng(0), battery_fraction=[1.0, 0.5])
        model.roll(0.0, 100)
        for _ in range(20):
            model.step(0.01)
        speeds[sag] = model.speed_cm_s
    full, half = speeds[0.2]
    assert speeds[0.0][0] == pytest.approx(speeds[0.0][1], rel=1e-3)
    assert half / full == pytest.approx(0.9, rel=2e-3)
    with pytest.raises(DriftlabError, match="battery_speed_sag"):
        RobotParams(battery_speed_sag=0.6)
