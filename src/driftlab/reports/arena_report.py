"""The arena study's Markdown report: Table 4.3, Tables 6.3–6.9, Table 6.10, the ablation."""

from __future__ import annotations

import math

import numpy as np

from driftlab.experiments.arena import LEARNERS, SETTINGS, ArenaStudy, pairs
from driftlab.reports.simulation_report import pair
from driftlab.robot.straight_drive import TABLE_4_3

#: Thesis §6.5 / Table 6.10: robot/setting pairs that improved on Default.
THESIS_IMPROVED = (16, 24)


def setting_label(setting: tuple[str, bool, float, float]) -> str:
    floor, periodic, u, r = setting
    return f"{floor}, {'periodic' if periodic else 'no periodic'} calibration, u = {u:g}, r = {r:g}"


def _fmt(v: float, digits: int = 1) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def _rows(study: ArenaStudy) -> dict[tuple, dict]:
    """Each run's row of arena.csv by its keys."""
    t = study.arena
    return {tuple(row[:7]): dict(zip(t.columns, row)) for row in t.rows}


def score(row: dict) -> tuple[float, float]:
    """The order that decides a winner: lowest MAE (0.1 px), then lowest σ_d; runs with fewer
    than two passes cannot win."""
    if row["samples"] < 2 or math.isnan(row["sigma_d"]):
        return (math.inf, math.inf)
    return (round(row["mae"], 1), row["sigma_d"])


def winners(study: ArenaStudy, feed: str = "raw") -> list[tuple[str, tuple, str, dict]]:
    """(robot, setting, winning learner, {learner: row}) for every pair of the grid."""
    rows = _rows(study)
    out = []
    for robot, setting in pairs(study.grid):
        floor, periodic, u, r = setting
        by = {name: rows[(robot, floor, periodic, u, r, name, "raw" if name == "default" else feed)]
              for name in LEARNERS}
        out.append((robot, setting, min(by, key=lambda name: score(by[name])), by))
    return out


def render_arena_report(study: ArenaStudy, figures: dict[str, str] | None) -> str:
    """The whole report as Markdown; ``figures`` maps figure keys to files in ``figures/``."""
    fig = (lambda key, alt: f"\n![{alt}](figures/{figures[key]})\n" if key in figures else "") if figures \
        else (lambda *_: "")
    res = study.result
    out = [
        "# driftlab: the thesis's robot experiments in simulation (§4.1, §6.2)",
        "",
        f"Grid `{study.grid}`, seed {study.seed}: {len(res.runs)} simulated runs of the virtual fleet "
        f"({res.frames} camera frames at {1 / (res.duration_s.max() / res.frames):.0f} Hz at most). "
        f"Reproduce with `driftlab reproduce arena --out DIR --grid {study.grid} --seed {study.seed}`.",
        "",
        "Everything here is simulated: the robots are driftlab's Sphero model with the virtual "
        "fleet's parameters, the camera adds position noise, reflections (tracking jumps) and dropped "
        "frames, and the controller and learners are the ones that drive real robots.",
        "",
        "## How the columns are computed",
        "",
        "- A **pass** (sample) is one traversal from m1's target region (radius r) to m2's or back; "
        "`d` is the path length the camera saw between the last frame inside the start region and the "
        "first inside the other, `duration` its time (§6.2).",
        "- `samples` (#samples) counts the passes kept; `removed` the passes rejected as physically "
        "impossible (a tracking jump: a frame-to-frame step or a mean speed beyond a Sphero's top speed).",
        "- `mu_d`, `sigma_d` (ddof = 1), `mu_t` over the kept passes; `mae` is Eq. 6.2, "
        "(1/n) Σ |d_i − 400| − 2r, reported as 0 when negative.",
        "- `feed`: `raw` (the learner gets the reconstructed uncorrected error, driftlab's default) or "
        "`residual` (the closed-loop ablation). Default has no learner and runs once per pair.",
        "- **Winner** of a robot/setting pair: the lowest MAE (to 0.1 px), ties broken by the lowest σ_d; "
        "a pair *improved on Default* when its winner is a learner.",
        "",
        "## Motion analysis (§4.1, Table 4.3)",
        "",
        "PGW and YRB drive straight at speed 32 for 2 s (50 cm) or 3.2 s (100 cm), 30 runs per setting; "
        "the first run's end point is the reference, so the means are relative to one random run "
        "(thesis.md §2, errata 6).",
        "",
        "| robot | floor | distance | μ (x, y) | σ (x, y) | thesis μ | thesis σ |",
        "|---|---|---|---|---|---|---|",
    ]
    m = study.motion
    for row in m.rows:
        r = dict(zip(m.columns, row))
        ref = TABLE_4_3[(r["robot"], r["floor"], r["distance_cm"])]
        out.append(f"| {r['robot']} | {r['floor']} | {r['distance_cm']} | {pair(r['mu_x'], r['mu_y'])} | "
                   f"{pair(r['sigma_x'], r['sigma_y'])} | {pair(*ref.mean_cm)} | {pair(*ref.std_cm)} |")
    out += ["", "A simulated mean relative to one random first run is itself one draw of width σ·√(1 − 1/30): "
            "the σ columns are what a fit can match; the μ columns agree with the thesis only to within that.",
            fig("motion_analysis", "Straight-drive errors (Fig. 4.1b)"),
            fig("speed_law", "The speed law (Fig. 6.2)"), fig("trajectory", "The trajectory (Fig. 6.3)")]

    rows = _rows(study)
    for k, setting in enumerate(SETTINGS):
        robots = [robot for robot, s in pairs(study.grid) if s == setting]
        if not robots:
            continue
        floor, periodic, u, r = setting
        out += [f"## Table 6.{k + 3}: {setting_label(setting)}", "",
                "| robot | learner | #samples | removed | μ_d (px) | σ_d (px) | MAE (px) | μ_t (s) |",
                "|---|---|---|---|---|---|---|---|"]
        for robot in robots:
            for name in LEARNERS:
                row = rows[(robot, floor, periodic, u, r, name, "raw")]
                out.append(f"| {robot} | {name.upper()} | {row['samples']} | {row['removed']} | {_fmt(row['mu_d'])} | "
                           f"{_fmt(row['sigma_d'])} | {_fmt(row['mae'])} | {_fmt(row['mu_t'], 2)} |")
        out += [fig(f"boxplot_{k}", f"Driven length d per robot and learner, {setting_label(setting)}"),
                fig(f"heatmap_{k}", f"Positions, {setting_label(setting)}")]

    table = winners(study)
    improved = sum(w != "default" for _, _, w, _ in table)
    count = {name: sum(w == name for _, _, w, _ in table) for name in LEARNERS}
    out += ["## Table 6.10: summary", "",
            "| robot | setting | winner | Default MAE / σ_d | winner MAE / σ_d |", "|---|---|---|---|---|"]
    for robot, setting, w, by in table:
        d, best = by["default"], by[w]
        out.append(f"| {robot} | {setting_label(setting)} | {w.upper()} | {_fmt(d['mae'])} / {_fmt(d['sigma_d'])} | "
                   f"{_fmt(best['mae'])} / {_fmt(best['sigma_d'])} |")
    out += ["", f"**{improved} of {len(table)}** robot/setting pairs improved on Default "
            f"(thesis: {THESIS_IMPROVED[0]} of {THESIS_IMPROVED[1]}). Wins: "
            + ", ".join(f"{name.upper()} {count[name]}" for name in LEARNERS) + " (thesis: AIA won most often).", ""]

    out += ["## Closed-loop ablation: raw- versus residual-fed learners", "",
            "The same pairs, the learners fed the residual error the camera sees instead of the "
            "reconstructed raw error (thesis.md errata 5).", "",
            "| learner | pairs where raw has the lower σ_d | median σ_d raw / residual | median MAE raw / residual "
            "| median lateral correction raw / residual (px per u) |",
            "|---|---|---|---|---|"]
    index = {run.key(): i for i, run in enumerate(res.runs)}
    for name in LEARNERS[1:]:
        raw_rows, res_rows, raw_c, res_c = [], [], [], []
        for robot, (floor, periodic, u, r) in pairs(study.grid):
            for feed, rows_, corr in (("raw", raw_rows, raw_c), ("residual", res_rows, res_c)):
                key = (robot, floor, periodic, u, r, name, feed)
                rows_.append(rows[key])
                corr.append(abs(res.correction_px[index[key], 1]))
        better = sum(a["sigma_d"] < b["sigma_d"] for a, b in zip(raw_rows, res_rows))
        median = lambda rs, key: np.nanmedian([x[key] for x in rs])  # noqa: E731
        out.append(f"| {name.upper()} | {better} of {len(raw_rows)} | {_fmt(median(raw_rows, 'sigma_d'))} / "
                   f"{_fmt(median(res_rows, 'sigma_d'))} | {_fmt(median(raw_rows, 'mae'))} / {_fmt(median(res_rows, 'mae'))} | "
                   f"{_fmt(np.median(raw_c), 2)} / {_fmt(np.median(res_c), 2)} |")
    out += ["", "Medians over the pairs, because a run that circles a target it cannot reach makes passes "
            "thousands of px long. Fed residuals, the incremental learners settle at about half the correction "
            "(the last column); whether that shows in the passes depends on how large the robot's drift is "
            "against the other errors of the run."]

    durations = res.duration_s / 60
    out += ["", "## Calibration drift (Fig. 6.6)", "",
            "With periodic calibration each robot re-measures its heading offset γ every six samples; the "
            "figure shows γ relative to the first calibration against time, and the true offset drift.",
            fig("calibration_drift", "Calibration drift (Fig. 6.6)"),
            "## What differs from the thesis, and why", "",
            "- **Simulated robots.** The fleet's parameters are chosen to reproduce what the thesis reports "
            "(large systematic error for GPR, WBR, GGY and OBO; PGW and GWP nearly accurate; OOP's battery "
            "defective); only PGW's and YRB's straight-drive statistics are fitted (`driftlab fit-robot`).",
            "- **Table 6.2's assignment** of robots to settings is our reconstruction (24 pairs, 96 runs).",
            f"- **Run lengths**: runs last until the simulated battery is empty, "
            f"{durations.min():.0f}–{durations.max():.0f} min here (thesis: 30–60 min, OOP shorter).",
            "- **Error samples** are measured while the robot is sent straight, in the path frame of its "
            "aim (x along, y to the right), and fed raw; the thesis does not say which error its "
            "implementation fed back (thesis.md errata 5).",
            "- **Passes** are measured on the simulated camera's positions, with its noise and jumps, as the "
            "thesis measured them on its tracker's.",
            ]
    return "\n".join(out) + "\n"
