"""Fit a robot's parameters to straight-drive moments (thesis §4.1, Table 4.3).

What is fitted, and why only that.  The protocol measures every run against the first run's
end point, rotated onto the x axis (§4.1).  Whatever is the same in every run cancels: the
wheel mismatch, the steady heading error it leaves under the heading controller, the speed
factor.  The table cannot identify them, so they are kept as given.  What the moments identify:

- ``RobotParams.rcs_drift_deg_min`` (per robot, shared by its floors): the RCS drifts between
  runs and turns later runs away from the first, which sets the mean lateral error (and, through
  ``1 − cos``, a little of the longitudinal one) and adds lateral scatter growing with distance;
- ``RobotParams.battery_speed_sag`` (per robot): the battery drains through the session and the
  later runs are slower and shorter than the first, which sets the mean longitudinal error
  (growing with distance);
- ``Surface.start_kick_deg`` (per floor): lateral scatter that does not grow with distance;
- ``Surface.grip_delay_s`` (per floor): longitudinal scatter that does not grow with distance;
- ``Surface.slip_sd`` (per floor): longitudinal scatter that grows with distance.

Scatter sources add in variance, so near 0 a source has no first-order effect on the stds: a
source fitted near 0 is only bounded above.  With one distance only (PGW's ideal floor) the
split between grip delay and rolling slip, and between start kick and drift trend, is not
identified; the fit then stays near its starting point along that direction
(``RobotFit.jacobian`` shows it).  The fitted drift uses the experiment's run interval (30 s
assumed): only ``rate × interval`` is identified.

Surfaces are shared floors in the plant, but the thesis found that each robot has its own
motion model on each floor (§4.1): PGW and YRB scatter very differently on PVC and alike on the
mat.  So the fit returns the robot's own version of each floor it was measured on
(``RobotFit.surfaces``), starting from :data:`~driftlab.robot.params.SURFACES` and changing only
the three scatter parameters.

The objective.  For each setting the experiment of ``n`` runs is repeated
``⌈runs_in_objective/n⌉`` times with a fixed seed (common random numbers, so the objective is a
smooth function of the parameters); the *expected published moments* are the averages over the
repetitions of each repetition's mean and std.  A moment's residual is its distance from the
target in units of the target's own sampling standard deviation (:meth:`Moments.standard_errors`:
``σ√(1 − 1/n)`` for a mean, ``σ/√(2(n − 1))`` for a std).  ``scipy.optimize.least_squares``
(trust-region reflective within the parameters' valid ranges) minimises their sum of squares.
A published mean is one draw as wide as the runs, so the means weigh little and the stds much.

Tolerance: a fitted moment reproduces the table when it lies within :data:`FIT_TOLERANCE_Z` = 2
sampling standard deviations of it (a two-sided 95 % band for one moment).
:func:`protocol_outliers` names the moments no fit of this model can be expected to reach.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from driftlab.errors import DriftlabError
from driftlab.robot.params import Bound, RobotParams, Surface, bounds, get_surface
from driftlab.robot.straight_drive import (
    DRIVE_DURATION_S,
    DT_S,
    RUN_INTERVAL_S,
    Moments,
    straight_drive_experiments,
    summarize,
)

#: A fitted moment reproduces the table within this many sampling standard deviations.
FIT_TOLERANCE_Z = 2.0
#: Simulated runs per setting in the objective (default).
RUNS_IN_OBJECTIVE = 2000

Setting = tuple[str, int]  # (floor name, nominal distance in cm)
MomentKey = tuple[Setting, str, int]  # (setting, "mean" or "std", axis 0 = x or 1 = y)

# The optimiser's relative tolerances: the objective's Monte Carlo error is about
# 1/√(runs_in_objective/n) ≈ 0.12 sampling standard deviations per moment, far above what
# tighter tolerances would buy.
_TOLERANCE = 1e-3

# Fitted fields, each with the scale that makes its optimiser variable O(1).
_ROBOT_FIELDS = (("rcs_drift_deg_min", 1.0), ("battery_speed_sag", 0.1))
_FLOOR_FIELDS = (("start_kick_deg", 10.0), ("grip_delay_s", 0.1), ("slip_sd", 0.02))


@dataclass(frozen=True)
class _Slot:
    """One fitted field: its owner (None for the robot, else a floor name), scale and valid range."""

    owner: str | None
    name: str
    scale: float
    bound: Bound


@dataclass(frozen=True, eq=False)
class FitRow:
    """One setting of a fit: the target, the expected simulated moments and the residuals.

    ``mean_cm``, ``std_cm``: the expected published moments under the fitted model, ``(2,)`` cm.
    ``z_mean``, ``z_std``: ``(simulated − target) / sampling std of the target``, ``(2,)``.
    """

    floor: str
    distance_cm: int
    target: Moments
    mean_cm: NDArray[np.float64]
    std_cm: NDArray[np.float64]
    z_mean: NDArray[np.float64]
    z_std: NDArray[np.float64]

    @property
    def within_tolerance(self) -> bool:
        """True when all four moments are within :data:`FIT_TOLERANCE_Z`."""
        return bool(np.all(np.abs(np.concatenate((self.z_mean, self.z_std))) <= FIT_TOLERANCE_Z))


@dataclass(frozen=True, eq=False)
class RobotFit:
    """The result of :func:`fit_robot`: the robot, its own floors, the rows and the optimiser's report.

    ``parameter_names``: the fitted parameters, ``"rcs_drift_deg_min"``, ``"battery_speed_sag"`` and
    ``"<floor>.<field>"``.
    ``jacobian``: ``(4·rows, parameters)``, the derivative of the residuals (row by row: z of
    mean x, mean y, std x, std y) with respect to each parameter in its own unit.  Where the
    problem is well posed, ``(JᵀJ)⁻¹`` is the Gauss–Newton covariance of the parameters under
    the targets' sampling noise (the residuals are in sampling standard deviations); a near-zero
    singular value marks a direction the moments do not identify (a scatter source fitted near
    0, or grip delay against rolling slip on a floor measured at one distance).
    """

    params: RobotParams
    surfaces: dict[str, Surface]
    rows: tuple[FitRow, ...]
    parameter_names: tuple[str, ...]
    jacobian: NDArray[np.float64]
    cost: float
    nfev: int
    success: bool
    message: str


def expected_moments(
    params: RobotParams,
    surfaces: Mapping[str, Surface],
    settings: Mapping[Setting, int],
    *,
    seed: int = 0,
    runs_in_objective: int = RUNS_IN_OBJECTIVE,
    run_interval_s: float = RUN_INTERVAL_S,
    dt_s: float = DT_S,
) -> dict[Setting, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Expected published (mean, std), ``(2,)`` cm each, of an ``n``-run experiment per setting.

    ``settings`` maps (floor, distance_cm) to n; ``surfaces`` maps each floor name to its
    :class:`Surface`.  Each setting has its own generator, seeded with ``seed``, the distance
    and the floor's name, so a call is a deterministic function of the parameters (common
    random numbers) and a setting's result does not depend on the other settings.
    """
    spread = expected_moment_spread(params, surfaces, settings, seed=seed, runs_in_objective=runs_in_objective,
                                    run_interval_s=run_interval_s, dt_s=dt_s)
    return {setting: (mean, std) for setting, (mean, std, _) in spread.items()}


def expected_moment_spread(
    params: RobotParams,
    surfaces: Mapping[str, Surface],
    settings: Mapping[Setting, int],
    *,
    seed: int = 0,
    runs_in_objective: int = RUNS_IN_OBJECTIVE,
    run_interval_s: float = RUN_INTERVAL_S,
    dt_s: float = DT_S,
) -> dict[Setting, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]:
    """As :func:`expected_moments`, with a third ``(2,)`` array: the standard deviation of the
    published mean over the repetitions (what one published mean scatters by)."""
    result = {}
    for floor, distance_cm in settings:
        n = settings[floor, distance_cm]
        errors = straight_drive_experiments(
            params, surfaces[floor], distance_cm, np.random.default_rng([seed, distance_cm, *floor.encode()]),
            runs=n, experiments=math.ceil(runs_in_objective / n), run_interval_s=run_interval_s, dt_s=dt_s,
        )
        means = errors.mean(axis=1)
        result[floor, distance_cm] = means.mean(axis=0), errors.std(axis=1, ddof=1).mean(axis=0), means.std(axis=0)
    return result


#: The bands of the ``"expectation"`` objective: a published mean should lie within the central
#: 95 % of the simulated ones (±1.96 of their spread), a published σ within ±30 % of the expected.
EXPECTATION_Z = 1.96
EXPECTATION_SIGMA = 0.3
#: The ``"expectation"`` residual ``r`` (|r| ≤ 1: inside the band) enters the least squares as
#: ``sign(r)·max(|r| − HINGE, 0) + HINGE_SLOPE·r``: a moment well inside its band costs little, one
#: outside it costs fully, so the fit puts as many moments as it can inside their bands instead of
#: trading a moment far inside for one just outside.
HINGE = 0.6
HINGE_SLOPE = 0.2


def _hinge(r: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.sign(r) * np.maximum(np.abs(r) - HINGE, 0.0) + HINGE_SLOPE * r


def fit_robot(
    targets: Mapping[Setting, Moments],
    params: RobotParams | None = None,
    surfaces: Mapping[str, Surface] | None = None,
    *,
    seed: int = 0,
    runs_in_objective: int = RUNS_IN_OBJECTIVE,
    run_interval_s: float = RUN_INTERVAL_S,
    dt_s: float = DT_S,
    objective: str = "table",
) -> RobotFit:
    """Fit the RCS drift and the robot's own floors to straight-drive moments (module docstring).

    ``objective``: ``"table"`` (default) scales each residual by the target's sampling standard
    deviation; ``"expectation"`` asks for Table 4.3 *in expectation*: a mean's residual is its
    distance from the expected published mean in units of 1.96 × the simulated spread of that
    mean (|r| ≤ 1: inside the simulated 95 % interval), a σ's its relative distance in units of
    30 % (|r| ≤ 1: within ±30 %), each through the hinge of :data:`HINGE`.  The robot's session-to-session drift spread
    (``rcs_drift_sd_deg_min``) is kept as given, so the published means' consistent sign comes
    from the fitted directional rate.

    Args:
        targets: the moments to reproduce, by (floor name, distance_cm in {50, 100}).
        params: the robot's starting parameters (default :class:`RobotParams`); all but
            ``rcs_drift_deg_min`` and ``battery_speed_sag`` are kept.
        surfaces: starting floors by name (default :data:`SURFACES`); all but ``start_kick_deg``,
            ``grip_delay_s`` and ``slip_sd`` are kept.
        seed: the common-random-numbers seed of the objective.
        runs_in_objective: simulated runs per setting in the objective.
        run_interval_s, dt_s: as for :func:`straight_drive_experiments`.
    """
    if not targets:
        raise DriftlabError("targets is empty: need at least one (floor, distance_cm) setting")
    if objective not in ("table", "expectation"):
        raise DriftlabError(f"objective {objective!r}: expected 'table' or 'expectation'")
    for _, distance_cm in targets:
        if distance_cm not in DRIVE_DURATION_S:
            raise DriftlabError(f"distance_cm must be one of {sorted(DRIVE_DURATION_S)}, got {distance_cm!r}")
    params = RobotParams() if params is None else params
    start_floors = {f: surfaces[f] if surfaces and f in surfaces else get_surface(f) for f, _ in targets}
    floors = sorted(start_floors)
    settings = sorted(targets)
    n_by_setting = {s: targets[s].n for s in settings}

    robot_bounds, floor_bounds = bounds(RobotParams), bounds(Surface)
    slots = [_Slot(None, name, scale, robot_bounds[name]) for name, scale in _ROBOT_FIELDS]
    slots += [_Slot(f, name, scale, floor_bounds[name]) for f in floors for name, scale in _FLOOR_FIELDS]
    lower = np.array([slot.bound.low / slot.scale for slot in slots])
    upper = np.array([slot.bound.high / slot.scale for slot in slots])
    x0 = np.array([getattr(params if s.owner is None else start_floors[s.owner], s.name) / s.scale for s in slots])

    def unpack(x: NDArray[np.float64]) -> tuple[RobotParams, dict[str, Surface]]:
        values: dict[str | None, dict[str, float]] = {owner: {} for owner in [None, *floors]}
        for slot, value in zip(slots, x):
            values[slot.owner][slot.name] = float(np.clip(value * slot.scale, slot.bound.low, slot.bound.high))
        return replace(params, **values[None]), {f: replace(start_floors[f], **values[f]) for f in floors}

    def rows(x: NDArray[np.float64]) -> list[FitRow]:
        robot, floor_map = unpack(x)
        simulated = expected_moments(
            robot, floor_map, n_by_setting, seed=seed, runs_in_objective=runs_in_objective,
            run_interval_s=run_interval_s, dt_s=dt_s,
        )
        return [_row(s, targets[s], *simulated[s]) for s in settings]

    def residuals(x: NDArray[np.float64]) -> NDArray[np.float64]:
        if objective == "expectation":
            robot, floor_map = unpack(x)
            simulated = expected_moment_spread(
                robot, floor_map, n_by_setting, seed=seed, runs_in_objective=runs_in_objective,
                run_interval_s=run_interval_s, dt_s=dt_s,
            )
            out = []
            for s in settings:
                mean, std, spread = simulated[s]
                out += [_hinge((mean - targets[s].mean_cm) / (EXPECTATION_Z * np.maximum(spread, 1e-3))),
                        _hinge((std / targets[s].std_cm - 1.0) / EXPECTATION_SIGMA)]
            return np.concatenate(out)
        return np.concatenate([np.concatenate((row.z_mean, row.z_std)) for row in rows(x)])

    # Each floor's parameters move only that floor's rows: the finite differences can then
    # perturb all floors at once (scipy groups the columns by this sparsity pattern).
    sparsity = np.array([[s.owner in (None, floor) for s in slots] for floor, _ in settings for _ in range(4)])
    solution = scipy.optimize.least_squares(
        residuals, np.clip(x0, lower, upper), bounds=(lower, upper), jac_sparsity=sparsity,
        diff_step=1e-2, method="trf", ftol=_TOLERANCE, xtol=_TOLERANCE,
    )
    robot, floor_map = unpack(solution.x)
    names = tuple(slot.name if slot.owner is None else f"{slot.owner}.{slot.name}" for slot in slots)
    jacobian = solution.jac.toarray() / np.array([slot.scale for slot in slots])
    return RobotFit(
        robot, floor_map, tuple(rows(solution.x)), names, jacobian, float(solution.cost),
        int(solution.nfev), bool(solution.success), str(solution.message),
    )


def _row(setting: Setting, target: Moments, mean_cm: NDArray[np.float64], std_cm: NDArray[np.float64]) -> FitRow:
    se_mean, se_std = target.standard_errors()
    z_mean, z_std = (mean_cm - target.mean_cm) / se_mean, (std_cm - target.std_cm) / se_std
    return FitRow(setting[0], setting[1], target, mean_cm, std_cm, z_mean, z_std)


def fit_robot_from_errors(
    errors_by_setting: Mapping[Setting, NDArray[np.float64]],
    params: RobotParams | None = None,
    surfaces: Mapping[str, Surface] | None = None,
    **options: Any,
) -> RobotFit:
    """Fit a user's robot from recorded straight-drive errors.

    ``errors_by_setting`` maps (floor name, distance_cm) to the ``(n, 2)`` errors
    ``e = p_target − p_real``, cm, of one experiment recorded with this protocol (the first run
    as the reference, its (0, 0) row included).  Options as for :func:`fit_robot`.
    """
    return fit_robot({s: summarize(e) for s, e in errors_by_setting.items()}, params, surfaces, **options)


def protocol_outliers(targets: Mapping[Setting, Moments]) -> dict[MomentKey, str]:
    """The target moments this model can match only by chance, each with the reason.

    Two tests at :data:`FIT_TOLERANCE_Z` sampling standard deviations:

    - a mean further than that from 0: with exchangeable runs the expected published mean is 0
      (docs/decisions.md, decision 6), so only a trend across the runs can reach it, and the RCS-drift
      trend that would is bounded by the stds, since its scatter grows with distance;
    - a std that falls from 50 to 100 cm on the same floor by more than that (combined): every
      scatter term of the model is constant in distance or grows with it.
    """
    outliers: dict[MomentKey, str] = {}
    for setting, target in targets.items():
        se_mean, _ = target.standard_errors()
        for axis in (0, 1):
            if abs(target.mean_cm[axis]) > FIT_TOLERANCE_Z * se_mean[axis]:
                outliers[setting, "mean", axis] = "mean beyond 2 sampling SDs of 0: needs a trend across the runs"
    for (floor, distance_cm), far in targets.items():
        near = targets.get((floor, 50))
        if distance_cm != 100 or near is None:
            continue
        combined = np.hypot(near.standard_errors()[1], far.standard_errors()[1])
        for axis in (0, 1):
            if near.std_cm[axis] - far.std_cm[axis] > FIT_TOLERANCE_Z * combined[axis]:
                for d in (50, 100):
                    outliers[(floor, d), "std", axis] = "std falls from 50 to 100 cm on one floor"
    return outliers
