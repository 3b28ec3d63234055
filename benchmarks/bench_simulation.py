"""Benchmark: the whole simulation study (thesis §5.2 + closed loop), vectorised vs a plain loop.

Times :func:`driftlab.experiments.simulation.run_simulation_study` (the computation behind
``driftlab reproduce simulation``; figures and files excluded) and the same computation
written as a plain per-repetition Python loop (each repetition draws its disturbances and
steps through Algorithm 1 with Python floats), in one run.  It checks that the loop gives
exactly the study's corrections when fed the study's disturbances, and statistically the
same ones with its own draws.  Target on a 2-core machine: the study under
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


def loop_study(reps: int, seed: int, per_step: bool = False) -> dict[str, np.ndarray]:
    """Every experiment of the study, one repetition at a time, each drawing its own noise.

    ``per_step``: draw ε inside the step loop, as Algorithm 1 is written (the *literal*
    loop); otherwise each repetition draws its ``(n_steps, 2)`` disturbances at once (the
    *tuned* loop).  Returns the final corrections per experiment, shaped like the study's.
    """
    def draws(model, n_steps: int, rng: np.random.Generator) -> np.ndarray:
        if per_step:
            return np.array([model.sample_steps(rng, 1)[0] for _ in range(n_steps)])
        return model.sample_steps(rng, n_steps)  # one repetition's disturbances, (n_steps, 2)

    def grid(models, n_steps, experiment, name, params, closed=False, raw=True):
        finals = []
        for k, model in enumerate(models):
            rng = S.generator(seed, experiment, k, 1)
            finals.append([loop_run(name, params, draws(model, n_steps, rng), closed, raw) for _ in range(reps)])
        return np.array(finals)

    out = {}
    models = [Gaussian(mu, sigma) for mu, sigma in S.DISTRIBUTIONS]
    for size in S.TRAINING_SIZES:
        out[f"training/{size}"] = grid(models, size, S._EXP_TRAINING, "atc", {"training_size": size})
    for name in S.LEARNERS:
        out[f"distortion/{name}"] = grid(models, S.LEARNING_ITERATIONS, S._EXP_DISTORTION, name, {})
    files = [get_preset(f).model() for f in S.FILES]
    for name in S.LEARNERS:
        out[f"real/{name}"] = grid(files, S.LEARNING_ITERATIONS, S._EXP_REAL, name, {})
    schedule = S.environment_schedule()
    n_env = S.SEGMENT_STEPS * len(schedule.models)
    for label, name, params in S.ENVIRONMENT_LEARNERS:
        rng = S.generator(seed, S._EXP_ENVIRONMENT, 1)
        out[f"environment/{label}"] = np.array([loop_run(name, params, draws(schedule, n_env, rng))
                                                for _ in range(reps)])
    drifts = list(S.closed_loop_drifts())
    for label, name, params in S.CLOSED_LOOP_LEARNERS:
        for feed in ("raw", "residual"):
            out[f"closed/{label}/{feed}"] = grid(drifts, S.CLOSED_LOOP_STEPS, S._EXP_CLOSED, name, params,
                                                 True, feed == "raw")
    return out


def check_same_computation(study: S.SimulationStudy, loop: dict[str, np.ndarray], reps: int, seed: int) -> None:
    """The loop computes what the vectorised study computes.

    Exactly, when fed the study's own disturbances; and statistically, with its own draws:
    the mean final corrections agree within 5 standard errors of their difference.
    """
    models = [Gaussian(mu, sigma) for mu, sigma in S.DISTRIBUTIONS]
    eps = S._disturbances(models, S.LEARNING_ITERATIONS, reps, seed, S._EXP_DISTORTION)
    for name in S.LEARNERS:
        exact = np.array([[loop_run(name, {}, eps[:, k, r]) for r in range(reps)] for k in range(len(models))])
        np.testing.assert_allclose(exact, study.distortion_runs[name].final_correction_cm, atol=1e-9)
    pairs = [(loop[f"training/{s}"], study.training_finals[s]) for s in S.TRAINING_SIZES]
    pairs += [(loop[f"distortion/{n}"], study.distortion_runs[n].final_correction_cm) for n in S.LEARNERS]
    pairs += [(loop[f"real/{n}"], study.real_finals[n]) for n in S.LEARNERS]
    pairs += [(loop[f"closed/{label}/{feed}"], study.closed_loop_runs[(label, feed)].final_correction_cm)
              for label, _, _ in S.CLOSED_LOOP_LEARNERS for feed in ("raw", "residual")]
    for a, b in pairs:
        se = np.sqrt(a.var(axis=-2, ddof=1) / reps + b.var(axis=-2, ddof=1) / reps) + 1e-12
        z = np.abs(a.mean(axis=-2) - b.mean(axis=-2)) / se
        # the alternating periodic ATC is bimodal: compare it through its means only
        assert (z < 5).all(), f"loop and vectorised study disagree: z = {z.max():.1f}"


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
    t_literal, literal = best_of(lambda: loop_study(args.reps, args.seed, per_step=True), 1)

    check_same_computation(study, loop, args.reps, args.seed)
    check_same_computation(study, literal, args.reps, args.seed)

    print(f"simulation study, {args.reps} repetitions (figures excluded), best of {args.repeat}:")
    print(f"  vectorised (driftlab)                      {t_vec * 1e3:9.1f} ms   target < 1000 ms")
    print(f"  literal loop (Algorithm 1, eps each step)  {t_literal * 1e3:9.1f} ms   {t_literal / t_vec:6.1f} x slower")
    print(f"  tuned loop (eps per repetition, floats)    {t_loop * 1e3:9.1f} ms   {t_loop / t_vec:6.1f} x slower")
    print("  target: >= 30 x faster than the plain per-repetition loop")

if __name__ == "__main__":
    main()
