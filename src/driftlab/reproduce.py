"""``driftlab reproduce``: run an experiment, then write its CSV files, report and figures.

The one step above :mod:`driftlab.experiments` (which computes and writes nothing) and
:mod:`driftlab.reports` (which renders): each function here checks its output directory,
runs the experiment, and writes everything into a hidden staging directory that becomes
``out_dir`` only when complete (:func:`driftlab.output.staged_directory`) — so bad input or
an interruption leaves nothing half-written, and an existing ``out_dir`` keeps its other files.

**Seed sweeps** (:func:`reproduce_arena_seeds`, :func:`reproduce_simulation_seeds`) run one
task per seed (per experiment and seed for the simulation) on an executor of
:mod:`driftlab.experiments.sweep` and keep each finished task's result, written atomically, as
``<key>.json`` in the **task directory** ``.<name>.tasks/`` beside ``out_dir`` (``results/.arena.tasks``
for ``results/arena``), with the sweep's configuration in ``sweep.json``.  It is not a temporary
directory: it survives an interrupt and a kill, so ``resume=True`` (``--resume``) continues the
sweep from the finished tasks and computes nothing twice; it is removed once the results are in
place.  The results are always built from the task files (also those of this run), so a
resumed sweep writes the same bytes as an uninterrupted one.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from driftlab.errors import DriftlabError
from driftlab.experiments.arena import pairs, run_arena_study
from driftlab.experiments.simulation import run_simulation_study
from driftlab.experiments.sweep import (
    SIMULATION_EXPERIMENTS,
    Executor,
    InProcess,
    arena_batches,
    simulation_batches,
    task_key,
)
from driftlab.output import check_output_dir, staged_directory, write_text_atomic
from driftlab.robot.fleet import Fleet
from driftlab.tables import Table
from driftlab.validate import check_int

Stage = Callable[[str], None]


def _write(folder: Path, tables: Mapping[str, Table], render_report: Callable[[dict[str, str] | None], str],
           draw_figures: Callable[[Path], dict[str, str]] | None, stage: Stage) -> None:
    """``<name>.csv`` per table, ``figures/`` (``draw_figures`` returns {key: file name}) and
    ``report.md`` rendered with those names (or None without figures)."""
    for name, table in tables.items():
        (folder / f"{name}.csv").write_text(table.to_csv(), encoding="utf-8")
    names = None
    if draw_figures is not None:
        stage("figures")
        names = draw_figures(folder / "figures")
    (folder / "report.md").write_text(render_report(names), encoding="utf-8")


def reproduce_simulation(out_dir: str | Path, *, reps: int = 100, seed: int = 0, figures: bool = True,
                         on_stage: Stage | None = None) -> Path:
    """The simulation study of thesis §5.2 and the closed-loop ablation into ``out_dir``:
    five CSV files, ``report.md`` and ``figures/`` (``driftlab reproduce simulation``)."""
    from driftlab.reports.simulation_report import render_report

    stage = on_stage or (lambda _: None)
    reps, seed = check_int("reps", reps, 2), check_int("seed", seed, 0)
    with staged_directory(out_dir) as folder:
        study = run_simulation_study(reps, seed, stage)
        draw = None
        if figures:
            from driftlab.reports.simulation_figures import write_figures

            draw = lambda into: write_figures(study, into)  # noqa: E731
        _write(folder, study.tables(), lambda names: render_report(study, names), draw, stage)
    return Path(out_dir)


def reproduce_arena(out_dir: str | Path, *, grid: str = "thesis", seed: int = 0, figures: bool = True,
                    max_minutes: float = 90.0, on_stage: Stage | None = None,
                    on_progress: Callable[[float], None] | None = None, fleet: Fleet | None = None,
                    spread_seeds: int = 0) -> Path:
    """The robot experiments of thesis §4.1 and §6.2 on the virtual fleet into ``out_dir``:
    ``motion_analysis.csv``, ``arena.csv``, ``passes.csv``, ``report.md`` and ``figures/``
    (``driftlab reproduce arena``).  ``on_progress`` gets the fraction of simulated time done;
    ``fleet`` replaces the shipped fleet (``--fleet FILE``); ``spread_seeds`` > 0 adds the seed
    spread of every Table 6.3–6.9 cell over that many further seeds to the report
    (``--spread-seeds``)."""
    from driftlab.reports.arena_report import render_arena_report

    stage = on_stage or (lambda _: None)
    pairs(grid)
    seed = check_int("seed", seed, 0)
    with staged_directory(out_dir) as folder:
        study = run_arena_study(grid, seed, max_minutes=max_minutes, on_stage=stage, on_progress=on_progress,
                                fleet=fleet)
        if spread_seeds:
            from driftlab.experiments.arena import seed_spread

            stage(f"seed spread: {spread_seeds} more seeds")
            study.spread = seed_spread(grid, seed, spread_seeds, max_minutes=max_minutes, fleet=fleet)
        draw = None
        if figures:
            from driftlab.reports.arena_figures import write_arena_figures

            draw = lambda into: write_arena_figures(study, into)  # noqa: E731
        tables = {"motion_analysis": study.motion, "arena": study.arena, "passes": study.passes}
        _write(folder, tables, lambda names: render_arena_report(study, names), draw, stage)
    return Path(out_dir)


def bench_learners(out_dir: str | Path, *, seeds: int | Sequence[int] = 100, seed: int = 0,
                   learners: Sequence[str] | None = None,
                   scenarios: Sequence[str] | None = None, figures: bool = True, arena: bool = False,
                   arena_seeds: int = 3, max_minutes: float = 90.0, on_stage: Stage | None = None,
                   on_progress: Callable[[float], None] | None = None) -> Path:
    """The learner benchmark (:mod:`driftlab.experiments.learner_bench`) into ``out_dir``:
    ``leaderboard.csv``, ``verdicts.csv``, ``report.md`` and ``figures/`` (``driftlab bench learners``);
    with ``arena`` also the arena grid (``arena_runs.csv``, ``arena_pairs.csv``), ``arena_seeds`` times."""
    from driftlab.experiments.learner_bench import (
        add_arena_rows,
        check_learners,
        check_scenarios,
        run_arena_bench,
        run_learner_bench,
        seed_list,
    )
    from driftlab.reports.learner_bench import render_learner_report

    stage = on_stage or (lambda _: None)
    seeds, seed = seed_list(seeds), check_int("seed", seed, 0)
    arena_seeds = check_int("arena_seeds", arena_seeds, 1)
    learners, scenarios = check_learners(learners), check_scenarios(scenarios)
    with staged_directory(out_dir) as folder:
        stage("point-mass scenarios")
        bench = run_learner_bench(seeds, seed, learners, scenarios,
                                  on_progress=(lambda f: on_progress(f * (0.05 if arena else 1.0))) if on_progress
                                  else None)
        tables = bench.tables()
        if arena:
            stage(f"arena grid, {arena_seeds} seed(s)")
            bench.arena = run_arena_bench(arena_seeds, seed, learners, max_minutes=max_minutes,
                                          on_progress=(lambda f: on_progress(0.05 + 0.95 * f)) if on_progress
                                          else None)
            add_arena_rows(bench.leaderboard, bench.arena)
            tables.update(arena_runs=bench.arena.runs, arena_pairs=bench.arena.pairs)
        draw = None
        if figures:
            from driftlab.reports.learner_bench import write_learner_figures

            draw = lambda into: write_learner_figures(bench, into)  # noqa: E731
        _write(folder, tables, lambda names: render_learner_report(bench, names), draw, stage)
    return Path(out_dir)


# --------------------------------------------------------------------------- seed sweeps
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep did: its output folder, and its tasks — in all, finished before (resumed), computed now."""

    out_dir: Path
    tasks: int
    resumed: int
    computed: int


def tasks_dir(out_dir: str | Path) -> Path:
    """The task directory of a sweep into ``out_dir``: ``.<name>.tasks`` beside it (module docstring)."""
    out = Path(out_dir).absolute()
    return out.parent / f".{out.name}.tasks"


class _TaskStore:
    """The finished tasks of one sweep, one JSON file each, written atomically."""

    def __init__(self, out_dir: Path, config: dict[str, Any], resume: bool) -> None:
        self.dir = tasks_dir(out_dir)
        meta = self.dir / "sweep.json"
        if self.dir.exists():
            if not resume:
                raise DriftlabError(f"{self.dir} holds the finished tasks of an interrupted sweep: add --resume to "
                                    "continue it, or delete it to start over")
            try:
                saved = json.loads(meta.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                raise DriftlabError(f"--resume: {meta} is missing or unreadable; delete {self.dir} to start over"
                                    ) from None
            if saved != config:
                diff = ", ".join(f"{k} {saved.get(k)!r}" for k in sorted(set(saved) | set(config))
                                 if saved.get(k) != config.get(k))
                raise DriftlabError(f"--resume: {self.dir} is a sweep with {diff}, not this one; "
                                    "resume it with its own options, or delete it")
        else:
            self.dir.mkdir(parents=True)
            write_text_atomic(meta, json.dumps(config, sort_keys=True) + "\n")

    def done(self) -> set[str]:
        return {p.stem for p in self.dir.glob("*.json") if p.name != "sweep.json"}

    def save(self, key: str, result: dict[str, Any]) -> None:
        write_text_atomic(self.dir / f"{key}.json", json.dumps(result, sort_keys=True))

    def load(self, key: str) -> dict[str, Any]:
        return json.loads((self.dir / f"{key}.json").read_text(encoding="utf-8"))

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def _check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    seeds = tuple(sorted(check_int("seed", s, 0) for s in seeds))
    if not seeds:
        raise DriftlabError("a sweep needs at least one seed")
    if len(set(seeds)) < len(seeds):
        raise DriftlabError("a sweep names a seed twice")
    return seeds


def _sweep(store: _TaskStore, keys: Sequence[str], batches: Callable[[set[str], int], list],
           executor: Executor, on_progress: Progress | None) -> tuple[int, int]:
    """Run the batches of the tasks not yet done, saving each result as it comes: (resumed, computed)."""
    done = store.done() & set(keys)
    resumed = len(done)
    report = on_progress or (lambda *_: None)
    report(len(done), len(keys))
    for _, results in executor.run(batches(done, executor.workers)):
        for key, result in results.items():
            store.save(key, result)
            done.add(key)
        report(len(done), len(keys))
    return resumed, len(done) - resumed


def reproduce_arena_seeds(out_dir: str | Path, seeds: Sequence[int], *, grid: str = "thesis",
                          max_minutes: float = 90.0, executor: Executor | None = None, resume: bool = False,
                          seeds_per_batch: int | None = None, on_progress: Progress | None = None,
                          fleet: Fleet | None = None) -> SweepOutcome:
    """The arena study for every seed of ``seeds`` into ``out_dir`` (``reproduce arena --seeds``):
    per-seed and over-seed CSV files and ``seeds.md`` (README; module docstring for the task
    directory).  ``on_progress`` gets (tasks done, tasks in all) after each batch; ``fleet``
    replaces the shipped fleet (``--fleet FILE``)."""
    from driftlab.experiments import seed_stats
    from driftlab.reports.seeds_report import render_arena_seeds_report

    out = check_output_dir(out_dir)
    pairs(grid)
    seeds = _check_seeds(seeds)
    robots = None if fleet is None else fleet.to_dict()
    store = _TaskStore(out, {"kind": "arena", "grid": grid, "max_minutes": float(max_minutes), "fleet": robots},
                       resume)
    keys = [task_key("arena", s) for s in seeds]

    def batches(done: set[str], workers: int) -> list:
        todo = [s for s, k in zip(seeds, keys) if k not in done]
        return arena_batches(grid, todo, max_minutes, workers, seeds_per_batch, robots)

    resumed, computed = _sweep(store, keys, batches, executor or InProcess(), on_progress)
    results = {s: store.load(k) for s, k in zip(seeds, keys)}
    summaries = [seed_stats.seed_summaries(results, feed) for feed in ("raw", "residual")]
    tables = {
        "arena_by_seed": seed_stats.by_seed("arena", results),
        "arena_seeds": seed_stats.aggregate("arena", results),
        "motion_analysis_by_seed": seed_stats.by_seed("motion_analysis", results),
        "motion_analysis_seeds": seed_stats.aggregate("motion_analysis", results),
        "table_6_10_by_seed": _stack(summaries),
        "table_6_10_seeds": seed_stats.summary_over_seeds(summaries),
        "pairs_seeds": seed_stats.pair_shares(results),
    }
    with staged_directory(out) as folder:
        for name, table in tables.items():
            (folder / f"{name}.csv").write_text(table.to_csv(), encoding="utf-8")
        report = render_arena_seeds_report(tables, seeds=seeds, grid=grid, max_minutes=max_minutes)
        (folder / "seeds.md").write_text(report, encoding="utf-8")
    store.remove()
    return SweepOutcome(Path(out_dir), len(keys), resumed, computed)


def _stack(tables: Sequence[Table]) -> Table:
    out = Table(tables[0].columns)
    for table in tables:
        out.rows.extend(table.rows)
    return out


def reproduce_simulation_seeds(out_dir: str | Path, seeds: Sequence[int], *, reps: int = 100,
                               executor: Executor | None = None, resume: bool = False,
                               seeds_per_batch: int | None = None,
                               on_progress: Progress | None = None) -> SweepOutcome:
    """The simulation study for every seed of ``seeds`` into ``out_dir`` (``reproduce simulation
    --seeds``): one task per (experiment, seed); per-seed and over-seed CSV files and ``seeds.md``."""
    from driftlab.experiments import seed_stats
    from driftlab.reports.seeds_report import render_simulation_seeds_report

    out = check_output_dir(out_dir)
    reps = check_int("reps", reps, 2)
    seeds = _check_seeds(seeds)
    store = _TaskStore(out, {"kind": "simulation", "reps": reps}, resume)
    tasks = [(e, s) for s in seeds for e in SIMULATION_EXPERIMENTS]
    keys = [task_key("simulation", s, e) for e, s in tasks]

    def batches(done: set[str], workers: int) -> list:
        return simulation_batches([t for t, k in zip(tasks, keys) if k not in done], reps, workers, seeds_per_batch)

    resumed, computed = _sweep(store, keys, batches, executor or InProcess(), on_progress)
    results: dict[int, dict[str, Any]] = {s: {"seed": s, "tables": {}} for s in seeds}
    for (_, s), k in zip(tasks, keys):
        results[s]["tables"].update(store.load(k)["tables"])
    summary = seed_stats.simulation_summaries(results)
    tables: dict[str, Table] = {}
    for name in SIMULATION_EXPERIMENTS:
        tables[f"{name}_by_seed"] = seed_stats.by_seed(name, results)
        tables[f"{name}_seeds"] = seed_stats.aggregate(name, results)
    tables["acceptance_by_seed"] = summary
    tables["acceptance_seeds"] = seed_stats.summary_over_seeds([summary])
    with staged_directory(out) as folder:
        for name, table in tables.items():
            (folder / f"{name}.csv").write_text(table.to_csv(), encoding="utf-8")
        (folder / "seeds.md").write_text(render_simulation_seeds_report(tables, seeds=seeds, reps=reps),
                                         encoding="utf-8")
    store.remove()
    return SweepOutcome(Path(out_dir), len(keys), resumed, computed)
