"""The learner benchmark's report (``report.md``) and figures (``driftlab bench learners``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from driftlab.experiments.learner_bench import (
    LOOPS,
    METRICS,
    N_STEPS,
    NOT_BENCHED,
    RECOVERY_FRACTION,
    RECOVERY_HOLD,
    SCENARIOS,
    TARGET_REDUCTION,
    THESIS_LEARNERS,
    LearnerBench,
    paired_difference,
)
from driftlab.learners import LEARNERS
from driftlab.reports.plotting import pyplot, save

METRIC_NAMES = {"rmse": "RMSE (cm)", "steady": "steady-state RMSE (cm)", "recovery": "samples to recover"}


def _row(bench: LearnerBench, scenario: str, loop: str, learner: str, metric: str) -> tuple[float, float, float] | None:
    t = bench.leaderboard
    c = list(t.columns)
    for r in t.rows:
        if (r[c.index("scenario")], r[c.index("loop")], r[c.index("learner")], r[c.index("metric")]) == (
                scenario, loop, learner, metric):
            return r[c.index("mean")], r[c.index("ci_low")], r[c.index("ci_high")]
    return None


def _cell(value: tuple[float, float, float] | None, digits: int = 2) -> str:
    if value is None:
        return "–"
    mean, low, high = value
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def _label(name: str) -> str:
    return name.upper() if name in THESIS_LEARNERS else name


def render_learner_report(bench: LearnerBench, figures: dict[str, str] | None) -> str:
    """``report.md``: the verdict per scenario, then a ranking per scenario and loop with 95 % CIs."""
    fig = (lambda key, alt: f"\n![{alt}](figures/{figures[key]})\n" if key in figures else "") if figures \
        else (lambda *_: "")
    command = f"driftlab bench learners --seeds {bench.seeds_option} --seed {bench.seed}"
    if bench.learners != [n for n in LEARNERS if n not in NOT_BENCHED]:
        command += " --learners " + ",".join(bench.learners)
    if bench.scenarios != list(SCENARIOS):
        command += " --scenarios " + ",".join(bench.scenarios)
    out = [
        "# driftlab: the learner benchmark",
        "",
        f"{bench.seeds} seeds per scenario, seed {bench.seed}; `{command}` reproduces it (same seed, same "
        "`leaderboard.csv`). Every learner is run with its default parameters on the same disturbances; "
        "each scenario has 200 steps of 50 cm (thesis §5.1). The error at a step is ‖μ_c + m‖, the "
        "correction against the ideal −m; a transform learner (heading) is judged by the offset its gain "
        "amounts to for that step's command. **Open loop**: the correction after the step's update (the "
        "thesis's Algorithm 1); **closed loop** (raw feed): the correction in the command, learnt before "
        "the step — a prediction, which no learner can make across an unannounced change.",
        "",
        f"Metrics: **RMSE** over the run; **steady**: RMSE over the last quarter of each segment between "
        f"changes; **recovery**: samples after a change until the correction's bias (its error averaged "
        f"over seeds) is within {RECOVERY_FRACTION:.0%} of the change's size for {RECOVERY_HOLD} samples "
        "(capped at the segment's length). Brackets: 95 % bootstrap intervals over seeds (percentile, "
        "1,000 resamples of the seeds, the same resamples for every learner).",
        "",
        "## Verdict: the best new learner against the best thesis learner (RMSE)",
        "",
        f"The target: an RMSE at least {TARGET_REDUCTION:.0%} below the best of Default, ATC, AIA and IAM, "
        "with intervals that do not overlap. *Reduction* is 1 − RMSE(new)/RMSE(thesis), with its paired "
        "bootstrap interval.",
        "",
        "| scenario | loop | best new | RMSE | best thesis | RMSE | reduction | target met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    v = bench.verdicts
    c = list(v.columns)
    for r in v.rows:
        get = dict(zip(c, r))
        met = "yes" if get["target_met"] else ("no (intervals overlap)" if not get["separated"] else "no")
        out.append(f"| {get['scenario']} | {get['loop']} | {get['best_new']} | {get['rmse_new']:.2f} | "
                   f"{_label(get['best_thesis'])} | {get['rmse_thesis']:.2f} | {get['reduction']:+.0%} "
                   f"[{get['reduction_low']:+.0%}, {get['reduction_high']:+.0%}] | {met} |")
    if v.rows:
        met = sum(1 for r in v.rows if dict(zip(c, r))["target_met"])
        missed = [f"{dict(zip(c, r))['scenario']} ({dict(zip(c, r))['loop']})" for r in v.rows
                  if not dict(zip(c, r))["target_met"]]
        out += ["", f"Target met in {met} of {len(v.rows)} scenario/loop pairs."
                + (f" Not met: {', '.join(missed)}." if missed else "")]
        out += ["", _where_thesis_wins(bench)]
    out += ["", "## Scenarios", ""]
    for name in bench.scenarios:
        out.append(f"- **{name}**: {SCENARIOS[name].description}.")
    out += [fig("traces", "error traces around the changes"), fig("pareto", "accuracy against recovery")]
    for name in bench.scenarios:
        out += ["", f"## {name}", "", SCENARIOS[name].description + ".", ""]
        for loop in LOOPS:
            out += [f"**{loop} loop**, ranked by RMSE:", "",
                    "| rank | learner | " + " | ".join(METRIC_NAMES[m] for m in METRICS) + " |",
                    "|---|---|" + "---|" * len(METRICS)]
            ranked = sorted(bench.learners, key=lambda n: bench.values[(name, loop, n, "rmse")].mean())
            for k, learner in enumerate(ranked, 1):
                cells = [_cell(_row(bench, name, loop, learner, m), 1 if m == "recovery" else 2) for m in METRICS]
                out.append(f"| {k} | {_label(learner)} | " + " | ".join(cells) + " |")
            out.append("")
    if bench.arena is not None:
        out += _arena_section(bench) + [fig("arena", "arena metrics per learner")]
    return "\n".join(out).rstrip() + "\n"


ARENA_TITLES = {
    "arena-grid": ("The arena grid (thesis §6.2, Table 6.2)",
                   "Every learner on the {pairs} robot/setting pairs of the `thesis` grid, raw feed, every run until "
                   "its battery is empty."),
    "arena-floors": ("A floor that changes: carpet → PVC → carpet",
                     "The {pairs} arena robots on carpet (no periodic calibration, u = r = 50), on PVC from minute 15, "
                     "on carpet again from minute 30, each with every learner and with `memory` (the Huber filter "
                     "kept per floor: back on carpet it has carpet's model again)."),
}


def _arena_section(bench: LearnerBench) -> list[str]:
    arena = bench.arena
    assert arena is not None
    rows = {(r[0], r[2], r[3]): (r[4], r[5], r[6]) for r in bench.leaderboard.rows if r[0].startswith("arena")}
    out = []
    for scenario, names in arena.learners.items():
        title, text = ARENA_TITLES[scenario]
        out += ["", f"## {title}", "", text.format(pairs=arena.n_pairs[scenario]) + f" {arena.seeds} seed(s) "
                f"(seed {arena.seed} on). A learner *improves on Default* in a pair when it wins there by the "
                "thesis's rule — the lower MAE, ties broken by the lower σ_d; a run with fewer than 10 passes cannot "
                "win — seed by seed; every learner's runs of a seed draw the same random numbers (the same camera "
                "noise, slips and drifts). Metrics are averaged over the pairs; brackets: 95 % bootstrap intervals "
                "over seeds. The numbers describe the shipped virtual fleet (docs/model.md), not real robots.",
                "", "| learner | pairs improved on Default | μ_d (px) | σ_d (px) | MAE (px) | passes/h |",
                "|---|---|---|---|---|---|"]
        for name in names:
            improved = _cell(rows.get((scenario, name, "improved_pairs")), 1) if name != "default" else "–"
            cells = [_cell(rows.get((scenario, name, m)), 1) for m in ("mu_d", "sigma_d", "mae", "passes_per_hour")]
            out.append(f"| {_label(name)} | {improved} | " + " | ".join(cells) + " |")
        thesis = [n for n in names if n in THESIS_LEARNERS and n != "default"]
        new = [n for n in names if n not in THESIS_LEARNERS]
        if thesis and new:
            best_t = max(thesis, key=lambda n: arena.improved[(scenario, n)].mean())
            best_n = max(new, key=lambda n: arena.improved[(scenario, n)].mean())
            t, n = rows[(scenario, best_t, "improved_pairs")], rows[(scenario, best_n, "improved_pairs")]
            diff, low, high = paired_difference(arena, scenario, best_n, best_t)
            verdict = "more" if low > 0 else ("fewer" if high < 0 else "a tie: neither more nor fewer")
            out += ["", f"The best new learner, **{best_n}**, improves on Default in {n[0]:.1f} of "
                    f"{arena.n_pairs[scenario]} pairs [{n[1]:.1f}, {n[2]:.1f}]; the best thesis learner, "
                    f"{_label(best_t)}, in {t[0]:.1f} [{t[1]:.1f}, {t[2]:.1f}]. Paired by seed (the runs of a seed "
                    f"share their random numbers), the difference is {diff:+.2f} pairs [{low:+.2f}, {high:+.2f}]: "
                    f"{verdict} pairs than the best thesis learner, at 95 %."
                    + (" (The thesis, on real robots: 16 of 24 pairs improved by its learners together.)"
                       if scenario == "arena-grid" else "")]
    return out


def _where_thesis_wins(bench: LearnerBench) -> str:
    """A sentence naming the scenarios where a thesis learner is within the interval of the best."""
    notes = []
    for name in bench.scenarios:
        for loop in LOOPS:
            ranked = sorted(bench.learners, key=lambda n: bench.values[(name, loop, n, "rmse")].mean())
            best = ranked[0]
            if best in THESIS_LEARNERS:
                notes.append(f"{name} ({loop}): {_label(best)} is the best of all")
    if not notes:
        return "No thesis learner is the best on any scenario."
    return "Where a thesis learner is still the best: " + "; ".join(notes) + "."


# ---------------------------------------------------------------------------------- figures
def write_learner_figures(bench: LearnerBench, folder: Path) -> dict[str, str]:
    """The error traces, the Pareto plot; {key: file name}."""
    plt = pyplot()
    out = {}
    changing = [s for s in bench.scenarios if SCENARIOS[s].changes]
    if changing:
        out["traces"] = _traces(plt, bench, changing, folder)
        out["pareto"] = _pareto(plt, bench, changing, folder)
    if bench.arena is not None:
        out["arena"] = _arena(plt, bench, folder)
    return out


def _arena(plt, bench: LearnerBench, folder: Path) -> str:
    arena = bench.arena
    assert arena is not None
    panels = [("improved_pairs", "pairs improved on Default"), ("sigma_d", "σ_d (px)"), ("mae", "MAE (px)"),
              ("passes_per_hour", "passes per hour")]
    rows = {(r[0], r[2], r[3]): (r[4], r[5], r[6]) for r in bench.leaderboard.rows if r[0].startswith("arena")}
    scenarios = list(arena.learners)
    fig, axes = plt.subplots(len(scenarios), len(panels), figsize=(4.0 * len(panels), 3.6 * len(scenarios)),
                             squeeze=False)
    for row, scenario in zip(axes, scenarios):
        for ax, (metric, title) in zip(row, panels):
            names = [n for n in arena.learners[scenario] if (scenario, n, metric) in rows]
            mean = np.array([rows[(scenario, n, metric)][0] for n in names])
            low = mean - np.array([rows[(scenario, n, metric)][1] for n in names])
            high = np.array([rows[(scenario, n, metric)][2] for n in names]) - mean
            ax.bar(range(len(names)), mean, yerr=[low, high], capsize=3,
                   color=[_colour(n, bench.learners) if n in bench.learners else "0.3" for n in names])
            ax.set_xticks(range(len(names)), [_label(n) for n in names], rotation=45, ha="right")
            ax.set(title=f"{scenario}: {title}")
    fig.suptitle(f"the arena, {arena.seeds} seed(s); bars: 95 % intervals over seeds")
    return save(fig, folder / "arena.png")


def _colour(name: str, names: list[str]) -> str:
    return f"C{names.index(name) % 10}"


def _traces(plt, bench: LearnerBench, scenarios: list[str], folder: Path) -> str:
    fig, axes = plt.subplots(len(scenarios), 1, figsize=(9, 3.0 * len(scenarios)), squeeze=False)
    for ax, name in zip(axes[:, 0], scenarios):
        steps = np.arange(N_STEPS)
        first = SCENARIOS[name].changes[0]
        window = slice(max(0, first - 10), min(N_STEPS, first + 60)) if len(SCENARIOS[name].changes) > 6 \
            else slice(0, N_STEPS)
        for learner in bench.learners:
            style = "--" if learner in THESIS_LEARNERS else "-"
            ax.plot(steps[window], bench.traces[(name, learner)][window], style, lw=1.2,
                    color=_colour(learner, bench.learners), label=_label(learner))
        for change in SCENARIOS[name].changes:
            if window.start <= change < window.stop:
                ax.axvline(change, color="0.5", lw=0.8, ls=":")
        ax.set(title=f"{name}: mean error over seeds (open loop); dotted: changes", xlabel="step",
               ylabel="‖μ_c + m‖ (cm)", yscale="log")
        ax.legend(ncol=5, fontsize=7)
    return save(fig, folder / "error_traces.png")


def _pareto(plt, bench: LearnerBench, scenarios: list[str], folder: Path) -> str:
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.8 * len(scenarios), 4.0), squeeze=False)
    for ax, name in zip(axes[0], scenarios):
        for learner in bench.learners:
            x = bench.values[(name, "open", learner, "steady")].mean()
            y = bench.values[(name, "open", learner, "recovery")][0]
            marker = "s" if learner in THESIS_LEARNERS else "o"
            ax.scatter([x], [y], marker=marker, color=_colour(learner, bench.learners), s=40)
            ax.annotate(_label(learner), (x, y), fontsize=7, xytext=(4, 3), textcoords="offset points")
        ax.set(title=f"{name}: accuracy against recovery speed", xlabel="steady-state RMSE (cm)",
               ylabel="samples to recover (bias within 10 %)", xscale="log")
    return save(fig, folder / "pareto.png")
