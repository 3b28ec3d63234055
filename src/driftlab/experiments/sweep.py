"""Seed sweeps: seeds as a first-class axis, tasks, and the executors that run them.

A sweep runs an experiment for many seeds.  Its unit of result is a **task**: one seed of the
arena study (the motion analysis and every run of the grid), or one (experiment, seed) of the
simulation study.  Each task draws only from its own streams, derived from
``numpy.random.SeedSequence`` — the arena's runs by (seed, run configuration)
(:mod:`driftlab.experiments.run_streams`), the simulation's experiments by (seed, experiment,
distribution) (:func:`driftlab.experiments.simulation.generator`) — so a task's result is the
same whichever executor runs it, with how many workers, and in what order.

Tasks are run in **batches**: several seeds simulated together (the arena loop is vectorised
over runs, so 8 seeds' grids in one batch of 1,344 runs cost about a third per seed of one
grid alone; results do not depend on the batching).  A batch is a plain function call
(:func:`run_batch`), so it can run in this process, in a pool of local processes
(``concurrent.futures.ProcessPoolExecutor``) or on a Dask cluster (``distributed``, an
optional dependency imported only here).  Each batch returns ``{task key: result}``, where a
result is a JSON-able dict of tables (``{name: {"columns": [...], "rows": [...]}}``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from driftlab.errors import DriftlabError

#: At most this many seeds per arena batch (measured: 8 seeds ≈ 1/3 of the time per seed of 1).
ARENA_SEEDS_PER_BATCH = 8
#: At most this many seeds per simulation batch (one experiment, several seeds).
SIMULATION_SEEDS_PER_BATCH = 10
#: How long to wait for a Dask scheduler before giving up, s.
CONNECT_TIMEOUT_S = 5.0
#: The simulation study's experiments, in the order of its tables.
SIMULATION_EXPERIMENTS = ("training_size", "changing_distortion", "real_data", "changing_environment",
                          "closed_loop")


def parse_seeds(text: str) -> tuple[int, ...]:
    """``START:STOP`` (half-open: ``0:100`` is 0 … 99) or a comma list (``0,3,7``) → sorted seeds.

    Raises a one-line :class:`DriftlabError` for an empty range, a negative or malformed
    seed, or a seed given twice.
    """
    raw = str(text).strip()
    try:
        if ":" in raw:
            start_text, stop_text = raw.split(":", 1)
            start, stop = int(start_text), int(stop_text)
            if start < 0:
                raise DriftlabError(f"{raw!r}: seeds must be >= 0")
            if stop <= start:
                raise DriftlabError(f"{raw!r} is an empty range: expected START:STOP with START < STOP "
                                    "(half-open: 0:100 is 0 to 99)")
            return tuple(range(start, stop))
        seeds = [int(part) for part in raw.split(",")]
    except DriftlabError:
        raise
    except ValueError:
        raise DriftlabError(f"{raw!r}: expected START:STOP (e.g. 0:100) or a comma list (e.g. 0,3,7)") from None
    if any(s < 0 for s in seeds):
        raise DriftlabError(f"{raw!r}: seeds must be >= 0")
    if len(set(seeds)) < len(seeds):
        raise DriftlabError(f"{raw!r} names a seed twice")
    return tuple(sorted(seeds))


# ------------------------------------------------------------------------------------ tasks
def table_dict(table: Any) -> dict[str, Any]:
    """A :class:`~driftlab.tables.Table` as JSON-able ``{"columns", "rows"}`` (NumPy scalars made plain)."""
    def plain(v: Any) -> Any:
        return v.item() if isinstance(v, np.generic) else v

    return {"columns": list(table.columns), "rows": [[plain(v) for v in row] for row in table.rows]}


def task_key(kind: str, seed: int, experiment: str | None = None) -> str:
    """The file stem of a task's result: ``arena-seed-000017``, ``simulation-real_data-seed-000003``."""
    return f"{kind}-seed-{seed:06d}" if experiment is None else f"{kind}-{experiment}-seed-{seed:06d}"


#: arena.csv's columns and two more for the sweep (:func:`sweep_arena_table`).
SWEEP_ARENA_COLUMNS = ["robot", "floor", "periodic", "u", "r", "learner", "feed", "samples", "removed",
                       "mu_d", "sigma_d", "mae", "mu_t", "passes_per_h", "long"]
#: A kept pass longer than this many times |m2 − m1| counts as circling (as in the arena report).
LONG_PASS_FACTOR = 2.0


def sweep_arena_table(result: Any, indices: Sequence[int]) -> Any:
    """The rows of ``arena.csv`` (as :func:`~driftlab.experiments.arena.run_arena_study` makes
    them) for the runs ``indices`` of ``result``, with ``passes_per_h`` and ``long``."""
    from driftlab.arena.metrics import metrics_of
    from driftlab.tables import Table

    table = Table(SWEEP_ARENA_COLUMNS)
    reference = result.trajectory.reference_distance_px
    for i in indices:
        run, p = result.runs[i], result.passes[i]
        keep = ~p["impossible"]
        m = metrics_of(p["d_px"][keep], p["duration_s"][keep], run.r, reference)
        table.add(**dict(zip(SWEEP_ARENA_COLUMNS[:7], run.key())), samples=m.samples, removed=int((~keep).sum()),
                  mu_d=m.mu_d_px, sigma_d=m.sigma_d_px, mae=m.mae_px, mu_t=m.mu_t_s,
                  passes_per_h=m.samples / (float(result.duration_s[i]) / 3600),
                  long=int((p["d_px"][keep] > LONG_PASS_FACTOR * reference).sum()))
    return table


def arena_batch(grid: str, seeds: Sequence[int], max_minutes: float,
                fleet: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """The arena study for ``seeds``, all grids simulated in one vectorised batch:
    ``{task key: {"seed", "tables": {"motion_analysis", "arena"}}}``.  ``fleet``: a
    :class:`~driftlab.robot.fleet.Fleet` as its ``to_dict()`` (default: the shipped fleet).

    ``arena``'s rows are ``arena.csv``'s with two more columns: ``passes_per_h`` (kept passes
    per hour of the run) and ``long`` (kept passes longer than twice |m2 − m1|: circling).
    """
    from driftlab.experiments.arena import grid_runs, run_motion_analysis
    from driftlab.experiments.arena_sim import simulate_arena
    from driftlab.robot.fleet import Fleet

    robots = None if fleet is None else Fleet.from_dict(fleet)
    runs = grid_runs(grid)
    result = simulate_arena(runs * len(seeds), max_minutes=max_minutes,
                            run_seeds=[s for s in seeds for _ in runs], fleet=robots, heat_map=False)
    out = {}
    for k, seed in enumerate(seeds):
        arena = sweep_arena_table(result, range(k * len(runs), (k + 1) * len(runs)))
        motion, _ = run_motion_analysis(seed, robots)
        out[task_key("arena", seed)] = {"seed": seed, "tables": {"motion_analysis": table_dict(motion),
                                                                  "arena": table_dict(arena)}}
    return out


def simulation_batch(experiment: str, seeds: Sequence[int], reps: int) -> dict[str, dict[str, Any]]:
    """One experiment of the simulation study for ``seeds``: ``{task key: {"seed", "tables": {experiment}}}``."""
    from driftlab.experiments import simulation

    run = getattr(simulation, f"run_{experiment}")
    return {task_key("simulation", seed, experiment): {"seed": seed,
                                                        "tables": {experiment: table_dict(run(reps, seed)[0])}}
            for seed in seeds}


@dataclass(frozen=True)
class Batch:
    """One call of :func:`run_batch`: ``function`` (``"arena"`` or ``"simulation"``) with ``args``,
    producing the tasks ``keys``."""

    function: str
    args: tuple
    keys: tuple[str, ...]


def run_batch(batch: Batch) -> dict[str, dict[str, Any]]:
    """Run one batch (a top-level function, so process pools and Dask workers can call it)."""
    function = {"arena": arena_batch, "simulation": simulation_batch}[batch.function]
    return function(*batch.args)


def _chunks(seeds: Sequence[int], workers: int, most: int) -> list[list[int]]:
    """``seeds`` in chunks of at most ``most`` and of nearly equal size, as many as a multiple of
    ``workers`` where there are seeds enough, so that no worker idles in the last round."""
    workers = max(int(workers), 1)
    count = math.ceil(len(seeds) / most)
    count = min(len(seeds), math.ceil(count / workers) * workers)
    size, extra = divmod(len(seeds), count) if count else (0, 0)
    out, start = [], 0
    for k in range(count):
        stop = start + size + (k < extra)
        out.append(list(seeds[start:stop]))
        start = stop
    return out


def arena_batches(grid: str, seeds: Sequence[int], max_minutes: float, workers: int = 1,
                  seeds_per_batch: int | None = None, fleet: dict[str, Any] | None = None) -> list[Batch]:
    """The batches of an arena sweep over ``seeds`` (the tasks not yet done)."""
    most = seeds_per_batch or ARENA_SEEDS_PER_BATCH
    return [Batch("arena", (grid, tuple(chunk), float(max_minutes), fleet), tuple(task_key("arena", s) for s in chunk))
            for chunk in _chunks(seeds, workers, most)]


def simulation_batches(tasks: Sequence[tuple[str, int]], reps: int, workers: int = 1,
                       seeds_per_batch: int | None = None) -> list[Batch]:
    """The batches of a simulation sweep over ``tasks`` ((experiment, seed), the ones not yet done)."""
    most = seeds_per_batch or SIMULATION_SEEDS_PER_BATCH
    batches = []
    share = max(1, workers // len(SIMULATION_EXPERIMENTS))
    for experiment in SIMULATION_EXPERIMENTS:
        seeds = [s for e, s in tasks if e == experiment]
        for chunk in _chunks(seeds, share, most) if seeds else []:
            batches.append(Batch("simulation", (experiment, tuple(chunk), int(reps)),
                                 tuple(task_key("simulation", s, experiment) for s in chunk)))
    return batches


# -------------------------------------------------------------------------------- executors
class Executor:
    """Runs batches and yields ``(batch, {task key: result})`` as each finishes (any order).

    Use as a context manager; leaving it (also by an exception or an interrupt) stops every
    worker it started and cancels what has not run.
    """

    #: How many batches it runs at once (to size the batches).
    workers = 1

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the workers."""

    def run(self, batches: Sequence[Batch]) -> Iterator[tuple[Batch, dict[str, dict[str, Any]]]]:
        raise NotImplementedError


class InProcess(Executor):
    """One batch after the other in this process."""

    def run(self, batches: Sequence[Batch]) -> Iterator[tuple[Batch, dict[str, dict[str, Any]]]]:
        for batch in batches:
            yield batch, run_batch(batch)


def _worker_init() -> None:
    """Workers leave Ctrl-C and SIGTERM to the parent, which stops them itself."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalProcesses(Executor):
    """``jobs`` local worker processes (``concurrent.futures.ProcessPoolExecutor``, spawned: a
    fresh interpreter per worker, so no thread of the parent — the progress bar — is forked)."""

    def __init__(self, jobs: int) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if int(jobs) < 1:
            raise DriftlabError(f"--jobs must be at least 1, got {jobs}")
        self.workers = int(jobs)
        self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_worker_init)

    def run(self, batches: Sequence[Batch]) -> Iterator[tuple[Batch, dict[str, dict[str, Any]]]]:
        from concurrent.futures import as_completed

        futures = {self._pool.submit(run_batch, batch): batch for batch in batches}
        for future in as_completed(futures):
            yield futures[future], future.result()

    def close(self) -> None:
        processes = list(getattr(self._pool, "_processes", {}).values())  # stop running batches too
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)


class DaskCluster(Executor):
    """A Dask cluster: the scheduler at ``scheduler`` (``tcp://HOST:8786``), or ``local``
    workers of a ``distributed.LocalCluster`` started here (one thread each).  Results come
    back to this process, which writes them: the workers need driftlab, not the output folder."""

    def __init__(self, scheduler: str | None = None, local: int | None = None,
                 timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        if local is None:
            check_scheduler(str(scheduler), timeout_s)
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise DriftlabError("Dask is not installed: pip install 'driftlab[dask]' (dask and distributed)"
                                ) from None
        self._cluster = None
        if local is not None:
            if int(local) < 1:
                raise DriftlabError(f"--dask-local must be at least 1 worker, got {local}")
            self._cluster = LocalCluster(n_workers=int(local), threads_per_worker=1, processes=True,
                                         dashboard_address=None)
            self._client = Client(self._cluster)
        else:
            try:
                self._client = Client(scheduler, timeout=f"{timeout_s}s")
            except Exception as exc:  # noqa: BLE001 - whatever answers there, it is not a Dask scheduler
                why = " ".join(str(exc).split())[:120] or type(exc).__name__
                raise DriftlabError(f"cannot connect to a Dask scheduler at {scheduler}: {why}") from None
        self.workers = max(1, sum(self._client.nthreads().values()))
        self._futures: list[Any] = []

    def run(self, batches: Sequence[Batch]) -> Iterator[tuple[Batch, dict[str, dict[str, Any]]]]:
        from distributed import as_completed

        self._futures = [self._client.submit(run_batch, batch, pure=False) for batch in batches]
        owner = {f.key: b for f, b in zip(self._futures, batches)}
        for future in as_completed(self._futures):
            yield owner[future.key], future.result()

    def close(self) -> None:
        try:
            if self._futures:
                self._client.cancel(self._futures)
            self._client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()


def check_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """A one-line DriftlabError unless a TCP connection to the scheduler ``tcp://HOST:PORT`` opens
    within ``timeout_s`` (before Dask itself is imported: a wrong address fails in seconds)."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if parts.scheme not in ("tcp", "tls") or not host or port is None:
        raise DriftlabError(f"--scheduler {address!r}: expected tcp://HOST:PORT, e.g. tcp://10.0.0.5:8786")
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or type(exc).__name__)
        raise DriftlabError(f"cannot reach the Dask scheduler at {address}: {why}") from None


def make_executor(jobs: int | None = None, scheduler: str | None = None,
                  dask_local: int | None = None) -> Executor:
    """In-process (nothing given or ``jobs == 1``), ``jobs`` local processes, or a Dask cluster
    (``scheduler`` address, or ``dask_local`` workers of a LocalCluster): at most one of the three."""
    given = [name for name, value in (("--jobs", jobs), ("--scheduler", scheduler), ("--dask-local", dask_local))
             if value is not None]
    if len(given) > 1:
        raise DriftlabError(f"{' and '.join(given)} exclude each other: choose one executor")
    if scheduler is not None or dask_local is not None:
        return DaskCluster(scheduler, dask_local)
    if jobs is not None and int(jobs) < 1:
        raise DriftlabError(f"--jobs must be at least 1, got {jobs}")
    if jobs is None or int(jobs) == 1:
        return InProcess()
    return LocalProcesses(int(jobs))

