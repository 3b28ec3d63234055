"""Writing results without ever leaving half of them behind.

:func:`check_output_file` and :func:`check_output_dir` check an output path before any long
work starts (the ``driftlab`` command checks every output option through them, so a typo
costs a one-line error, not a finished computation).  :func:`staged_directory` builds an
output directory in a hidden temporary sibling and moves it into place only when everything
was written; on any error or interrupt (the command turns SIGINT and SIGTERM into an
exception, so its ``finally`` runs) the temporary directory is removed and an existing
output directory is left as it was.  :func:`write_text_atomic` writes one file through a
temporary file and a rename, with the mode a plain ``open`` would give it.
"""

from __future__ import annotations

import os
import shutil
import signal
import stat
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from driftlab.errors import DriftlabError


def _existing_ancestor(path: Path) -> Path:
    for parent in (path, *path.parents):
        if parent.exists():
            return parent
    return Path.cwd()


def _umask() -> int:
    """The process's umask, read without changing it where Linux tells (``/proc``)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    umask = os.umask(0o022)  # elsewhere: set and restore at once
    os.umask(umask)
    return umask


def check_output_file(path: str | Path, option: str = "output") -> Path:
    """``path`` as a Path if a file can be written there, else a one-line DriftlabError.

    The file may exist (it is replaced); ``path`` must not be a directory, and its folder
    must exist and be writable.  ``option`` names the path in the message (``"--out"``).
    """
    out = Path(path)
    if out.is_dir():
        raise DriftlabError(f"{option} {out} is a directory; expected a file name")
    folder = out.parent
    if not folder.exists():
        raise DriftlabError(f"{option} {out}: folder {folder} does not exist")
    if not folder.is_dir():
        raise DriftlabError(f"{option} {out}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise DriftlabError(f"{option} {out}: cannot write into {folder}")
    return out


def check_output_dir(path: str | Path, option: str = "output") -> Path:
    """``path`` as a Path if a directory can be made or written there, else a one-line DriftlabError.

    An existing directory is fine (its other files are kept); a missing one is made later
    with its parents, so its nearest existing ancestor must be a writable directory.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise DriftlabError(f"{option} {out} exists and is not a directory")
    anchor = _existing_ancestor(out.absolute())
    if not anchor.is_dir():
        raise DriftlabError(f"{option} {out}: {anchor} is not a directory")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise DriftlabError(f"{option} {out}: cannot write into {anchor}")
    return out


#: The signals a command is interrupted by (the CLI turns them into an exception).
_INTERRUPTS = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def staged_directory(out_dir: str | Path) -> Iterator[Path]:
    """Yield a temporary directory whose contents become ``out_dir`` on success.

    If ``out_dir`` exists, files of the same names are replaced and other files are kept.
    """
    out = check_output_dir(out_dir)
    anchor = _existing_ancestor(out.parent.absolute())
    # SIGINT and SIGTERM are held while the directory is made: a signal between its making and the
    # `try` that removes it would leave it behind.  One held meanwhile is raised inside the `try`.
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _INTERRUPTS)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=anchor))
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        raise
    try:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        tmp.chmod(0o777 & ~_umask())  # mkdtemp makes it private; the result should not be
        yield tmp
        out.parent.mkdir(parents=True, exist_ok=True)
        if not out.exists():
            os.replace(tmp, out)
            return
        for entry in tmp.iterdir():
            target = out / entry.name
            if target.is_dir() and entry.is_dir():
                shutil.rmtree(target)
            os.replace(entry, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename.

    The file gets the mode a plain ``open(path, "w")`` would give it: an existing file's
    own mode, else ``0o666`` less the umask (``mkstemp`` alone would make it ``0o600``).
    """
    path = Path(path)
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
    except OSError:
        mode = 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_results(out_dir: str | Path, tables: Mapping[str, object],
                  render_report: Callable[[dict[str, str] | None], str],
                  draw_figures: Callable[[Path], dict[str, str]] | None = None,
                  on_stage: Callable[[str], None] | None = None) -> Path:
    """Write an experiment's results into ``out_dir``, all or nothing: ``<name>.csv`` for each
    table (anything with ``to_csv()``), ``figures/`` if ``draw_figures`` is given (it returns
    {figure key: file name}), and ``report.md`` rendered with those figure names (or None)."""
    with staged_directory(out_dir) as tmp:
        for name, table in tables.items():
            (tmp / f"{name}.csv").write_text(table.to_csv(), encoding="utf-8")
        names = None
        if draw_figures is not None:
            (on_stage or (lambda _: None))("figures")
            names = draw_figures(tmp / "figures")
        (tmp / "report.md").write_text(render_report(names), encoding="utf-8")
    return Path(out_dir)
