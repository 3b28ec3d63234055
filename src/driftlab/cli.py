"""The ``driftlab`` command line.  Every command is a thin shell over one library call.

User mistakes (a bad value, an unreadable file, an unknown name) print one line,
``driftlab: error: …``, on standard error and exit with status 2, writing nothing.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import click

from driftlab.errors import DriftlabError


@contextmanager
def _progress(quiet: bool) -> Iterator[Callable[[str], None]]:
    """A spinner with the current stage on a terminal; silent with --quiet, in CI or piped."""
    from rich.console import Console

    console = Console(stderr=True)
    if quiet or os.environ.get("CI") or not console.is_terminal:
        yield lambda _stage: None
        return
    with console.status("starting") as status:
        yield lambda stage: status.update(f"[bold]{stage}[/]")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="driftlab")
def cli() -> None:
    """driftlab: learn and correct the motion error of small rolling robots."""


# ---------------------------------------------------------------------------- reproduce
@cli.group()
def reproduce() -> None:
    """Reproduce the thesis's experiments: tables, figures and a report."""


@reproduce.command("simulation")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("results/simulation"),
              show_default=True, help="Directory for the CSV files, report.md and figures/.")
@click.option("--reps", type=int, default=100, show_default=True, help="Repetitions per configuration (>= 2).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random draw.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures (the report then has none).")
@click.option("--quiet", "-q", is_flag=True, help="No progress and no summary.")
def reproduce_simulation_cmd(out_dir: Path, reps: int, seed: int, no_figures: bool, quiet: bool) -> None:
    """The simulation study of thesis §5.2 and the closed-loop ablation.

    Writes training_size.csv, changing_distortion.csv, real_data.csv,
    changing_environment.csv, closed_loop.csv, report.md and figures/*.png.
    """
    from driftlab.experiments.simulation import reproduce_simulation

    with _progress(quiet) as stage:
        reproduce_simulation(out_dir, reps=reps, seed=seed, figures=not no_figures, on_stage=stage)
    if not quiet:
        click.echo(f"wrote {out_dir}/report.md, 5 CSV files" + ("" if no_figures else " and figures/"))


@reproduce.command("arena")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("results/arena"),
              show_default=True, help="Directory for the CSV files, report.md and figures/.")
@click.option("--grid", default="thesis", show_default=True,
              help="thesis: the 24 robot/setting pairs of Table 6.2; full: every robot in every setting.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random draw.")
@click.option("--max-minutes", type=float, default=90.0, show_default=True,
              help="Stop runs whose battery is still charged after this many simulated minutes.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--quiet", "-q", is_flag=True, help="No progress and no summary.")
def reproduce_arena_cmd(out_dir: Path, grid: str, seed: int, max_minutes: float, no_figures: bool,
                        quiet: bool) -> None:
    """The robot experiments of thesis §4.1 and §6.2 on the virtual fleet.

    Writes motion_analysis.csv, arena.csv, passes.csv, report.md and figures/*.png.
    """
    from driftlab.experiments.arena import reproduce_arena

    if not max_minutes > 0:
        raise DriftlabError(f"--max-minutes must be > 0, got {max_minutes!r}")
    with _progress(quiet) as stage:
        reproduce_arena(out_dir, grid=grid, seed=seed, figures=not no_figures, max_minutes=max_minutes,
                        on_stage=stage)
    if not quiet:
        click.echo(f"wrote {out_dir}/report.md, 3 CSV files" + ("" if no_figures else " and figures/"))


# -------------------------------------------------------------------------------- noise
@cli.group()
def noise() -> None:
    """Disturbance models and the thesis's published presets."""


@noise.command("list")
def noise_list() -> None:
    """List the presets (thesis Table 4.3 and the real-data files of §5.2.3)."""
    from rich.console import Console
    from rich.table import Table

    from driftlab.noise import PRESETS

    table = Table(title="Noise presets (cm). All are Gaussian reconstructions from published moments.")
    for col in ("name", "mean (x, y)", "std (x, y)", "what it is"):
        table.add_column(col)
    for p in PRESETS.values():
        table.add_row(p.name, f"({p.mean_cm[0]:g}, {p.mean_cm[1]:g})", f"({p.std_cm[0]:g}, {p.std_cm[1]:g})",
                      p.description)
    console = Console()
    (console if console.is_terminal else Console(width=150)).print(table)
    click.echo("Also: normal:MU,SIGMA, normal:MUX,MUY:SX,SY, or a CSV file of recorded errors with x,y columns (cm).")


# ----------------------------------------------------------------------------- simulate
@cli.command()
@click.option("--noise", "noise_specs", multiple=True, required=True, metavar="SPEC",
              help="Preset, normal:MU,SIGMA, normal:MUX,MUY:SX,SY or errors.csv; repeat for a schedule.")
@click.option("--change-every", type=int, default=None, help="Steps per noise segment when --noise is repeated.")
@click.option("--learner", default="atc", show_default=True, help="default, atc, aia or iam.")
@click.option("--alpha", type=float, default=None, help="Step size of aia/iam (default 0.5 / 0.1).")
@click.option("--training-size", type=int, default=None, help="ATC memory size |M| (default 30).")
@click.option("--periodic", is_flag=True, help="ATC recomputes every |M| errors (thesis §5.2.4).")
@click.option("--steps", type=int, default=30, show_default=True, help="Iterations per run.")
@click.option("--reps", type=int, default=100, show_default=True, help="Repetitions.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--loop", type=click.Choice(["open", "closed"]), default="open", show_default=True,
              help="open: the thesis's Algorithm 1; closed: correction added to the command.")
@click.option("--feed", type=click.Choice(["raw", "residual"]), default="raw", show_default=True,
              help="Closed loop: learn from the reconstructed raw error or the residual.")
@click.option("--out", "out_csv", type=click.Path(path_type=Path), default=None,
              help="Write each repetition's final correction to this CSV (rep, muc_x, muc_y).")
def simulate(noise_specs: tuple[str, ...], change_every: int | None, learner: str, alpha: float | None,
             training_size: int | None, periodic: bool, steps: int, reps: int, seed: int, loop: str,
             feed: str, out_csv: Path | None) -> None:
    """Run one learner in the point-mass simulation and summarise its final correction."""
    import numpy as np

    from driftlab.learners import make_learner
    from driftlab.noise import Schedule, parse_noise
    from driftlab.output import write_text_atomic
    from driftlab.sim import simulate as run
    from driftlab.stats import summarize_corrections
    from driftlab.tables import Table
    from driftlab.validate import check_int

    models = [parse_noise(s) for s in noise_specs]
    if len(models) > 1 or change_every is not None:
        model = Schedule(models, check_int("--change-every", change_every if change_every is not None else steps, 1))
    else:
        model = models[0]
    params = {k: v for k, v in (("alpha", alpha), ("training_size", training_size)) if v is not None}
    if periodic:
        params["periodic"] = True
    learn = make_learner(learner, **params)
    result = run(learn, model, n_steps=steps, n_reps=reps, rng=np.random.default_rng(seed), loop=loop, feed=feed)
    final = result.final_correction_cm
    mu = model.mean_at(np.array(steps - 1))
    s = summarize_corrections(final, mu, rep_axis=0)
    if out_csv is not None:
        table = Table(["rep", "muc_x", "muc_y"], [(i, *row) for i, row in enumerate(final.tolist())])
        write_text_atomic(out_csv, table.to_csv())
    click.echo(f"{learn!r} on {model.label}, {steps} steps x {reps} repetitions, {loop} loop"
               + (f" ({feed}-fed)" if loop == "closed" else ""))
    click.echo(f"  noise mean at the last step  mu = ({mu[0]:.3f}, {mu[1]:.3f}) cm; ideal correction -mu")
    for label, v in (("muc", s.muc), ("sigma_c", s.sc), ("median", s.median), ("AE", s.ae), ("|muc + mu|", s.error)):
        click.echo(f"  {label:<12} ({v[0]:.3f}, {v[1]:.3f})")


# -------------------------------------------------------------------------------- drive
@cli.command()
@click.option("--robots", "robots_file", type=click.Path(path_type=Path), default=None,
              help="The robots file (TOML). Robots naming `virtual` run in the simulator under its rendered footage.")
@click.option("--camera", default=None, help="Camera index, video file or image folder (real robots).")
@click.option("--adapter", default=None,
              help="spherov2 adapter for real robots: ble (default) or tcp://host:port (spherov2's relay).")
@click.option("--learner", default="aia", show_default=True, help="default, atc, aia or iam.")
@click.option("--floor", default="carpet", show_default=True, help="The floor (the learned model is kept per floor).")
@click.option("--update-distance", "update_distance", type=float, default=50.0, show_default=True,
              help="u: px travelled between two error samples.")
@click.option("--radius", type=float, default=50.0, show_default=True, help="r: a target counts as reached within r px.")
@click.option("--periodic-calibration", is_flag=True, help="Recalibrate every 6 samples at the trajectory's start.")
@click.option("--minutes", type=float, default=60.0, show_default=True, help="Stop after this many minutes.")
@click.option("--trajectory", "trajectory_file", default=None, help="A trajectory CSV (x_px,y_px targets).")
@click.option("--feed", type=click.Choice(["raw", "residual"]), default="raw", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of a virtual run.")
@click.option("--realtime", is_flag=True, help="Pace a virtual run at the camera's frame rate.")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=None, help="The run directory.")
@click.option("--resume", "resume_dir", type=click.Path(path_type=Path), default=None,
              help="Continue the run in this directory with its learned state (--minutes more).")
@click.option("--quiet", "-q", is_flag=True, help="No status lines.")
def drive(robots_file: Path | None, camera: str | None, adapter: str | None, learner: str, floor: str, update_distance: float,
          radius: float, periodic_calibration: bool, minutes: float, trajectory_file: str | None, feed: str,
          seed: int, realtime: bool, out_dir: Path | None, resume_dir: Path | None, quiet: bool) -> None:
    """Drive robots on the arena trajectory, learning each one's error online (thesis §6).

    Calibrates each robot in turn, drives, learns, logs everything to RUN_DIR (log-*.mcap,
    passes.csv, state.json) and keeps each robot's learned model for the next run.
    """
    from driftlab.learners import make_learner
    from driftlab.live.drive import DriveConfig, resume_config, run_drive
    from driftlab.robot.params import get_surface

    if resume_dir is not None:
        cfg = resume_config(resume_dir, minutes=minutes)
    else:
        if robots_file is None or out_dir is None:
            raise DriftlabError("drive needs --robots FILE and --out RUN_DIR (or --resume RUN_DIR)")
        make_learner(learner)
        get_surface(floor)
        cfg = DriveConfig(robots_file=str(robots_file), out_dir=str(out_dir), learner=learner, floor=floor,
                          camera=camera, update_distance_px=update_distance, radius_px=radius,
                          periodic_calibration=periodic_calibration, minutes=minutes,
                          trajectory_file=trajectory_file, seed=seed, realtime=realtime, feed=feed,
                          adapter=adapter)
    status = None
    if not quiet:
        from rich.console import Console
        from rich.live import Live
        from rich.text import Text

        console = Console(stderr=True)
        if console.is_terminal and not os.environ.get("CI"):
            live = Live(console=console, refresh_per_second=4)
            live.start()
            status = lambda lines: live.update(Text("\n".join(lines)))  # noqa: E731
    try:
        result = run_drive(cfg, resume=resume_dir is not None, on_status=status)
    finally:
        if status is not None:
            live.stop()
    if not quiet:
        for name, n, p, c in zip(result.robots, result.samples, result.passes, result.correction_px):
            click.echo(f"{name}: {n} samples, {p} passes, correction ({c[0]:+.2f}, {c[1]:+.2f}) px")
        click.echo(f"stopped by {result.stopped_by} after {result.elapsed_s / 60:.1f} min; run in {cfg.out_dir}")


@cli.command()
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option("--no-figures", is_flag=True)
def report(run_dir: Path, no_figures: bool) -> None:
    """The thesis's measures and figures from a run directory (real or virtual): report.md, summary.csv."""
    from driftlab.live.report import report_run

    table = report_run(run_dir, figures=not no_figures)
    click.echo(table.to_markdown())


# ---------------------------------------------------------------------------------- ros
@cli.command("ros")
@click.option("--robots", default="GPR,WBR", show_default=True, help="Fleet robots to simulate, comma-separated.")
@click.option("--floor", default="carpet", show_default=True)
@click.option("--learner", default="aia", show_default=True)
@click.option("--minutes", type=float, default=None, help="Stop after this many minutes (default: Ctrl-C).")
@click.option("--time-scale", type=float, default=1.0, show_default=True, help="Simulated seconds per wall second.")
@click.option("--model-dir", type=click.Path(path_type=Path), default=None,
              help="Where the learners (models.sqlite) and passes.csv are kept (default $ROS_HOME/driftlab).")
def ros_cmd(robots: str, floor: str, learner: str, minutes: float | None, time_scale: float,
            model_dir: Path | None) -> None:
    """Run the thesis's ROS 1 node graph (tracking, sphero_main, sphero_calc, sim_sphero) with simulated robots.

    Uses the master at $ROS_MASTER_URI, or starts one. Needs Debian's ROS 1 packages:
    sudo bash tools/install-ros.sh
    """
    from driftlab.ros import run_graph

    if minutes is not None and not minutes > 0:
        raise DriftlabError(f"--minutes must be > 0, got {minutes!r}")
    options = {"time_scale": time_scale} | ({"model_dir": model_dir} if model_dir else {})
    out = run_graph([r.strip() for r in robots.split(",") if r.strip()], floor, learner,
                    duration_s=None if minutes is None else minutes * 60, **options)
    click.echo(f"stopped; learners and passes in {out}")


# -------------------------------------------------------------------------------- track
@cli.command()
@click.argument("source")
@click.option("--robots", "robots_file", type=click.Path(path_type=Path), required=True,
              help="The robots file (TOML): each robot's name and LED colour.")
@click.option("--out", "out_csv", type=click.Path(path_type=Path), default=Path("tracks.csv"), show_default=True)
@click.option("--fps", type=float, default=None, help="Frame rate of an image folder (default 30).")
@click.option("--full-frame", is_flag=True, help="Search every frame whole (no windows around the last positions).")
@click.option("--max-frames", type=int, default=None, help="Stop after this many frames (a camera runs until then).")
def track(source: str, robots_file: Path, out_csv: Path, fps: float | None, full_frame: bool,
          max_frames: int | None) -> None:
    """Track the robots' glowing shells in SOURCE (a camera index, a video file or a folder of images).

    Writes frame, time_s, robot, x_px, y_px, status (ok or lost; x, y empty when lost).
    """
    from driftlab.tracking import track_source

    n = track_source(source, robots_file, out_csv, fps=fps, full_frame=full_frame, max_frames=max_frames)
    click.echo(f"tracked {n} frames into {out_csv}")


# ---------------------------------------------------------------------------- fit-robot
@cli.command("fit-robot")
@click.option("--errors", "error_files", multiple=True, metavar="FLOOR:DISTANCE:FILE",
              help="Recorded straight-drive errors (CSV with x,y in cm, first run as reference) "
                   "for one setting, e.g. pvc:50:pvc50.csv; repeat for each setting.")
@click.option("--table", "table_robot", default=None, metavar="ROBOT",
              help="Fit to the thesis's Table 4.3 rows of PGW or YRB instead of recorded errors.")
@click.option("--start", "start_robot", default=None, metavar="ROBOT",
              help="Start from this fleet robot's parameters (default: the --table robot, else a perfect robot).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the fit's simulated runs.")
@click.option("--out", "out_json", type=click.Path(path_type=Path), default=None,
              help="Write the fitted robot and floors as JSON.")
def fit_robot_cmd(error_files: tuple[str, ...], table_robot: str | None, start_robot: str | None,
                  seed: int, out_json: Path | None) -> None:
    """Fit a robot's parameters to straight-drive errors (thesis §4.1, Table 4.3).

    Prints each setting's fitted moments beside the target, with z = (fitted − target) /
    sampling standard deviation of the target (|z| <= 2 counts as reproduced).
    """
    import dataclasses
    import json

    from driftlab.noise import load_errors_csv
    from driftlab.output import write_text_atomic
    from driftlab.robot.fit import fit_robot, fit_robot_from_errors
    from driftlab.robot.fleet import get_robot
    from driftlab.robot.params import get_surface
    from driftlab.robot.straight_drive import DRIVE_DURATION_S, table_4_3
    from driftlab.validate import check_int

    if bool(error_files) == bool(table_robot):
        raise DriftlabError("give either --errors FLOOR:DISTANCE:FILE (repeatable) or --table ROBOT")
    check_int("seed", seed, 0)
    start = get_robot(start_robot or table_robot) if (start_robot or table_robot) else None
    if table_robot:
        fit = fit_robot(table_4_3(table_robot), start, seed=seed)
    else:
        errors = {}
        for spec in error_files:
            parts = spec.split(":", 2)
            if len(parts) != 3 or not parts[1].isdigit():
                raise DriftlabError(f"bad --errors {spec!r}; expected FLOOR:DISTANCE:FILE, e.g. pvc:50:pvc50.csv")
            floor, distance = get_surface(parts[0]).name, int(parts[1])
            if distance not in DRIVE_DURATION_S:
                raise DriftlabError(f"distance must be one of {sorted(DRIVE_DURATION_S)} cm, got {distance}")
            errors[(floor, distance)] = load_errors_csv(parts[2])
        fit = fit_robot_from_errors(errors, start, seed=seed)
    click.echo("setting        target mean    fitted mean    z         target std     fitted std     z")
    for row in fit.rows:
        click.echo(f"{row.floor:>6} {row.distance_cm:>3} cm  ({row.target.mean_cm[0]:5.2f}, {row.target.mean_cm[1]:5.2f})"
                   f"  ({row.mean_cm[0]:5.2f}, {row.mean_cm[1]:5.2f})  ({row.z_mean[0]:+.1f}, {row.z_mean[1]:+.1f})"
                   f"  ({row.target.std_cm[0]:5.2f}, {row.target.std_cm[1]:5.2f})  ({row.std_cm[0]:5.2f}, {row.std_cm[1]:5.2f})"
                   f"  ({row.z_std[0]:+.1f}, {row.z_std[1]:+.1f})")
    click.echo(f"rcs_drift_deg_min = {fit.params.rcs_drift_deg_min:.4f}; "
               + "; ".join(f"{name}: kick {f.start_kick_deg:.2f} deg, grip {f.grip_delay_s:.4f} s, slip {f.slip_sd:.4f}"
                           for name, f in fit.surfaces.items()))
    if out_json is not None:
        data = {"robot": dataclasses.asdict(fit.params),
                "floors": {name: dataclasses.asdict(f) for name, f in fit.surfaces.items()}}
        write_text_atomic(out_json, json.dumps(data, indent=2) + "\n")


# ------------------------------------------------------------------------------- models
@cli.group()
def models() -> None:
    """The learned models kept between runs (one per robot and floor; $DRIFTLAB_HOME/models.sqlite)."""


@models.command("list")
def models_list() -> None:
    """List the stored models."""
    from driftlab.live.models import ModelStore

    store = ModelStore()
    rows = store.list()
    if not rows:
        click.echo(f"no models in {store.path}")
    for m in rows:
        click.echo(f"{m.robot:<8} {m.floor:<8} {m.learner:<8} {m.samples:6d} samples  correction "
                   f"({m.correction_px[0]:+.2f}, {m.correction_px[1]:+.2f}) px  {m.updated}")


@models.command("show")
@click.argument("robot")
@click.argument("floor")
def models_show(robot: str, floor: str) -> None:
    """Print one model (learner, parameters, state) as JSON."""
    import json

    from driftlab.live.models import ModelStore

    model = ModelStore().get(robot, floor)
    if model is None:
        raise DriftlabError(f"no model for {robot} on {floor}")
    click.echo(json.dumps(model.state, indent=2))


@models.command("delete")
@click.argument("robot")
@click.argument("floor", required=False)
def models_delete(robot: str, floor: str | None) -> None:
    """Delete a robot's model on FLOOR (or on every floor)."""
    from driftlab.live.models import ModelStore

    n = ModelStore().delete(robot, floor)
    if n == 0:
        raise DriftlabError(f"no model for {robot}" + (f" on {floor}" if floor else ""))
    click.echo(f"deleted {n} model(s) of {robot}")


@cli.command("learners")
def learners_cmd() -> None:
    """List the registered learners and their default parameters."""
    from driftlab.learners import LEARNERS

    for name, cls in LEARNERS.items():
        click.echo(f"{name:<8} {cls()!r}  — {(cls.__doc__ or '').strip().splitlines()[0]}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning user errors into one line and status 2."""
    try:
        cli.main(args=argv, prog_name="driftlab", standalone_mode=False)
    except DriftlabError as exc:
        click.echo(f"driftlab: error: {exc}", err=True)
        return 2
    except click.ClickException as exc:
        click.echo(f"driftlab: error: {exc.format_message()}", err=True)
        return 2
    except click.exceptions.Abort:
        click.echo("driftlab: interrupted", err=True)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
