"""Benchmark: the 100-seed thesis grid as a seed sweep with ``--jobs 2``.

Measures, in one run: the single-process time of one seed's thesis grid (each of
``--baseline-seeds`` seeds simulated alone, in this process: what ``driftlab reproduce arena
--seed S`` costs in computation), then the wall time of the whole sweep
(``driftlab reproduce arena --seeds 0:N --jobs J``: J worker processes, several seeds per
vectorised batch, aggregation and report included), and prints both and the ratio of the
single-process estimate for N seeds (N × the per-seed time) to the sweep's wall time.
Target on a 2-core machine: the 100-seed grid under 10 minutes.

``--estimate-seeds K`` runs the same sweep over K seeds only — batched as the N-seed sweep would
be (``--batch-seeds`` of the N-seed sweep, so each worker's batches are as large) — and prints an
**estimate** for N seeds: its wall time per seed × N (the N-seed sweep has more rounds of the same
batches; worker start-up and aggregation, paid once, are spread over the K seeds, so the estimate
errs high).  ``--granularity 1,4,8,16`` instead times one batch of each size in this process (at
``--granularity-minutes`` simulated minutes) and prints the time per seed: how much larger batches
save (CPU time, which a shared machine disturbs less than wall time; the results do not depend on the
batching, tests check that).  Which kernel ran is printed
(``driftlab.kernel.kernel_name()``; ``DRIFTLAB_KERNEL=numpy`` for the reference).

    python benchmarks/bench_sweep.py [--seeds 100] [--jobs 2] [--baseline-seeds 2] [--max-minutes 90]
        [--estimate-seeds K] [--batch-seeds B] [--no-baseline] [--granularity 1,4,8,16]
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

from driftlab.experiments.sweep import LocalProcesses, arena_batch, arena_batches
from driftlab.kernel import kernel_name
from driftlab.reproduce import reproduce_arena_seeds

#: Seeds outside any sweep's, for the timings in this process.
OFF_SEEDS = 10_000


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def children_cpu_s() -> float:
    """CPU time (user + system) of this process's finished child processes (the workers), s."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def granularity(sizes: list[int], minutes: float) -> None:
    """One batch of each size in this process: time per seed, against a batch of the first size."""
    arena_batch("thesis", [OFF_SEEDS], 0.1)  # compile / load the kernels, import everything
    print(f"batch size (seeds of the thesis grid in one vectorised batch), {minutes:g} simulated minutes, "
          "in this process:", flush=True)
    first = None
    for size in sizes:
        t0, c0 = time.perf_counter(), time.process_time()
        arena_batch("thesis", range(OFF_SEEDS, OFF_SEEDS + size), minutes)
        wall, cpu = (time.perf_counter() - t0) / size, (time.process_time() - c0) / size
        first = first or cpu
        print(f"  {size:4d} seeds ({168 * size:6,d} runs): {cpu:7.2f} s CPU per seed ({wall:7.2f} s wall)   "
              f"{cpu / first:5.2f} x the {sizes[0]}-seed batch's CPU", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100, help="seeds of the sweep (0 … N−1)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--baseline-seeds", type=int, default=2, help="seeds timed alone for the baseline")
    ap.add_argument("--no-baseline", action="store_true", help="skip the single-seed baseline")
    ap.add_argument("--max-minutes", type=float, default=90.0, help="simulated minutes at most per run")
    ap.add_argument("--batch-seeds", type=int, default=None,
                    help="seeds per batch (default: the sweep's own choice for --seeds and --jobs)")
    ap.add_argument("--estimate-seeds", type=int, default=None, metavar="K",
                    help="run K seeds only, batched as the --seeds sweep, and print an estimate for --seeds")
    ap.add_argument("--granularity", default=None, metavar="B,B,...",
                    help="only time one batch of each of these sizes in this process (time per seed)")
    ap.add_argument("--granularity-minutes", type=float, default=5.0, help="simulated minutes of --granularity")
    args = ap.parse_args()
    print(f"load average at start: {load()} on {os.cpu_count()} CPUs; kernel: {kernel_name()}", flush=True)
    if args.granularity:
        granularity([int(b) for b in args.granularity.split(",")], args.granularity_minutes)
        print(f"load average at end: {load()}", flush=True)
        return

    # The batches the full sweep would run: their size is kept when only K seeds are run.
    full = arena_batches("thesis", range(args.seeds), args.max_minutes, args.jobs, args.batch_seeds)
    batch_seeds = args.batch_seeds or max(len(b.keys) for b in full)
    seeds = args.seeds if args.estimate_seeds is None else min(args.estimate_seeds, args.seeds)
    print(f"{args.seeds}-seed sweep: {len(full)} batches of up to {batch_seeds} seeds on {args.jobs} workers"
          + (f"; running {seeds} of its seeds in batches of up to {batch_seeds}" if seeds < args.seeds else ""),
          flush=True)

    per_seed = None
    if not args.no_baseline:
        # Baseline: one seed's grid alone in this process, as `reproduce arena --seed S` computes it.
        arena_batch("thesis", [OFF_SEEDS], 0.1)  # compile / load the kernels outside the timing
        t0 = time.perf_counter()
        for seed in range(OFF_SEEDS, OFF_SEEDS + args.baseline_seeds):
            arena_batch("thesis", [seed], args.max_minutes)
        per_seed = (time.perf_counter() - t0) / args.baseline_seeds
        print(f"single process, one seed's thesis grid alone: {per_seed:.1f} s per seed "
              f"(mean of {args.baseline_seeds})", flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        done = [0]

        def progress(finished: int, total: int) -> None:
            if finished != done[0]:
                done[0] = finished
                print(f"  {finished}/{total} seeds after {time.perf_counter() - t0:.0f} s", flush=True)

        t0, c0 = time.perf_counter(), children_cpu_s()
        with LocalProcesses(args.jobs) as executor:
            reproduce_arena_seeds(Path(tmp) / "sweep", range(seeds), max_minutes=args.max_minutes,
                                  executor=executor, on_progress=progress, seeds_per_batch=batch_seeds)
        wall = time.perf_counter() - t0
    cpu = children_cpu_s() - c0
    print(f"CPU time of the {args.jobs} workers: {cpu:.0f} s, {cpu / seeds:.1f} s per seed; on {args.jobs} cores "
          f"of their own that is {cpu / args.jobs:.0f} s of wall time at least (a loaded machine takes longer)",
          flush=True)
    if seeds < args.seeds:
        guess = wall / seeds * args.seeds
        print(f"{seeds}-seed thesis grid, --jobs {args.jobs}, batches of up to {batch_seeds}: {wall:.0f} s, "
              f"{wall / seeds:.1f} s per seed", flush=True)
        print(f"ESTIMATE (not measured) for the {args.seeds}-seed grid: {wall / seeds:.1f} s per seed x {args.seeds} "
              f"= {guess:.0f} s = {guess / 60:.1f} min (target < 10 min)", flush=True)
        wall = guess
    else:
        print(f"{args.seeds}-seed thesis grid, --jobs {args.jobs}: {wall:.0f} s = {wall / 60:.1f} min "
              f"(target < 10 min); {wall / args.seeds:.1f} s per seed", flush=True)
    if per_seed is not None:
        estimate = per_seed * args.seeds
        print(f"single-process estimate for {args.seeds} seeds one by one: {estimate:.0f} s = "
              f"{estimate / 60:.1f} min; ratio {estimate / wall:.2f} x", flush=True)
    print(f"load average at end: {load()}", flush=True)


if __name__ == "__main__":
    main()
