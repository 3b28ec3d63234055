"""Benchmark: the time of one ``update`` at 10,000 robots, for every registered learner, against IAM's.

Every learner updates a whole fleet in one call (arrays ``(N, 2)``); per-object libraries
(river's ``stats.EWMean``, ``drift.PageHinkley``; filterpy's ``KalmanFilter``) update one
stream per call, so the same step for 10,000 robots is 10,000 calls — that cost, for one
stream, is printed alongside for scale.  Each learner is timed on the same errors, interleaved
with IAM (the baseline) in every repetition, so a busy machine slows both alike: a time is the
fastest of ``--number`` calls, in the steady state (after 120 updates: past the new learners'
warm-ups); the printed time is its median over repetitions, and the ratio the median over
repetitions of the learner's time over the IAM time measured just before it (paired, so that
the VM's speed, which moves within minutes, is the same for both), the range of those ratios
beside it.  Target: every learner within 10x of IAM.

For scale it also prints the time of one element-wise NumPy pass (``np.multiply(a, b, out=c)``)
over the arrays each learner's step works on — one value per robot and axis, ``(2, N)``;
BOCPD's run lengths, ``(4, 2, N)`` — so that a learner's time can be read as a number of such
passes.  The learners with fused kernels (Kalman/Huber, BOCPD, the noise estimate of CUSUM:
:mod:`driftlab.kernel`) run them unless ``DRIFTLAB_KERNEL=numpy`` (the NumPy references).

    python benchmarks/bench_learner_update.py [--robots 10000] [--repeat 7] [--number 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from driftlab.kernel import kernel_name
from driftlab.learners import BOCPD, LEARNERS, make_learner

TARGET_RATIO = 10.0
#: Updates before timing: past the new learners' first 100 samples (their noise estimate's memory).
WARM_UP = 120


def time_update(name: str, errors: np.ndarray, number: int) -> float:
    """Seconds per ``update`` of the learner registered as ``name`` (fastest of ``number``)."""
    learner = make_learner(name).reset(errors.shape[1])
    for e in errors[:WARM_UP]:  # the steady state: past diffuse starts, warm-ups and the noise estimate's memory
        learner.update(e)
    best = float("inf")
    for k in range(number):
        e = errors[WARM_UP + k % (len(errors) - WARM_UP)]
        start = time.perf_counter()
        learner.update(e)
        best = min(best, time.perf_counter() - start)
    return best


def time_pass(shape: tuple[int, ...], number: int) -> float:
    """Seconds of one element-wise pass, ``np.multiply(a, b, out=c)``, over arrays of ``shape`` (fastest)."""
    a, b = np.random.default_rng(1).random((2, *shape))
    c = np.empty(shape)
    best = float("inf")
    for _ in range(number):
        start = time.perf_counter()
        np.multiply(a, b, out=c)
        best = min(best, time.perf_counter() - start)
    return best


def time_river_per_stream(number: int = 2000) -> dict[str, float]:
    """Seconds per update of one stream with the libraries the tests cross-check against."""
    out = {}
    try:
        from river import drift, stats

        for label, obj in (("river stats.EWMean", stats.EWMean(0.1)), ("river drift.PageHinkley", drift.PageHinkley())):
            start = time.perf_counter()
            for k in range(number):
                obj.update(float(k % 7))
            out[label] = (time.perf_counter() - start) / number
    except ImportError:
        pass
    try:
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=1, dim_z=1)
        kf.Q, kf.R = np.array([[0.01]]), np.array([[1.0]])
        z = np.array([[1.0]])
        start = time.perf_counter()
        for _ in range(number):
            kf.predict()
            kf.update(z)
        out["filterpy KalmanFilter"] = (time.perf_counter() - start) / number
    except ImportError:
        pass
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--number", type=int, default=20)
    args = parser.parse_args()
    errors = np.random.default_rng(0).normal([2.0, -1.0], 1.5, (WARM_UP + 40, args.robots, 2))
    names = [n for n in LEARNERS if n != "iam"]
    times: dict[str, list[float]] = {n: [] for n in ["iam", *names]}
    ratios: dict[str, list[float]] = {n: [] for n in names}
    for _ in range(args.repeat):
        for name in names:  # IAM interleaved with each learner: the pair measured alike
            baseline = time_update("iam", errors, args.number)
            times["iam"].append(baseline)
            times[name].append(time_update(name, errors, args.number))
            ratios[name].append(times[name][-1] / baseline)
    iam = float(np.median(times["iam"]))
    print(f"time per update at {args.robots:,} robots (median of {args.repeat} x fastest of {args.number} calls; "
          f"x IAM: the median of the {args.repeat} ratios to the IAM time measured next to it; kernels: "
          f"{kernel_name()})")
    width = max(len(name) for name in ["learner", *names])
    print(f"{'learner':<{width}} {'time':>10} {'x IAM':>7} {'(range)':>13}  target <= {TARGET_RATIO:g}x")
    worst, slowest = 0.0, "iam"
    for name in ["iam", *names]:
        t = float(np.median(times[name]))
        ratio = float(np.median(ratios[name])) if name in ratios else 1.0
        if ratio > worst:
            worst, slowest = ratio, name
        flag = "" if ratio <= TARGET_RATIO else "  over target"
        spread = f"({min(ratios[name]):.1f}–{max(ratios[name]):.1f}x)" if name in ratios else ""
        print(f"{name:<{width}} {t * 1e6:8.0f} µs {ratio:6.1f}x {spread:>13}{flag}")
    banks = {"(2, N): a value per robot and axis": (2, args.robots),
             f"({BOCPD().slots}, 2, N): bocpd run lengths": (BOCPD().slots, 2, args.robots)}
    print("one element-wise pass (np.multiply, out=) over:")
    for label, shape in banks.items():
        t = time_pass(shape, 5 * args.number)
        print(f"  {label:<38} {t * 1e6:8.1f} µs ({t / iam:4.1f}x IAM)")
    per_stream = time_river_per_stream()
    if per_stream:
        print(f"per-object libraries, one stream per call (x {args.robots:,} for the same fleet step):")
        for label, t in per_stream.items():
            print(f"  {label:<24} {t * 1e6:8.2f} µs/stream -> {t * args.robots * 1e3:7.1f} ms per fleet step "
                  f"({t * args.robots / iam:,.0f}x IAM)")
    verdict = "within" if worst <= TARGET_RATIO else "over"
    print(f"slowest learner: {slowest}, {worst:.1f}x IAM ({verdict} the {TARGET_RATIO:g}x target)")


if __name__ == "__main__":
    main()
