"""The virtual fleet: the thesis's eight Spheros as simulated robots (thesis §1, §4.1, §6.2).

Robots are told apart by the blinking colour triple of their LED, which is also their name
(§1: "GPR" = green, purple, red).  Their parameters are fixed values, not drawn at import, chosen
to reproduce what the thesis reports of them:

- GPR, WBR, GGY, OBO: large systematic error (wheel mismatch 2–3.5 %, so a steady heading
  error of 3–7° at speed 32 under the heading controller): learning helped them (§6.5);
- PGW, GWP: nearly accurate (mismatch ≤ 0.3 %): learning could only hurt them (§6.5);
- OOP: a defective battery that lasts 8 min instead of 40–60 (§6.2);
- PGW, YRB: the RCS drift, and their own versions of the floors they were measured on, are
  fitted to Table 4.3 (:data:`FITTED_FLOORS`); their other parameters are not identified by
  the table (the first run is the reference, §4.1) and are set like the others.

Common to all: RCS random walk 0.2 deg/√min, position noise 0.5 cm/√m, battery idle draw 0.9.
"""

from __future__ import annotations

from dataclasses import replace

from driftlab.errors import DriftlabError
from driftlab.robot.params import SURFACES, RobotParams, Surface, get_surface

RGB = tuple[int, int, int]

#: LED colour of each letter of a robot's name, RGB 0–255 (thesis §1).
LED_COLOURS_RGB: dict[str, RGB] = {
    "G": (0, 255, 0),
    "P": (128, 0, 128),
    "R": (255, 0, 0),
    "W": (255, 255, 255),
    "B": (0, 0, 255),
    "Y": (255, 255, 0),
    "O": (255, 165, 0),
}


def led_colours(name: str) -> tuple[RGB, ...]:
    """The blinking colour triple of a robot named by its colours, e.g. "GPR" → green, purple, red."""
    letters = name.upper()
    unknown = [c for c in letters if c not in LED_COLOURS_RGB]
    if not letters or unknown:
        raise DriftlabError(f"robot name {name!r} must be made of the colour letters {''.join(LED_COLOURS_RGB)}")
    return tuple(LED_COLOURS_RGB[c] for c in letters)


def _robot(**values: float) -> RobotParams:
    return RobotParams(rcs_random_walk_deg_sqrt_min=0.2, position_noise_cm_sqrt_m=0.5,
                       battery_idle_draw=BATTERY_IDLE_DRAW, **values)


#: The fleet's batteries: the electronics, LED and radio draw most of the charge, so the arena
#: runs at speeds 25–60 last 40–60 min as the thesis's did (§6.2), about their runtime at top speed.
BATTERY_IDLE_DRAW = 0.9


#: The seed of the fits below.
FIT_SEED = 0

# PGW and YRB: rcs_drift_deg_min and FITTED_FLOORS (rounded to 4 significant digits) come from
#   fit_robot(table_4_3(name), replace(FLEET[name], rcs_drift_deg_min=0.0), seed=FIT_SEED)
# with the default starting floors (params.SURFACES) and objective (2,000 runs per setting,
# dt 0.02 s, 30 s between runs); tests/test_robot_fit.py re-runs these fits.
FLEET: dict[str, RobotParams] = {
    "GPR": _robot(speed_gain=1.02, wheel_mismatch=0.030, heading_gain_per_s=2.0, rcs_drift_deg_min=-1.0, battery_runtime_min=50.0),
    "PGW": _robot(speed_gain=0.99, wheel_mismatch=0.002, heading_gain_per_s=2.0, rcs_drift_deg_min=-0.4558, battery_runtime_min=55.0),
    "WBR": _robot(speed_gain=0.97, wheel_mismatch=-0.025, heading_gain_per_s=1.8, rcs_drift_deg_min=0.8, battery_runtime_min=48.0),
    "GGY": _robot(speed_gain=1.03, wheel_mismatch=0.020, heading_gain_per_s=2.2, rcs_drift_deg_min=-0.6, battery_runtime_min=42.0),
    "GWP": _robot(speed_gain=1.00, wheel_mismatch=-0.003, heading_gain_per_s=2.0, rcs_drift_deg_min=-0.3, battery_runtime_min=56.0),
    "OBO": _robot(speed_gain=0.98, wheel_mismatch=-0.035, heading_gain_per_s=1.6, rcs_drift_deg_min=1.2, battery_runtime_min=38.0),
    "OOP": _robot(speed_gain=1.01, wheel_mismatch=0.010, heading_gain_per_s=2.0, rcs_drift_deg_min=-0.5, battery_runtime_min=8.0),
    "YRB": _robot(speed_gain=1.00, wheel_mismatch=0.012, heading_gain_per_s=2.0, rcs_drift_deg_min=-0.4730, battery_runtime_min=52.0),
}

#: Each fitted robot's own version of the floors it was measured on (see the fit above).
FITTED_FLOORS: dict[str, dict[str, Surface]] = {
    "PGW": {
        "ideal": replace(SURFACES["ideal"], grip_delay_s=0.09284, slip_sd=0.01206, start_kick_deg=0.2686),
        "pvc": replace(SURFACES["pvc"], grip_delay_s=0.1188, slip_sd=0.0001676, start_kick_deg=31.44),
        "mat": replace(SURFACES["mat"], grip_delay_s=0.001520, slip_sd=0.03024, start_kick_deg=27.84),
    },
    "YRB": {
        "pvc": replace(SURFACES["pvc"], grip_delay_s=0.006006, slip_sd=0.0009737, start_kick_deg=69.51),
        "mat": replace(SURFACES["mat"], grip_delay_s=0.09389, slip_sd=0.01111, start_kick_deg=22.44),
    },
}


def get_robot(name: str) -> RobotParams:
    """The fleet robot ``name`` (case-insensitive); DriftlabError for an unknown name."""
    try:
        return FLEET[name.upper()]
    except (KeyError, AttributeError):
        raise DriftlabError(f"unknown robot {name!r}, expected one of {', '.join(FLEET)}") from None


def get_floor(robot: str, floor: str) -> Surface:
    """The floor as ``robot`` experiences it: its fitted version if it has one, else the shared floor."""
    get_robot(robot)
    shared = get_surface(floor)
    return FITTED_FLOORS.get(robot.upper(), {}).get(shared.name, shared)
