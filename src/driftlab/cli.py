"""The ``driftlab`` command line.  Every command is a thin shell over one library call.

The rules every command follows (tested in ``tests/test_cli*.py``):

- **Bad input** prints one line on standard error and exits with status 2, writing nothing.
  A mistake in how the command was typed (an unknown option, a value out of range, options
  that contradict each other) is a click usage error: ``driftlab: error: Invalid value for
  '--reps': … Try 'driftlab simulate -h' for help.`` — it names the option typed.  A mistake
  found in what the command reads (a malformed file, a run directory without state) is a
  :class:`~driftlab.errors.DriftlabError`: ``driftlab: error: …``, without the hint.
- **Output paths are checked first**, through :func:`driftlab.output.check_output_file` and
  :func:`~driftlab.output.check_output_dir` (the ``OUT_FILE`` and ``OUT_DIR`` types below),
  before any long work starts.
- **Interrupts**: SIGINT and SIGTERM raise :class:`~driftlab.errors.Interrupted` in the main
  thread, so every ``finally`` runs (staged output removed, robots stopped); the command
  prints one line, ``driftlab: interrupted (SIGINT)``, and exits with 130 (SIGINT) or 143
  (SIGTERM).  Once a command's output is in place, signals no longer change its outcome.
- Warnings (the request is honoured but probably not what was meant) are one line each,
  ``driftlab: warning: …``, on standard error.
"""

from __future__ import annotations

import inspect
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click

from driftlab.errors import DriftlabError, Interrupted

HELP = ("-h", "--help")


# ------------------------------------------------------------------------ click types
class _Finite(click.FloatRange):
    """A FloatRange that also refuses nan and ±inf (click's FloatRange lets nan through)."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = click.FLOAT.convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return super().convert(number, param, ctx)


POSITIVE = _Finite(min=0, min_open=True)


class _Names(click.Choice):
    """A case-insensitive choice among names loaded on first use (the registries import NumPy)."""

    def __init__(self, load: Callable[[], Sequence[str]]) -> None:  # Choice.__init__ would load at once
        self._load = load
        self._names: tuple[str, ...] | None = None
        self.case_sensitive = False

    @property
    def choices(self) -> tuple[str, ...]:  # type: ignore[override]
        if self._names is None:
            self._names = tuple(self._load())
        return self._names

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        try:
            return super().convert(value, param, ctx)
        except click.BadParameter:
            self.fail(f"{value!r} is not one of {', '.join(self.choices)}.", param, ctx)


def _learner_names() -> list[str]:
    from driftlab.learners import LEARNERS

    return list(LEARNERS)


def _floor_names() -> list[str]:
    from driftlab.robot.params import SURFACES

    return list(SURFACES)


def _robot_names() -> list[str]:
    from driftlab.robot.fleet import FLEET

    return list(FLEET)


def _table_robots() -> list[str]:
    from driftlab.noise import PRESETS

    return sorted({p.robot for p in PRESETS.values()})


def _grid_names() -> list[str]:
    from driftlab.experiments.arena import GRIDS

    return list(GRIDS)


LEARNER = _Names(_learner_names)
FLOOR = _Names(_floor_names)


class _Output(click.ParamType):
    """An output path, checked at once (before any work) by driftlab.output's one helper."""

    def __init__(self, directory: bool) -> None:
        self.directory = directory
        self.name = "directory" if directory else "file"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Path:
        from driftlab.output import check_output_dir, check_output_file

        check = check_output_dir if self.directory else check_output_file
        option = param.opts[0] if param is not None and param.opts else self.name
        try:
            return check(Path(value), option)
        except DriftlabError as exc:
            self.fail(str(exc).removeprefix(f"{option} "), param, ctx)


OUT_FILE = _Output(directory=False)
OUT_DIR = _Output(directory=True)


class _Noise(click.ParamType):
    """A ``--noise`` specification (:func:`driftlab.noise.parse_noise`), parsed as it is read."""

    name = "noise"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        from driftlab.noise import NoiseModel, parse_noise

        if isinstance(value, NoiseModel):
            return value
        try:
            return parse_noise(value)
        except DriftlabError as exc:
            self.fail(str(exc), param, ctx)


class _Setting(click.ParamType):
    """``FLOOR:DISTANCE:FILE`` of ``fit-robot --errors``: (floor, distance in cm, errors (n, 2) cm)."""

    name = "FLOOR:DISTANCE:FILE"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        from driftlab.noise import load_errors_csv
        from driftlab.robot.params import get_surface
        from driftlab.robot.straight_drive import DRIVE_DURATION_S

        if isinstance(value, tuple):
            return value
        parts = str(value).split(":", 2)
        if len(parts) != 3 or not parts[1].isdigit() or not parts[2]:
            self.fail(f"{value!r}: expected FLOOR:DISTANCE:FILE, e.g. pvc:50:pvc50.csv", param, ctx)
        try:
            floor = get_surface(parts[0]).name
            distance = int(parts[1])
            if distance not in DRIVE_DURATION_S:
                raise DriftlabError(f"distance must be one of {sorted(DRIVE_DURATION_S)} cm, got {distance}")
            return floor, distance, load_errors_csv(parts[2])
        except DriftlabError as exc:
            self.fail(f"{value}: {exc}", param, ctx)


class _RobotList(click.ParamType):
    """Comma-separated fleet robot names, e.g. ``GPR,WBR`` (case-insensitive)."""

    name = "ROBOT,..."

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, list):
            return value
        names = [r.strip().upper() for r in str(value).split(",") if r.strip()]
        fleet = _robot_names()
        unknown = [r for r in names if r not in fleet]
        if not names or unknown:
            what = f"unknown robot {unknown[0]!r}" if unknown else "no robot named"
            self.fail(f"{what}; expected comma-separated names among {', '.join(fleet)}", param, ctx)
        if len(set(names)) < len(names):
            self.fail(f"{value!r} names a robot twice", param, ctx)
        return names


def _given(ctx: click.Context, *names: str) -> list[str]:
    """The options among ``names`` (parameter names) that the user typed, as typed (``--alpha``)."""
    typed = []
    for param in ctx.command.params:
        if param.name in names and ctx.get_parameter_source(param.name) not in (
                click.core.ParameterSource.DEFAULT, click.core.ParameterSource.DEFAULT_MAP, None):
            typed.append(param.opts[0])
    return typed


def _and(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _warn(message: str) -> None:
    click.echo(f"driftlab: warning: {message}", err=True)


# -------------------------------------------------------------------------- interrupts
class _Signals:
    """SIGINT and SIGTERM → :class:`Interrupted` in the main thread (module docstring).

    The first signal raises; the ones after it are ignored while its ``finally`` blocks run.
    After :func:`_done` (the command's output is in place) signals are ignored: they can no
    longer turn a finished command into an interrupted one.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self.done = False
        self.previous: dict[int, Any] = {}

    def handler(self, signum: int, _frame: object) -> None:
        if self.done or self.received is not None:
            return
        self.received = signum
        raise Interrupted(signum)

    def install(self) -> None:
        self.received, self.done = None, False
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.previous[sig] = signal.signal(sig, self.handler)

    def restore(self) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        self.previous.clear()


_SIGNALS = _Signals()


def _done() -> None:
    """The command's output is complete: from now on, a signal changes nothing."""
    _SIGNALS.done = True


class _Progress:
    """What long work reports: ``stage(text)`` (also callable as ``on_stage``) and
    ``advance(fraction)`` (the fraction done, in [0, 1]: a percentage and an ETA)."""

    def __init__(self, progress: Any = None) -> None:
        self._progress = progress
        self._task = None if progress is None else progress.add_task("starting", total=None)

    def stage(self, text: str) -> None:
        if self._progress is not None:
            self._progress.update(self._task, description=text)

    __call__ = stage

    def advance(self, fraction: float) -> None:
        if self._progress is not None:
            self._progress.update(self._task, total=1.0, completed=min(max(float(fraction), 0.0), 1.0))


@contextmanager
def _progress(quiet: bool) -> Iterator[_Progress]:
    """A progress line on a terminal (stage, bar, percentage, ETA); silent with --quiet, in CI or piped."""
    from rich.console import Console

    console = Console(stderr=True)
    if quiet or os.environ.get("CI") or not console.is_terminal:
        yield _Progress()
        return
    from rich.progress import BarColumn, Progress, SpinnerColumn, TaskProgressColumn, TextColumn, TimeRemainingColumn

    columns = (SpinnerColumn(), TextColumn("[bold]{task.description}"), BarColumn(), TaskProgressColumn(),
               TextColumn("ETA"), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True) as progress:
        yield _Progress(progress)


# ------------------------------------------------------------------------- the group
def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class _Driftlab(click.Group):
    """The top-level group: one-line errors, exit statuses and signal handling for every command."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            result = super().invoke(ctx)
        except KeyboardInterrupt as exc:  # Interrupted, or Ctrl-C before our handler was set
            raise _Stopped(exc.exit_status if isinstance(exc, Interrupted) else 130) from None
        if _SIGNALS.received is not None:  # a library stopped cleanly on the signal (ros)
            raise _Stopped(128 + _SIGNALS.received)
        return result

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,  # type: ignore[override]
             complete_var: str | None = None, standalone_mode: bool = True, **extra: Any) -> Any:
        keep_handlers = extra.pop("keep_handlers", False)
        _SIGNALS.install()
        try:
            code = self._run(args, prog_name or "driftlab", complete_var, **extra)
        finally:
            _SIGNALS.done = True
            if not keep_handlers:
                _SIGNALS.restore()
        if standalone_mode:
            sys.exit(code)
        return code

    def _run(self, args: Sequence[str] | None, prog_name: str, complete_var: str | None, **extra: Any) -> int:
        no_args = getattr(click.exceptions, "NoArgsIsHelpError", ())
        try:
            code = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                                standalone_mode=False, **extra)
        except no_args as exc:  # bare `driftlab` (or a bare group): its usage, no error
            click.echo(exc.ctx.get_help() if exc.ctx is not None else exc.format_message())
            return 0
        except DriftlabError as exc:
            click.echo(f"driftlab: error: {_one_line(exc)}", err=True)
            return 2
        except click.UsageError as exc:
            message = _one_line(exc.format_message())
            if not message.endswith((".", "!", "?")):
                message += "."
            hint = f" Try '{exc.ctx.command_path} {HELP[0]}' for help." if exc.ctx is not None else ""
            click.echo(f"driftlab: error: {message}{hint}", err=True)
            return 2
        except click.ClickException as exc:
            click.echo(f"driftlab: error: {_one_line(exc.format_message())}", err=True)
            return exc.exit_code
        except _Stopped as stop:
            name = signal.Signals(stop.status - 128).name if stop.status > 128 else "SIGINT"
            click.echo(f"driftlab: interrupted ({name})", err=True)
            return stop.status
        except click.exceptions.Abort:  # Ctrl-C while click itself was parsing
            click.echo("driftlab: interrupted (SIGINT)", err=True)
            return 130
        except OSError as exc:  # the system refused (disk full, permissions): not a bug, not bad input
            where = f": {exc.filename}" if exc.filename else ""
            click.echo(f"driftlab: error: {exc.strerror or exc}{where}", err=True)
            return 1
        return code if isinstance(code, int) else 0


class _Stopped(Exception):
    """A command ended by a signal; carries the exit status (128 + signal number)."""

    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


@click.group("driftlab", cls=_Driftlab, context_settings={"help_option_names": list(HELP)})
@click.version_option(package_name="driftlab")
def cli() -> None:
    """driftlab: learn and correct the motion error of small rolling robots."""


# ---------------------------------------------------------------------------- reproduce
class _Seeds(click.ParamType):
    """``--seeds``: ``START:STOP`` (half-open) or a comma list (:func:`driftlab.experiments.sweep.parse_seeds`)."""

    name = "START:STOP|S,S,..."

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        from driftlab.experiments.sweep import parse_seeds

        if isinstance(value, tuple):
            return value
        try:
            return parse_seeds(value)
        except DriftlabError as exc:
            self.fail(str(exc), param, ctx)


class _SeedsOrCount(_Seeds):
    """``bench learners --seeds``: a count N (seeds 0 … N−1) or the seeds of :class:`_Seeds`; at least 2."""

    name = "N|START:STOP|S,S,..."

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        from driftlab.experiments.learner_bench import seed_list

        try:
            count = isinstance(value, int) or str(value).strip().isdigit()
            return seed_list(int(value) if count else super().convert(value, param, ctx))
        except DriftlabError as exc:
            self.fail(str(exc), param, ctx)


_SWEEP_ONLY = ("jobs", "scheduler", "dask_local", "resume", "batch_seeds")


def _sweep_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """The seed-sweep options of ``reproduce simulation`` and ``reproduce arena``."""
    options = [
        click.option("--seeds", type=_Seeds(), default=None,
                     help="A seed sweep: START:STOP (half-open, 0:100 = 0..99) or a comma list; writes the "
                          "per-seed and over-seed tables (mean, 95 % bootstrap CI) and seeds.md. Excludes --seed."),
        click.option("--jobs", type=click.IntRange(min=1), default=None,
                     help="With --seeds: this many local worker processes [default: 1, in this process]."),
        click.option("--scheduler", default=None, metavar="tcp://HOST:8786",
                     help="With --seeds: run the tasks on this Dask scheduler (pip install 'driftlab[dask]')."),
        click.option("--dask-local", type=click.IntRange(min=1), default=None, metavar="N",
                     help="With --seeds: start a local Dask cluster of N workers and run the tasks on it."),
        click.option("--resume", is_flag=True,
                     help="With --seeds: continue an interrupted sweep from its finished tasks (kept in "
                          ".<OUT>.tasks beside --out)."),
        click.option("--batch-seeds", type=click.IntRange(min=1), default=None, metavar="N",
                     help="With --seeds: seeds computed together in one batch [default: up to 8 for the arena, "
                          "10 for the simulation]; the results do not depend on it."),
    ]
    for option in reversed(options):
        command = option(command)
    return click.pass_context(command)


def _check_sweep(ctx: click.Context, seeds: tuple[int, ...] | None, out_dir: Path, resume: bool) -> None:
    """Options that contradict each other or do nothing are usage errors; a leftover task directory
    without --resume is an error — all before any work."""
    if seeds is None:
        given = _given(ctx, *_SWEEP_ONLY)
        if given:
            verb = "applies" if len(given) == 1 else "apply"
            raise click.UsageError(f"{_and(given)} {verb} only to a sweep: add --seeds", ctx)
        return
    if _given(ctx, "seed"):
        raise click.UsageError("--seeds and --seed exclude each other: --seed S is the single-seed form", ctx)
    if _given(ctx, "no_figures"):
        raise click.UsageError("--no-figures does nothing with --seeds: a sweep writes no figures", ctx)
    executors = _given(ctx, "jobs", "scheduler", "dask_local")
    if len(executors) > 1:
        raise click.UsageError(f"{_and(executors)} exclude each other: choose one executor", ctx)
    from driftlab.reproduce import tasks_dir

    leftover = tasks_dir(out_dir)
    if leftover.exists() and not resume:
        raise DriftlabError(f"{leftover} holds the finished tasks of an interrupted sweep: add --resume to "
                            "continue it, or delete it to start over")


@contextmanager
def _sweeping(quiet: bool, what: str, jobs: int | None, scheduler: str | None,
              dask_local: int | None) -> Iterator[tuple[Any, Callable[[int, int], None]]]:
    """The executor and a progress callback (tasks done of all, with an ETA) of a sweep."""
    from driftlab.experiments.sweep import make_executor

    with make_executor(jobs, scheduler, dask_local) as executor, _progress(quiet) as progress:
        def on_progress(done: int, total: int) -> None:
            progress.stage(f"{what}: {done}/{total} tasks done")
            progress.advance(done / total)

        yield executor, on_progress


def _sweep_summary(outcome: Any, quiet: bool) -> None:
    if not quiet:
        resumed = f", {outcome.resumed} of them from the interrupted sweep" if outcome.resumed else ""
        click.echo(f"wrote {outcome.out_dir}/seeds.md and its CSV files: {outcome.tasks} tasks{resumed}")


@cli.group()
def reproduce() -> None:
    """Reproduce the thesis's experiments: tables, figures and a report."""


@reproduce.command("simulation")
@click.option("--out", "out_dir", type=OUT_DIR, default=Path("results/simulation"),
              show_default=True, help="Directory for the CSV files, report.md and figures/ (other files kept).")
@click.option("--reps", type=click.IntRange(min=2), default=100, show_default=True,
              help="Repetitions per configuration (>= 2).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of every random draw.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures (the report then has none).")
@click.option("--quiet", "-q", is_flag=True, help="No progress and no summary.")
@_sweep_options
def reproduce_simulation_cmd(ctx: click.Context, out_dir: Path, reps: int, seed: int, no_figures: bool, quiet: bool,
                             seeds: tuple[int, ...] | None, jobs: int | None, scheduler: str | None,
                             dask_local: int | None, resume: bool, batch_seeds: int | None) -> None:
    """The simulation study of thesis §5.2 and the closed-loop ablation.

    Writes training_size.csv, changing_distortion.csv, real_data.csv,
    changing_environment.csv, closed_loop.csv, report.md and figures/*.png;
    with --seeds, every (experiment, seed) as a task, and the tables over seeds.
    """
    from driftlab.reproduce import reproduce_simulation, reproduce_simulation_seeds

    _check_sweep(ctx, seeds, out_dir, resume)
    if seeds is not None:
        with _sweeping(quiet, "simulation", jobs, scheduler, dask_local) as (executor, on_progress):
            outcome = reproduce_simulation_seeds(out_dir, seeds, reps=reps, executor=executor, resume=resume,
                                                 seeds_per_batch=batch_seeds, on_progress=on_progress)
        _done()
        _sweep_summary(outcome, quiet)
        return
    with _progress(quiet) as progress:
        reproduce_simulation(out_dir, reps=reps, seed=seed, figures=not no_figures, on_stage=progress.stage)
    _done()
    if not quiet:
        click.echo(f"wrote {out_dir}/report.md, 5 CSV files" + ("" if no_figures else " and figures/"))


@reproduce.command("arena")
@click.option("--out", "out_dir", type=OUT_DIR, default=Path("results/arena"),
              show_default=True, help="Directory for the CSV files, report.md and figures/ (other files kept).")
@click.option("--grid", type=_Names(_grid_names), default="thesis", show_default=True,
              help="thesis: the 24 robot/setting pairs of Table 6.2; full: every robot in every setting.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of every random draw.")
@click.option("--max-minutes", type=POSITIVE, default=90.0, show_default=True,
              help="Stop runs whose battery is still charged after this many simulated minutes.")
@click.option("--fleet", "fleet_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A fleet file (driftlab fit-sim --out) instead of the shipped fleet.")
@click.option("--spread-seeds", type=click.IntRange(min=0), default=5, show_default=True,
              help="Seeds after --seed whose spread the report gives beside every cell (0: none).")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--quiet", "-q", is_flag=True, help="No progress and no summary.")
@_sweep_options
def reproduce_arena_cmd(ctx: click.Context, out_dir: Path, grid: str, seed: int, max_minutes: float,
                        fleet_file: Path | None, spread_seeds: int, no_figures: bool, quiet: bool,
                        seeds: tuple[int, ...] | None, jobs: int | None, scheduler: str | None, dask_local: int | None,
                        resume: bool, batch_seeds: int | None) -> None:
    """The robot experiments of thesis §4.1 and §6.2 on the virtual fleet.

    Writes motion_analysis.csv, arena.csv, passes.csv, report.md and figures/*.png;
    with --seeds, every seed as a task, and the tables and Table 6.10's conclusions over seeds.
    """
    from driftlab.reproduce import reproduce_arena, reproduce_arena_seeds

    _check_sweep(ctx, seeds, out_dir, resume)
    if seeds is not None and _given(ctx, "spread_seeds"):
        raise click.UsageError("--spread-seeds does nothing with --seeds: the sweep's intervals are over --seeds", ctx)
    from driftlab.robot.fleet import Fleet

    fleet = Fleet.load(fleet_file) if fleet_file is not None else None
    if seeds is not None:
        with _sweeping(quiet, "arena", jobs, scheduler, dask_local) as (executor, on_progress):
            outcome = reproduce_arena_seeds(out_dir, seeds, grid=grid, max_minutes=max_minutes, executor=executor,
                                            resume=resume, seeds_per_batch=batch_seeds, on_progress=on_progress,
                                            fleet=fleet)
        _done()
        _sweep_summary(outcome, quiet)
        return
    with _progress(quiet) as progress:
        reproduce_arena(out_dir, grid=grid, seed=seed, figures=not no_figures, max_minutes=max_minutes,
                        on_stage=progress.stage, on_progress=progress.advance, fleet=fleet,
                        spread_seeds=spread_seeds)
    _done()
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
@click.option("--noise", "noise_models", type=_Noise(), multiple=True, required=True, metavar="SPEC",
              help="Preset, normal:MU,SIGMA, normal:MUX,MUY:SX,SY or errors.csv (x,y in cm); "
                   "repeat, with --change-every, for a schedule.")
@click.option("--change-every", type=click.IntRange(min=1), default=None,
              help="Steps per noise segment; needed (and only allowed) with two or more --noise.")
@click.option("--learner", type=LEARNER, default="atc", show_default=True, help="The registered learner.")
@click.option("--alpha", type=_Finite(min=0, max=1, min_open=True), default=None,
              help="Step size in (0, 1] of aia/iam (default 0.5 / 0.1).")
@click.option("--training-size", type=click.IntRange(min=1), default=None, help="ATC memory size |M| (default 30).")
@click.option("--periodic", is_flag=True, help="ATC recomputes every |M| errors (thesis §5.2.4).")
@click.option("--steps", type=click.IntRange(min=1), default=30, show_default=True, help="Iterations per run.")
@click.option("--reps", type=click.IntRange(min=2), default=100, show_default=True, help="Repetitions (>= 2).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the disturbances.")
@click.option("--loop", type=click.Choice(["open", "closed"], case_sensitive=False), default="open",
              show_default=True, help="open: the thesis's Algorithm 1; closed: correction added to the command.")
@click.option("--feed", type=click.Choice(["raw", "residual"], case_sensitive=False), default="raw",
              show_default=True, help="Closed loop only: learn from the reconstructed raw error or the residual.")
@click.option("--out", "out_csv", type=OUT_FILE, default=None,
              help="Write each repetition's final correction to this CSV (rep, muc_x, muc_y).")
@click.pass_context
def simulate(ctx: click.Context, noise_models: tuple[Any, ...], change_every: int | None, learner: str,
             alpha: float | None, training_size: int | None, periodic: bool, steps: int, reps: int, seed: int,
             loop: str, feed: str, out_csv: Path | None) -> None:
    """Run one learner in the point-mass simulation and summarise its final correction."""
    import numpy as np

    from driftlab.learners import LEARNERS, learner_parameters, make_learner
    from driftlab.noise import Schedule
    from driftlab.output import write_text_atomic
    from driftlab.sim import simulate as run
    from driftlab.stats import summarize_corrections
    from driftlab.tables import Table

    if len(noise_models) > 1 and change_every is None:
        raise click.UsageError(f"{len(noise_models)} --noise need --change-every N (steps per noise)", ctx)
    if len(noise_models) == 1 and change_every is not None:
        raise click.UsageError("--change-every needs two or more --noise (a schedule)", ctx)
    if loop == "open" and feed == "residual":
        raise click.UsageError("--feed residual applies to --loop closed (the open loop feeds -ε)", ctx)
    params = {k: v for k, v in (("alpha", alpha), ("training_size", training_size), ("periodic", periodic or None))
              if v is not None}
    for name in params:
        if name not in learner_parameters(learner):
            takers = [n for n in LEARNERS if name in learner_parameters(n)]
            raise click.UsageError(f"--{name.replace('_', '-')} applies to {_and(takers)}, not {learner}", ctx)
    model = Schedule(list(noise_models), change_every) if len(noise_models) > 1 else noise_models[0]
    learn = make_learner(learner, **params)
    size = getattr(learn, "training_size", None)
    if isinstance(size, int) and steps < size:
        _warn(f"--steps {steps} is fewer than {learner}'s training size {size}: it is still training at the end, "
              "so its correction is 0")
    result = run(learn, model, n_steps=steps, n_reps=reps, rng=np.random.default_rng(seed), loop=loop, feed=feed)
    final = result.final_correction_cm
    mu = model.mean_at(np.array(steps - 1))
    s = summarize_corrections(final, mu, rep_axis=0)
    if out_csv is not None:
        table = Table(["rep", "muc_x", "muc_y"], [(i, *row) for i, row in enumerate(final.tolist())])
        write_text_atomic(out_csv, table.to_csv())
    _done()
    click.echo(f"{learn!r} on {model.label}, {steps} steps x {reps} repetitions, {loop} loop"
               + (f" ({feed}-fed)" if loop == "closed" else ""))
    click.echo(f"  noise mean at the last step  mu = ({mu[0]:.3f}, {mu[1]:.3f}) cm; ideal correction -mu")
    for label, v in (("muc", s.muc), ("sigma_c", s.sc), ("median", s.median), ("AE", s.ae), ("|muc + mu|", s.error)):
        click.echo(f"  {label:<12} ({v[0]:.3f}, {v[1]:.3f})")


# -------------------------------------------------------------------------------- drive
#: The options ``drive --resume`` takes (the rest of the configuration is the run's own).
DRIVE_RESUME_OPTIONS = ("resume_dir", "minutes", "quiet", "live", "live_port")


@cli.command()
@click.option("--robots", "robots_file", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="The robots file (TOML). Robots naming `virtual` run in the simulator under its rendered footage.")
@click.option("--camera", default=None, help="Camera index, video file or image folder (real robots).")
@click.option("--adapter", default=None,
              help="spherov2 adapter for real robots: ble (default) or tcp://host:port (spherov2's relay).")
@click.option("--learner", type=LEARNER, default="aia", show_default=True, help="The registered learner.")
@click.option("--floor", type=FLOOR, default="carpet", show_default=True,
              help="The floor (the learned model is kept per floor).")
@click.option("--update-distance", "update_distance", type=POSITIVE, default=50.0, show_default=True,
              help="u: px travelled between two error samples (> 0).")
@click.option("--radius", type=POSITIVE, default=50.0, show_default=True,
              help="r: a target counts as reached within r px (> 0).")
@click.option("--periodic-calibration", is_flag=True, help="Recalibrate every 6 samples at the trajectory's start.")
@click.option("--minutes", type=POSITIVE, default=60.0, show_default=True, help="Stop after this many minutes (> 0).")
@click.option("--trajectory", "trajectory_file", type=click.Path(exists=True, dir_okay=False), default=None,
              help="A trajectory CSV (x_px,y_px targets; default: the arena's).")
@click.option("--feed", type=click.Choice(["raw", "residual"], case_sensitive=False), default="raw",
              show_default=True, help="Learn from the reconstructed raw error, or the residual (the ablation).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of a virtual run.")
@click.option("--realtime", is_flag=True, help="Pace a virtual run at the camera's frame rate.")
@click.option("--out", "out_dir", type=OUT_DIR, default=None, help="The run directory (new, or empty of runs).")
@click.option("--resume", "resume_dir", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None,
              help="Continue the run in this directory with its own configuration and learned state "
                   "(--minutes more; no other option).")
@click.option("--replace-model", is_flag=True,
              help="Start robots whose stored model on this floor is another learner (or has other parameters) "
                   "afresh, overwriting it; without it that is an error.")
@click.option("--live", is_flag=True,
              help="Stream the run to Foxglove as it happens (a Foxglove WebSocket; needs driftlab[live]).")
@click.option("--live-port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="The live view's port (0: a free one).")
@click.option("--fleet", "fleet_file", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Virtual robots: a fleet file (driftlab fit-sim --out) instead of the shipped fleet.")
@click.option("--quiet", "-q", is_flag=True, help="No status lines.")
def drive(robots_file: Path | None, camera: str | None, adapter: str | None, learner: str, floor: str,
          update_distance: float, radius: float, periodic_calibration: bool, minutes: float,
          trajectory_file: str | None, feed: str, seed: int, realtime: bool, out_dir: Path | None,
          resume_dir: Path | None, replace_model: bool, live: bool, live_port: int, fleet_file: str | None,
          quiet: bool) -> None:
    """Drive robots on the arena trajectory, learning each one's error online (thesis §6).

    Calibrates each robot in turn, drives, learns, logs everything to RUN_DIR (log-*.mcap,
    passes.csv, state.json) and keeps each robot's learned model for the next run: a robot
    continues from its stored model when that is the same learner with the same parameters.
    """
    from driftlab.live.drive import DriveConfig, resume_config, run_drive

    ctx = click.get_current_context()
    if resume_dir is not None:
        others = _given(ctx, *(p.name for p in ctx.command.params if p.name not in DRIVE_RESUME_OPTIONS))
        if others:
            raise click.UsageError(f"--resume continues the run with its own configuration: {_and(others)} "
                                   "cannot be changed (only --minutes)", ctx)
        cfg = resume_config(resume_dir, minutes=minutes)
    else:
        if robots_file is None or out_dir is None:
            raise click.UsageError("drive needs --robots FILE and --out RUN_DIR (or --resume RUN_DIR)", ctx)
        cfg = DriveConfig(robots_file=str(robots_file), out_dir=str(out_dir), learner=learner, floor=floor,
                          camera=camera, update_distance_px=update_distance, radius_px=radius,
                          periodic_calibration=periodic_calibration, minutes=minutes,
                          trajectory_file=trajectory_file, seed=seed, realtime=realtime, feed=feed,
                          adapter=adapter, replace_model=replace_model, fleet_file=fleet_file)
        if fleet_file is not None:
            from driftlab.robot.fleet import Fleet

            Fleet.load(fleet_file)  # a bad fleet file: one line, before anything starts
    if _given(ctx, "live_port") and not live:
        raise click.UsageError("--live-port needs --live", ctx)
    view = None
    if live:  # before any robot connects: a port in use is an error with nothing started
        from driftlab.live.view import LiveView
        from driftlab.robots_file import load_robots_file

        view = LiveView([spec.name for spec in load_robots_file(cfg.robots_file)], port=live_port,
                        trajectory_px=_trajectory_px(cfg.trajectory_file))
        click.echo(f"driftlab: live view on {view.url} (Foxglove: Open connection, Foxglove WebSocket)", err=True)
    status = None
    if not quiet:
        from rich.console import Console
        from rich.live import Live
        from rich.text import Text

        console = Console(stderr=True)
        if console.is_terminal and not os.environ.get("CI"):
            status_live = Live(console=console, refresh_per_second=4)
            status_live.start()
            status = lambda lines: status_live.update(Text("\n".join(lines)))  # noqa: E731
    try:
        result = run_drive(cfg, resume=resume_dir is not None, on_status=status,
                           on_frame=None if view is None else view.frame)
    finally:
        if status is not None:
            status_live.stop()
        if view is not None:
            view.close()
    if not quiet:
        for name, n, p, c in zip(result.robots, result.samples, result.passes, result.correction_px):
            click.echo(f"{name}: {n} samples, {p} passes, correction ({c[0]:+.2f}, {c[1]:+.2f}) px")
        click.echo(f"stopped by {result.stopped_by} after {result.elapsed_s / 60:.1f} min; run in {cfg.out_dir}")
    if result.stopped_by in ("SIGINT", "SIGTERM"):  # the robots are stopped, the run is kept: exit as interrupted
        raise Interrupted(getattr(signal, result.stopped_by))


def _trajectory_px(trajectory_file: str | None):
    """The targets of one cycle of a drive's trajectory (the arena's by default), px."""
    from driftlab.arena.trajectory import Trajectory, default_trajectory

    return (Trajectory.from_csv(trajectory_file) if trajectory_file else default_trajectory()).targets_px


@cli.command()
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures (report.md and summary.csv only).")
def report(run_dir: Path, no_figures: bool) -> None:
    """The thesis's measures and figures from a run directory (real or virtual): report.md, summary.csv."""
    from driftlab.live.report import report_run
    from driftlab.output import check_output_dir

    if not (run_dir / "state.json").is_file():
        raise DriftlabError(f"{run_dir} is not a run directory: no state.json")
    check_output_dir(run_dir, "RUN_DIR")
    table = report_run(run_dir, figures=not no_figures)
    _done()
    click.echo(table.to_markdown())


# ---------------------------------------------------------------------------------- ros
@cli.command("ros")
@click.option("--robots", type=_RobotList(), default="GPR,WBR", show_default=True,
              help="Fleet robots to simulate, comma-separated.")
@click.option("--floor", type=FLOOR, default="carpet", show_default=True, help="The floor the robots drive on.")
@click.option("--learner", type=LEARNER, default="aia", show_default=True, help="The registered learner.")
@click.option("--minutes", type=POSITIVE, default=None, help="Stop after this many minutes (default: Ctrl-C).")
@click.option("--time-scale", type=POSITIVE, default=1.0, show_default=True,
              help="Simulated seconds per wall second (> 0).")
@click.option("--model-dir", type=OUT_DIR, default=None,
              help="Where the learners (models.sqlite) and passes.csv are kept "
                   "(default: driftlab-models in the current directory).")
def ros_cmd(robots: list[str], floor: str, learner: str, minutes: float | None, time_scale: float,
            model_dir: Path | None) -> None:
    """Run the thesis's ROS 1 node graph (tracking, sphero_main, sphero_calc, sim_sphero) with simulated robots.

    Uses the master at $ROS_MASTER_URI, or starts one. Needs Debian's ROS 1 packages:
    sudo bash tools/install-ros.sh
    """
    from driftlab.ros import run_graph

    options = {"time_scale": time_scale} | ({"model_dir": model_dir} if model_dir else {})
    out = run_graph(robots, floor, learner, duration_s=None if minutes is None else minutes * 60, **options)
    click.echo(f"stopped; learners and passes in {out}")


# -------------------------------------------------------------------------------- track
@cli.command()
@click.argument("source")
@click.option("--robots", "robots_file", type=click.Path(exists=True, dir_okay=False, path_type=Path), required=True,
              help="The robots file (TOML): each robot's name and LED colour.")
@click.option("--out", "out_csv", type=OUT_FILE, default=Path("tracks.csv"), show_default=True,
              help="The CSV written (frame, time_s, robot, x_px, y_px, status).")
@click.option("--fps", type=POSITIVE, default=None, help="Frame rate of an image folder (default 30).")
@click.option("--full-frame", is_flag=True, help="Search every frame whole (no windows around the last positions).")
@click.option("--max-frames", type=click.IntRange(min=1), default=None,
              help="Stop after this many frames (a camera runs until then).")
@click.option("--calibrate", is_flag=True,
              help="First measure each robot's colour in SOURCE's first seconds and write it to the robots file "
                   "(as calibrate-colours does).")
@click.option("--calibrate-seconds", type=POSITIVE, default=None,
              help="Seconds of footage --calibrate measures (default 2).")
@click.option("--quiet", "-q", is_flag=True, help="No progress and no summary.")
def track(source: str, robots_file: Path, out_csv: Path, fps: float | None, full_frame: bool,
          max_frames: int | None, calibrate: bool, calibrate_seconds: float | None, quiet: bool) -> None:
    """Track the robots' glowing shells in SOURCE (a camera index, a video file or a folder of images).

    The robots file needs each robot's name and colour (start_px helps); a robot with a
    measured colour signature (calibrate-colours) is looked for by it.  Writes frame, time_s,
    robot, x_px, y_px, status (ok or lost; x, y empty when lost).
    """
    from driftlab.robots_file import load_robots_file
    from driftlab.tracking import track_source

    if calibrate_seconds is not None and not calibrate:
        raise click.UsageError("--calibrate-seconds needs --calibrate", click.get_current_context())
    robots = load_robots_file(robots_file, need_link=False)
    if calibrate:
        robots = _calibrate_colours(source, robots_file, robots, fps=fps, quiet=quiet,
                                    seconds=2.0 if calibrate_seconds is None else calibrate_seconds)
    with _progress(quiet) as progress:
        n = track_source(source, robots, out_csv, fps=fps, full_frame=full_frame, max_frames=max_frames,
                         on_frame=lambda count: progress.stage(f"tracking: {count} frames")
                         if count % 10 == 0 else None)
    _done()
    if not quiet:
        click.echo(f"tracked {n} frames into {out_csv}")


# ---------------------------------------------------------------------------- fit-robot
@cli.command("fit-robot")
@click.option("--errors", "settings", type=_Setting(), multiple=True,
              help="Recorded straight-drive errors (CSV with x,y in cm, first run as reference) "
                   "for one setting, e.g. pvc:50:pvc50.csv; repeat for each setting.")
@click.option("--table", "table_robot", type=_Names(_table_robots), default=None,
              help="Fit to the thesis's Table 4.3 rows of this robot instead of recorded errors.")
@click.option("--start", "start_robot", type=_Names(_robot_names), default=None,
              help="Start from this fleet robot's parameters (default: the --table robot, else a perfect robot).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the fit's simulated runs.")
@click.option("--out", "out_json", type=OUT_FILE, default=None, help="Write the fitted robot and floors as JSON.")
@click.option("--quiet", "-q", is_flag=True, help="No progress.")
@click.pass_context
def fit_robot_cmd(ctx: click.Context, settings: tuple[tuple[str, int, Any], ...], table_robot: str | None,
                  start_robot: str | None, seed: int, out_json: Path | None, quiet: bool) -> None:
    """Fit a robot's parameters to straight-drive errors (thesis §4.1, Table 4.3).

    Prints each setting's fitted moments beside the target, with z = (fitted − target) /
    sampling standard deviation of the target (|z| <= 2 counts as reproduced; larger ones
    are marked *).
    """
    import dataclasses
    import json

    from driftlab.output import write_text_atomic
    from driftlab.robot.fit import FIT_TOLERANCE_Z, fit_robot, fit_robot_from_errors
    from driftlab.robot.fleet import get_robot
    from driftlab.robot.straight_drive import table_4_3

    if bool(settings) == bool(table_robot):
        raise click.UsageError("give either --errors FLOOR:DISTANCE:FILE (repeatable) or --table ROBOT", ctx)
    errors = {}
    for floor, distance, recorded in settings:
        if (floor, distance) in errors:
            raise click.UsageError(f"--errors gives {floor}:{distance} twice", ctx)
        errors[(floor, distance)] = recorded
    start = get_robot(start_robot or table_robot) if (start_robot or table_robot) else None
    with _progress(quiet) as progress:
        progress.stage("fitting")
        if table_robot:
            fit = fit_robot(table_4_3(table_robot), start, seed=seed)
        else:
            fit = fit_robot_from_errors(errors, start, seed=seed)
    if out_json is not None:
        data = {"robot": dataclasses.asdict(fit.params),
                "floors": {name: dataclasses.asdict(f) for name, f in fit.surfaces.items()}}
        write_text_atomic(out_json, json.dumps(data, indent=2) + "\n")
    _done()

    def z(values: Any) -> str:
        return "(" + ", ".join(f"{v:+.1f}" + ("*" if abs(v) > FIT_TOLERANCE_Z else "") for v in values) + ")"

    click.echo("setting        target mean    fitted mean    z            target std     fitted std     z")
    for row in fit.rows:
        target, fitted = row.target, row
        click.echo(f"{row.floor:>6} {row.distance_cm:>3} cm  ({target.mean_cm[0]:5.2f}, {target.mean_cm[1]:5.2f})"
                   f"  ({fitted.mean_cm[0]:5.2f}, {fitted.mean_cm[1]:5.2f})  {z(row.z_mean):<12}"
                   f" ({target.std_cm[0]:5.2f}, {target.std_cm[1]:5.2f})"
                   f"  ({fitted.std_cm[0]:5.2f}, {fitted.std_cm[1]:5.2f})  {z(row.z_std)}")
    if not all(row.within_tolerance for row in fit.rows):
        click.echo(f"* |z| > {FIT_TOLERANCE_Z:g}: that moment is not reproduced within twice its sampling error")
    click.echo(f"rcs_drift_deg_min = {fit.params.rcs_drift_deg_min:.4f}; "
               + "; ".join(f"{name}: kick {f.start_kick_deg:.2f} deg, grip {f.grip_delay_s:.4f} s, slip {f.slip_sd:.4f}"
                           for name, f in fit.surfaces.items()))


# ------------------------------------------------------------------------------- models
@cli.group()
def models() -> None:
    """The learned models kept between runs (one per robot and floor; $DRIFTLAB_HOME/models.sqlite)."""


def _store_path() -> Path:
    from driftlab.model_store import default_store_path

    return default_store_path()


def _existing_store() -> Any:
    """The model store, or None when there is none yet (reading never creates one)."""
    from driftlab.model_store import ModelStore

    path = _store_path()
    return ModelStore(path) if path.is_file() else None


@models.command("list")
def models_list() -> None:
    """List the stored models."""
    store = _existing_store()
    rows = [] if store is None else store.list()
    if not rows:
        click.echo(f"no models in {_store_path()}")
        return
    click.echo(f"{'robot':<8} {'floor':<8} {'learner':<8} {'samples':>7}  {'correction':<28}  updated")
    for m in rows:
        click.echo(f"{m.robot:<8} {m.floor:<8} {m.learner:<8} {m.samples:7d}  {_stored_correction(m):<28}  {m.updated}")


def _stored_correction(model: Any) -> str:
    """A stored model's correction in its own units: an offset learner's ``(x, y) px``; a transform
    learner's (heading) turn ``δθ`` in rad and gain excess ``k − 1`` (the two numbers the store keeps)."""
    try:
        kind = model.learner_object().correction_kind
    except DriftlabError:  # a model saved by another version: show the numbers as stored
        kind = "offset"
    a, b = model.correction_px
    return f"turn {a:+.4f} rad, k-1 {b:+.4f}" if kind == "transform" else f"({a:+.2f}, {b:+.2f}) px"


@models.command("show")
@click.argument("robot")
@click.argument("floor")
def models_show(robot: str, floor: str) -> None:
    """Print one model (learner, parameters, state) as JSON."""
    import json

    store = _existing_store()
    model = None if store is None else store.get(robot, floor)
    if model is None:
        raise DriftlabError(f"no model for {robot} on {floor}")
    click.echo(json.dumps(model.state, indent=2))


@models.command("delete")
@click.argument("robot")
@click.argument("floor", required=False)
def models_delete(robot: str, floor: str | None) -> None:
    """Delete a robot's model on FLOOR (or on every floor)."""
    store = _existing_store()
    n = 0 if store is None else store.delete(robot, floor)
    if n == 0:
        raise DriftlabError(f"no model for {robot}" + (f" on {floor}" if floor else ""))
    click.echo(f"deleted {n} model(s) of {robot}")


@cli.command("learners")
def learners_cmd() -> None:
    """List the registered learners, their parameters with the defaults, and what each does."""
    from driftlab.learners import LEARNERS

    rows = []
    for name, cls in LEARNERS.items():
        try:
            params = ", ".join(f"{k}={v!r}" for k, v in cls().params().items()) or "-"
        except Exception:  # a registered learner without defaults: name its parameters only
            params = ", ".join(list(inspect.signature(cls.__init__).parameters)[1:]) or "-"
        rows.append((name, params, _first_sentence(cls.__doc__ or "")))
    width = max(len(r[1]) for r in rows) if rows else 0
    click.echo(f"{'name':<8} {'parameters (defaults)':<{width}}  rule")
    for name, params, rule in rows:
        click.echo(f"{name:<8} {params:<{width}}  {rule}")


def _first_sentence(doc: str) -> str:
    """A docstring's first sentence as plain text: ``x`` → x, :role:`x` → x.

    A sentence ends at a full stop followed by an upper-case letter or the paragraph's end
    (so "Eq. 4.5" and "e.g. the" do not end it).
    """
    import re

    paragraph = " ".join(inspect.cleandoc(doc).split("\n\n")[0].split())
    text = re.sub(r":[a-z:]+:`~?([^`]*)`", r"\1", paragraph)
    text = re.sub(r"``([^`]*)``", r"\1", text)
    text = re.sub(r"`([^`]*)`", r"\1", text)
    match = re.search(r"\.(?=\s+[A-Z(]|$)", text)
    return text[: match.end()] if match else text


# ------------------------------------------------------------------------------- render
class _NumberList(click.ParamType):
    """Comma-separated finite numbers, e.g. ``15,-20,18``."""

    name = "X[,X...]"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, tuple):
            return value
        try:
            numbers = tuple(float(v) for v in str(value).split(","))
        except ValueError:
            numbers = ()
        if not numbers or not all(math.isfinite(v) for v in numbers):
            self.fail(f"{value!r}: expected comma-separated finite numbers", param, ctx)
        return numbers


@cli.command("render")
@click.option("--robots", "robots_file", type=click.Path(exists=True, dir_okay=False, path_type=Path), required=True,
              help="The robots file (TOML): names, LED colours, and the fleet robot each virtual one moves like.")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help="A video file (.mp4 or .avi), or else a folder for one PNG per frame.")
@click.option("--seconds", type=POSITIVE, default=20.0, show_default=True, help="Length of the footage, s.")
@click.option("--fps", type=POSITIVE, default=15.0, show_default=True, help="The camera's frame rate, frames/s.")
@click.option("--floor", type=FLOOR, default="carpet", show_default=True, help="The floor the robots drive on.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the robots, their start headings and the camera.")
@click.option("--truth", "truth_csv", type=OUT_FILE, default=None,
              help="The ground truth CSV (frame, time_s, robot, x_px, y_px, visible) "
                   "[default: OUT's name with .truth.csv for a video, truth.csv inside a folder].")
@click.option("--hue-shift", type=_NumberList(), default=None,
              help="Each LED's hue off its colour, degrees: one value, or one per robot (e.g. 15,-20,18).")
@click.option("--white-balance", type=_NumberList(), default=None,
              help="The camera's R,G,B gains, e.g. 1.15,1,0.8 (warm).")
@click.option("--core-blowout", type=_Finite(min=0, max=1, max_open=True), default=0.0,
              help="Radius of each LED's overexposed white core, a fraction of the shell's, in [0, 1).")
@click.option("--vignetting", type=_Finite(min=0, max=1, max_open=True), default=0.0,
              help="Uneven light: brightness lost at the image corners, in [0, 1).")
@click.option("--quiet", "-q", is_flag=True, help="No progress and no summary.")
def render_cmd(robots_file: Path, out: Path, seconds: float, fps: float, floor: str, seed: int,
               truth_csv: Path | None, hue_shift: tuple[float, ...] | None, white_balance: tuple[float, ...] | None,
               core_blowout: float, vignetting: float, quiet: bool) -> None:
    """Render test footage of the robots driving the arena trajectory, with its ground truth.

    For `driftlab track` (which should find every robot within a pixel or two of the truth)
    and as the --camera of `driftlab drive`.  The robots calibrate, then drive, spread along
    the trajectory, under the simulated overhead camera (1600 x 1200 px, 4 px/cm).
    """
    from driftlab.camera.footage import is_video_path
    from driftlab.robots_file import load_robots_file
    from driftlab.tracking.synthetic import render_driving

    robots = load_robots_file(robots_file, need_link=False)
    ctx = click.get_current_context()
    if hue_shift is not None and len(hue_shift) not in (1, len(robots)):
        raise click.BadParameter(f"{len(hue_shift)} values: expected 1 or one per robot ({len(robots)})", ctx,
                                 param_hint="'--hue-shift'")
    if white_balance is not None and len(white_balance) != 3:
        raise click.BadParameter(f"{len(white_balance)} values: expected 3 (R,G,B)", ctx,
                                 param_hint="'--white-balance'")
    effects = {"core_blowout": core_blowout, "vignetting": vignetting}
    if hue_shift is not None:
        effects["hue_shift_deg"] = hue_shift[0] if len(hue_shift) == 1 else list(hue_shift)
    if white_balance is not None:
        effects["white_balance_rgb"] = white_balance
    if truth_csv is None:
        truth_csv = out.with_name(out.stem + ".truth.csv") if is_video_path(out) else out / "truth.csv"
    total = max(1, round(seconds * fps))
    with _progress(quiet) as progress:
        progress.stage("rendering")
        n = render_driving(robots, out, seconds=seconds, seed=seed, truth_csv=truth_csv, floor=floor,
                           frame_rate_hz=fps, on_frame=lambda count: progress.advance(count / total),
                           renderer_options=effects)
    _done()
    if not quiet:
        click.echo(f"rendered {n} frames into {out}; ground truth in {truth_csv}")


# -------------------------------------------------------------------------------- bench
class _NameList(click.ParamType):
    """A comma-separated list of names from a registry (loaded on first use), each once."""

    name = "names"

    def __init__(self, load: Callable[[], Sequence[str]], what: str) -> None:
        self._load, self._what = load, what

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, list):
            return value
        choices = list(self._load())
        names = [part.strip().lower() for part in str(value).split(",")]
        if not any(names) or not all(names):
            self.fail(f"{value!r} is not a comma-separated list of {self._what} names.", param, ctx)
        for name in names:
            if name not in choices:
                self.fail(f"unknown {self._what} {name!r}; expected one of {', '.join(choices)}.", param, ctx)
        if len(set(names)) != len(names):
            self.fail(f"{value!r} names a {self._what} twice.", param, ctx)
        return names


def _scenario_names() -> list[str]:
    from driftlab.experiments.learner_bench import SCENARIOS

    return list(SCENARIOS)


@cli.group()
def bench() -> None:
    """Benchmarks that rank driftlab's parts on the same data, with confidence intervals."""


@bench.command("learners")
@click.option("--seeds", type=_SeedsOrCount(), default="100", show_default=True,
              help="Seeds per scenario: a count N (seeds 0..N-1), START:STOP (half-open) or a comma list; "
                   "at least 2 (the confidence intervals resample them).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Root of every random draw.")
@click.option("--learners", "learner_names", type=_NameList(_learner_names, "learner"), default=None,
              help="Comma-separated learners to bench [default: every registered one].")
@click.option("--scenarios", "scenario_names", type=_NameList(_scenario_names, "scenario"), default=None,
              help="Comma-separated point-mass scenarios [default: all].")
@click.option("--out", "out_dir", type=OUT_DIR, default=Path("results/learners"), show_default=True,
              help="Output directory (created; its other files are kept).")
@click.option("--arena", is_flag=True, help="Also run the arena grid (thesis Table 6.2) with every learner (minutes).")
@click.option("--arena-seeds", type=click.IntRange(min=1), default=3, show_default=True,
              help="Seeds of the arena grid (with --arena).")
@click.option("--max-minutes", type=POSITIVE, default=90.0, show_default=True,
              help="Longest simulated time of the arena batch (with --arena).")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--quiet", "-q", is_flag=True, help="No progress and no summary.")
@click.pass_context
def bench_learners_cmd(ctx: click.Context, seeds: tuple[int, ...], seed: int, learner_names: list[str] | None,
                       scenario_names: list[str] | None, out_dir: Path, arena: bool, arena_seeds: int,
                       max_minutes: float, no_figures: bool, quiet: bool) -> None:
    """Rank every learner on the point-mass scenarios (constant bias, step, ramp, heavy tails, the
    two-way straight), open and closed loop, with bootstrap confidence intervals over seeds.

    Writes leaderboard.csv (scenario, loop, learner, metric, mean, ci_low, ci_high), verdicts.csv
    (the best new learner against the best thesis learner per scenario), report.md and figures/;
    with --arena also arena_runs.csv and arena_pairs.csv.
    """
    from driftlab.reproduce import bench_learners

    given = _given(ctx, "arena_seeds", "max_minutes")
    if given and not arena:
        raise click.UsageError(f"{_and(given)} only apply with --arena", ctx)
    with _progress(quiet) as progress:
        bench_learners(out_dir, seeds=seeds, seed=seed, learners=learner_names, scenarios=scenario_names,
                       figures=not no_figures, arena=arena, arena_seeds=arena_seeds, max_minutes=max_minutes,
                       on_stage=progress.stage, on_progress=progress.advance)
    _done()
    if not quiet:
        figures = "" if no_figures else " and figures/"
        click.echo(f"wrote {out_dir}/report.md, leaderboard.csv, verdicts.csv{figures}")


# ------------------------------------------------------------------------------ fit-sim
@cli.command("fit-sim")
@click.option("--cells", "cells_csv", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A CSV of per-cell pass statistics: robot, floor, periodic, u, r, learner, mu_d, sigma_d, mae, "
                   "samples [default: the thesis's Tables 6.3, 6.4 and 6.7, unless --run is given].")
@click.option("--run", "run_dirs", type=click.Path(exists=True, file_okay=False, path_type=Path), multiple=True,
              help="A run directory of driftlab drive or the ROS nodes (its passes.csv); repeatable.")
@click.option("--fleet", "fleet_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="The starting fleet file [default: the shipped fleet].")
@click.option("--param", "params", multiple=True, metavar="[OWNER.]FIELD=LOW:HIGH",
              help="A fitted parameter and its range, e.g. command_latency_s=0.05:0.15 (shared), "
                   "GPR.heading_gain_per_s=1:3, '*.wheel_mismatch=-0.05:0.05' (each robot), "
                   "carpet.heading_noise_deg_sqrt_m=0:60 (a floor); repeatable [default: the built-in space].")
@click.option("--seeds", type=click.IntRange(min=2), default=3, show_default=True, help="Seeds per evaluation (>= 2).")
@click.option("--minutes", type=POSITIVE, default=20.0, show_default=True, help="Simulated minutes of every fit run.")
@click.option("--max-evals", type=click.IntRange(min=1), default=200, show_default=True,
              help="The most candidate evaluations (each simulates every cell with every seed).")
@click.option("--popsize", type=click.IntRange(min=0), default=0, show_default=True,
              help="Candidates per generation (0: max(6, 2 x parameters)).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the optimiser.")
@click.option("--out", "out_file", type=OUT_FILE, default=Path("fleet.json"), show_default=True,
              help="The fleet file written (JSON; reproduce arena --fleet and drive --fleet read it).")
@click.option("--quiet", "-q", is_flag=True, help="No progress.")
def fit_sim_cmd(cells_csv: Path | None, run_dirs: tuple[Path, ...], fleet_file: Path | None, params: tuple[str, ...],
                seeds: int, minutes: float, max_evals: int, popsize: int, seed: int, out_file: Path,
                quiet: bool) -> None:
    """Fit the virtual fleet's dynamics to observed pass statistics by simulation (thesis §6.2).

    Differential evolution over the chosen robot and floor parameters; every candidate is simulated
    on every target cell with --seeds seeds (common random numbers) in one vectorised batch per
    generation, and the loss scales each statistic by its seed-to-seed spread. Prints per cell and
    statistic (mu_d, sigma_d, MAE): the target, the fitted mean ± seed spread and z.
    """
    from driftlab.experiments.fit_sim import (
        DEFAULT_SPACE,
        FitParameter,
        cells_from_run_dirs,
        fit_sim,
        fit_table,
        load_cells_csv,
        thesis_cells_path,
    )
    from driftlab.robot.fleet import DEFAULT_FLEET, Fleet

    cells = []
    if cells_csv is not None or not run_dirs:
        cells += load_cells_csv(cells_csv or thesis_cells_path())
    cells += cells_from_run_dirs(run_dirs) if run_dirs else []
    fleet = Fleet.load(fleet_file) if fleet_file is not None else DEFAULT_FLEET
    space = [FitParameter.parse(p) for p in params] or list(DEFAULT_SPACE)
    with _progress(quiet) as progress:
        progress.stage(f"fit-sim: {len(cells)} cells x {seeds} seeds per candidate")
        fit = fit_sim(cells, fleet=fleet, space=space, seeds=seeds, minutes=minutes, max_evals=max_evals,
                      popsize=popsize, seed=seed, on_progress=progress.advance)
    fit.fleet.save(out_file)
    _done()
    for line in fit_table(fit):
        click.echo(line)
    click.echo(f"loss {fit.start_loss:.3f} at the start, {fit.loss:.3f} fitted ({fit.evaluations} evaluations, "
               f"seeds {', '.join(map(str, fit.seeds))}, {fit.minutes:g} min runs); z = (fitted − target) / spread")
    click.echo("fitted: " + ", ".join(f"{p.label} = {v:.4g}" for p, v in zip(fit.parameters, fit.x)))
    click.echo(f"wrote {out_file}")


# ------------------------------------------------------------------------------ virtual
@cli.group()
def virtual() -> None:
    """Virtual Spheros for any spherov2 program (no hardware)."""


@virtual.command("serve")
@click.option("--robots", "robots_file", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Robots file: one toy per robot, advertised under its bluetooth name (SM-… a Mini, "
                   "SK-… a SPRK+, Sphero-… a Sphero 2.0), starting at its start_px "
                   "(default: SK-0000 and SM-0001).")
@click.option("--port", type=click.IntRange(0, 65535), default=50004, show_default=True,
              help="TCP port (spherov2's TCP adapter default; 0: any free port).")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to listen on.")
@click.option("--floor", type=FLOOR, default="carpet", show_default=True, help="The floor the robots drive on.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the robots' noise.")
@click.option("--status", "status_file", type=OUT_FILE, default=None,
              help="JSON file rewritten ten times a second with every toy's position, heading, speed and LEDs.")
@click.option("--live", is_flag=True,
              help="Stream the toys' poses to Foxglove (WebSocket on --live-port; needs driftlab[live]).")
@click.option("--live-port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="Port of the live view's WebSocket server (with --live).")
@click.pass_context
def virtual_serve(ctx: click.Context, robots_file: Path | None, port: int, host: str, floor: str, seed: int,
                  status_file: Path | None, live: bool, live_port: int) -> None:
    """Host virtual Spheros behind spherov2's TCP relay until Ctrl-C (or SIGTERM).

    A spherov2 program reaches them with
    spherov2.adapter.tcp_adapter.get_tcp_adapter(HOST, PORT) as its adapter.
    """
    from driftlab.drivers.virtual_serve import ServedToy, default_toys, serve_virtual, toy_kind

    if robots_file is None:
        toys = default_toys()
    else:
        import numpy as np

        from driftlab.camera.model import CameraModel
        from driftlab.robot.fleet import FLEET
        from driftlab.robots_file import load_robots_file

        specs = load_robots_file(robots_file)
        missing = [spec.name for spec in specs if spec.bluetooth is None]
        if missing:
            raise DriftlabError(f"{robots_file}: robot {missing[0]!r} has no bluetooth name, "
                                "which virtual serve advertises its toy under")
        camera, fleet = CameraModel(), list(FLEET)
        toys = [ServedToy(spec.bluetooth, spec.virtual or (spec.name.upper() if spec.name.upper() in FLEET
                                                           else fleet[i % len(fleet)]),
                          tuple(camera.px_to_cm(np.array(spec.start_px))) if spec.start_px is not None
                          else (150.0 + 50.0 * i, 150.0))
                for i, spec in enumerate(specs)]

    def ready(url: str, names: list[str]) -> None:
        click.echo(f"serving {len(names)} virtual Spheros on {url}: "
                   + ", ".join(f"{name} ({toy_kind(name)})" for name in names))
        if view is not None:
            click.echo(f"live view on {view.url} (Foxglove: Open connection, Foxglove WebSocket)")
        click.echo("press Ctrl-C to stop")

    if _given(ctx, "live_port") and not live:
        raise click.UsageError("--live-port goes with --live", ctx)
    view, on_frame = None, None
    if live:
        import numpy as np

        from driftlab.camera.model import CameraModel
        from driftlab.live.view import LiveFrame, LiveView

        names, camera = [t.name for t in toys], CameraModel()
        view = LiveView(names, port=live_port)  # a port in use fails here, before anything is served

        def on_frame(state) -> None:
            positions = camera.cm_to_px(np.array([[toy.x_cm, toy.y_cm] for toy in state.toys]))
            view.frame(LiveFrame(state.time_s, names, positions, ["ok"] * len(names)))
    try:
        serve_virtual(toys, host=host, port=port, floor=floor, seed=seed, status_path=status_file, on_ready=ready,
                      on_frame=on_frame)
    finally:
        if view is not None:
            view.close()


# --------------------------------------------------------------------- calibrate-colours
def _calibrate_colours(source: str, robots_file: Path, robots: list[Any], *, seconds: float, fps: float | None,
                       quiet: bool) -> list[Any]:
    """Measure the robots' colour signatures in SOURCE's first ``seconds``, write them into
    the robots file, print them (unless quiet) and any warning; the robots with them."""
    import dataclasses
    from contextlib import closing

    from driftlab.robots_file import write_signatures
    from driftlab.tracking.calibration import calibrate_colours
    from driftlab.tracking.sources import open_source

    if not os.access(robots_file, os.W_OK) or not os.access(robots_file.absolute().parent, os.W_OK):
        raise DriftlabError(f"{robots_file}: cannot write the robots file (expected a writable file in a writable "
                            "folder: the signatures are written into it)")
    with _progress(quiet) as progress, closing(open_source(source, fps)) as frames:
        progress.stage("calibrating colours")
        result = calibrate_colours(frames, robots, seconds=seconds, source=source)
    for line in result.warnings:
        _warn(line)
    write_signatures(robots_file, {r.name: s for r, s in zip(robots, result.signatures)})
    if not quiet:
        for robot, signature, found in zip(robots, result.signatures, result.found):
            click.echo(f"{robot.name}: {signature.describe()} (in {found} of {result.frames} frames)")
        click.echo(f"signatures written to {robots_file}")
    return [dataclasses.replace(r, signature=s) for r, s in zip(robots, result.signatures)]


@cli.command("calibrate-colours")
@click.argument("source")
@click.option("--robots", "robots_file", type=click.Path(exists=True, dir_okay=False, path_type=Path), required=True,
              help="The robots file (TOML): each robot's name, colour and, where known, start_px. "
                   "The measured signatures are written into it.")
@click.option("--seconds", type=POSITIVE, default=2.0, show_default=True,
              help="Seconds of footage measured, from its start.")
@click.option("--fps", type=POSITIVE, default=None, help="Frame rate of an image folder (default 30).")
@click.option("--quiet", "-q", is_flag=True, help="No progress and no summary.")
def calibrate_colours_cmd(source: str, robots_file: Path, seconds: float, fps: float | None, quiet: bool) -> None:
    """Measure each robot's LED colour in SOURCE's first seconds (the user's own light) for the tracker.

    Every robot's LED lit, in view: robots with start_px are found near it, the others by the
    hue nearest their nominal colour.  Writes each robot's signature (hue centre and spread,
    saturation and value floors) into the robots file, keeping the rest of it; two robots
    whose colours cannot be told apart in this light are an error.
    """
    from driftlab.robots_file import load_robots_file

    robots = load_robots_file(robots_file, need_link=False)
    _calibrate_colours(source, robots_file, robots, seconds=seconds, fps=fps, quiet=quiet)
    _done()


def main(argv: list[str] | None = None) -> int:
    """Entry point (the ``driftlab`` script, ``python -m driftlab``): run the CLI and return its
    exit status — 0, 2 for bad input (one line), 130/143 when interrupted (module docstring).

    Called without ``argv`` (the process's own command line), the signal handlers stay in
    place, ignoring, until the process ends: a Ctrl-C during the interpreter's shutdown can
    neither print ``Exception ignored … KeyboardInterrupt`` nor change the status.
    """
    return cli.main(args=argv, prog_name="driftlab", standalone_mode=False, keep_handlers=argv is None)


if __name__ == "__main__":
    sys.exit(main())
