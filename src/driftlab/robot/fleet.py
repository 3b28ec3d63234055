"""The virtual fleet: the thesis's eight Spheros as simulated robots (thesis §1, §4.1, §6.2).

Robots are told apart by the blinking colour triple of their LED, which is also their name
(§1: "GPR" = green, purple, red).  Their parameters are fixed values, not drawn at import, chosen
to reproduce what the thesis reports of them:

- GPR, WBR, GGY, OBO: large systematic error (wheel mismatch 2–3.5 %, so a steady heading
  error of 3–7° at speed 32 under the heading controller): learning helped them (§6.5);
- PGW, GWP: nearly accurate (mismatch ≤ 0.3 %): learning could only hurt them (§6.5);
- OOP: a defective battery that lasts 8 min instead of 40–60 (§6.2);
- PGW, YRB: the directional RCS drift rate, the battery's speed sag, and their own versions of
  the floors they were measured on, are fitted to Table 4.3 *in expectation*
  (:data:`FITTED_FLOORS`); their other parameters are not identified by the table (the first run
  is the reference, §4.1).

The arena dynamics are fitted with ``driftlab fit-sim`` to Tables 6.3, 6.4 and 6.7 and to
nothing else (:data:`ARENA_FIT`): the command latency and the session-to-session spread of
the drift rate (shared by every robot), GPR's, PGW's and WBR's heading-controller gains, GPR's
and WBR's drift rates, and the carpet's heading noise, its saturation speed and its start kick
(:data:`~driftlab.robot.params.SURFACES`).  GGY, GWP, OBO and OOP, which those tables do not
measure, keep their chosen gains.

Common to all: RCS random walk 0.2 deg/√min, position noise 0.5 cm/√m, battery idle draw 0.9,
command latency :data:`COMMAND_LATENCY_S`, drift-rate spread :data:`RCS_DRIFT_SD_DEG_MIN`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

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
                       battery_idle_draw=BATTERY_IDLE_DRAW, command_latency_s=COMMAND_LATENCY_S,
                       rcs_drift_sd_deg_min=RCS_DRIFT_SD_DEG_MIN, **values)


#: How the arena dynamics were fitted (rounded to 4 significant digits below), on the thesis's
#: Tables 6.3, 6.4 and 6.7 (src/driftlab/data/thesis_cells.csv), issue 10 (docs/decisions.md,
#: decision 22).  START is the previous fleet with command_latency_s = 0.2 and the carpet's
#: heading_noise_saturation_cm_s = 20 and start_kick_deg = 3, where a hand exploration of the
#: saturation and the latency put all three tables' medians in their bands:
#:   driftlab fit-sim --fleet START.json --seeds 2 --minutes 35 --max-evals 32 --popsize 8 --seed 2 \
#:       --param command_latency_s=0.12:0.25 --param rcs_drift_sd_deg_min=0.3:1.2 \
#:       --param '*.heading_gain_per_s=1.8:3.0' --param carpet.heading_noise_deg_sqrt_s=15:35 \
#:       --param carpet.heading_noise_saturation_cm_s=14:20 --param carpet.start_kick_deg=2:10
#: (per-cell loss only: 12.7 → 10.0, but Table 6.3's MAE share fell to 62 %: the cells' loss traded
#: the table away); its result with the latency, saturation and kick back at START's values, then
#: the same command with the tables' medians in the loss (TABLE_STATISTICS), --seed 3,
#: --max-evals 40, --param carpet.heading_noise_saturation_cm_s=12:20: loss 16.0 → 9.73.
#: That fleet's seed-0 medians were outside two σ_d bands (Table 6.4: 21 px, below 0.6 × 47;
#: Table 6.7: 25 px, above 1.6 × 15.5; over seeds 0–4 Table 6.7's too).  GPR's and WBR's drift
#: rates then joined the fitted set, and the arena dynamics were refitted by hand exploration
#: (a scripted local random search, five rounds of 24–48 candidates, kept outside the tree): each
#: candidate simulated, as `reproduce arena` does (whole runs, common random numbers), on the
#: three tables' 28 cells with seeds 0–4 and scored by the largest |z| of the tables' medians in
#: units of their bands (fit_sim.TABLE_BANDS), on seed 0 and on the median over the seeds.  The
#: last round searched GPR.rcs_drift_deg_min=-1.45:-1.15, WBR.rcs_drift_deg_min=1.55:1.85,
#: GPR.heading_gain_per_s=1.88:2.1, WBR.heading_gain_per_s=2.4:2.68 (WBR keeps a steady heading
#: error above 5 cm/m, tests/test_robot_fleet.py), carpet.heading_noise_deg_sqrt_s=27:29,
#: carpet.start_kick_deg=4.8:6 and carpet.heading_noise_saturation_cm_s=19:20.  Kept: the drift
#: spread and PGW's gain (they also set Table 4.3), and the latency (any value in 0.10–0.166 s acts
#: after two 15 Hz frames, so the fits above could not tell them apart).  Check:
#:   driftlab reproduce arena --grid thesis --seed 0 --spread-seeds 4
#: (medians seed 0 / over seeds 0–4: Table 6.3 499/137/88 % and 499/135/88 %, Table 6.4 439/35/25 %
#: and 439/54/25 %, Table 6.7 416/20/0 % and 421/20/0 %; seeds 5–9, not searched: 511/101/88 %,
#: 432/53/12 %, 416/20/0 %).  fit-sim's own loss does not favour it:
#:   driftlab fit-sim --fleet FLEET.json --seeds 5 --minutes 90 --max-evals 1
#: (which only evaluates FLEET) gives 10.0 for the previous fleet and 13.6 for this one: its
#: per-cell z² is capped at 36 and dominated by the few cells where one seed circles a target
#: for most of its run (WBR's no-calibration Default and IAM here); its tables' medians, averaged
#: over the seeds, stay within |z| ≤ 1.0 (Table 6.7's σ_d 25 → 21 px, Table 6.4's 66 → 74 px).
ARENA_FIT = "fit-sim on Tables 6.3, 6.4, 6.7"
#: Camera frame + tracking + controller + Bluetooth, s (fitted; a spherov2 command takes 60–120 ms).
COMMAND_LATENCY_S = 0.1621
#: The session-to-session spread of every robot's RCS drift rate, deg/min (fitted).
RCS_DRIFT_SD_DEG_MIN = 1.055


#: The fleet's batteries: the electronics, LED and radio draw most of the charge, so the arena
#: runs at speeds 25–60 last 40–60 min as the thesis's did (§6.2), about their runtime at top speed.
BATTERY_IDLE_DRAW = 0.9


#: The seed of the fits below.
FIT_SEED = 0

# PGW and YRB: rcs_drift_deg_min, battery_speed_sag and FITTED_FLOORS (rounded to 4 significant
# digits) come from
#   fit_robot(table_4_3(name), replace(FLEET[name], battery_speed_sag=0.15), FITTED_FLOORS[name],
#             seed=FIT_SEED, runs_in_objective=1000, objective="expectation")
# started from the earlier fit with the drift spread fixed at RCS_DRIFT_SD_DEG_MIN;
# tests/test_robot_fit.py checks Table 4.3 in expectation.  YRB's (which no arena table
# measures) were then refitted by hand exploration (a scripted random search outside the tree,
# two rounds of 80 and 40 candidates) on the count Table 4.3's bar asks for: over seeds 0–4 of
# motion_intervals, the published means inside the simulated 95 % interval, then the σ within
# ±30 %.  The least-squares fit's hinge loss does not count moments, and it stayed at 5–7 of
# YRB's 8 means; the search put 7 of 8 inside in every seed (6 of 8 σ in four), by making PVC's scatter
# at 50 cm large enough for the published 11.5 cm mean (the σ at 100 cm, out of reach anyway,
# moves further off: ×3.0 against ×1.6).  The last round searched rcs_drift_deg_min=-0.6:0,
# battery_speed_sag=0.15:0.3, pvc.grip_delay_s=0.22:0.45, pvc.slip_sd=0.01:0.035,
# pvc.start_kick_deg=70:90, mat.grip_delay_s=0.005:0.04, mat.slip_sd=0.01:0.03 and
# mat.start_kick_deg=15:30.  PGW's (a round of 40 over its three floors) gained nothing.  PGW's
# ideal floor then got rcs_drift_scale = 0.6 (Surface: the floor's share in the drift), chosen from
# 0.3-1 on its own row (motion_intervals seeds 0-9): its σ_y 2.7 → 1.7-1.9 cm (thesis 1.64), its
# means still inside the interval in every seed; the other floors keep 1 (PGW's PVC drives in the
# arena; 0.3-0.6 on YRB's mat traded its means for its σ's), and its mat's slip_sd 0.02723 → 0.023
# (its σ_x at 50 cm 1.68 → 1.56, thesis 1.35; at 100 cm 2.62 → 2.42, thesis 2.46).
FLEET: dict[str, RobotParams] = {
    "GPR": _robot(speed_gain=1.02, wheel_mismatch=0.030, heading_gain_per_s=2.032,
                  rcs_drift_deg_min=-1.258, battery_runtime_min=50.0),
    "PGW": _robot(speed_gain=0.99, wheel_mismatch=0.002, heading_gain_per_s=2.864,
                  rcs_drift_deg_min=0.2284, battery_runtime_min=55.0, battery_speed_sag=0.1579),
    "WBR": _robot(speed_gain=0.97, wheel_mismatch=-0.025, heading_gain_per_s=2.578,
                  rcs_drift_deg_min=1.582, battery_runtime_min=48.0),
    "GGY": _robot(speed_gain=1.03, wheel_mismatch=0.020, heading_gain_per_s=2.2,
                  rcs_drift_deg_min=-0.6, battery_runtime_min=42.0),
    "GWP": _robot(speed_gain=1.00, wheel_mismatch=-0.003, heading_gain_per_s=2.0,
                  rcs_drift_deg_min=-0.3, battery_runtime_min=56.0),
    "OBO": _robot(speed_gain=0.98, wheel_mismatch=-0.035, heading_gain_per_s=1.6,
                  rcs_drift_deg_min=1.2, battery_runtime_min=38.0),
    "OOP": _robot(speed_gain=1.01, wheel_mismatch=0.010, heading_gain_per_s=2.0,
                  rcs_drift_deg_min=-0.5, battery_runtime_min=8.0),
    "YRB": _robot(speed_gain=1.00, wheel_mismatch=0.012, heading_gain_per_s=2.0,
                  rcs_drift_deg_min=-0.435, battery_runtime_min=52.0, battery_speed_sag=0.2486),
}

#: Each fitted robot's own version of the floors it was measured on (see the fit above).
FITTED_FLOORS: dict[str, dict[str, Surface]] = {
    "PGW": {
        "ideal": replace(SURFACES["ideal"], grip_delay_s=0.105, slip_sd=0.004828, start_kick_deg=0.2239,
                         rcs_drift_scale=0.6),
        "pvc": replace(SURFACES["pvc"], grip_delay_s=0.1251, slip_sd=1.255e-06, start_kick_deg=41.5),
        "mat": replace(SURFACES["mat"], grip_delay_s=0.01571, slip_sd=0.023, start_kick_deg=28.02),
    },
    "YRB": {
        "pvc": replace(SURFACES["pvc"], grip_delay_s=0.3493, slip_sd=0.01375, start_kick_deg=78.65),
        "mat": replace(SURFACES["mat"], grip_delay_s=0.02843, slip_sd=0.01846, start_kick_deg=24.5),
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


# ----------------------------------------------------------------------------- fleet files
#: The ``format`` of a fleet file (:meth:`Fleet.save`).
FLEET_FORMAT = "driftlab-fleet"
FLEET_VERSION = 1


@dataclass(frozen=True)
class Fleet:
    """A set of simulated robots and floors: what ``driftlab reproduce arena --fleet FILE``, a
    virtual ``driftlab drive`` and ``driftlab fit-sim`` run on (default: the shipped fleet).

    Attributes:
        robots: each robot's :class:`RobotParams`, by upper-case name.
        floors: the shared floors, by lower-case name (every floor of :data:`SURFACES` unless
            replaced).
        robot_floors: a robot's own version of a floor (robot → floor → :class:`Surface`),
            as :data:`FITTED_FLOORS`.

    A fleet file is JSON (:meth:`to_dict`): ``{"format": "driftlab-fleet", "version": 1,
    "robots": {name: {field: value}}, "floors": {name: {field: value}}, "robot_floors":
    {robot: {floor: {field: value}}}}``; a robot or floor lists only the fields that differ
    from the defaults of :class:`RobotParams` / the named floor, and every value is validated.
    """

    robots: dict[str, RobotParams]
    floors: dict[str, Surface] = field(default_factory=lambda: dict(SURFACES))
    robot_floors: dict[str, dict[str, Surface]] = field(default_factory=dict)

    def robot(self, name: str) -> RobotParams:
        """The robot ``name`` (case-insensitive); DriftlabError for an unknown name."""
        try:
            return self.robots[name.upper()]
        except (KeyError, AttributeError):
            raise DriftlabError(f"unknown robot {name!r}, expected one of {', '.join(self.robots)}") from None

    def floor(self, robot: str, floor: str) -> Surface:
        """The floor as ``robot`` experiences it: its own version if it has one, else the shared floor."""
        self.robot(robot)
        try:
            shared = self.floors[floor.lower()]
        except (KeyError, AttributeError):
            raise DriftlabError(f"unknown floor {floor!r}, expected one of {', '.join(self.floors)}") from None
        return self.robot_floors.get(robot.upper(), {}).get(shared.name, shared)

    def with_robots(self, **robots: RobotParams) -> Fleet:
        """A copy with some robots replaced or added."""
        return replace(self, robots={**self.robots, **{k.upper(): v for k, v in robots.items()}})

    def to_dict(self) -> dict[str, Any]:
        """The fleet as a JSON-able dict (the fleet file's content)."""
        base = RobotParams()
        return {
            "format": FLEET_FORMAT, "version": FLEET_VERSION,
            "robots": {name: _changed(p, base) for name, p in self.robots.items()},
            "floors": {name: _changed(f, SURFACES.get(name, Surface(name))) for name, f in self.floors.items()},
            "robot_floors": {robot: {name: _changed(f, self.floors.get(name, Surface(name))) for name, f in fl.items()}
                             for robot, fl in self.robot_floors.items()},
        }

    @classmethod
    def from_dict(cls, data: Any, where: str = "fleet") -> Fleet:
        """The fleet of a fleet file's content; DriftlabError naming ``where`` and the bad entry."""
        if not isinstance(data, dict) or data.get("format") != FLEET_FORMAT:
            raise DriftlabError(f"{where}: not a fleet file: expected a JSON object with "
                                f"\"format\": \"{FLEET_FORMAT}\"")
        if data.get("version") != FLEET_VERSION:
            raise DriftlabError(f"{where}: fleet file version {data.get('version')!r}: expected {FLEET_VERSION}")
        unknown = set(data) - {"format", "version", "robots", "floors", "robot_floors"}
        if unknown:
            raise DriftlabError(f"{where}: unknown key {sorted(unknown)[0]!r} in the fleet file")
        robots = {str(n).upper(): _build(RobotParams, RobotParams(), v, f"{where}: robot {n}")
                  for n, v in _mapping(data.get("robots"), f"{where}: robots").items()}
        if not robots:
            raise DriftlabError(f"{where}: the fleet file has no robots")
        floors = dict(SURFACES)
        for n, v in _mapping(data.get("floors", {}), f"{where}: floors").items():
            name = str(n).lower()
            floors[name] = _build(Surface, SURFACES.get(name, Surface(name)), {**_mapping(v, f"{where}: floor {n}"),
                                                                                "name": name}, f"{where}: floor {n}")
        robot_floors: dict[str, dict[str, Surface]] = {}
        for robot, fl in _mapping(data.get("robot_floors", {}), f"{where}: robot_floors").items():
            if str(robot).upper() not in robots:
                raise DriftlabError(f"{where}: robot_floors names robot {robot!r}, which the fleet does not have")
            own = {}
            for n, v in _mapping(fl, f"{where}: robot_floors.{robot}").items():
                name = str(n).lower()
                if name not in floors:
                    raise DriftlabError(f"{where}: robot_floors.{robot}: unknown floor {n!r}")
                own[name] = _build(Surface, floors[name], {**_mapping(v, f"{where}: robot_floors.{robot}.{n}"),
                                                           "name": name}, f"{where}: robot_floors.{robot}.{n}")
            robot_floors[str(robot).upper()] = own
        return cls(robots, floors, robot_floors)

    def save(self, path: str | Path) -> None:
        """Write the fleet file (atomically)."""
        from driftlab.output import write_text_atomic

        write_text_atomic(Path(path), json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Fleet:
        """Read a fleet file; DriftlabError (one line) for a missing, malformed or invalid file."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise DriftlabError(f"cannot read fleet file {path}: {exc.strerror or exc}") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DriftlabError(f"{path}: not JSON (line {exc.lineno}: {exc.msg})") from None
        return cls.from_dict(data, str(path))


def _changed(item: Any, base: Any) -> dict[str, Any]:
    return {f.name: getattr(item, f.name) for f in fields(item)
            if f.name != "name" and getattr(item, f.name) != getattr(base, f.name)}


def _mapping(value: Any, where: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise DriftlabError(f"{where}: expected a JSON object")
    return value


def _build(cls: type, base: Any, values: Any, where: str) -> Any:
    values = _mapping(values, where)
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise DriftlabError(f"{where}: unknown parameter {unknown[0]!r}, expected one of {', '.join(sorted(known))}")
    try:
        return replace(base, **values)
    except DriftlabError as exc:
        raise DriftlabError(f"{where}: {exc}") from None
    except TypeError as exc:
        raise DriftlabError(f"{where}: {exc}") from None


#: The shipped fleet as a :class:`Fleet`.
DEFAULT_FLEET = Fleet(dict(FLEET), dict(SURFACES), {k: dict(v) for k, v in FITTED_FLOORS.items()})
