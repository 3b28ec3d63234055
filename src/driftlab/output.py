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
import secrets
import shutil
import stat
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


def _fresh_name(folder: Path, prefix: str) -> Path:
    """A name for a temporary file or directory in ``folder`` that nothing has (64 random bits).

    ``tempfile.mkdtemp`` and ``mkstemp`` make the file and then return its name, so a signal (the
    CLI turns SIGINT and SIGTERM into an exception) between the making and the ``try`` that
    removes it would leave it behind; with the name known first it is made inside that ``try``.
    (Holding the signals with ``pthread_sigmask`` would not do: in a process with other threads
    the signal is delivered to one of those, and Python runs its handler in the main thread all the
    same.)
    """
    return folder / f"{prefix}{secrets.token_hex(8)}"


@contextmanager
def staged_directory(out_dir: str | Path) -> Iterator[Path]:
    """Yield a temporary directory whose contents become ``out_dir`` on success.

    If ``out_dir`` exists, files of the same names are replaced and other files are kept.
    """
    out = check_output_dir(out_dir)
    anchor = _existing_ancestor(out.parent.absolute())
    tmp: Path | None = _fresh_name(anchor, f".{out.name}.partial-")
    try:
        try:
            os.mkdir(tmp, 0o777)  # inside the `try` that removes it (_fresh_name); the umask applies
        except FileExistsError:
            tmp = None  # another's: not ours to remove
            raise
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
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename.

    The file gets the mode a plain ``open(path, "w")`` would give it: an existing file's
    own mode, else ``0o666`` less the umask.
    """
    path = Path(path)
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
    except OSError:
        mode = 0o666 & ~_umask()
    tmp: Path | None = _fresh_name(path.parent, f".{path.name}.")
    try:
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)  # inside the `try` (_fresh_name)
        except FileExistsError:
            tmp = None  # another's: not ours to remove
            raise
        os.fchmod(fd, mode)
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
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
