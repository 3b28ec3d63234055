"""The virtual fleet (driftlab.robot.fleet, thesis §1, §6.2)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from driftlab.errors import DriftlabError
from driftlab.robot import (
    FITTED_FLOORS,
    FLEET,
    SURFACES,
    RobotParams,
    SpheroModel,
    Surface,
    get_floor,
    get_robot,
    led_colours,
)
from driftlab.robot.model import speed_to_cm_s

NAMES = ("GPR", "PGW", "WBR", "GGY", "GWP", "OBO", "OOP", "YRB")


def test_the_fleet_has_the_thesis_robots() -> None:
    assert tuple(FLEET) == NAMES
    assert all(isinstance(p, RobotParams) for p in FLEET.values())


def test_led_colours_follow_the_name() -> None:
    green, purple, red = (0, 255, 0), (128, 0, 128), (255, 0, 0)
    assert led_colours("GPR") == (green, purple, red)
    assert led_colours("oop") == ((255, 165, 0), (255, 165, 0), purple)
    assert led_colours("WBR") == ((255, 255, 255), (0, 0, 255), red)
    assert led_colours("YRB")[0] == (255, 255, 0)
    assert len({led_colours(name) for name in NAMES}) == len(NAMES)  # told apart by colour
    with pytest.raises(DriftlabError, match="colour letters"):
        led_colours("GXZ")


def test_unknown_robot_and_floor_names_are_rejected() -> None:
    assert get_robot("pgw") is FLEET["PGW"]
    with pytest.raises(DriftlabError, match="unknown robot 'ABC'"):
        get_robot("ABC")
    with pytest.raises(DriftlabError, match="unknown robot"):
        get_floor("ABC", "pvc")
    with pytest.raises(DriftlabError, match="unknown floor 'sand'"):
        get_floor("PGW", "sand")


def test_fitted_robots_have_their_own_floors_and_the_others_share_them() -> None:
    assert get_floor("YRB", "PVC") is FITTED_FLOORS["YRB"]["pvc"]
    assert get_floor("YRB", "ideal") is SURFACES["ideal"]  # YRB was not measured on it
    assert get_floor("GPR", "carpet") is SURFACES["carpet"]
    for floors in FITTED_FLOORS.values():
        for name, floor in floors.items():
            shared = SURFACES[name]
            # Only the fitted scatter (and the floor's share in the drift) differs from the shared floor.
            fitted = {"grip_delay_s": 0, "slip_sd": 0, "start_kick_deg": 0, "rcs_drift_scale": 1}
            assert replace(floor, **fitted) == replace(shared, **fitted)
    # The arena's floors keep the drift as the arena fit had it.
    assert all(f.rcs_drift_scale == 1 for f in SURFACES.values())
    assert FITTED_FLOORS["PGW"]["pvc"].rcs_drift_scale == 1 and FITTED_FLOORS["PGW"]["ideal"].rcs_drift_scale < 1


def steady_heading_error_rad(params: RobotParams, speed: int) -> float:
    """The continuous-time steady heading error under the P controller, −v·m/(track·K)."""
    v = speed_to_cm_s(speed) * params.speed_gain
    return -v * params.wheel_mismatch / (params.track_cm * params.heading_gain_per_s)


def test_systematic_error_large_for_four_robots_small_for_pgw_and_gwp() -> None:
    # Drive every robot, noise and drift switched off, at speed 32 for 12 s on a perfect floor:
    # after the transient (≫ 1/K) it heads at the steady error angle; the discrete fixed point
    # differs from −v·m/(track·K) by the factor K·dt/(1 − e^{−K·dt}) = 1 + O(K·dt).
    quiet = [replace(FLEET[n], rcs_drift_deg_min=0.0, rcs_drift_sd_deg_min=0.0, rcs_random_walk_deg_sqrt_min=0.0,
                     position_noise_cm_sqrt_m=0.0) for n in NAMES]
    dt = 0.02
    model = SpheroModel(quiet, Surface(), np.random.default_rng(0))
    model.roll(0.0, 32)
    for _ in range(600):
        model.step(dt)
    expected = np.array([steady_heading_error_rad(p, 32) for p in quiet])
    np.testing.assert_allclose(model.heading_rad, expected, rtol=max(p.heading_gain_per_s for p in quiet) * dt)
    # Large: after 1 m the robot is further off than the thesis's small target radius, 20 px =
    # 5 cm (§6.1.2), so it would miss the target; accurate: within 1 cm per metre.
    lateral_cm_per_m = {n: abs(math.tan(h)) * 100 for n, h in zip(NAMES, model.heading_rad)}
    assert sorted(lateral_cm_per_m, key=lateral_cm_per_m.get)[:2] in (["PGW", "GWP"], ["GWP", "PGW"])
    assert all(lateral_cm_per_m[n] < 1.0 for n in ("PGW", "GWP"))
    assert all(lateral_cm_per_m[n] > 5.0 for n in ("GPR", "WBR", "GGY", "OBO"))


def test_oop_has_the_defective_battery() -> None:
    # At top speed a robot's life is its runtime (drain law of RobotParams).
    dt = 5.0
    model = SpheroModel([FLEET[n] for n in NAMES], Surface(), np.random.default_rng(0))
    model.roll(0.0, 255)
    death_s = np.full(len(NAMES), np.nan)
    for k in range(1, round(70 * 60 / dt)):
        model.step(dt)
        death_s[np.isnan(death_s) & ~model.battery_alive] = k * dt
    expected = np.array([FLEET[n].battery_runtime_min * 60 for n in NAMES])
    np.testing.assert_allclose(death_s, expected, atol=dt)
    assert NAMES[int(np.argmin(death_s))] == "OOP"
    others = np.delete(death_s, NAMES.index("OOP"))
    assert death_s[NAMES.index("OOP")] < others.min() / 4
