"""Benchmark: the whole simulation study (thesis §5.2 + closed loop), vectorised vs a plain loop.

Times :func:`driftlab.experiments.simulation.run_simulation_study` (the computation behind
``driftlab reproduce simulation``; figures and files excluded) and the same computation
written as a plain per-repetition Python loop over the same disturbances, in one run, and
checks both give the same final corrections.  Target on a 2-core machine: the study under
1 s and at least 30x faster than the loop.

    python benchmarks/bench_simulation.py [--reps 100] [--repeat 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from driftlab.experiments import simulation as S
from driftlab.noise import Gaussian, get_preset


def loop_run(name: str, params: dict, eps: np.ndarray, closed: bool = False, raw: bool = True) -> list[float]:
    """One repetition of the point-mass simulation, scalar Python; returns the final correction."""
    size = params.get("training_size", 30)
    alpha = {"aia": 0.5, "iam": 0.1}.get(name, 0.0)
    periodic = params.get("periodic", False)
    c = [0.0, 0.0]
    memory: list[list[float]] = []
    target = [0.0, 0.0]
    count = 0
    for ex, ey in eps.tolist():
        applied = c if closed else [0.0, 0.0]
        real = [target[0] + applied[0] + ex, target[1] + applied[1] + ey]
        e = [target[0] - real[0], target[1] - real[1]]
        if closed and raw:
            e = [e[0] + applied[0], e[1] + applied[1]]
        if name == "atc":
            if periodic or count < size:
                memory.append(e)
                memory = memory[-size:]
                if (count + 1) % size == 0:
                    c = [sum(m[0] for m in memory) / size, sum(m[1] for m in memory) / size]
        elif name != "default":
            c = [c[0] + alpha * (e[0] - c[0]), c[1] + alpha * (e[1] - c[1])]
        count += 1
        _position = real if closed else [real[0] + c[0], real[1] + c[1]]
        target = [target[0] + 50.0, target[1]]
    return c


def loop_study(reps: int, seed: int) -> dict[str, np.ndarray]:
    """Every experiment of the study, one repetition at a time; final corrections per experiment."""
    out = {}
    models = [Gaussian(mu, sigma) for mu, sigma in S.DISTRIBUTIONS]
    eps = S._disturbances(models, max(S.TRAINING_SIZES), reps, seed, S._EXP_TRAINING)
    for size in S.TRAINING_SIZES:
        out[f"training/{size}"] = np.array([[loop_run("atc", {"training_size": size}, eps[:size, k, r])
                                             for r in range(reps)] for k in range(len(models))])
    eps = S._disturbances(models, S.LEARNING_ITERATIONS, reps, seed, S._EXP_DISTORTION)
    for name in S.LEARNERS:
        out[f"distortion/{name}"] = np.array([[loop_run(name, {}, eps[:, k, r]) for r in range(reps)]
                                              for k in range(len(models))])
    files = [get_preset(f).model() for f in S.FILES]
    eps = S._disturbances(files, S.LEARNING_ITERATIONS, reps, seed, S._EXP_REAL)
    for name in S.LEARNERS:
        out[f"real/{name}"] = np.array([[loop_run(name, {}, eps[:, k, r]) for r in range(reps)]
                                        for k in range(len(files))])
    schedule = S.environment_schedule()
    eps = schedule.sample_steps(np.random.default_rng([seed, S._EXP_ENVIRONMENT]),
                                S.SEGMENT_STEPS * len(schedule.models), (reps,))
    for label, name, params in S.ENVIRONMENT_LEARNERS:
        out[f"environment/{label}"] = np.array([loop_run(name, params, eps[:, r]) for r in range(reps)])
    drifts = list(S.closed_loop_drifts())
    eps = S._disturbances(drifts, S.CLOSED_LOOP_STEPS, reps, seed, S._EXP_CLOSED)
    for label, name, params in S.CLOSED_LOOP_LEARNERS:
        for feed in ("raw", "residual"):
            out[f"closed/{label}/{feed}"] = np.array([[loop_run(name, params, eps[:, k, r], True, feed == "raw")
                                                       for r in range(reps)] for k in range(len(drifts))])
    return out


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, result = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    t_vec, study = best_of(lambda: S.run_simulation_study(args.reps, args.seed), args.repeat)
    t_loop, loop = best_of(lambda: loop_study(args.reps, args.seed), max(1, args.repeat // 2))

    # Same computation: the loop's final corrections equal the vectorised ones.
    np.testing.assert_allclose(loop["training/30"], study.training_finals[30], atol=1e-9)
    np.testing.assert_allclose(loop["distortion/aia"], study.distortion_runs["aia"].final_correction_cm, atol=1e-9)
    np.testing.assert_allclose(loop["real/iam"], study.real_finals["iam"], atol=1e-9)
    np.testing.assert_allclose(loop["environment/atc-periodic"],
                               study.environment_runs["atc-periodic"].final_correction_cm, atol=1e-9)
    np.testing.assert_allclose(loop["closed/iam/residual"].mean(axis=1),
                               study.closed_loop_runs[("iam", "residual")].final_correction_cm.mean(axis=1),
                               atol=1e-9)

    print(f"simulation study, {args.reps} repetitions (figures excluded), best of {args.repeat}:")
    print(f"  vectorised (driftlab)      {t_vec * 1e3:9.1f} ms   target < 1000 ms")
    print(f"  per-repetition Python loop {t_loop * 1e3:9.1f} ms   (baseline, same run)")
    print(f"  speed-up                   {t_loop / t_vec:9.1f} x    target >= 30 x")


if __name__ == "__main__":
    main()
