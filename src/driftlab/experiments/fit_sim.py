"""Fit the virtual fleet to observed pass statistics by simulation (``driftlab fit-sim``).

What is fitted.  Robot dynamics — per robot (``GPR.heading_gain_per_s``) or shared by every
robot of the fleet (``command_latency_s``), each a validated :class:`~driftlab.robot.params.RobotParams`
field searched within bounds (:class:`FitParameter`, :data:`DEFAULT_SPACE`) — so that the
simulated arena (:func:`~driftlab.experiments.arena_sim.simulate_arena`, thesis §6.2)
reproduces per-cell pass statistics: μ_d, σ_d and the MAE of Eq. 6.2 of every (robot, floor,
periodic, u, r, learner) cell.  The targets come from a CSV of published statistics
(:func:`load_cells_csv`; the thesis's Tables 6.3, 6.4 and 6.7 ship as :data:`THESIS_CELLS`) or
from run directories (:func:`cells_from_run_dirs`: the ``passes.csv`` that ``driftlab drive``
and the ROS nodes write).

How.  Simulation-based optimisation:

- **common random numbers**: a run's random numbers depend only on its seed and its
  configuration (:mod:`driftlab.experiments.run_streams`), so every candidate is simulated on
  the same draws and the loss is a deterministic function of the parameters;
- **several seeds per evaluation** (``seeds``): each cell is simulated once per seed; the
  fitted value of a statistic is the mean over the seeds and its **seed spread** the sample
  standard deviation over them;
- **the loss** scales each statistic by that spread: ``z = (mean − target) / spread`` (the
  spread floored at :data:`SPREAD_FLOOR` so that a candidate whose seeds happen to agree is
  not rewarded for it, and capped at :data:`SPREAD_CAP` of the target so that an erratic one
  cannot make its z small by scattering), and the loss is the mean of ``z²`` capped at
  :data:`Z_CAP`² per statistic (a cell whose robot circled all run cannot dominate);
- **plus the tables' medians**: cells that name their table (the thesis's CSV does) are also
  compared as a table — the median μ_d and σ_d over its cells and the share of cells with
  MAE > 0, each seed's value averaged over the seeds, in units of the band it should lie in
  (:data:`TABLE_BANDS`) — and the mean of those z² is added (:data:`TABLE_WEIGHT`).  A published
  cell is one run of one robot; what a table's cells agree on is what a fleet should reproduce;
- **the optimiser** is SciPy's ``differential_evolution`` (derivative-free, global, bounded),
  with ``vectorized=True``: a whole population — every candidate × seed × cell — is **one
  batch** of the vectorised arena simulation, which is what makes the fit affordable.

The result (:class:`SimFit`) holds the fitted :class:`~driftlab.robot.fleet.Fleet` (written
as a fleet file by the CLI) and, per cell and statistic, the target, the fitted mean ± seed
spread and z.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from driftlab.arena.metrics import metrics_of
from driftlab.errors import DriftlabError
from driftlab.experiments.arena_sim import ArenaRun, simulate_arena
from driftlab.learners import LEARNERS
from driftlab.robot.fleet import DEFAULT_FLEET, Fleet
from driftlab.robot.params import RobotParams, Surface, bounds
from driftlab.validate import check_int, check_number

#: The statistics fitted, with the floor of their seed spread in px (see the module docstring).
STATISTICS = ("mu_d", "sigma_d", "mae")
SPREAD_FLOOR = {"mu_d": 4.0, "sigma_d": 3.0, "mae": 3.0}
#: The most the seed spread may scale a statistic by, relative to the target (at least 20 px):
#: a candidate whose seeds scatter wildly (a robot circling for ever in one seed) cannot make
#: its z small by being erratic.
SPREAD_CAP = {"mu_d": 0.25, "sigma_d": 0.75, "mae": 0.75}
#: |z| is capped here inside the loss.
Z_CAP = 6.0
#: z given to a statistic the simulation could not produce (fewer than two passes).
Z_MISSING = Z_CAP
#: The table-level statistics (cells that name their ``table``, two or more of them): the median
#: μ_d and σ_d over the table's cells and the share (%) of its cells with MAE > 0, each compared
#: with the same statistic of the targets in units of its band (issue 10's acceptance: μ_d within
#: ±8 %, σ_d within ×0.6–1.6, the share within ±30 points), so |z| ≤ 1 is inside the band.
TABLE_STATISTICS = ("median mu_d", "median sigma_d", "MAE share")
TABLE_BANDS = {"median mu_d": 0.08, "median sigma_d": float(np.log(1.6)), "MAE share": 30.0}
#: How much the table-level statistics weigh in the loss against the per-cell ones (1: the mean of
#: their z² counts as much as the mean over every cell and statistic).  A published cell is one run,
#: as wide as its robot's luck; a table's medians are what its cells agree on.
TABLE_WEIGHT = 1.0
#: The columns of a cells CSV (``table`` is optional).
CELL_COLUMNS = ("robot", "floor", "periodic", "u", "r", "learner", "mu_d", "sigma_d", "mae", "samples")


@dataclass(frozen=True)
class Cell:
    """One observed robot × setting × learner cell: its configuration and pass statistics (px)."""

    robot: str
    floor: str
    periodic: bool
    u: float
    r: float
    learner: str
    mu_d: float
    sigma_d: float
    mae: float
    samples: int
    table: str = ""

    def run(self) -> ArenaRun:
        return ArenaRun(self.robot, self.floor, self.periodic, self.u, self.r, self.learner)

    def target(self, name: str) -> float:
        return float(getattr(self, name))


def thesis_cells_path() -> Path:
    """The shipped CSV of the thesis's Tables 6.3, 6.4 and 6.7 (the fit targets)."""
    return Path(str(resources.files("driftlab") / "data" / "thesis_cells.csv"))


def load_cells_csv(path: str | Path) -> list[Cell]:
    """The cells of a CSV with columns :data:`CELL_COLUMNS` (and optionally ``table``);
    DriftlabError naming the file and line for a malformed or empty file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DriftlabError(f"cannot read {path}: {exc.strerror or exc}") from None
    rows = list(csv.DictReader(text.splitlines()))
    header = text.splitlines()[0].split(",") if text.strip() else []
    missing = [c for c in CELL_COLUMNS if c not in header]
    if missing:
        raise DriftlabError(f"{path}: missing column {missing[0]!r}; expected columns {', '.join(CELL_COLUMNS)}")
    if not rows:
        raise DriftlabError(f"{path}: no cells (the file has a header and no rows)")
    cells = []
    for line, row in enumerate(rows, start=2):
        where = f"{path}, line {line}"
        try:
            periodic = {"true": True, "false": False, "1": True, "0": False, "yes": True, "no": False}[
                str(row["periodic"]).strip().lower()]
        except KeyError:
            raise DriftlabError(f"{where}: periodic {row['periodic']!r}: expected true or false") from None
        values = {}
        for name in ("u", "r", "mu_d", "sigma_d", "mae", "samples"):
            try:
                values[name] = float(row[name])
            except (TypeError, ValueError):
                raise DriftlabError(f"{where}: {name} {row[name]!r} is not a number") from None
            check_number(f"{where}: {name}", values[name], low=0.0, low_open=name in ("u", "r", "mu_d"))
        learner = str(row["learner"]).strip().lower()
        if learner not in LEARNERS:
            raise DriftlabError(f"{where}: unknown learner {row['learner']!r}")
        cells.append(Cell(str(row["robot"]).strip().upper(), str(row["floor"]).strip().lower(), periodic,
                          values["u"], values["r"], learner, values["mu_d"], values["sigma_d"], values["mae"],
                          int(values["samples"]), str(row.get("table") or "").strip()))
    return cells


def cells_from_run_dirs(run_dirs: Sequence[str | Path], reference_distance_px: float = 400.0) -> list[Cell]:
    """The cells of one or more run directories: their ``passes.csv`` grouped by the run's
    keys (robot, floor, periodic, u, r, learner), with μ_d, σ_d and the MAE of Eq. 6.2."""
    groups: dict[tuple, list[float]] = {}
    for run_dir in run_dirs:
        path = Path(run_dir) / "passes.csv"
        if not path.is_file():
            raise DriftlabError(f"{run_dir}: no passes.csv (expected a run directory of driftlab drive or the "
                                "ROS nodes)")
        rows = list(csv.DictReader(path.read_text(encoding="utf-8").splitlines()))
        if not rows:
            raise DriftlabError(f"{path}: no passes")
        for line, row in enumerate(rows, start=2):
            try:
                key = (row["robot"].upper(), row["floor"].lower(), row["periodic"].strip().lower() == "true",
                       float(row["u"]), float(row["r"]), row["learner"].lower())
                groups.setdefault(key, []).append(float(row["d_px"]))
            except (KeyError, TypeError, ValueError, AttributeError):
                raise DriftlabError(f"{path}, line {line}: malformed pass row") from None
    cells = []
    for key, d in groups.items():
        m = metrics_of(np.array(d), np.ones(len(d)), key[4], reference_distance_px)
        if m.samples < 2:
            raise DriftlabError(f"run cell {key[0]} {key[1]} u={key[3]:g} r={key[4]:g} {key[5]} has {m.samples} pass: "
                                "need at least 2")
        cells.append(Cell(*key, m.mu_d_px, m.sigma_d_px, m.mae_px, m.samples))
    return cells


@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter, searched in ``[low, high]`` (within the field's valid range):

    - a :class:`RobotParams` field of one robot (``robot="GPR"``), of each fitted robot
      separately (``robot="*"``) or one value shared by every robot of the fleet
      (``robot=None``: the command latency is the camera's and the link's, the same for all);
    - or a :class:`~driftlab.robot.params.Surface` field of one floor (``floor="carpet"``),
      shared by every robot on it (and by the robots' own versions of that floor).
    """

    field: str
    low: float
    high: float
    robot: str | None = None
    floor: str | None = None

    def __post_init__(self) -> None:
        known = bounds(Surface) if self.floor is not None else bounds(RobotParams)
        if self.field not in known:
            kind = f"floor parameter of {self.floor}" if self.floor is not None else "robot parameter"
            raise DriftlabError(f"unknown {kind} {self.field!r}, expected one of {', '.join(known)}")
        b = known[self.field]
        for name in ("low", "high"):
            b.check(f"{self.label} {name}", getattr(self, name))
        if not self.low < self.high:
            raise DriftlabError(f"{self.label}: low {self.low!r} must be below high {self.high!r}")

    @property
    def label(self) -> str:
        owner = self.floor or self.robot
        return self.field if owner is None else f"{owner}.{self.field}"

    @classmethod
    def parse(cls, text: str) -> FitParameter:
        """``FIELD=LOW:HIGH`` (shared), ``ROBOT.FIELD=LOW:HIGH`` (one robot; ``*`` each
        robot) or ``FLOOR.FIELD=LOW:HIGH`` (a floor's parameter, e.g. ``carpet.start_kick_deg``)."""
        name, _, rng = str(text).partition("=")
        low, _, high = rng.partition(":")
        owner, _, field = name.strip().rpartition(".")
        try:
            lo, hi = float(low), float(high)
        except ValueError:
            raise DriftlabError(f"parameter {text!r}: expected [OWNER.]FIELD=LOW:HIGH") from None
        if field in bounds(Surface) and field not in bounds(RobotParams):
            if not owner:
                raise DriftlabError(f"parameter {text!r}: a floor parameter needs its floor, e.g. carpet.{field}")
            return cls(field, lo, hi, floor=owner.lower())
        return cls(field, lo, hi, owner.upper() or None)


#: What ``fit-sim`` fits by default (and what the shipped fleet was fitted over): the shared
#: command latency and session-to-session spread of the heading-reference drift rate, each
#: fitted robot's heading-controller gain, and the carpet's heading noise, the speed below which
#: that noise saturates, and its start kick.  The latency spans camera exposure and transfer
#: (up to a frame, 67 ms at 15 frames/s), tracking and the controller, and the Bluetooth link
#: (60–120 ms for a spherov2 command).
DEFAULT_SPACE: tuple[FitParameter, ...] = (
    FitParameter("command_latency_s", 0.06, 0.25),
    FitParameter("rcs_drift_sd_deg_min", 0.3, 2.0),
    FitParameter("heading_gain_per_s", 1.6, 3.0, "*"),
    FitParameter("heading_noise_deg_sqrt_s", 10.0, 40.0, floor="carpet"),
    FitParameter("heading_noise_saturation_cm_s", 10.0, 20.0, floor="carpet"),
    FitParameter("start_kick_deg", 2.0, 25.0, floor="carpet"),
)


def expand_space(space: Sequence[FitParameter], robots: Sequence[str]) -> list[FitParameter]:
    """The space with every ``robot="*"`` entry repeated for each of ``robots``."""
    out = []
    for p in space:
        if p.floor is not None:
            out.append(p)
        elif p.robot == "*":
            out += [replace(p, robot=r) for r in robots]
        elif p.robot is not None and p.robot not in robots:
            raise DriftlabError(f"parameter {p.label}: robot {p.robot} has no target cell")
        else:
            out.append(p)
    return out


@dataclass(frozen=True)
class CellFit:
    """One cell after the fit: per statistic, the target, the fitted mean, the seed spread and z."""

    cell: Cell
    mean: dict[str, float]
    spread: dict[str, float]
    z: dict[str, float]
    samples: float


@dataclass(frozen=True)
class TableFit:
    """One table after the fit: per table statistic (:data:`TABLE_STATISTICS`), the target's value,
    the fitted mean over the seeds (each seed's value over the table's simulated cells) and z."""

    table: str
    cells: int
    target: dict[str, float]
    mean: dict[str, float]
    z: dict[str, float]


@dataclass(frozen=True)
class SimFit:
    """The result of :func:`fit_sim`."""

    fleet: Fleet
    parameters: tuple[FitParameter, ...]
    x: np.ndarray
    start_loss: float
    loss: float
    cells: tuple[CellFit, ...]
    evaluations: int
    seeds: tuple[int, ...]
    minutes: float
    message: str
    tables: tuple[TableFit, ...] = ()


class _Evaluator:
    """The loss of a population of candidates, each simulated on every cell and seed: one batch."""

    def __init__(self, cells: Sequence[Cell], fleet: Fleet, parameters: Sequence[FitParameter],
                 seeds: Sequence[int], minutes: float, on_batch: Callable[[int], None] | None = None) -> None:
        self.cells, self.fleet, self.parameters = list(cells), fleet, list(parameters)
        self.seeds, self.minutes = list(seeds), minutes
        self.on_batch = on_batch
        self.evaluations = 0

    def fleet_of(self, x: np.ndarray) -> Fleet:
        robots = dict(self.fleet.robots)
        floors = dict(self.fleet.floors)
        own = {robot: dict(fl) for robot, fl in self.fleet.robot_floors.items()}
        values: dict[str, dict[str, float]] = {}
        floor_values: dict[str, dict[str, float]] = {}
        for p, v in zip(self.parameters, np.asarray(x, dtype=float)):
            b = (bounds(Surface) if p.floor is not None else bounds(RobotParams))[p.field]
            v = float(np.clip(v, b.low, b.high))
            if p.floor is not None:
                floor_values.setdefault(p.floor, {})[p.field] = v
                continue
            for robot in ([p.robot] if p.robot else list(robots)):  # shared: every robot of the fleet
                values.setdefault(robot, {})[p.field] = v
        for robot, changes in values.items():
            robots[robot] = replace(robots[robot], **changes)
        for name, changes in floor_values.items():
            floors[name] = replace(floors[name], **changes)
            for fl in own.values():
                if name in fl:
                    fl[name] = replace(fl[name], **changes)
        return replace(self.fleet, robots=robots, floors=floors, robot_floors=own)

    def simulate(self, xs: np.ndarray) -> np.ndarray:
        """``(S, C, K, 4)``: per candidate, cell and seed: μ_d, σ_d, MAE, samples (NaN when missing)."""
        xs = np.atleast_2d(xs)
        fleets = [self.fleet_of(x) for x in xs]
        runs, params, floors, seeds = [], [], [], []
        for fleet in fleets:
            for cell in self.cells:
                for seed in self.seeds:
                    runs.append(cell.run())
                    params.append(fleet.robot(cell.robot))
                    floors.append(fleet.floor(cell.robot, cell.floor))
                    seeds.append(seed)
        result = simulate_arena(runs, run_seeds=seeds, max_minutes=self.minutes, fleet=self.fleet,
                                robot_params=params, surfaces=floors, heat_map=False)
        reference = result.trajectory.reference_distance_px
        out = np.full((len(runs), 4), np.nan)
        for i, (run, p) in enumerate(zip(runs, result.passes)):
            keep = ~p["impossible"]
            m = metrics_of(p["d_px"][keep], p["duration_s"][keep], run.r, reference)
            out[i] = (m.mu_d_px, m.sigma_d_px, m.mae_px, m.samples)
        self.evaluations += len(xs)
        if self.on_batch:
            self.on_batch(self.evaluations)
        return out.reshape(len(xs), len(self.cells), len(self.seeds), 4)

    def summarise(self, sims: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(mean, spread, z)``, each ``(S, C, 3)`` over the seeds (statistics μ_d, σ_d, MAE)."""
        stats = sims[..., :3]
        with np.errstate(invalid="ignore"), warnings_off():
            mean = np.nanmean(stats, axis=2)
            spread = np.nanstd(stats, axis=2, ddof=1) if stats.shape[2] > 1 else np.zeros_like(mean)
        target = np.array([[c.target(s) for s in STATISTICS] for c in self.cells])
        floor = np.array([SPREAD_FLOOR[s] for s in STATISTICS])
        cap = np.maximum(np.array([SPREAD_CAP[s] for s in STATISTICS]) * np.maximum(target, 20.0), floor)
        scale = np.minimum(np.sqrt(np.nan_to_num(spread) ** 2 + floor**2), cap[None])
        z = (mean - target[None]) / scale
        z = np.where(np.isfinite(z), z, Z_MISSING)
        return mean, spread, z

    def tables(self) -> dict[str, np.ndarray]:
        """The indices of the cells of each named table with at least two cells."""
        groups: dict[str, list[int]] = {}
        for i, c in enumerate(self.cells):
            if c.table:
                groups.setdefault(c.table, []).append(i)
        return {t: np.array(ix) for t, ix in groups.items() if len(ix) >= 2}

    def table_summary(self, sims: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per table: (target ``(3,)``, fitted mean over seeds ``(S, 3)``, z ``(S, 3)``) of
        :data:`TABLE_STATISTICS`."""
        out = {}
        bands = np.array([TABLE_BANDS[s] for s in TABLE_STATISTICS])
        for table, ix in self.tables().items():
            target = _table_stats(np.array([[self.cells[i].target(s) for s in STATISTICS] for i in ix]))
            with np.errstate(invalid="ignore"), warnings_off():
                per_seed = np.stack([_table_stats(sims[:, ix, k, :3]) for k in range(sims.shape[2])], axis=1)
                mean = np.nanmean(per_seed, axis=1)
            ratio = np.log(np.maximum(mean[:, 1], 1e-9) / target[1])
            z = np.column_stack(((mean[:, 0] / target[0] - 1.0), ratio, mean[:, 2] - target[2])) / bands
            out[table] = (target, mean, np.where(np.isfinite(z), z, Z_MISSING))
        return out

    def loss(self, xs: np.ndarray) -> np.ndarray:
        return self.losses(self.simulate(xs))

    def losses(self, sims: np.ndarray) -> np.ndarray:
        """The loss of each candidate of ``sims``: the cells' mean capped z², plus
        :data:`TABLE_WEIGHT` × the tables' (module docstring)."""
        _, _, z = self.summarise(sims)
        loss = np.mean(np.minimum(z**2, Z_CAP**2), axis=(1, 2))
        tables = self.table_summary(sims)
        if tables:
            zt = np.stack([z for _, _, z in tables.values()], axis=1)
            loss = loss + TABLE_WEIGHT * np.mean(np.minimum(zt**2, Z_CAP**2), axis=(1, 2))
        return loss


def _table_stats(stats: np.ndarray) -> np.ndarray:
    """``(..., 3)``: over the cells axis (−2) of ``(..., cells, 3)`` μ_d, σ_d, MAE: the median μ_d,
    the median σ_d and the share (%) of cells with MAE > 0 (a cell without passes counts as MAE > 0)."""
    with np.errstate(invalid="ignore"), warnings_off():
        mu = np.nanmedian(stats[..., 0], axis=-1)
        sd = np.nanmedian(stats[..., 1], axis=-1)
    share = 100.0 * np.mean(~(stats[..., 2] <= 0), axis=-1)
    return np.stack((mu, sd, share), axis=-1)


class warnings_off:
    """Silence NumPy's RuntimeWarnings about all-NaN slices (a cell without passes)."""

    def __enter__(self) -> None:
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc: object) -> None:
        self._ctx.__exit__(*exc)


def fit_sim(cells: Sequence[Cell], *, fleet: Fleet | None = None, space: Sequence[FitParameter] = DEFAULT_SPACE,
            seeds: int | Sequence[int] = 3, minutes: float = 20.0, max_evals: int = 200, popsize: int = 0,
            seed: int = 0, start: Mapping[str, float] | None = None,
            on_progress: Callable[[float], None] | None = None) -> SimFit:
    """Fit ``space`` so the simulated arena reproduces ``cells`` (module docstring).

    Args:
        cells: the targets (:func:`load_cells_csv`, :func:`cells_from_run_dirs`).
        fleet: the starting fleet (default: the shipped one); every cell's robot must be in it.
        space: the fitted parameters (``robot="*"``: one per fitted robot).
        seeds: the number of seeds per evaluation (seeds 0 … k − 1), or the seeds themselves.
        minutes: the simulated length of every fit run (shorter than a battery's life is fine:
            the statistics are per pass).
        max_evals: the most candidate evaluations (each is every cell × seed).
        popsize: candidates per generation (0: ``max(6, 2 · parameters)``).
        seed: seeds the optimiser.
        start: a starting value per parameter label (default: the fleet's values), put in the
            first generation.
        on_progress: the fraction of ``max_evals`` used.
    """
    import scipy.optimize

    fleet = fleet or DEFAULT_FLEET
    cells = list(cells)
    if not cells:
        raise DriftlabError("no target cells to fit")
    for c in cells:
        fleet.robot(c.robot)
        fleet.floor(c.robot, c.floor)
    seed_list = list(range(check_int("seeds", seeds, 2))) if isinstance(seeds, int) else \
        [check_int("seed", s, 0) for s in seeds]
    if len(seed_list) < 2:
        raise DriftlabError("need at least 2 seeds per evaluation (the seed spread scales the loss)")
    check_number("minutes", minutes, low=0.0, low_open=True, unit="min")
    max_evals = check_int("max_evals", max_evals, 1)
    parameters = expand_space(space, sorted({c.robot for c in cells}))
    if not parameters:
        raise DriftlabError("nothing to fit: the parameter space is empty")
    dims = len(parameters)
    size = check_int("popsize", popsize, 0) or max(6, 2 * dims)
    evaluator = _Evaluator(cells, fleet, parameters, seed_list, minutes,
                           None if on_progress is None else lambda n: on_progress(min(1.0, n / max_evals)))
    x0 = np.array([_start_value(p, fleet, cells, start) for p in parameters])
    lower, upper = np.array([p.low for p in parameters]), np.array([p.high for p in parameters])
    x0 = np.clip(x0, lower, upper)
    rng = np.random.default_rng(seed)
    init = lower + (upper - lower) * _latin(rng, size, dims)
    init[0] = x0
    generations = max(0, max_evals // size - 1)
    if generations and size < 5:  # differential evolution needs five candidates a generation
        size = 5
        init = np.vstack([init, lower + (upper - lower) * _latin(rng, 5 - len(init), dims)])
        generations = max(0, max_evals // size - 1)
    if generations == 0:
        losses = evaluator.loss(init[:1]) if max_evals < size else evaluator.loss(init)
        best = int(np.argmin(losses))
        x_best, message = init[best], "max_evals allows one generation: the best of the initial population"
    else:
        solution = scipy.optimize.differential_evolution(
            lambda xs: evaluator.loss(xs.T), list(zip(lower, upper)), vectorized=True, updating="deferred",
            init=init, maxiter=generations, popsize=size, polish=False, seed=seed, tol=0.0, atol=0.0,
            mutation=(0.5, 1.0), recombination=0.7)
        x_best, message = solution.x, str(solution.message)
    final = evaluator.simulate(np.vstack([x0, x_best]))
    mean, spread, z = evaluator.summarise(final)
    losses = evaluator.losses(final)
    fits = tuple(CellFit(c, dict(zip(STATISTICS, mean[1, i])), dict(zip(STATISTICS, spread[1, i])),
                         dict(zip(STATISTICS, z[1, i])), float(np.mean(final[1, i, :, 3])))
                 for i, c in enumerate(cells))
    tables = tuple(TableFit(t, len(evaluator.tables()[t]), dict(zip(TABLE_STATISTICS, target)),
                            dict(zip(TABLE_STATISTICS, fitted[1])), dict(zip(TABLE_STATISTICS, zt[1])))
                   for t, (target, fitted, zt) in evaluator.table_summary(final).items())
    return SimFit(evaluator.fleet_of(x_best), tuple(parameters), np.asarray(x_best), float(losses[0]),
                  float(losses[1]), fits, evaluator.evaluations, tuple(seed_list), float(minutes), message, tables)


def _start_value(p: FitParameter, fleet: Fleet, cells: Sequence[Cell], start: Mapping[str, float] | None) -> float:
    if start and p.label in start:
        return float(start[p.label])
    if p.floor is not None:
        return float(getattr(fleet.floors[p.floor], p.field))
    robots = [p.robot] if p.robot else sorted({c.robot for c in cells})
    return float(np.mean([getattr(fleet.robot(r), p.field) for r in robots]))


def _latin(rng: np.random.Generator, n: int, dims: int) -> np.ndarray:
    """``(n, dims)`` Latin-hypercube points in [0, 1)."""
    u = (rng.random((n, dims)) + np.arange(n)[:, None]) / n
    for d in range(dims):
        u[:, d] = u[rng.permutation(n), d]
    return u


def cell_label(cell: Cell) -> str:
    """``GPR carpet no-cal u20 r20 default`` (how fit-sim prints a cell)."""
    return (f"{cell.robot} {cell.floor} {'cal' if cell.periodic else 'no-cal'} u{cell.u:g} r{cell.r:g} "
            f"{cell.learner}")


def fit_table(fit: SimFit) -> list[str]:
    """The lines ``fit-sim`` prints: per cell and statistic, target, fitted mean ± seed spread, z."""
    lines = [f"{'cell':<34} " + "  ".join(f"{s + ' target':>11} {'fitted':>15} {'z':>5}" for s in STATISTICS)]
    for cf in fit.cells:
        parts = []
        for s in STATISTICS:
            m, sp, z = cf.mean[s], cf.spread[s], cf.z[s]
            fitted = "–" if not math.isfinite(m) else f"{m:.0f} ± {sp:.0f}"
            parts.append(f"{cf.cell.target(s):>11.0f} {fitted:>15} {z:>+5.1f}")
        lines.append(f"{cell_label(cf.cell):<34} " + "  ".join(parts))
    for tf in fit.tables:
        lines.append(f"Table {tf.table} ({tf.cells} cells): " + ", ".join(
            f"{s} {tf.target[s]:.0f} target, {tf.mean[s]:.0f} fitted, z {tf.z[s]:+.1f}" for s in TABLE_STATISTICS))
    return lines
