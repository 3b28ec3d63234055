"""Who wins a robot/setting pair of the arena grid (thesis §6.3–6.5, Table 6.10; docs/arena.md).

One rule, used by the arena report (:mod:`driftlab.reports.arena_report`) and by the seed sweep's
Table 6.10 per seed (:mod:`driftlab.experiments.seed_stats`):

- a run can be compared when it has at least :data:`MIN_PASSES` kept passes and a finite σ_d
  (a run with fewer spent it circling a target instead of driving the straight);
- the winner of a pair is, among its comparable runs (Default's and each learner's), the one
  with the lowest MAE to 0.1 px, ties broken by the lowest σ_d, and among equals the first in
  the order given (Default first);
- a pair whose Default run, or all of whose learner runs, cannot be compared is *undecided*
  (no winner): "improved on Default" needs both to be measured.

A run is a mapping with at least ``samples``, ``mae`` and ``sigma_d`` (a row of ``arena.csv``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

#: A run with fewer kept passes than this cannot decide a pair (it is flagged in the report).
MIN_PASSES = 10
#: The name of the baseline run of a pair.
DEFAULT = "default"


def valid_run(row: Mapping[str, Any]) -> bool:
    """Whether a run has enough passes (:data:`MIN_PASSES`) and a finite σ_d to be compared."""
    sigma = row["sigma_d"]
    return row["samples"] >= MIN_PASSES and sigma is not None and bool(np.isfinite(sigma))


def score(row: Mapping[str, Any]) -> tuple[float, float]:
    """The order that decides a winner: lowest MAE (0.1 px), then lowest σ_d; a run that cannot
    be compared (:func:`valid_run`) cannot win."""
    if not valid_run(row):
        return (np.inf, np.inf)
    return (round(row["mae"], 1), row["sigma_d"])


def pair_winner(runs: Mapping[str, Mapping[str, Any]]) -> str | None:
    """The winner of one pair, ``runs`` its runs by learner name (:data:`DEFAULT` among them), or
    None when the pair is undecided (module docstring)."""
    learners = [name for name in runs if name != DEFAULT]
    decided = valid_run(runs[DEFAULT]) and any(valid_run(runs[name]) for name in learners)
    return min(runs, key=lambda name: score(runs[name])) if decided else None
