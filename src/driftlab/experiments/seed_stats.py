"""Statistics over seeds: every table as mean ± a bootstrap confidence interval, and the
thesis's conclusions with the share of seeds in which each holds.

**The interval** is a 95 % percentile bootstrap over seeds: :data:`RESAMPLES` resamples of
the seeds with replacement, drawn once (NumPy's SFC64 seeded by ``SeedSequence(BOOTSTRAP_SEED)``
and the number of seeds) and shared by every statistic, so intervals of different rows are
paired and the same seeds give the same bytes.  A resample's mean is a weighted mean with the
resample's multinomial counts as weights — one matrix product for all statistics at once.
A value that is NaN for a seed (``mu_d`` of a run without a pass) leaves that seed out of that
statistic: ``seeds`` counts the seeds that have it.  With one seed there is no interval (NaN).

**Table 6.10's conclusions** (thesis §6.3–6.5) are decided per seed on the arena table with
the report's rule (docs/arena.md; :mod:`driftlab.experiments.winners`, shared with
:mod:`driftlab.reports.arena_report`): the winner of a robot/setting pair has the lowest MAE
(to 0.1 px), ties broken by the lowest σ_d, among its runs with at least
:data:`~driftlab.experiments.winners.MIN_PASSES` passes; a pair whose Default run, or all of whose
learner runs, have fewer is undecided.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from driftlab.experiments.winners import pair_winner, valid_run
from driftlab.tables import Table

#: Bootstrap resamples, and the seed of their draw.
RESAMPLES = 2000
BOOTSTRAP_SEED = 20_260_901
CONFIDENCE = 0.95
THESIS_LEARNERS = ("atc", "aia", "iam")
STAT_COLUMNS = ["statistic", "seeds", "mean", "sd", "ci_low", "ci_high"]

#: Key columns of each table (the others are statistics).
KEYS: dict[str, tuple[str, ...]] = {
    "arena": ("robot", "floor", "periodic", "u", "r", "learner", "feed"),
    "motion_analysis": ("robot", "floor", "distance_cm"),
    "training_size": ("mu", "sigma", "memory_size"),
    "changing_distortion": ("learner", "mu", "sigma"),
    "real_data": ("learner", "file", "mu_x", "mu_y"),
    "changing_environment": ("learner", "segment", "mu_x", "mu_y"),
    "closed_loop": ("learner", "feed", "drift_x", "drift_y"),
}


def bootstrap(values: np.ndarray, resamples: int = RESAMPLES, confidence: float = CONFIDENCE
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(mean, sd, ci_low, ci_high, n)`` per row of ``values`` (rows × seeds, NaN = missing).

    The percentile bootstrap of the mean over seeds (module docstring); ``sd`` is the
    seed-to-seed standard deviation (ddof = 1).
    """
    x = np.asarray(values, dtype=float)
    rows, seeds = x.shape
    have = np.isfinite(x)
    n = have.sum(axis=1)
    filled = np.where(have, x, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = filled.sum(axis=1) / n
        sd = np.sqrt(np.where(have, (x - mean[:, None]) ** 2, 0.0).sum(axis=1) / (n - 1))
    low = np.full(rows, np.nan)
    high = np.full(rows, np.nan)
    if seeds >= 2:
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence([BOOTSTRAP_SEED, seeds])))
        weights = rng.multinomial(seeds, np.full(seeds, 1.0 / seeds), size=resamples).T.astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            means = (filled @ weights) / (have.astype(float) @ weights)  # rows × resamples
        alpha = (1.0 - confidence) / 2
        ok = n >= 2
        if ok.any():
            with np.errstate(invalid="ignore"), _quiet_nan():
                q = np.nanquantile(means[ok], [alpha, 1.0 - alpha], axis=1)
            low[ok], high[ok] = q[0], q[1]
    sd[n < 2] = np.nan
    mean[n == 0] = np.nan
    return mean, sd, low, high, n


class _quiet_nan:
    """Silence NumPy's all-NaN-slice warning (a statistic present in too few resamples)."""

    def __enter__(self) -> None:
        import warnings

        self._catch = warnings.catch_warnings()
        self._catch.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc: object) -> None:
        self._catch.__exit__(*exc)


def _is_stat(value: Any) -> bool:
    return isinstance(value, (bool, int, float)) or value is None


def by_seed(name: str, results: Mapping[int, Mapping[str, Any]]) -> Table:
    """Table ``name`` of every seed, one under the other, with a leading ``seed`` column."""
    first = results[min(results)]["tables"][name]
    table = Table(["seed", *first["columns"]])
    for seed in sorted(results):
        for row in results[seed]["tables"][name]["rows"]:
            table.rows.append((seed, *row))
    return table


def aggregate(name: str, results: Mapping[int, Mapping[str, Any]]) -> Table:
    """Table ``name`` over seeds in long form: its key columns, then ``statistic, seeds, mean,
    sd, ci_low, ci_high`` for each statistic column (booleans as the share of seeds)."""
    keys = KEYS[name]
    seeds = sorted(results)
    first = results[seeds[0]]["tables"][name]
    columns = list(first["columns"])
    key_idx = [columns.index(k) for k in keys]
    stats = [c for i, c in enumerate(columns) if i not in key_idx and all(_is_stat(r[i]) for r in first["rows"])]
    stat_idx = [columns.index(c) for c in stats]
    order = [tuple(r[i] for i in key_idx) for r in first["rows"]]
    values = np.full((len(order), len(stats), len(seeds)), np.nan)
    where = {k: j for j, k in enumerate(order)}
    for s, seed in enumerate(seeds):
        for row in results[seed]["tables"][name]["rows"]:
            j = where.get(tuple(row[i] for i in key_idx))
            if j is not None:
                values[j, :, s] = [np.nan if row[i] is None else float(row[i]) for i in stat_idx]
    mean, sd, low, high, n = bootstrap(values.reshape(-1, len(seeds)))
    table = Table([*keys, *STAT_COLUMNS])
    for j, key in enumerate(order):
        for c, stat in enumerate(stats):
            k = j * len(stats) + c
            table.rows.append((*key, stat, int(n[k]), mean[k], sd[k], low[k], high[k]))
    return table


# ------------------------------------------------------------------- Table 6.10 per seed
def arena_winners(result: Mapping[str, Any]) -> Table:
    """One seed's Table 6.10: per robot/setting pair and feed, the ``winner`` (a learner name
    or ``undecided``) and whether the pair ``improved`` on Default (a learner won)."""
    arena = result["tables"]["arena"]
    rows = [dict(zip(arena["columns"], r)) for r in arena["rows"]]
    table = Table(["robot", "floor", "periodic", "u", "r", "feed", "winner", "improved"])
    pairs: dict[tuple, dict[tuple[str, str], dict]] = {}
    for row in rows:
        pairs.setdefault((row["robot"], row["floor"], row["periodic"], row["u"], row["r"]), {})[
            (row["learner"], row["feed"])] = row
    for pair, runs in pairs.items():
        for feed in ("raw", "residual"):
            if ("default", "raw") not in runs or not all((name, feed) in runs for name in THESIS_LEARNERS):
                continue
            by = {"default": runs[("default", "raw")], **{name: runs[(name, feed)] for name in THESIS_LEARNERS}}
            winner = pair_winner(by)
            table.add(robot=pair[0], floor=pair[1], periodic=pair[2], u=pair[3], r=pair[4], feed=feed,
                      winner=winner or "undecided", improved=winner is not None and winner != "default")
    return table


#: The conclusions checked per seed: (key, statement, thesis's value).
CONCLUSIONS = (
    ("most_pairs_improve", "most decided pairs improve on Default", "16 of 24 pairs"),
    ("no_periodic_default_wins", "without periodic calibration Default wins most decided pairs "
     "(the learners do worse)", "yes"),
    ("helps_some_hurts_others", "learning helps some pairs and not others", "yes"),
    ("no_learner_everywhere", "no learner wins every decided pair", "yes"),
    ("aia_wins_most", "AIA wins at least as many pairs as ATC and as IAM", "yes"),
    ("r50_mae_zero", "with r = 50, MAE is 0 for nearly all runs (>= 90 % of those compared)", "yes"),
    ("r20_mae_positive", "with r = 20, MAE is above 0 for most runs (> 50 % of those compared)", "yes"),
)


def arena_seed_summary(result: Mapping[str, Any], feed: str = "raw") -> dict[str, float]:
    """One seed's Table 6.10 counts (``decided``, ``improved``, ``wins_<learner>``) and its
    conclusions (:data:`CONCLUSIONS`, 1 = holds, 0 = does not) for the learners fed ``feed``."""
    winners = arena_winners(result)
    w = [dict(zip(winners.columns, r)) for r in winners.rows]
    w = [row for row in w if row["feed"] == feed]
    decided = [row for row in w if row["winner"] != "undecided"]
    improved = sum(row["improved"] for row in decided)
    wins = {name: sum(row["winner"] == name for row in decided) for name in ("default", *THESIS_LEARNERS)}
    fixed = [row for row in decided if not row["periodic"]]
    arena = result["tables"]["arena"]
    runs = [dict(zip(arena["columns"], r)) for r in arena["rows"]]
    runs = [r for r in runs if (r["feed"] == feed or r["learner"] == "default") and valid_run(r)]

    def share_zero(radius: float) -> float:
        at = [r["mae"] == 0 for r in runs if r["r"] == radius]
        return float(np.mean(at)) if at else np.nan

    zero50, zero20 = share_zero(50.0), share_zero(20.0)
    out = {"decided": float(len(decided)), "improved": float(improved),
           **{f"wins_{name}": float(v) for name, v in wins.items()}}
    some = bool(decided)  # without a decided pair the pair conclusions are not measured (NaN)
    holds = {
        "most_pairs_improve": improved > len(decided) / 2 if some else None,
        "no_periodic_default_wins": sum(r["winner"] == "default" for r in fixed) > len(fixed) / 2 if fixed else None,
        "helps_some_hurts_others": 0 < improved < len(decided) if some else None,
        "no_learner_everywhere": not any(wins[name] == len(decided) for name in THESIS_LEARNERS) if some else None,
        "aia_wins_most": wins["aia"] >= max(wins["atc"], wins["iam"]) and wins["aia"] > 0 if some else None,
        "r50_mae_zero": zero50 >= 0.9 if np.isfinite(zero50) else None,
        "r20_mae_positive": (1 - zero20) > 0.5 if np.isfinite(zero20) else None,
    }
    out.update({key: np.nan if value is None else float(value) for key, value in holds.items()})
    return out


def seed_summaries(results: Mapping[int, Mapping[str, Any]], feed: str = "raw") -> Table:
    """:func:`arena_seed_summary` of every seed as rows of ``seed, feed`` and its values."""
    seeds = sorted(results)
    summaries = {seed: arena_seed_summary(results[seed], feed) for seed in seeds}
    names = list(summaries[seeds[0]])
    table = Table(["seed", "feed", *names])
    for seed in seeds:
        table.rows.append((seed, feed, *[summaries[seed][k] for k in names]))
    return table


def summary_over_seeds(tables: Sequence[Table]) -> Table:
    """The per-seed summaries (:func:`seed_summaries`, one table per feed) as ``feed,
    statistic, seeds, mean, sd, ci_low, ci_high``: counts as their mean, conclusions as the
    share of seeds in which they hold."""
    out = Table(["feed", *STAT_COLUMNS])
    for table in tables:
        names = list(table.columns[2:])
        values = np.array([[np.nan if v is None else float(v) for v in row[2:]] for row in table.rows]).T
        mean, sd, low, high, n = bootstrap(values)
        feed = table.rows[0][1]
        for k, name in enumerate(names):
            out.rows.append((feed, name, int(n[k]), mean[k], sd[k], low[k], high[k]))
    return out


def pair_shares(results: Mapping[int, Mapping[str, Any]]) -> Table:
    """Per robot/setting pair and feed over seeds: the share of seeds each learner wins,
    the share undecided and the share improved on Default."""
    seeds = sorted(results)
    names = ("default", *THESIS_LEARNERS, "undecided")
    counts: dict[tuple, dict[str, int]] = {}
    for seed in seeds:
        w = arena_winners(results[seed])
        for row in w.rows:
            r = dict(zip(w.columns, row))
            c = counts.setdefault((r["robot"], r["floor"], r["periodic"], r["u"], r["r"], r["feed"]),
                                  {**{n: 0 for n in names}, "improved": 0})
            c[r["winner"]] += 1
            c["improved"] += bool(r["improved"])
    table = Table(["robot", "floor", "periodic", "u", "r", "feed", "seeds",
                   *[f"win_{n}" if n != "undecided" else n for n in names], "improved"])
    for key, c in counts.items():
        table.rows.append((*key, len(seeds), *[c[n] / len(seeds) for n in names], c["improved"] / len(seeds)))
    return table


# ------------------------------------------------------------------ the simulation study
def simulation_seed_summary(result_tables: Mapping[str, Mapping[str, Any]]) -> dict[str, float]:
    """One seed's acceptance counts: training size at 1 % per |M| (§5.2.1) and changing
    distortion at 10 % per learner (§5.2.2), and the thesis's orderings as 1/0."""
    ts = result_tables["training_size"]
    rows = [dict(zip(ts["columns"], r)) for r in ts["rows"]]
    out: dict[str, float] = {}
    for size in sorted({r["memory_size"] for r in rows}):
        at = [r for r in rows if r["memory_size"] == size]
        out[f"accepted_1pct_M{size}"] = float(sum(r["ae_x"] < 0.01 * abs(r["mu"]) and r["ae_y"] < 0.01 * abs(r["mu"])
                                                 for r in at))
    cd = result_tables["changing_distortion"]
    rows = [dict(zip(cd["columns"], r)) for r in cd["rows"]]
    for name in THESIS_LEARNERS:
        out[f"accepted_10pct_{name}"] = float(sum(bool(r["accepted"]) for r in rows if r["learner"] == name))
    sizes = sorted({r for r in (k.removeprefix("accepted_1pct_M") for k in out) if r.isdigit()}, key=int)
    out["larger_memory_more_accurate"] = float(out[f"accepted_1pct_M{sizes[-1]}"] >= out[f"accepted_1pct_M{sizes[0]}"])
    out["iam_aia_atc_order"] = float(out["accepted_10pct_iam"] >= out["accepted_10pct_aia"]
                                     >= out["accepted_10pct_atc"])
    return out


#: The simulation study's conclusions checked per seed: (key, statement, thesis's value).
SIMULATION_CONCLUSIONS = (
    ("larger_memory_more_accurate", "ATC with the largest memory is accepted at 1 % at least as often as with "
     "the smallest (§5.2.1)", "8 vs 4 of 10"),
    ("iam_aia_atc_order", "at 10 %, IAM accepts at least as many distributions as AIA, and AIA as ATC (§5.2.2)",
     "9, 8, 7 of 10"),
)


def simulation_summaries(results: Mapping[int, Mapping[str, Any]]) -> Table:
    """:func:`simulation_seed_summary` per seed (``seed, feed = "-"``, its values)."""
    seeds = sorted(results)
    summaries = {seed: simulation_seed_summary(results[seed]["tables"]) for seed in seeds}
    names = list(summaries[seeds[0]])
    table = Table(["seed", "feed", *names])
    for seed in seeds:
        table.rows.append((seed, "-", *[summaries[seed][k] for k in names]))
    return table
