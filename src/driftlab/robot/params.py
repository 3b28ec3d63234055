"""Parameters of the simulated Sphero: per robot (:class:`RobotParams`) and per floor (:class:`Surface`).

Both are frozen dataclasses whose every field carries its unit, default, meaning and valid
range (``field(metadata=...)``); ``__post_init__`` rejects a value outside its range with a
one-line :class:`~driftlab.errors.DriftlabError`.  The vectorised plant
(:mod:`driftlab.robot.model`) turns N of them into ``(N,)`` arrays with :func:`stack`.

The defaults describe a perfect robot (equal wheels, no drift, no noise, nominal battery) and a
perfect floor (no slip, no scatter, no stiction), so a test or a user switches on exactly the
effects they want.  The named floors of the thesis (§4.1: ideal, PVC, mat; §6.2: carpet) are in
:data:`SURFACES`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.sphero import SHELL_DIAMETER_CM
from driftlab.validate import check_number


@dataclass(frozen=True)
class Bound:
    """The unit and the valid range ``low ≤ value ≤ high`` of one parameter (``open_low``: ``low < value``)."""

    unit: str
    low: float
    high: float
    open_low: bool = False

    def check(self, name: str, value: Any) -> None:
        """DriftlabError unless ``value`` is a finite number in this range (:func:`driftlab.validate.check_number`)."""
        check_number(name, value, low=self.low, high=self.high, low_open=self.open_low, unit=self.unit)


def _param(default: float, unit: str, low: float, high: float, open_low: bool = False) -> Any:
    return field(default=default, metadata={"bound": Bound(unit, low, high, open_low)})


def _validate(instance: Any) -> None:
    for f in fields(instance):
        bound = f.metadata.get("bound")
        if bound is not None:
            bound.check(f"{type(instance).__name__}.{f.name}", getattr(instance, f.name))


def bounds(cls: type) -> dict[str, Bound]:
    """The :class:`Bound` (unit and range) of every numeric field of ``cls``, by field name."""
    return {f.name: f.metadata["bound"] for f in fields(cls) if "bound" in f.metadata}


def stack(items: Sequence[Any]) -> dict[str, np.ndarray]:
    """The numeric fields of N parameter dataclasses as ``(N,)`` float arrays, by field name."""
    if len(items) == 0:
        raise DriftlabError("need at least one parameter set, got an empty sequence")
    names = bounds(type(items[0]))
    # N items are usually a few distinct objects repeated (a fleet's robots): a row per distinct one.
    ids = np.fromiter(map(id, items), dtype=np.int64, count=len(items))
    _, at, index = np.unique(ids, return_index=True, return_inverse=True)
    distinct = [items[int(k)] for k in at]
    table = np.array([[getattr(item, name) for name in names] for item in distinct], dtype=float)
    rows = table[index]
    return {name: np.ascontiguousarray(rows[:, k]) for k, name in enumerate(names)}


@dataclass(frozen=True)
class RobotParams:
    """One Sphero's own parameters (thesis §1 and §3.1; error sources §1.2, §2.3).

    Motion:

    - ``speed_gain`` (–, default 1, [0.5, 1.5]): the robot's speed over the nominal law
      ``v = s · 200/255 cm/s`` (Eq. 4.1–4.3, :data:`driftlab.sphero.CM_S_PER_SPEED_UNIT`);
      manufacturing spread of motors and shells.
    - ``max_accel_cm_s2`` (cm/s², default 100, (0, 2000]): the bounded acceleration: a Sphero
      needs ``v/a`` seconds to reach speed ``v``; braking uses the same bound.
    - ``track_cm`` (cm, default 4.5, [1, 7.62]): distance between the two drive wheels inside
      the 7.62 cm shell.
    - ``wheel_mismatch`` (–, default 0, [−0.2, 0.2]): ``(r_R − r_L)/r̄``, the relative difference
      of the right and left wheel radii (``r̄`` their mean).  It bends the path with the yaw rate
      ``ω = −v·wheel_mismatch/track_cm`` (rad/s, arena frame; positive mismatch turns left,
      i.e. counter-clockwise on the screen); with the heading controller off the path is a
      circle of radius ``R = track/|mismatch| = (track/2)(r_R + r_L)/|r_R − r_L|``.

    Heading (the robot's own clockwise frame, RCS, thesis §1):

    - ``heading_gain_per_s`` (1/s, default 2, [0, 50]): gain ``K`` of the internal proportional
      yaw controller acting on the gyro heading; 0 switches it off.  Against the constant yaw
      disturbance ``ω`` of a wheel mismatch it leaves the steady heading error ``ω/K``, so the
      lateral error grows linearly with the distance driven.
    - ``max_turn_rate_deg_s`` (deg/s, default 180, (0, 1000]): the controller's rate limit.
    - ``rcs_drift_deg_min`` (deg/min, default 0, [−60, 60]): the deterministic drift rate of the
      RCS-to-arena offset (positive: clockwise on the screen); the thesis blames the inner drive
      slipping in the shell (§1, §6.3.2).
    - ``rcs_random_walk_deg_sqrt_min`` (deg/√min, default 0, [0, 30]): random-walk intensity of
      that offset: its standard deviation after one minute.
    - ``rcs_drift_sd_deg_min`` (deg/min, default 0, [0, 30]): the drift rate is not the same in
      every session: each run (each simulated robot) drifts at ``rcs_drift_deg_min + sd·Z``,
      ``Z ~ N(0, 1)`` drawn once.  A directional drift (a rate of one sign) with a spread from
      session to session is what the thesis's straight-drive means show (x > 0 and y > 0 in 16
      of 18 moments of Table 4.3, docs/decisions.md, decision 6); in the arena it is the
      heading-reference drift that makes the errors grow through a run without periodic
      calibration (§6.3.2).

    Command path:

    - ``command_latency_s`` (s, default 0, [0, 0.5]): the time from the camera frame a command
      is computed on to the robot acting on it — camera exposure, tracking, the controller and
      the Bluetooth link (a spherov2 command takes 60–120 ms).  A roll or stop command takes
      effect ``command_latency_s`` after it is given (rounded to the nearest simulation step).
      In pursuit of a target the aim turns ever faster as the robot gets close, and the latency
      adds to the heading controller's lag ``1/K``: with a heading-offset error the robot then
      spirals onto an orbit around a small target instead of arriving (docs/arena.md,
      "Circling").

    Noise:

    - ``position_noise_cm_sqrt_m`` (cm/√m, default 0, [0, 20]): isotropic process noise on the
      position while rolling; its standard deviation per axis after 1 m driven (grows with the
      square root of the distance, so a robot at rest does not jitter).

    Battery (thesis §1: about 60 min at top speed; only charged/empty is observable):

    - ``battery_runtime_min`` (min, default 60, (0, 600]): life at top speed.  Drain law:
      ``d(charge)/dt = −(idle + (1 − idle)·s/255) / runtime`` with ``s`` the commanded speed, so
      the life at constant speed ``s`` is ``runtime / (idle + (1 − idle)·s/255)`` (motor draw is
      proportional to the duty cycle the speed command sets).
    - ``battery_idle_draw`` (–, default 0.2, [0, 1]): the draw at rest (electronics, LED,
      stabilisation) as a fraction of the draw at top speed.
    - ``battery_fade_fraction`` (–, default 0.1, (0, 0.5]): below this charge the battery is
      reported empty and the maximum speed and acceleration fade linearly with the charge, to 0
      at empty; at empty the robot stops for good.
    - ``battery_speed_sag`` (–, default 0, [0, 0.5]): the motors run on the battery's voltage,
      which falls as it discharges (a lithium cell from about 4.2 V full to 3.6 V near empty), so
      the speed a command gives falls with the charge: ``v ∝ 1 − sag·(1 − charge)`` (thesis §1:
      "low charge means lower acceleration and speed").  In a session of straight drives the
      later runs are a little shorter than the first, the reference (Table 4.3's x > 0).
    """

    speed_gain: float = _param(1.0, "", 0.5, 1.5)
    max_accel_cm_s2: float = _param(100.0, "cm/s^2", 0.0, 2000.0, open_low=True)
    track_cm: float = _param(4.5, "cm", 1.0, SHELL_DIAMETER_CM)
    wheel_mismatch: float = _param(0.0, "", -0.2, 0.2)
    heading_gain_per_s: float = _param(2.0, "1/s", 0.0, 50.0)
    max_turn_rate_deg_s: float = _param(180.0, "deg/s", 0.0, 1000.0, open_low=True)
    rcs_drift_deg_min: float = _param(0.0, "deg/min", -60.0, 60.0)
    rcs_random_walk_deg_sqrt_min: float = _param(0.0, "deg/sqrt(min)", 0.0, 30.0)
    rcs_drift_sd_deg_min: float = _param(0.0, "deg/min", 0.0, 30.0)
    command_latency_s: float = _param(0.0, "s", 0.0, 0.5)
    position_noise_cm_sqrt_m: float = _param(0.0, "cm/sqrt(m)", 0.0, 20.0)
    battery_runtime_min: float = _param(60.0, "min", 0.0, 600.0, open_low=True)
    battery_idle_draw: float = _param(0.2, "", 0.0, 1.0)
    battery_fade_fraction: float = _param(0.1, "", 0.0, 0.5, open_low=True)
    battery_speed_sag: float = _param(0.0, "", 0.0, 0.5)

    def __post_init__(self) -> None:
        _validate(self)


#: The ground speed at which ``Surface.heading_noise_deg_sqrt_s`` is stated, cm/s.
HEADING_NOISE_SPEED_CM_S = 20.0


@dataclass(frozen=True)
class Surface:
    """One floor and how it interacts with the shell (thesis §1.2, §2.3, §4.1, §7).

    - ``name``: the floor's name (free text, default "perfect"; the registry is :data:`SURFACES`).
    - ``speed_factor`` (–, default 1, [0.1, 1.5]): ground speed over the robot's speed on an
      ideal floor (soft floors are slower).
    - ``stiction_speed_cm_s`` (cm/s, default 0, [0, 50]): a commanded ground speed (speed value
      × 200/255 × speed_gain × speed_factor) below this does not move the robot at all (the shell
      does not break loose).
    - ``grip_delay_s`` (s, default 0, [0, 2]): slip, the random loss of forward motion.  Each
      time the robot starts from rest its wheels spin in the shell for an exponentially
      distributed dead time of this mean before the shell grips; the distance lost is about
      speed × delay whatever the distance driven.
    - ``slip_sd`` (–, default 0, [0, 0.5]): slip while rolling.  The fraction of forward motion
      lost fluctuates around the floor's mean (which ``speed_factor`` holds) with this standard
      deviation, as a stationary Ornstein–Uhlenbeck process of correlation time
      ``slip_correlation_s``; over a run shorter than that the distance lost grows with the
      distance driven.
    - ``slip_correlation_s`` (s, default 10, (0, 600]): that correlation time.
    - ``heading_noise_deg_sqrt_s`` (deg/√s, default 0, [0, 90]): the floor turns the rolling
      shell at random (the pile and seams of a carpet): a random walk of the heading, of this
      intensity at :data:`HEADING_NOISE_SPEED_CM_S` = 20 cm/s and in inverse proportion to the
      square of the ground speed (a slow shell is turned by the pile, a fast one rolls over it),
      at most four times that intensity (below 10 cm/s).  The robot's heading controller turns
      it back, so the heading wobbles with a standard deviation of about
      ``noise·(20/v)²/√(2K)``.  On the fast straight it only makes the path a little wavy;
      orbiting a target slowly it is what lets a robot that cannot quite reach the target
      region fall into it after a while instead of circling for ever (docs/arena.md,
      "Circling").
    - ``heading_noise_saturation_cm_s`` (cm/s, default 10, [1, 20]): below this ground speed the
      heading noise stops growing: its scale is ``(20/max(v, saturation))²``, at most
      ``(20/saturation)²`` (4 at the default 10 cm/s, 1 at 20 cm/s).  It matters while the robot
      accelerates from rest, above all in the calibration roll (thesis §6.1.3): a shell turned
      hard at walking pace in its first few centimetres ends the roll off its heading, and the
      calibration takes that as the heading offset γ.  The thesis's Default robots measure
      404–408 px (σ 13–18) at r = 50 with periodic calibration (Table 6.7), which needs
      calibrations good to a few degrees: the arena fit puts the carpet's saturation near 20 cm/s.
    - ``start_kick_deg`` (deg, default 0, [0, 90]): lateral scatter.  When the shell grips, the
      robot's heading jumps by a normal random angle of this standard deviation; the gyro sees
      it and the heading controller turns it back, leaving a lateral offset of about
      ``v·kick/K`` that does not grow with the distance driven.  This is our model of the
      thesis's finding that the error is not cumulative with distance (§4.1).
    - ``rcs_drift_scale`` (–, default 1, [0, 5]): the floor's share in the heading reference's
      drift.  While a robot is on this floor its RCS drift — the rate, the session-to-session
      spread of the rate and the random walk (:class:`RobotParams`) — is multiplied by it.  The
      thesis blames the drift on the inner drive slipping in the shell (§1, §6.3.2), which a clean,
      even floor provokes less: Table 4.3's smallest lateral scatter is PGW's on the ideal floor
      (σ_y 1.64 cm against 4.65–5.30 on PVC and mat), which PGW's drift spread, fitted with the
      arena on carpet, would put at 2.7 cm; PGW's ideal floor has 0.6 (``driftlab.robot.fleet``).
    """

    name: str = "perfect"
    speed_factor: float = _param(1.0, "", 0.1, 1.5)
    stiction_speed_cm_s: float = _param(0.0, "cm/s", 0.0, 50.0)
    grip_delay_s: float = _param(0.0, "s", 0.0, 2.0)
    slip_sd: float = _param(0.0, "", 0.0, 0.5)
    slip_correlation_s: float = _param(10.0, "s", 0.0, 600.0, open_low=True)
    heading_noise_deg_sqrt_s: float = _param(0.0, "deg/sqrt(s)", 0.0, 90.0)
    start_kick_deg: float = _param(0.0, "deg", 0.0, 90.0)
    heading_noise_saturation_cm_s: float = _param(10.0, "cm/s", 1.0, 20.0)
    rcs_drift_scale: float = _param(1.0, "", 0.0, 5.0)

    def __post_init__(self) -> None:
        _validate(self)


#: The named floors.  ``ideal``, ``pvc`` and ``mat`` are the floors of the motion analysis
#: (thesis §4.1, Table 4.3).  Their scatter (grip delay, rolling slip, start kick) is rounded
#: from a preliminary fit of the accurate robot PGW (so it reflects the floor more than a robot's
#: defects), and is the starting point of
#: :func:`~driftlab.robot.fit.fit_robot`; each robot's own fitted version of a floor is in
#: ``driftlab.robot.fleet.FITTED_FLOORS``.  ``carpet`` (the arena floor of §6.2) was never
#: measured straight: its grip delay and slip are assumptions between the mat's and the PVC's;
#: its start kick and heading noise are fitted to the arena (Tables 6.3, 6.4, 6.7, ``driftlab
#: fit-sim``; see ``driftlab.robot.fleet.ARENA_FIT``).  Speed factors and
#: stiction speeds cannot be identified from Table 4.3 (the reference is the first run's end,
#: §4.1) and are assumptions: hard, clean floors are fast; soft, textured ones slower and stickier.
SURFACES: dict[str, Surface] = {
    "ideal": Surface("ideal", 1.0, stiction_speed_cm_s=2.0, grip_delay_s=0.05, slip_sd=0.02, start_kick_deg=2.0),
    "pvc": Surface("pvc", 0.95, stiction_speed_cm_s=4.0, grip_delay_s=0.10, slip_sd=0.005, start_kick_deg=30.0),
    "carpet": Surface("carpet", 0.85, stiction_speed_cm_s=8.0, grip_delay_s=0.06, slip_sd=0.02, start_kick_deg=5.758,
                      heading_noise_deg_sqrt_s=27.75, heading_noise_saturation_cm_s=19.19),
    "mat": Surface("mat", 0.9, stiction_speed_cm_s=6.0, grip_delay_s=0.02, slip_sd=0.03, start_kick_deg=25.0),
}


def get_surface(name: str) -> Surface:
    """The named floor of :data:`SURFACES` (case-insensitive); DriftlabError for an unknown name."""
    try:
        return SURFACES[name.lower()]
    except (KeyError, AttributeError):
        raise DriftlabError(f"unknown floor {name!r}, expected one of {', '.join(SURFACES)}") from None
