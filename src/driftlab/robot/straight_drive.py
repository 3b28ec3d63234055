"""The straight-drive motion analysis of real robots (thesis §2, §4.1, Eq. 4.1–4.3, Table 4.3).

Protocol: a robot drives straight at speed 32 for 2 s (≈50 cm) or 3.2 s (≈100 cm), 30 runs per
setting, on one floor.  The reference ``p_target`` is where the *first* run ended, rotated onto
the x axis; each run's error is ``e = p_target − p_real`` in cm, x along the first run's
direction and y lateral to it (arena handedness: ``e_y > 0`` means the run ended on the −y side,
to the left of the drive direction as seen on the screen).

Counting: the thesis's n = 30 is the number of runs, the first included: its error is (0, 0) by
construction and is one of the 30 rows, so the mean error is ``p_1 − p̄``.  For independent runs
of variance σ² this has ``E = 0`` and ``Var = σ²(1 − 1/n)``: the published means are one draw of
a quantity as wide as the runs themselves (docs/model.md, Motion analysis; docs/decisions.md,
decision 6), which
:meth:`Moments.standard_errors` states.

Note on the durations: with the linear speed law (Eq. 4.1: 1 unit ≈ 0.784 cm/s) 32 units for
3.2 s is ≈80 cm, not 100; the thesis's own reference for that setting (Table 4.2) is 93 cm.  We
keep the commands the thesis prescribes (speed, duration) and label the settings by its nominal
distances.

The 30 runs are simulated as 30 robots of the same parameters driven at once.  The runs of the
real experiment followed each other every ``run_interval_s`` seconds (the thesis does not state
it; we assume 30 s), and the RCS offset drifts between them: robot k starts with the offset
drifted over ``k·run_interval_s`` seconds (:func:`~driftlab.robot.model.rcs_drift_rad`, the same
drift law the plant applies during a run, scaled by the floor's ``rcs_drift_scale``).  The drift
rate of one experiment (one session of 30 runs) is ``rcs_drift_deg_min + rcs_drift_sd_deg_min·Z``,
drawn once per experiment: a directional drift per robot whose rate varies from session to session.

The battery drains through the session too: the first run starts fully charged, and run k
with the charge left after k run intervals (at rest at the battery's idle draw, driving at
speed 32 for the run's duration).  With a battery speed sag
(``RobotParams.battery_speed_sag``) the later runs are a little slower and shorter than the
first, the reference, so the mean longitudinal error is positive (Table 4.3: x > 0 in 8 of 9
rows).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from driftlab.errors import DriftlabError
from driftlab.noise.presets import PRESETS
from driftlab.robot.model import SpheroModel, rcs_drift_rad
from driftlab.robot.params import RobotParams, Surface
from driftlab.sphero import SPEED_MAX
from driftlab.validate import check_int, check_number

#: The speed value of the motion analysis (thesis §4.1.1).
DRIVE_SPEED = 32
#: Drive duration, s, by nominal distance, cm (thesis Eq. 4.2–4.3).
DRIVE_DURATION_S: dict[int, float] = {50: 2.0, 100: 3.2}
#: Runs per setting (thesis §4.1).
RUNS = 30
#: Assumed time from the start of one run to the start of the next, s (not stated in the thesis).
RUN_INTERVAL_S = 30.0
#: Default simulation step, s.
DT_S = 0.02


@dataclass(frozen=True, eq=False)
class Moments:
    """Per-axis moments of ``n`` straight-drive errors, cm: mean, sample std (ddof = 1), median.

    ``mean_cm``, ``std_cm`` and ``median_cm`` have shape ``(2,)`` (x along the drive, y lateral);
    ``median_cm`` is None where it was not published (Table 4.3).
    """

    mean_cm: NDArray[np.float64]
    std_cm: NDArray[np.float64]
    n: int
    median_cm: NDArray[np.float64] | None = None

    def standard_errors(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Sampling standard deviations ``(of the mean, of the std)``, ``(2,)`` each, cm.

        Mean: ``std·√(1 − 1/n)``, as the mean is relative to the first run (module docstring).
        Std: ``std/√(2(n − 1))``, the large-sample value for normal errors.
        """
        return self.std_cm * np.sqrt(1.0 - 1.0 / self.n), self.std_cm / np.sqrt(2.0 * (self.n - 1))


def summarize(errors_cm: NDArray[np.float64]) -> Moments:
    """Mean, sample std (ddof = 1) and median per axis of ``(n, 2)`` errors (thesis §3.3)."""
    e = np.asarray(errors_cm, dtype=float)
    if e.ndim != 2 or e.shape[1] != 2 or e.shape[0] < 2:
        raise DriftlabError(f"errors must have shape (n, 2) with n >= 2, got {e.shape}")
    return Moments(e.mean(axis=0), e.std(axis=0, ddof=1), e.shape[0], np.median(e, axis=0))


def _table(mean: tuple[float, float], std: tuple[float, float]) -> Moments:
    return Moments(np.array(mean), np.array(std), RUNS)


#: Table 4.3 of the thesis by (robot, floor, nominal distance in cm); n = 30 runs, no medians.
#: The published moments are kept once, with the noise presets built from them.
TABLE_4_3: dict[tuple[str, str, int], Moments] = {
    (p.robot, p.floor, p.distance_cm): _table(p.mean_cm, p.std_cm) for p in PRESETS.values() if p.alias_of is None
}


def table_4_3(robot: str) -> dict[tuple[str, int], Moments]:
    """The rows of Table 4.3 for ``robot`` ("PGW" or "YRB"), by (floor, distance_cm)."""
    rows = {(floor, d): m for (name, floor, d), m in TABLE_4_3.items() if name == robot.upper()}
    if not rows:
        raise DriftlabError(f"Table 4.3 has no robot {robot!r}, expected PGW or YRB")
    return rows


def session_charge(params: RobotParams, distance_cm: int, runs: int = RUNS,
                   run_interval_s: float = RUN_INTERVAL_S) -> NDArray[np.float64]:
    """``(runs,)`` the battery's charge at the start of each run of a session (module docstring):
    full for the first, then what k run intervals drained, at rest at the idle draw and driving at
    speed 32 for the drive's duration (the drain law of :class:`RobotParams`)."""
    drive_s = min(DRIVE_DURATION_S[distance_cm], run_interval_s)
    idle = params.battery_idle_draw
    per_run = (idle * run_interval_s + (1.0 - idle) * DRIVE_SPEED / SPEED_MAX * drive_s) / (
        60.0 * params.battery_runtime_min)
    return np.maximum(1.0 - per_run * np.arange(runs), 1e-3)


def straight_drive_experiments(
    params: RobotParams,
    surface: Surface,
    distance_cm: int,
    rng: np.random.Generator,
    *,
    runs: int = RUNS,
    experiments: int = 1,
    run_interval_s: float = RUN_INTERVAL_S,
    dt_s: float = DT_S,
) -> NDArray[np.float64]:
    """Errors of independent repetitions of the whole experiment, ``(experiments, runs, 2)``, cm.

    Each experiment is ``runs`` runs of one robot (module docstring); row 0 of each is the
    reference run, (0, 0).  All ``experiments × runs`` runs are simulated as one vectorised
    :class:`SpheroModel`.
    """
    if distance_cm not in DRIVE_DURATION_S:
        raise DriftlabError(f"distance_cm must be one of {sorted(DRIVE_DURATION_S)}, got {distance_cm!r}")
    runs = check_int("runs", runs, 2)
    experiments = check_int("experiments", experiments, 1)
    check_number("run_interval_s", run_interval_s, low=0.0, unit="s")

    # The session's drift rate (one per experiment), from a spawned generator so that a robot
    # without a spread draws what it drew before the spread existed.
    rate = np.full(experiments, params.rcs_drift_deg_min)
    if params.rcs_drift_sd_deg_min > 0:
        rate = np.clip(rate + params.rcs_drift_sd_deg_min * rng.spawn(1)[0].standard_normal(experiments), -60, 60)
    # RCS offset at the start of run k: the drift over k run intervals (0 for the first run).
    # (The robot waits on the floor between runs: the floor scales the drift there as while rolling.)
    drift = rcs_drift_rad(rate[:, None], params.rcs_random_walk_deg_sqrt_min,
                          np.full((experiments, runs - 1), run_interval_s), rng, scale=surface.rcs_drift_scale)
    heading_rad = np.concatenate((np.zeros((experiments, 1)), np.cumsum(drift, axis=1)), axis=1)

    robots = [replace(params, rcs_drift_deg_min=float(r), rcs_drift_sd_deg_min=0.0) for r in rate for _ in range(runs)]
    charge = np.tile(session_charge(params, distance_cm, runs, run_interval_s), experiments)
    model = SpheroModel(robots, surface, rng, heading_rad=heading_rad.ravel(), battery_fraction=charge)
    model.roll(0.0, DRIVE_SPEED)
    for _ in range(round(DRIVE_DURATION_S[distance_cm] / dt_s)):
        model.step(dt_s)
    model.stop()
    while model.moving.any():
        model.step(dt_s)
    p = model.position_cm.reshape(experiments, runs, 2)

    # Rotate every run into the frame of its experiment's first run: p_target = (|p_1|, 0).
    first = p[:, :1, :]
    angle = np.arctan2(first[..., 1], first[..., 0])
    c, s = np.cos(angle), np.sin(angle)
    along = c * p[..., 0] + s * p[..., 1]
    lateral = -s * p[..., 0] + c * p[..., 1]
    target = np.hypot(first[..., 0], first[..., 1])
    return np.stack((target - along, -lateral), axis=-1)


def straight_drive(
    params: RobotParams,
    surface: Surface,
    distance_cm: int,
    rng: np.random.Generator,
    *,
    runs: int = RUNS,
    run_interval_s: float = RUN_INTERVAL_S,
    dt_s: float = DT_S,
) -> NDArray[np.float64]:
    """One straight-drive experiment (thesis §4.1): the ``(runs, 2)`` errors, cm, row 0 the reference (0, 0)."""
    return straight_drive_experiments(
        params, surface, distance_cm, rng, runs=runs, run_interval_s=run_interval_s, dt_s=dt_s
    )[0]
