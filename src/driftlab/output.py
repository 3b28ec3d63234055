"""Writing results without ever leaving half of them behind.

:func:`staged_directory` builds an output directory in a hidden temporary sibling and
moves it into place only when everything was written; on any error the temporary
directory is removed and an existing output directory is left as it was.
"""

from __future__ import annotations

import os
import shutil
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


@contextmanager
def staged_directory(out_dir: str | Path) -> Iterator[Path]:
    """Yield a temporary directory whose contents become ``out_dir`` on success.

    If ``out_dir`` exists, files of the same names are replaced and other files are kept.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise DriftlabError(f"output {out} exists and is not a directory")
    anchor = _existing_ancestor(out.parent.absolute())
    if not os.access(anchor, os.W_OK):
        raise DriftlabError(f"cannot write into {anchor}")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=anchor))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; the result should not be
    try:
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
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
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
