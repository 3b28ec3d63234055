"""Where sphero_calc keeps what it learned: the CLI's model store and a ``passes.csv``.

Files in the model directory:

- ``models.sqlite``: the :class:`~driftlab.live.models.ModelStore` that ``driftlab drive``
  uses, one learner per (robot, floor), written after every error sample (one transaction:
  whole or not at all) — so ``driftlab models list`` shows what the ROS graph learned, with
  ``DRIFTLAB_HOME`` set to the model directory;
- ``passes.csv``: the passes of this run (thesis §6.2), columns ``robot, index, direction,
  d_px, duration_s``, rewritten through a temporary file and a rename after every pass.

:func:`save` and :func:`load_learner` are the only entry points.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from driftlab.arena import Passes
from driftlab.errors import DriftlabError
from driftlab.learners import Learner
from driftlab.live.models import ModelStore
from driftlab.output import write_text_atomic
from driftlab.tables import Table

PASS_COLUMNS = ("robot", "index", "direction", "d_px", "duration_s")


_STORES: dict[Path, ModelStore] = {}


def model_store(directory: Path) -> ModelStore:
    """The model store in ``directory`` (opened once per process)."""
    path = Path(directory).absolute() / "models.sqlite"
    if path not in _STORES:
        _STORES[path] = ModelStore(path)
    return _STORES[path]


def save(directory: Path, floor: str, learners: Mapping[str, Learner],
         passes: Mapping[str, Sequence[Passes]] | None = None) -> None:
    """Save the given robots' learners and, if given, every robot's passes (all of them)."""
    directory = Path(directory)
    for robot, learner in learners.items():
        model_store(directory).save(robot, floor, learner)
    if passes is not None:
        table = Table(PASS_COLUMNS)
        for robot, chunks in passes.items():
            for chunk in chunks:
                for row in zip(chunk.index, chunk.direction, chunk.d_px, chunk.duration_s):
                    index, direction, d_px, duration_s = row
                    table.add(robot=robot, index=int(index), direction=str(direction),
                              d_px=float(d_px), duration_s=float(duration_s))
        write_text_atomic(directory / "passes.csv", table.to_csv())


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
