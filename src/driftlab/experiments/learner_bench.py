"""The learner benchmark: every registered learner on the same disturbances, ranked with confidence intervals.

**Scenarios** (point mass, thesis §5.1: a target 50 cm ahead every step, 200 steps; the
disturbance ``ε_t`` has the systematic part ``m_t`` and the ideal correction is ``−m_t``):

========================  ===================================================================
``constant``              ``ε ~ N((15, −5), (7, 2.5))`` cm, the first distribution of §5.2.4
``step``                  the changing environment of §5.2.4: that distribution, then files
                          1, 2, 3 (Table 4.3's PGW ideal 50, YRB mat 50, PGW PVC 50), 50 steps each
``ramp``                  a heading-reference drift: the robot heads 3° off at the start and
                          10° off at the end (the fleet's drift of about 1°/min over a run of
                          200 steps of 50 cm), noise of PGW ideal 50
``heavy-tails``           PGW PVC 50 (file 3), and on 2 % of the samples a jump of 10 σ in a
                          random direction (a tracking jump, a knock)
``two-way``               the straight driven both ways, 8 steps per leg (400 px at u = 50 px):
                          the robot covers 1.05 × the command and heads 5° to its own side, so
                          the error turns with the direction of travel; noise of PGW ideal 50
``two-way-tilt``          the same straight on a tilted floor: the error (PGW ideal 50's mean)
                          does not turn with the robot
========================  ===================================================================

**Loops.**  Every learner is fed the uncorrected error ``e_t = −ε_t`` — in the open loop of the
thesis (Algorithm 1) and in the closed loop with the raw feed alike (docs/decisions.md,
decision 5: the raw feed reconstructs it), so one run per learner serves both.  They differ in
which correction is judged at step ``t``: the open loop applies the correction after the
step's update (``μ_c(t)``, the filtered estimate), the closed loop the one in the command,
learned before the step (``μ_c(t−1)``, a prediction).  A transform learner
(:class:`~driftlab.learners.heading.Heading`) is judged by the offset its gain amounts to for
that step's command.

**Metrics**, per scenario, loop, learner and seed (the ``error`` is ``‖μ_c(t) + m_t‖``, cm):

- ``rmse``: the root mean square error over the run;
- ``steady``: the same over the last quarter of each segment between changes (of the run
  when nothing changes): the accuracy once settled;
- ``recovery``: after each change of ``m`` (§5.2.4's segments; the two-way straight's turns),
  the samples until the correction's *bias* — its error averaged over seeds, ``E[μ_c + m]`` —
  is within 10 % of the change's size and stays there for 5 samples (or to the segment's end),
  capped at the segment's length; mean over changes.  (On one seed the noise alone keeps most
  learners outside 10 % of a small change; the bias is what re-learning removes.)

Each is averaged over seeds with a 95 % percentile bootstrap interval (the same resamples of
seeds for every learner, so differences are paired; for ``recovery`` the seed-averaged bias is
recomputed on each resample).  Each (scenario, seed) draws from its own
generator, seeded by ``SeedSequence([seed, scenario, k])``: same seed → the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.learners import LEARNERS, Learner, make_learner
from driftlab.noise import Gaussian, get_preset
from driftlab.tables import Table
from driftlab.validate import check_int

N_STEPS = 200
STEP_CM = 50.0
#: The thesis's learners: the baseline every new learner is held against.
THESIS_LEARNERS = ("default", "atc", "aia", "iam")
LOOPS = ("open", "closed")
METRICS = ("rmse", "steady", "recovery")
#: Recovery: within this fraction of the change's size, for this many samples.
RECOVERY_FRACTION, RECOVERY_HOLD = 0.10, 5
BOOTSTRAP = 1000
LEG_STEPS = 8


@dataclass(frozen=True)
class Draw:
    """One seed of a scenario, ``(N_STEPS, 2)`` arrays in cm."""

    disturbance: np.ndarray  # ε_t
    systematic: np.ndarray  # m_t, the mean of ε_t: the ideal correction is −m_t
    command: np.ndarray  # the step commanded (s_ref, or its reverse on the two-way straight)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    draw: Callable[[np.random.Generator], Draw]
    #: Steps at which the systematic error changes (a change in force from that step on).
    changes: tuple[int, ...] = ()

    def segments(self) -> list[tuple[int, int]]:
        """``[start, stop)`` of every segment between changes."""
        cuts = [0, *self.changes, N_STEPS]
        return list(zip(cuts[:-1], cuts[1:]))


def _forward() -> np.ndarray:
    return np.tile([STEP_CM, 0.0], (N_STEPS, 1))


def _two_way() -> np.ndarray:
    sign = np.where((np.arange(N_STEPS) // LEG_STEPS) % 2 == 0, 1.0, -1.0)
    return sign[:, None] * np.array([STEP_CM, 0.0])


def _gaussian_draw(rng: np.random.Generator, systematic: np.ndarray, sd: Sequence[float], command: np.ndarray) -> Draw:
    eps = systematic + rng.normal(0.0, 1.0, (N_STEPS, 2)) * np.asarray(sd, dtype=float)
    return Draw(eps, systematic, command)


def _rotate(v: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """``g v`` for complex gains ``g`` given as (re, im), broadcasting."""
    return np.stack([gain[..., 0] * v[..., 0] - gain[..., 1] * v[..., 1],
                     gain[..., 0] * v[..., 1] + gain[..., 1] * v[..., 0]], axis=-1)


def _constant(rng: np.random.Generator) -> Draw:
    first = Gaussian((15.0, -5.0), (7.0, 2.5))
    return _gaussian_draw(rng, np.tile(first.mean_cm, (N_STEPS, 1)), first.std_cm, _forward())


def _step(rng: np.random.Generator) -> Draw:
    from driftlab.experiments.simulation import SEGMENT_STEPS, environment_schedule

    models = environment_schedule().models
    mean = np.repeat([m.mean_cm for m in models], SEGMENT_STEPS, axis=0)
    sd = np.repeat([m.std_cm for m in models], SEGMENT_STEPS, axis=0)
    return Draw(mean + rng.normal(0.0, 1.0, (N_STEPS, 2)) * sd, mean, _forward())


def _ramp(rng: np.random.Generator) -> Draw:
    theta = np.radians(np.linspace(3.0, 10.0, N_STEPS))
    gain = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    command = _forward()
    return _gaussian_draw(rng, _rotate(command, gain) - command, get_preset("pgw-ideal-50").std_cm, command)


def _heavy_tails(rng: np.random.Generator) -> Draw:
    p = get_preset("file3")
    sd = np.asarray(p.std_cm)
    d = _gaussian_draw(rng, np.tile(p.mean_cm, (N_STEPS, 1)), sd, _forward())
    jump = rng.random(N_STEPS) < 0.02
    angle = rng.uniform(0.0, 2 * np.pi, N_STEPS)
    kick = 10.0 * sd * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    return Draw(d.disturbance + jump[:, None] * kick, d.systematic, d.command)


def _two_way_turning(rng: np.random.Generator) -> Draw:
    gain = 1.05 * np.array([np.cos(np.radians(5.0)), np.sin(np.radians(5.0))])
    command = _two_way()
    return _gaussian_draw(rng, _rotate(command, gain) - command, get_preset("pgw-ideal-50").std_cm, command)


def _two_way_tilt(rng: np.random.Generator) -> Draw:
    p = get_preset("pgw-ideal-50")
    return _gaussian_draw(rng, np.tile(p.mean_cm, (N_STEPS, 1)), p.std_cm, _two_way())


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("constant", "constant bias: N((15, −5), (7, 2.5)) cm (§5.2.4's first distribution)", _constant),
    Scenario("step", "step changes: §5.2.4's changing environment, 4 × 50 steps", _step, (50, 100, 150)),
    Scenario("ramp", "slow ramp: the heading reference drifts from 3° to 10° over the run", _ramp),
    Scenario("heavy-tails", "heavy tails: file 3 with 2 % of samples 10 σ off", _heavy_tails),
    Scenario("two-way", "an error that turns with the robot: a straight driven both ways, gain 1.05, 5° off",
             _two_way_turning, tuple(range(LEG_STEPS, N_STEPS, LEG_STEPS))),
    Scenario("two-way-tilt", "an error that does not: the same straight on a tilted floor (PGW ideal 50)",
             _two_way_tilt),
)}


def _seed_generator(seed: int, scenario: int, k: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, scenario, k]))


def seed_list(seeds: int | Sequence[int]) -> tuple[int, ...]:
    """The benchmark's seeds: a count N is seeds 0 … N−1, else the seeds given (``--seeds 0:100``
    or ``0,3,7``, :func:`driftlab.experiments.sweep.parse_seeds`); at least 2, distinct, >= 0."""
    if isinstance(seeds, (int, np.integer)):
        return tuple(range(check_int("seeds", seeds, 2)))
    chosen = tuple(sorted(check_int("seed", s, 0) for s in seeds))
    if len(chosen) < 2:
        raise DriftlabError(f"{len(chosen)} seed(s) given: expected at least 2 (the intervals resample them)")
    if len(set(chosen)) < len(chosen):
        raise DriftlabError("the seeds name a seed twice")
    return chosen


def draw_scenarios(names: Sequence[str], seeds: int | Sequence[int], seed: int = 0) -> dict[str, Draw]:
    """Every seed of every scenario: ``{name: Draw}`` of ``(N_STEPS, seeds, 2)`` arrays (time-major);
    ``seeds`` a count or the seeds themselves (:func:`seed_list`)."""
    out = {}
    ks = range(seeds) if isinstance(seeds, (int, np.integer)) else seeds
    for name in names:
        index = list(SCENARIOS).index(name)
        draws = [SCENARIOS[name].draw(_seed_generator(seed, index, k)) for k in ks]
        out[name] = Draw(*(np.stack([getattr(d, f) for d in draws], axis=1)
                           for f in ("disturbance", "systematic", "command")))
    return out


# ---------------------------------------------------------------------------------- running
def learner_offsets(learner: Learner, errors: np.ndarray, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run ``learner`` on ``errors`` (``(T,) + batch + (2,)``) and return the additive corrections
    judged in the open loop (after each step's update) and in the closed loop (before it).

    An offset learner's correction is its μ_c; a transform learner's is the offset its gain
    amounts to for that step's ``command`` (:meth:`~driftlab.learners.heading.Heading.offset_for`).
    """
    learner.reset(errors.shape[1:-1])
    if learner.correction_kind == "offset":
        after = learner.update_sequence(errors)
        before = np.concatenate([np.zeros_like(after[:1]), after[:-1]])
        return after, before
    after, before = np.empty_like(errors), np.empty_like(errors)
    for t in range(len(errors)):
        before[t] = learner.offset_for(command[t])
        learner.update(errors[t], command=command[t])
        after[t] = learner.offset_for(command[t])
    return after, before


def recovery_samples(bias: np.ndarray, size: np.ndarray | float) -> np.ndarray:
    """Samples until the correction's bias is within ``RECOVERY_FRACTION · size`` and stays
    there for ``RECOVERY_HOLD`` samples (or to the segment's end), counted from the change.

    Args:
        bias: ``(L,) + batch + (2,)`` the mean correction error ``E[μ_c + m]`` over one segment.
        size: the change's size ``‖Δm‖``, broadcastable to ``batch``.

    Returns:
        ``batch``: 1 if recovered at the change's first sample, ..., ``L`` if never.
    """
    inside = np.linalg.norm(bias, axis=-1) <= RECOVERY_FRACTION * np.asarray(size)
    length = len(inside)
    held = inside.copy()
    for j in range(1, min(RECOVERY_HOLD, length)):
        shifted = np.ones_like(inside)
        shifted[: length - j] = inside[j:]
        held &= shifted
    return np.where(held.any(axis=0), held.argmax(axis=0) + 1, length).astype(float)


def _recovery(signed: np.ndarray, systematic: np.ndarray, scenario: Scenario, weights: np.ndarray) -> np.ndarray:
    """The mean over changes of :func:`recovery_samples` of the seed-averaged bias, for every
    row of ``weights`` (``(R, seeds)``, each row a distribution over seeds): ``(R,)``."""
    counts = []
    for start, stop in scenario.segments()[1:]:
        size = np.linalg.norm(systematic[start, 0] - systematic[start - 1, 0])
        bias = np.matmul(weights, signed[start:stop])  # (R, S) @ (L, S, K) -> (L, R, K), by BLAS
        counts.append(recovery_samples(bias, size))
    return np.mean(counts, axis=0)


def _resample_weights(resample: np.ndarray, seeds: int) -> np.ndarray:
    """``(R, seeds)``: how often each resample draws each seed, divided by the seeds."""
    weights = np.zeros((len(resample), seeds))
    np.add.at(weights, (np.arange(len(resample))[:, None], resample), 1.0)
    return weights / seeds


def scenario_metrics(after: np.ndarray, before: np.ndarray, draw: Draw, scenario: Scenario,
                     resample: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """``{loop: {metric: values}}`` for one learner's corrections on one scenario: ``rmse`` and
    ``steady`` per seed, ``(seeds,)``; ``recovery`` (scenarios with changes only) on all seeds
    followed by its value on each bootstrap resample of them (``resample``), ``(1 + R,)``."""
    steady = np.zeros(N_STEPS, bool)
    for start, stop in scenario.segments():
        steady[stop - max(1, (stop - start) // 4):stop] = True
    seeds = after.shape[1]
    weights = np.vstack([np.full(seeds, 1.0 / seeds), _resample_weights(resample, seeds)])
    out = {}
    for loop, correction in (("open", after), ("closed", before)):
        signed = correction + draw.systematic  # (T, seeds, 2)
        error = np.linalg.norm(signed, axis=-1)
        out[loop] = {
            "rmse": np.sqrt(np.mean(np.square(error), axis=0)),
            "steady": np.sqrt(np.mean(np.square(error[steady]), axis=0)),
        }
        if scenario.changes:
            out[loop]["recovery"] = _recovery(signed, draw.systematic, scenario, weights)
    return out


# ---------------------------------------------------------------------------------- result
@dataclass
class LearnerBench:
    """What the benchmark computed.

    Attributes:
        leaderboard: ``scenario, loop, learner, metric, mean, ci_low, ci_high``.
        verdicts: per scenario and loop, the best new learner against the best thesis learner
            by RMSE: ``scenario, loop, best_new, rmse_new, best_thesis, rmse_thesis,
            reduction, reduction_low, reduction_high, separated, target_met``.
        values: ``(scenario, loop, learner, metric) → (seeds,)`` the per-seed values.
        traces: ``(scenario, learner) → (T,)`` the open-loop error averaged over seeds.
    """

    seeds: int
    seed: int
    learners: list[str]
    scenarios: list[str]
    leaderboard: Table
    verdicts: Table
    values: dict[tuple[str, str, str, str], np.ndarray] = field(default_factory=dict)
    traces: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    arena: ArenaBench | None = None
    seed_list: tuple[int, ...] = ()

    @property
    def seeds_option(self) -> str:
        """``--seeds`` as it reproduces the run: the count for seeds 0 … N−1, else a range or a list."""
        chosen = self.seed_list or tuple(range(self.seeds))
        if chosen == tuple(range(len(chosen))):
            return str(len(chosen))
        if chosen == tuple(range(chosen[0], chosen[-1] + 1)):
            return f"{chosen[0]}:{chosen[-1] + 1}"
        return ",".join(map(str, chosen))

    def tables(self) -> dict[str, Table]:
        return {"leaderboard": self.leaderboard, "verdicts": self.verdicts}


#: The reduction of RMSE the issue asks of the best new learner: at least 25 %.
TARGET_REDUCTION = 0.25


#: Registered learners the benchmark leaves out by default: ``memory`` keeps its base learner per
#: floor label, and the point-mass scenarios have no floor labels (it would be its base learner).
NOT_BENCHED = ("memory",)


def check_learners(names: Sequence[str] | None) -> list[str]:
    """The learners to bench (default: every registered one but :data:`NOT_BENCHED`), each a
    registered name, once."""
    if names is None:
        return [n for n in LEARNERS if n not in NOT_BENCHED]
    names = [str(n).strip().lower() for n in names]
    if not names:
        raise DriftlabError("learners must name at least one learner")
    for name in names:
        if name not in LEARNERS:
            raise DriftlabError(f"unknown learner {name!r}; expected one of {', '.join(sorted(LEARNERS))}")
    if len(set(names)) != len(names):
        raise DriftlabError(f"learners names a learner twice: {', '.join(names)}")
    return names


def check_scenarios(names: Sequence[str] | None) -> list[str]:
    """The point-mass scenarios to run (default: all), each a known name, once."""
    if names is None:
        return list(SCENARIOS)
    names = [str(n).strip().lower() for n in names]
    if not names:
        raise DriftlabError("scenarios must name at least one scenario")
    for name in names:
        if name not in SCENARIOS:
            raise DriftlabError(f"unknown scenario {name!r}; expected one of {', '.join(SCENARIOS)}")
    if len(set(names)) != len(names):
        raise DriftlabError(f"scenarios names a scenario twice: {', '.join(names)}")
    return names


def bootstrap_indices(seeds: int, seed: int) -> np.ndarray:
    """``(BOOTSTRAP, seeds)`` resamples of the seeds, the same for every learner (paired)."""
    return _seed_generator(seed, 1000, 0).integers(0, seeds, (BOOTSTRAP, seeds))


def _interval(samples: np.ndarray) -> tuple[float, float]:
    low, high = np.percentile(samples, [2.5, 97.5])
    return float(low), float(high)


def run_learner_bench(seeds: int | Sequence[int] = 100, seed: int = 0, learners: Sequence[str] | None = None,
                      scenarios: Sequence[str] | None = None,
                      on_progress: Callable[[float], None] | None = None) -> LearnerBench:
    """Run every learner on every scenario for ``seeds`` seeds (module docstring).

    Args:
        seeds: seeds per scenario (the bootstrap resamples them), a count N (seeds 0 … N−1) or the
            seeds themselves (:func:`seed_list`); at least 2.
        seed: the root of every random draw.
        learners: registered names (default: all).
        scenarios: scenario names (default: all of :data:`SCENARIOS`).
        on_progress: called with the fraction done after each learner.
    """
    chosen_seeds = seed_list(seeds)
    seeds = len(chosen_seeds)
    seed = check_int("seed", seed, 0)
    names = check_learners(learners)
    chosen = check_scenarios(scenarios)
    draws = draw_scenarios(chosen, chosen_seeds, seed)
    # One batch for every scenario and seed: (T, scenarios, seeds, 2).
    errors = np.negative(np.stack([draws[s].disturbance for s in chosen], axis=1))
    command = np.stack([draws[s].command for s in chosen], axis=1)
    values: dict[tuple[str, str, str, str], np.ndarray] = {}
    traces: dict[tuple[str, str], np.ndarray] = {}
    resample = bootstrap_indices(seeds, seed)
    for i, name in enumerate(names):
        after, before = learner_offsets(make_learner(name), errors, command)
        for j, s in enumerate(chosen):
            metrics = scenario_metrics(after[:, j], before[:, j], draws[s], SCENARIOS[s], resample)
            for loop, by_metric in metrics.items():
                for metric, v in by_metric.items():
                    values[(s, loop, name, metric)] = v
            traces[(s, name)] = np.linalg.norm(after[:, j] + draws[s].systematic, axis=-1).mean(axis=1)
        if on_progress:
            on_progress((i + 1) / len(names))
    leaderboard = Table(["scenario", "loop", "learner", "metric", "mean", "ci_low", "ci_high"])
    for s in chosen:
        for loop in LOOPS:
            for name in names:
                for metric in METRICS:
                    v = values.get((s, loop, name, metric))
                    if v is None:
                        continue
                    if metric == "recovery":  # the value on all seeds, then on each resample
                        mean, (low, high) = float(v[0]), _interval(v[1:])
                    else:
                        mean, (low, high) = float(v.mean()), _interval(v[resample].mean(axis=1))
                    leaderboard.add(scenario=s, loop=loop, learner=name, metric=metric, mean=mean,
                                    ci_low=low, ci_high=high)
    verdicts = _verdicts(values, chosen, names, resample)
    return LearnerBench(seeds, seed, names, chosen, leaderboard, verdicts, values, traces, seed_list=chosen_seeds)


def _verdicts(values: dict[tuple[str, str, str, str], np.ndarray], scenarios: list[str], names: list[str],
              resample: np.ndarray) -> Table:
    table = Table(["scenario", "loop", "best_new", "rmse_new", "best_thesis", "rmse_thesis", "reduction",
                   "reduction_low", "reduction_high", "separated", "target_met"])
    thesis = [n for n in names if n in THESIS_LEARNERS]
    new = [n for n in names if n not in THESIS_LEARNERS]
    if not thesis or not new:
        return table
    for s in scenarios:
        for loop in LOOPS:
            rmse = {name: float(values[(s, loop, name, "rmse")].mean()) for name in names}
            best_new, best_thesis = min(new, key=rmse.__getitem__), min(thesis, key=rmse.__getitem__)
            a, b = values[(s, loop, best_new, "rmse")], values[(s, loop, best_thesis, "rmse")]
            ratio = a[resample].mean(axis=1) / b[resample].mean(axis=1)
            reduction = 1.0 - a.mean() / b.mean()
            high, low = (1.0 - q for q in _interval(ratio))
            ci_a, ci_b = _interval(a[resample].mean(axis=1)), _interval(b[resample].mean(axis=1))
            separated = ci_a[1] < ci_b[0] or ci_b[1] < ci_a[0]
            table.add(scenario=s, loop=loop, best_new=best_new, rmse_new=float(a.mean()), best_thesis=best_thesis,
                      rmse_thesis=float(b.mean()), reduction=float(reduction), reduction_low=low,
                      reduction_high=high, separated=bool(separated),
                      target_met=bool(separated and reduction >= TARGET_REDUCTION))
    return table


# ---------------------------------------------------------------------------------- the arena
#: The arena metrics, per run (thesis §6.2, Eq. 6.2): μ_d and σ_d of the pass length (px), MAE
#: (px) and passes per hour of driving.
ARENA_METRICS = ("mu_d", "sigma_d", "mae", "passes_per_hour")


#: The run whose floor changes (``arena-floors``): the arena robots in this setting, on carpet,
#: then PVC from minute 15, then carpet again from minute 30.
FLOOR_CHANGE_SETTING = ("carpet", False, 50.0, 50.0)
FLOOR_SCHEDULE = ((15.0, "pvc"), (30.0, "carpet"))
#: The learner that keeps a model per floor, added to the floor-change runs.
MEMORY_LEARNER = "memory"


@dataclass
class ArenaBench:
    """The arena part of the benchmark (``--arena``), for each arena scenario (``arena-grid``: the
    thesis grid; ``arena-floors``: carpet → PVC → carpet).

    Attributes:
        runs: one row per run: ``scenario, robot, setting, learner, seed, samples, mu_d, sigma_d,
            mae, passes_per_hour``.
        pairs: per scenario and learner, ``improved`` (the mean over seeds of the robot/setting
            pairs where it beats Default) with its bootstrap interval, and the pairs there are.
        improved: ``(scenario, learner) → (seeds,)`` pairs improved on Default, per seed.
        values: ``(scenario, learner, metric) → (seeds,)`` each metric averaged over the pairs.
    """

    seeds: int
    seed: int
    learners: dict[str, list[str]]
    n_pairs: dict[str, int]
    runs: Table
    pairs: Table
    improved: dict[tuple[str, str], np.ndarray]
    values: dict[tuple[str, str, str], np.ndarray]


def arena_resample(seed: int, seeds: int) -> np.ndarray:
    """``(BOOTSTRAP, seeds)`` the arena's bootstrap resamples of its seeds (the same for every
    learner and metric, so that differences are paired)."""
    return _seed_generator(seed, 2000, 0).integers(0, seeds, (BOOTSTRAP, seeds))


def _beats(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """The thesis's winner rule (§6.2): the lower MAE, ties broken by the lower σ_d."""
    (mae_a, sd_a), (mae_b, sd_b) = a, b
    if not np.isfinite(mae_a) or not np.isfinite(sd_a):
        return False
    if not np.isfinite(mae_b) or not np.isfinite(sd_b):
        return True
    return mae_a < mae_b or (mae_a == mae_b and sd_a < sd_b)


def run_arena_bench(seeds: int = 3, seed: int = 0, learners: Sequence[str] | None = None, *, grid: str = "thesis",
                    floor_change: bool = True, max_minutes: float = 90.0,
                    on_progress: Callable[[float], None] | None = None) -> ArenaBench:
    """Every learner on every robot/setting pair of the arena grid (thesis Table 6.2) with the
    raw feed, and (``floor_change``) on the arena robots driving carpet → PVC → carpet
    (:data:`FLOOR_SCHEDULE`, with :data:`MEMORY_LEARNER` besides), ``seeds`` times, in one
    vectorised batch (:func:`driftlab.experiments.arena_sim.simulate_arena`).

    A learner *improves on Default* in a pair when it wins there by the thesis's rule (lower MAE,
    ties broken by lower σ_d; a run with fewer than 10 passes cannot win), seed by seed; the
    count of pairs improved is averaged over seeds with a bootstrap interval.  Unlike the arena
    report's rule (:mod:`driftlab.experiments.winners`), which calls a pair whose Default run
    has fewer than 10 passes undecided, here a learner that drove its passes where Default
    circled has improved on it, and MAE is not rounded: the report's rule counts about 4 pairs
    fewer for every learner.

    The runs of one robot, setting and seed draw the same random numbers whatever their learner
    (``common_numbers``): the learners are compared on the same robot, camera and floor, frame
    by frame, so a difference between two learners is theirs and not their draws' (the
    point-mass scenarios are paired the same way, by seed); :func:`paired_difference` states it.
    """
    from driftlab.arena.metrics import metrics_of
    from driftlab.experiments.arena import ARENA_ROBOTS, ArenaSetting, pairs
    from driftlab.experiments.arena_sim import simulate_arena

    seeds = check_int("seeds", seeds, 1)
    seed = check_int("seed", seed, 0)
    names = check_learners(learners)
    if "default" not in names:
        names = ["default", *names]
    plan = {"arena-grid": (pairs(grid), names)}
    if floor_change:
        setting = ArenaSetting(*FLOOR_CHANGE_SETTING)
        plan["arena-floors"] = ([(robot, setting) for robot in ARENA_ROBOTS],
                                [*names, MEMORY_LEARNER] if MEMORY_LEARNER not in names else names)
    keys, runs = [], []  # keys[i] = (scenario, pair index)
    for scenario, (grid_pairs, learners_here) in plan.items():
        for j, (robot, setting) in enumerate(grid_pairs):
            for name in learners_here:
                keys.append((scenario, j))
                runs.append(setting.run(robot, name))
    batch = [run for _ in range(seeds) for run in runs]
    run_seeds = [seed + k for k in range(seeds) for _ in runs]
    schedule = [(minute, [floor if keys[i % len(runs)][0] == "arena-floors" else None for i in range(len(batch))])
                for minute, floor in FLOOR_SCHEDULE] if floor_change else None

    def progress(minutes: float, alive: int, fraction: float) -> None:
        if on_progress:
            on_progress(fraction)

    result = simulate_arena(batch, max_minutes=max_minutes, run_seeds=run_seeds, on_progress=progress,
                            floor_schedule=schedule, heat_map=False, common_numbers=True)
    reference = result.trajectory.reference_distance_px
    table = Table(["scenario", "robot", "setting", "learner", "seed", "samples", *ARENA_METRICS])
    score: dict[tuple[str, int, int, str], tuple[float, float]] = {}
    metric: dict[tuple[str, int, str, str], list[float]] = {}
    for i, (run, p) in enumerate(zip(batch, result.passes)):
        k = i // len(runs)
        scenario, j = keys[i % len(runs)]
        keep = ~p["impossible"]
        m = metrics_of(p["d_px"][keep], p["duration_s"][keep], run.r, reference)
        per_hour = m.samples / (result.duration_s[i] / 3600.0)
        robot, setting = plan[scenario][0][j]
        label = setting.label if scenario == "arena-grid" else "carpet → PVC → carpet, u = 50, r = 50"
        table.add(scenario=scenario, robot=robot, setting=label, learner=run.learner, seed=run_seeds[i],
                  samples=m.samples, mu_d=m.mu_d_px, sigma_d=m.sigma_d_px, mae=m.mae_px, passes_per_hour=per_hour)
        score[(scenario, k, j, run.learner)] = (m.mae_px, m.sigma_d_px) if m.samples >= 10 else (np.nan, np.nan)
        for name, value in zip(ARENA_METRICS, (m.mu_d_px, m.sigma_d_px, m.mae_px, per_hour)):
            metric.setdefault((scenario, k, run.learner, name), []).append(value)
    improved, values = {}, {}
    resample = arena_resample(seed, seeds)
    pair_table = Table(["scenario", "learner", "thesis", "improved", "ci_low", "ci_high", "pairs"])
    for scenario, (grid_pairs, learners_here) in plan.items():
        for name in learners_here:
            for m_name in ARENA_METRICS:
                values[(scenario, name, m_name)] = np.array(
                    [np.nanmean(metric[(scenario, k, name, m_name)]) for k in range(seeds)])
            if name == "default":
                continue
            counts = np.array([sum(_beats(score[(scenario, k, j, name)], score[(scenario, k, j, "default")])
                                   for j in range(len(grid_pairs))) for k in range(seeds)], dtype=float)
            improved[(scenario, name)] = counts
            low, high = _interval(counts[resample].mean(axis=1))
            pair_table.add(scenario=scenario, learner=name, thesis=name in THESIS_LEARNERS,
                           improved=float(counts.mean()), ci_low=low, ci_high=high, pairs=len(grid_pairs))
    return ArenaBench(seeds, seed, {s: list(v[1]) for s, v in plan.items()}, {s: len(v[0]) for s, v in plan.items()},
                      table, pair_table, improved, values)


def paired_difference(arena: ArenaBench, scenario: str, a: str, b: str) -> tuple[float, float, float]:
    """The pairs ``a`` improves on Default minus the pairs ``b`` does, averaged over seeds, with its
    95 % bootstrap interval (the same resamples of seeds for both: the runs of a seed share their
    random numbers, so the difference is paired): ``(mean, low, high)``."""
    diff = arena.improved[(scenario, a)] - arena.improved[(scenario, b)]
    resample = arena_resample(arena.seed, arena.seeds)
    low, high = _interval(diff[resample].mean(axis=1))
    return float(diff.mean()), low, high


def add_arena_rows(leaderboard: Table, arena: ArenaBench) -> None:
    """The arena's metrics per scenario and learner (averaged over the pairs, mean over seeds with
    its bootstrap interval) and the pairs improved on Default, as leaderboard rows (loop ``closed``)."""
    resample = arena_resample(arena.seed, arena.seeds)
    for scenario, names in arena.learners.items():
        for name in names:
            rows = [(m, arena.values[(scenario, name, m)]) for m in ARENA_METRICS]
            if (scenario, name) in arena.improved:
                rows.append(("improved_pairs", arena.improved[(scenario, name)]))
            for metric, v in rows:
                low, high = _interval(v[resample].mean(axis=1))
                leaderboard.add(scenario=scenario, loop="closed", learner=name, metric=metric, mean=float(v.mean()),
                                ci_low=low, ci_high=high)
