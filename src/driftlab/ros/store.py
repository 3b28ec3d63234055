"""Where sphero_calc keeps what it learned: the CLI's model store and a ``passes.csv``.

Files in the model directory:

- ``models.sqlite``: the :class:`~driftlab.live.models.ModelStore` that ``driftlab drive``
  uses, one learner per (robot, floor), written after every error sample (one transaction:
  whole or not at all) — so ``driftlab models list`` shows what the ROS graph learned, with
  ``DRIFTLAB_HOME`` set to the model directory;
- ``passes.csv``: every pass (thesis §6.2) in the columns of ``driftlab drive``'s
  (``robot, floor, periodic, u, r, learner, feed, index, direction, d_px, duration_s``),
  appended and flushed pass by pass; a later run continues it.

:func:`save` and :func:`load_learner` are the only entry points.
"""

from __future__ import annotations

import csv
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from driftlab.arena.passes import PASS_COLUMNS
from driftlab.errors import DriftlabError
from driftlab.learners import Learner
from driftlab.live.models import ModelStore
from driftlab.tables import format_value



_STORES: dict[Path, ModelStore] = {}


def model_store(directory: Path) -> ModelStore:
    """The model store in ``directory`` (opened once per process)."""
    path = Path(directory).absolute() / "models.sqlite"
    if path not in _STORES:
        _STORES[path] = ModelStore(path)
    return _STORES[path]


def save(directory: Path, floor: str, learners: Mapping[str, Learner]) -> None:
    """Save the given robots' learners (one transaction each)."""
    for robot, learner in learners.items():
        model_store(Path(directory)).save(robot, floor, learner)


class PassesFile:
    """``passes.csv`` in the columns of ``driftlab drive``'s, appended and flushed pass by pass.

    ``keys`` are the run's columns before ``index``: floor, periodic, u, r, learner, feed.  A
    file already there is continued: each robot's pass ``index`` goes on from its last row.
    """

    def __init__(self, directory: Path, keys: Sequence[object]) -> None:
        self.path = Path(directory) / "passes.csv"
        self._keys = [format_value(k) for k in keys]
        rows = []
        if self.path.exists():
            with self.path.open(newline="", encoding="utf-8") as fh:
                rows = list(csv.DictReader(fh))
        self.counts = Counter(row["robot"] for row in rows)
        new = not rows
        self._file = self.path.open("a" if rows else "w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file, lineterminator="\n")
        if new:
            self._writer.writerow(PASS_COLUMNS)
            self._file.flush()

    def append(self, robot: str, index: int, direction: str, d_px: float, duration_s: float) -> None:
        self._writer.writerow([robot, *self._keys, *(format_value(v) for v in (int(index), str(direction),
                                                                              float(d_px), float(duration_s)))])
        self._file.flush()
        self.counts[robot] += 1

    def close(self) -> None:
        self._file.close()


def load_learner(directory: Path, robot: str, floor: str, learner: Learner) -> Learner:
    """The saved learner of ``robot`` on ``floor`` if there is one with ``learner``'s
    parameters, else ``learner`` itself; a saved one with other parameters raises."""
    stored = model_store(directory).get(robot, floor)
    if stored is None or stored.learner != learner.name or stored.state.get("state") is None:
        return learner
    saved = stored.learner_object()
    if saved.params() != learner.params():
        raise DriftlabError(f"the model of {robot} on {floor} in {directory} is a {saved!r}, not the {learner!r} "
                            "asked for: delete it (driftlab models delete) or ask for its parameters")
    return saved
