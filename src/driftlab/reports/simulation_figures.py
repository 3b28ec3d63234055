"""Figures of the simulation study, in the spirit of thesis Figs. 5.1–5.12."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from driftlab.experiments.simulation import (
    CLOSED_LOOP_LEARNERS,
    DISTRIBUTIONS,
    FILES,
    LEARNERS,
    MUS_CM,
    SEGMENT_STEPS,
    SIGMAS_CM,
    TRAINING_SIZES,
    SimulationStudy,
    closed_loop_drifts,
)
from driftlab.noise import Gaussian, get_preset
from driftlab.reports.plotting import pyplot, save

AXES = ("x", "y")
COLORS = {"default": "0.45", "atc": "tab:blue", "atc-periodic": "tab:blue",
          "aia": "tab:orange", "iam": "tab:green"}
#: The repetition drawn in example traces.
EXAMPLE_REP = 0


def write_figures(study: SimulationStudy, folder: Path) -> dict[str, str]:
    """Write every figure into ``folder``; return {key: file name} for the report."""
    plt = pyplot()
    out = {
        "noise_pdfs": _noise_pdfs(plt, folder),
        "training_size": _training_size(plt, study, folder),
        "example_run": _example_run(plt, study, folder),
        "real_data_pdfs": _real_data_pdfs(plt, study, folder),
        "environment_traces": _environment_traces(plt, study, folder),
        "environment_last30": _environment_last30(plt, study, folder),
        "closed_loop": _closed_loop(plt, study, folder),
    }
    for name in LEARNERS:
        out[f"distortion_{name}"] = _distortion(plt, study, name, folder)
    return out


def _noise_pdfs(plt, folder: Path) -> str:
    """Fig. 5.1: the ten disturbance distributions."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for ax, mu in zip(axes, MUS_CM):
        x = np.linspace(mu - 25, mu + 25, 400)
        for sigma in SIGMAS_CM:
            ax.plot(x, Gaussian(mu, sigma).pdf(x, 0), label=f"σ = {sigma:g}")
        ax.set(title=f"N({mu:g}, σ), same on x and y", xlabel="ε (cm)", ylabel="density")
        ax.legend()
    return save(fig, folder / "noise_pdfs.png")


def _training_size(plt, study: SimulationStudy, folder: Path) -> str:
    """Fig. 5.4: ATC's final correction over repetitions for each |M|, per distribution."""
    fig, axes = plt.subplots(2, 5, figsize=(14, 5.5), sharex=True)
    for k, ((mu, sigma), ax) in enumerate(zip(DISTRIBUTIONS, axes.flat)):
        data = [study.training_finals[size][k, :, 0] for size in TRAINING_SIZES]
        ax.boxplot(data, tick_labels=[str(s) for s in TRAINING_SIZES], whis=1.5)
        ax.axhline(-mu, color="tab:red", lw=1, label="ideal −μ")
        ax.set(title=f"N({mu:g}, {sigma:g})", xlabel="|M|", ylabel="μ_c,x (cm)" if k % 5 == 0 else None)
    axes.flat[0].legend(loc="lower right")
    fig.suptitle(f"ATC: final correction (x) over {study.reps} repetitions by training size")
    return save(fig, folder / "training_size.png")


def _distortion(plt, study: SimulationStudy, name: str, folder: Path) -> str:
    """Figs. 5.5–5.7: one learner's final corrections on the ten distributions, x and y."""
    final = study.distortion_runs[name].final_correction_cm  # (10, reps, 2)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, mu in zip(axes, MUS_CM):
        ks = [k for k, (m, _) in enumerate(DISTRIBUTIONS) if m == mu]
        for a, (axis, shift) in enumerate(zip(AXES, (-0.18, 0.18))):
            pos = np.arange(len(ks)) + shift
            bp = ax.boxplot([final[k, :, a] for k in ks], positions=pos, widths=0.3,
                            patch_artist=True, whis=1.5)
            for box in bp["boxes"]:
                box.set(facecolor=("tab:blue", "tab:orange")[a], alpha=0.5)
            ax.plot([], [], color=("tab:blue", "tab:orange")[a], lw=6, alpha=0.5, label=axis)
        ax.axhline(-mu, color="tab:red", lw=1, label="ideal −μ")
        ax.set_xticks(range(len(ks)), [f"σ={SIGMAS_CM[i]:g}" for i in range(len(ks))])
        ax.set(title=f"μ = {mu:g}", ylabel="final μ_c (cm)")
        ax.legend(loc="best")
    fig.suptitle(f"{name.upper()}: final correction after 30 iterations, {study.reps} repetitions")
    return save(fig, folder / f"changing_distortion_{name}.png")


def _example_run(plt, study: SimulationStudy, folder: Path) -> str:
    """Figs. 5.2–5.3: one run of target and position, and the correction, at N(15, 7)."""
    k = DISTRIBUTIONS.index((15.0, 7.0))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    run0 = study.distortion_runs[LEARNERS[0]]
    target = run0.targets_cm[:, k, EXAMPLE_REP]
    axes[0].plot(target[:, 0], target[:, 1], "k.-", lw=1, label="target")
    for name in LEARNERS:
        run = study.distortion_runs[name]
        p = run.positions_cm[:, k, EXAMPLE_REP]
        axes[0].plot(p[:, 0], p[:, 1], ".-", color=COLORS[name], lw=0.8, label=name.upper())
        axes[1].plot(run.corrections_cm[:, k, EXAMPLE_REP, 1], color=COLORS[name], label=name.upper())
    axes[0].set(title="target and position, one run at N(15, 7)", xlabel="x (cm)", ylabel="y (cm)")
    axes[1].axhline(-15, color="tab:red", lw=1, label="ideal −μ")
    axes[1].set(title="correction μ_c,y", xlabel="iteration", ylabel="cm")
    for ax in axes:
        ax.legend()
    return save(fig, folder / "example_run.png")


def _real_data_pdfs(plt, study: SimulationStudy, folder: Path) -> str:
    """Figs. 5.8–5.10: the three recorded-error reconstructions, and what the learners found."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    for f, (file, ax) in enumerate(zip(FILES, axes)):
        preset = get_preset(file)
        model = preset.model()
        for a, axis in enumerate(AXES):
            m, s = model.mean_cm[a], model.std_cm[a]
            x = np.linspace(m - 4 * s, m + 4 * s, 300)
            ax.plot(x, model.pdf(x, a), color=("tab:blue", "tab:orange")[a], label=f"ε_{axis}")
            for name in LEARNERS:
                est = -study.real_finals[name][f, :, a].mean()
                ax.axvline(est, color=COLORS[name], ls=":", lw=1)
        ax.set(title=f"{file} = {preset.alias_of} (Gaussian reconstruction)", xlabel="cm", ylabel="density")
        ax.legend()
    fig.suptitle("Dotted: −mean final correction of ATC (blue), AIA (orange), IAM (green)")
    return save(fig, folder / "real_data_pdfs.png")


def _environment_traces(plt, study: SimulationStudy, folder: Path) -> str:
    """Fig. 5.11: position minus target through the changing environment, per learner."""
    labels = list(study.environment_runs)
    fig, axes = plt.subplots(len(labels), 1, figsize=(10, 2.0 * len(labels)), sharex=True)
    for ax, label in zip(axes, labels):
        run = study.environment_runs[label]
        dev = run.positions_cm - run.targets_cm  # (steps, reps, 2)
        for a, axis in enumerate(AXES):
            color = ("tab:blue", "tab:orange")[a]
            ax.plot(dev[:, EXAMPLE_REP, a], color=color, lw=0.6, alpha=0.5)
            ax.plot(dev[:, :, a].mean(axis=1), color=color, lw=1.5, label=f"{axis}: mean of {study.reps}")
        for change in range(SEGMENT_STEPS, dev.shape[0], SEGMENT_STEPS):
            ax.axvline(change, color="k", lw=0.8, ls="--")
        ax.set(title=label, ylabel="p − p_target (cm)")
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("iteration (noise changes at the dashed lines)")
    return save(fig, folder / "changing_environment_traces.png")


def _environment_last30(plt, study: SimulationStudy, folder: Path) -> str:
    """Fig. 5.12: the deviation over the last 30 iterations of every repetition."""
    labels = list(study.environment_runs)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    for a, (axis, ax) in enumerate(zip(AXES, axes)):
        data = [(r.positions_cm - r.targets_cm)[-30:, :, a].ravel()
                for r in (study.environment_runs[label] for label in labels)]
        ax.boxplot(data, tick_labels=labels, whis=1.5)
        ax.axhline(0, color="tab:red", lw=1)
        ax.set(title=f"p − p_target, {axis}, last 30 iterations", ylabel="cm")
    return save(fig, folder / "changing_environment_last30.png")


def _closed_loop(plt, study: SimulationStudy, folder: Path) -> str:
    """Closed-loop convergence: correction / ideal correction, raw- vs residual-fed."""
    drifts = closed_loop_drifts()
    k = len(drifts) - 1
    mu = drifts[k].mean_cm
    fig, axes = plt.subplots(1, len(CLOSED_LOOP_LEARNERS), figsize=(14, 3.2), sharey=True)
    for ax, (label, _, _) in zip(axes, CLOSED_LOOP_LEARNERS):
        for feed, style in (("raw", "-"), ("residual", "--")):
            ratio = study.closed_loop_runs[(label, feed)].corrections_cm[:, k].mean(axis=1) / -mu
            for a, axis in enumerate(AXES):
                ax.plot(ratio[:, a], style, color=("tab:blue", "tab:orange")[a], lw=1.2,
                        label=f"{feed}, {axis}")
        ax.axhline(1.0, color="k", lw=0.6)
        ax.axhline(0.5, color="k", lw=0.6, ls=":")
        ax.set(title=label, xlabel="iteration", ylim=(-0.2, 1.3))
    axes[0].set_ylabel("μ_c / (−μ)")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Closed loop, drift {drifts[k].label}: raw-fed learners reach the whole drift, "
                 "residual-fed AIA/IAM half of it, periodic ATC alternates")
    return save(fig, folder / "closed_loop.png")

