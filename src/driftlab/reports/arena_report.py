"""The arena study's Markdown report: Table 4.3, Tables 6.3–6.9, Table 6.10, the ablation."""

from __future__ import annotations

import numpy as np

from driftlab.arena.passes import straight_pass_px
from driftlab.experiments.arena import LEARNERS, SETTINGS, ArenaSetting, ArenaStudy, pairs
from driftlab.experiments.fit_sim import Cell, load_cells_csv, thesis_cells_path
from driftlab.experiments.winners import MIN_PASSES, pair_winner, valid_run
from driftlab.reports.formatting import number, pair
from driftlab.robot.straight_drive import TABLE_4_3

#: Thesis §6.5 / Table 6.10: robot/setting pairs that improved on Default.
THESIS_IMPROVED = (16, 24)
#: A pass longer than this many times |m2 − m1| is counted as circling.
LONG_PASS_FACTOR = 2.0
#: The acceptance bands of issue 10 against the thesis's Tables 6.3, 6.4 and 6.7 (medians over a
#: table's cells): μ_d within ±8 %, σ_d within ×0.6–1.6, the share of cells with MAE > 0 within
#: ±30 points; and Table 4.3's σ within ±30 %.
MU_D_TOLERANCE = 0.08
SIGMA_D_RATIO = (0.6, 1.6)
MAE_SHARE_POINTS = 30.0
SIGMA_TOLERANCE = 0.3


def thesis_cells() -> dict[tuple, Cell]:
    """The thesis's published cells (Tables 6.3, 6.4, 6.7) by run key (raw feed)."""
    return {c.run().key(): c for c in load_cells_csv(thesis_cells_path())}


def _spread(sp: dict | None, stat: str) -> str:
    if sp is None:
        return "–"
    values = sp[stat][np.isfinite(sp[stat])]
    if len(values) == 0:
        return "–"
    return f"{values.mean():.0f} ± {values.std(ddof=1):.0f}" if len(values) > 1 else f"{values[0]:.0f}"


def table_medians(cells: list[dict]) -> tuple[float, float, float]:
    """Median μ_d, median σ_d and the share (%) of cells with MAE > 0 of a table's cells."""
    with np.errstate(invalid="ignore"):
        mu = float(np.nanmedian([c["mu_d"] for c in cells])) if any(np.isfinite(c["mu_d"]) for c in cells) else np.nan
        sd = float(np.nanmedian([c["sigma_d"] for c in cells])) if any(np.isfinite(c["sigma_d"]) for c in cells) \
            else np.nan
    share = 100.0 * float(np.mean([c["mae"] > 0 for c in cells]))
    return mu, sd, share


def acceptance(sim: tuple[float, float, float], ref: tuple[float, float, float]) -> tuple[bool, bool, bool]:
    """Whether simulated (μ_d, σ_d, MAE share) medians are within the bands of the thesis's."""
    return (abs(sim[0] / ref[0] - 1) <= MU_D_TOLERANCE,
            SIGMA_D_RATIO[0] <= sim[1] / ref[1] <= SIGMA_D_RATIO[1],
            abs(sim[2] - ref[2]) <= MAE_SHARE_POINTS)


def _table_paragraph(name: str, setting: ArenaSetting, robots: list[str], rows: dict, thesis: dict,
                     spread: dict) -> str:
    keys = [setting.run(robot, learner).key() for robot in robots for learner in LEARNERS]
    sim = table_medians([rows[k] for k in keys])
    orbit = np.nanmedian([rows[k]["orbit_min"] for k in keys])
    long = sum(rows[k]["long"] for k in keys)
    text = (f"**Table {name}.** Seed 0: median μ_d {number(sim[0], 0)} px, median σ_d {number(sim[1], 0)} px, "
            f"MAE > 0 in {sim[2]:.0f} % of the {len(keys)} cells; {long} passes longer than 800 px, median "
            f"{number(orbit)} min orbiting a target per run.")
    if spread:
        per_seed = []
        n = len(next(iter(spread.values()))["mu_d"])
        for j in range(n):
            per_seed.append(table_medians([{s: spread[k][s][j] for s in ("mu_d", "sigma_d", "mae")} for k in keys]))
        per_seed = np.array(per_seed)
        text += (f" Over seeds 1–{n} the medians are μ_d {np.nanmean(per_seed[:, 0]):.0f} ± "
                 f"{np.nanstd(per_seed[:, 0], ddof=1):.0f}, σ_d {np.nanmean(per_seed[:, 1]):.0f} ± "
                 f"{np.nanstd(per_seed[:, 1], ddof=1):.0f}, MAE > 0 {np.mean(per_seed[:, 2]):.0f} ± "
                 f"{np.std(per_seed[:, 2], ddof=1):.0f} %.")
    refs = [thesis[k] for k in keys if k in thesis]
    if len(refs) == len(keys):
        ref = table_medians([{"mu_d": c.mu_d, "sigma_d": c.sigma_d, "mae": c.mae} for c in refs])
        ok = acceptance(sim, ref)
        verdict = lambda good: "within the band" if good else "outside the band"  # noqa: E731
        text += (f" The thesis: {ref[0]:.0f} / {ref[1]:.0f} px / {ref[2]:.0f} % — μ_d {verdict(ok[0])} (±8 %), "
                 f"σ_d {verdict(ok[1])} (×0.6–1.6), the MAE share {verdict(ok[2])} (±30 points)."
                 " This table was one of the fleet's fitting targets (`driftlab fit-sim`).")
        mae = lambda cells, learners: np.nanmedian([cells[k] for k in keys if k[5] in learners])  # noqa: E731
        sim_mae = {k: rows[k]["mae"] for k in keys}
        ref_mae = {k: thesis[k].mae for k in keys}
        text += (f" Median MAE of Default against the learners: {mae(sim_mae, ('default',)):.0f} against "
                 f"{mae(sim_mae, LEARNERS[1:]):.0f} px here, {mae(ref_mae, ('default',)):.0f} against "
                 f"{mae(ref_mae, LEARNERS[1:]):.0f} px in the thesis"
                 + (" (the thesis's learners did worse than Default without periodic calibration; driftlab's, fed the "
                    "raw error and sampling only on the straight, correct the drifting heading reference instead"
                    + (", and at r = 20 circle about as much as Default" if setting.radius_px <= 20 else "")
                    + ": docs/decisions.md, decision 22)." if not setting.periodic else "."))
    else:
        text += (" Our copy of the thesis does not give this table's values, so this setting is a prediction of the "
                 "fleet fitted to Tables 6.3, 6.4 and 6.7; the thesis's findings for it are qualitative: "
                 + ("with r = 20 robots often circle a target they cannot quite reach, so passes take longer and the "
                    "MAE is large." if setting.radius_px <= 20 else
                    "with r = 50 the MAE is 0 for nearly every robot"
                    + (" (Table 6.8's Default robots measure 395–435 px)." if name == "6.8" else ".")))
    return text


def _rows(study: ArenaStudy) -> dict[tuple, dict]:
    """Each run's row of arena.csv by its keys, with ``passes_per_h`` and ``long`` (passes
    longer than :data:`LONG_PASS_FACTOR` × |m2 − m1|) from the simulation."""
    t, res = study.arena, study.result
    index = {run.key(): i for i, run in enumerate(res.runs)}
    long_px = LONG_PASS_FACTOR * res.trajectory.reference_distance_px
    rows = {}
    for values in t.rows:
        row = dict(zip(t.columns, values))
        i = index[tuple(values[:7])]
        p = res.passes[i]
        row["passes_per_h"] = row["samples"] / (res.duration_s[i] / 3600)
        row["long"] = int((p["d_px"][~p["impossible"]] > long_px).sum())
        row["orbit_min"] = float(res.orbit_s[i] / 60) if res.orbit_s is not None else float("nan")
        rows[tuple(values[:7])] = row
    return rows


def winners(study: ArenaStudy, feed: str = "raw") -> list[tuple[str, ArenaSetting, str | None, dict]]:
    """(robot, setting, winning learner, {learner: row}) for every pair of the grid.

    The winner is None (the pair is undecided) when Default's run or every learner's run has
    fewer than ``MIN_PASSES`` passes: "improved on Default" needs both to be measured
    (:func:`driftlab.experiments.winners.pair_winner`)."""
    rows = _rows(study)
    out = []
    for robot, setting in pairs(study.grid):
        by = {name: rows[setting.run(robot, name, "raw" if name == "default" else feed).key()] for name in LEARNERS}
        out.append((robot, setting, pair_winner(by), by))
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
        "`d` is the path length the camera saw from the robot's entry into the start region (the first "
        "frame of its last visit there) to its first frame inside the other, `duration` its time "
        "(§6.2; docs/arena.md; docs/decisions.md, decision 7). A pass driven straight measures 400 px "
        "whatever r, as the thesis's Table 6.7 shows (404–408 px at r = 50).",
        "- `samples` (#samples) counts the passes kept; `removed` the passes rejected as physically "
        "impossible (a tracking jump: a frame-to-frame step or a mean speed beyond a Sphero's top speed).",
        "- `mu_d`, `sigma_d` (ddof = 1), `mu_t` over the kept passes; `mae` is Eq. 6.2, "
        "(1/n) Σ |d_i − 400| − 2r, reported as 0 when negative.",
        "- `feed`: `raw` (the learner gets the reconstructed uncorrected error, driftlab's default) or "
        "`residual` (the closed-loop ablation). Default has no learner and runs once per pair.",
        "- `passes/h`: kept passes per hour of the run; `> 800 px`: passes longer than twice |m2 − m1| "
        "(the robot circled a target on the way). A run with fewer than "
        f"{MIN_PASSES} passes is marked † : its robot spent the run circling a target it could not quite "
        "reach (few passes per hour, some of them thousands of px long), so its μ_d and MAE describe "
        "that, not the straight.",
        "- **Winner** of a robot/setting pair: the lowest MAE (to 0.1 px), ties broken by the lowest σ_d, "
        f"among the runs with at least {MIN_PASSES} passes; a pair *improved on Default* when its winner "
        "is a learner. A pair whose Default run, or all of whose learner runs, are marked † is undecided "
        "and left out of the count.",
        "",
        "## Motion analysis (§4.1, Table 4.3)",
        "",
        "PGW and YRB drive straight at speed 32 for 2 s (50 cm) or 3.2 s (100 cm), 30 runs per setting; "
        "the first run's end point is the reference, so the means are relative to one random run "
        "(docs/decisions.md, decision 6).",
        "",
        "| robot | floor | distance | μ (x, y) | σ (x, y) | thesis μ | thesis σ | simulated 95 % interval of μ "
        "(x; y) | expected σ (x, y) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    m = study.motion
    intervals = study.motion_intervals or {}
    inside = close = total = 0
    for row in m.rows:
        r = dict(zip(m.columns, row))
        key = (r["robot"], r["floor"], r["distance_cm"])
        ref = TABLE_4_3[key]
        extra = "– | –"
        if key in intervals:
            iv = intervals[key]
            ok = (ref.mean_cm >= iv.low) & (ref.mean_cm <= iv.high)
            near = np.abs(iv.sigma / ref.std_cm - 1) <= SIGMA_TOLERANCE
            inside, close, total = inside + int(ok.sum()), close + int(near.sum()), total + 2
            extra = ("; ".join(f"[{lo:.2f}, {hi:.2f}]{'' if k else ' ✗'}" for lo, hi, k in zip(iv.low, iv.high, ok))
                     + f" | {pair(*iv.sigma)}" + ("" if near.all() else " ✗"))
        out.append(f"| {r['robot']} | {r['floor']} | {r['distance_cm']} | {pair(r['mu_x'], r['mu_y'])} | "
                   f"{pair(r['sigma_x'], r['sigma_y'])} | {pair(*ref.mean_cm)} | {pair(*ref.std_cm)} | {extra} |")
    out += ["", "A simulated mean relative to one random first run is itself one draw of width σ·√(1 − 1/30): "
            "the σ columns are what a fit can match; the μ columns agree with the thesis only to within that."]
    if total:
        reps = next(iter(intervals.values())).repetitions
        centred_x = sum(int(iv.low[0] + iv.high[0] > 0) for iv in intervals.values())
        centred_y = sum(int(iv.low[1] + iv.high[1] > 0) for iv in intervals.values())
        out += ["", f"**In expectation** ({reps} repetitions of the whole experiment): {inside} of {total} published "
                f"means lie inside the simulated 95 % interval (driftlab's bar: 16 of 18), and {close} of {total} "
                f"expected σ lie within ±{SIGMA_TOLERANCE:.0%} of the published σ (✗ marks the others). "
                "No model whose scatter grows with the distance driven can match every σ: YRB's published "
                "scatter shrinks from 50 to 100 cm on both floors (PVC x 6.97 → 3.14 cm, mat y 4.18 → 3.78; "
                "docs/model.md). "
                f"{centred_x} of {len(intervals)} intervals of the longitudinal mean and {centred_y} of the lateral "
                "one "
                "are centred above 0, the side of the published means (x > 0 and y > 0 in 16 of 18, decision 6): the "
                "battery's speed sag makes the later runs fall short of the first; the heading-reference drift's "
                "session-to-session spread (shared with the arena fit) makes the intervals wide, and the robots' own "
                "drift rates, fitted with it, are too small to set the lateral sign (docs/decisions.md, decision 22)."]
    out += ["",
            fig("motion_analysis", "Straight-drive errors (Fig. 4.1b)"),
            fig("speed_law", "The speed law (Fig. 6.2)"), fig("trajectory", "The trajectory (Fig. 6.3)")]

    rows = _rows(study)
    thesis = thesis_cells()
    spread = study.spread or {}
    n_spread = len(next(iter(spread.values()))["mu_d"]) if spread else 0
    for k, setting in enumerate(SETTINGS):
        robots = [robot for robot, s in pairs(study.grid) if s == setting]
        if not robots:
            continue
        table_name = f"6.{k + 3}"
        out += [f"## Table {table_name}: {setting.label}", "",
                "Seed 0 in the first columns; then "
                + (f"the mean ± standard deviation over seeds 1–{n_spread} (`--spread-seeds`)" if n_spread
                   else "no seed spread (run with `--spread-seeds N`)")
                + "; then the thesis's values where our copy gives them (μ_d / σ_d / MAE, n). `orbit`: minutes spent "
                "orbiting a target (its bearing turned a full circle while the robot was within 150 px of it).", "",
                "| robot | learner | #samples | removed | μ_d (px) | σ_d (px) | MAE (px) | μ_t (s) | passes/h "
                "| > 800 px | orbit (min) | seeds: μ_d | seeds: σ_d | seeds: MAE | thesis |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for robot in robots:
            for name in LEARNERS:
                key = setting.run(robot, name).key()
                row = rows[key]
                flag = "" if valid_run(row) else " †"
                sp = spread.get(key)
                seeds_cols = " | ".join(_spread(sp, stat) for stat in ("mu_d", "sigma_d", "mae"))
                ref = thesis.get(key)
                ref_col = f"{ref.mu_d:g} / {ref.sigma_d:g} / {ref.mae:g}, n {ref.samples}" if ref else "–"
                out.append(f"| {robot} | {name.upper()}{flag} | {row['samples']} | {row['removed']} | "
                           f"{number(row['mu_d'])} | {number(row['sigma_d'])} | {number(row['mae'])} | "
                           f"{number(row['mu_t'], 2)} | {number(row['passes_per_h'], 0)} | {row['long']} | "
                           f"{number(row['orbit_min'])} | {seeds_cols} | {ref_col} |")
        out += ["", _table_paragraph(table_name, setting, robots, rows, thesis, spread)]
        straight = straight_pass_px(res.trajectory.reference_distance_px, setting.radius_px)
        out += [fig(f"boxplot_{k}", f"Driven length d per robot and learner, {setting.label} "
                                    f"(red: a straight pass, {straight:g} px)"),
                fig(f"heatmap_{k}", f"Positions, {setting.label}")]

    table = winners(study)
    decided = [w for _, _, w, _ in table if w is not None]
    improved = sum(w != "default" for w in decided)
    count = {name: sum(w == name for w in decided) for name in LEARNERS}
    out += ["## Table 6.10: summary", "",
            "| robot | setting | winner | Default MAE / σ_d | winner MAE / σ_d |", "|---|---|---|---|---|"]
    for robot, setting, w, by in table:
        d = by["default"]
        if w is None:
            out.append(f"| {robot} | {setting.label} | undecided (†) | {number(d['mae'])} / {number(d['sigma_d'])} "
                       f"({d['samples']} pass{'' if d['samples'] == 1 else 'es'}) | – |")
            continue
        best = by[w]
        out.append(f"| {robot} | {setting.label} | {w.upper()} | {number(d['mae'])} / {number(d['sigma_d'])} | "
                   f"{number(best['mae'])} / {number(best['sigma_d'])} |")
    undecided = len(table) - len(decided)
    out += ["", f"**{improved} of {len(decided)}** decided robot/setting pairs improved on Default "
            f"(thesis: {THESIS_IMPROVED[0]} of {THESIS_IMPROVED[1]})"
            + (f"; {undecided} of {len(table)} pairs undecided (a run with fewer than {MIN_PASSES} passes)"
               if undecided else "")
            + ". Wins: " + ", ".join(f"{name.upper()} {count[name]}" for name in LEARNERS)
            + " (thesis: AIA won most often).", ""]

    out += ["## Closed-loop ablation: raw- versus residual-fed learners", "",
            "The same pairs, the learners fed the residual error the camera sees instead of the "
            "reconstructed raw error (docs/decisions.md, decision 5).", "",
            "| learner | pairs where raw has the lower σ_d | median σ_d raw / residual | median MAE raw / residual "
            "| median lateral correction raw / residual (px per u) |",
            "|---|---|---|---|---|"]
    index = {run.key(): i for i, run in enumerate(res.runs)}
    for name in LEARNERS[1:]:
        raw_rows, res_rows, raw_c, res_c = [], [], [], []
        for robot, setting in pairs(study.grid):
            for feed, rows_, corr in (("raw", raw_rows, raw_c), ("residual", res_rows, res_c)):
                key = setting.run(robot, name, feed).key()
                rows_.append(rows[key])
                corr.append(abs(res.correction_px[index[key], 1]))
        better = sum(a["sigma_d"] < b["sigma_d"] for a, b in zip(raw_rows, res_rows))
        median = lambda rs, key: np.nanmedian([x[key] for x in rs])  # noqa: E731
        out.append(f"| {name.upper()} | {better} of {len(raw_rows)} | {number(median(raw_rows, 'sigma_d'))} / "
                   f"{number(median(res_rows, 'sigma_d'))} | {number(median(raw_rows, 'mae'))} / "
                   f"{number(median(res_rows, 'mae'))} | "
                   f"{number(np.median(raw_c), 2)} / {number(np.median(res_c), 2)} |")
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
            "- **Simulated robots.** The fleet's dynamics (command latency, heading controller, heading-reference "
            "drift, the carpet's heading noise and the speed below which it saturates, which sets how good a "
            "calibration roll is) are fitted with `driftlab fit-sim` to Tables 6.3, 6.4 and 6.7 only; "
            "PGW's and YRB's straight-drive statistics and battery sag to Table 4.3 (`driftlab fit-robot`). The other "
            "settings are "
            "predictions. GGY, GWP, OBO and OOP, which none of those tables measures, keep their chosen mismatch and "
            "battery (OOP's defective) and share the fitted latency and floor.",
            "- **Table 6.2's assignment** of robots to settings follows the columns of Tables 6.3–6.9 (24 pairs, "
            "96 runs).",
            f"- **Run lengths**: runs last until the simulated battery is empty, "
            f"{durations.min():.0f}–{durations.max():.0f} min here (thesis: 30–60 min, OOP shorter).",
            "- **Error samples** are measured while the robot is sent straight, in the path frame of its "
            "aim (x along, y to the right), and fed raw; the thesis does not say which error its "
            "implementation fed back (docs/decisions.md, decision 5).",
            "- **Passes** are measured on the simulated camera's positions, with its noise and jumps, as the "
            "thesis measured them on its tracker's.",
            ]
    return "\n".join(out) + "\n"
