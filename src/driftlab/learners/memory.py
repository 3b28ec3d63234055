"""Memory per environment: one model per floor, restored when a robot returns to a known floor.

The thesis's title is *different environments*, and its learners forget one floor while
learning the next (§5.2.4: the periodic ATC, AIA and IAM re-learn from scratch at every change).
A robot that drives from carpet onto PVC and back again should not: :class:`FloorMemory` wraps
any learner (``base``, by registry name, with ``base_params``) and keeps one copy of it per
floor label.  Each stream (robot) is on one floor at a time (:meth:`FloorMemory.set_floor`, the
floor label a run is given); its errors go to that floor's model, its correction is that
model's, and when it returns to a floor it had left, it picks up that floor's model where it
left it — not the last floor's, and not from nothing.  A floor never seen starts afresh.

**A detected change** (``detect=True``) switches floors without a label: a two-sided CUSUM
(:class:`~driftlab.learners.cusum.Cusum`, its defaults) watches each stream's errors, and when it
raises an alarm the mean ``m`` of the errors since the change (the CUSUM's new segment, ``n``
samples, noise ``σ̂`` per axis) is compared with the mean before it (an alarm whose errors are
those of before is a false one: nothing moves) and then with every other stored model of that
stream — its correction ``μ_f`` from ``n_f`` samples — by

    χ² = Σ_axes (m − μ_f)² / (σ̂² (1/n + 1/n_f))

The stream moves to the floor of the smallest ``χ²`` if it is below the 99 % point of χ² with 2
degrees of freedom (9.21: the new errors are what that floor's model expects), else to a new
floor, labelled ``detected-1``, ``detected-2``, … (an environment not seen before).  The floor
left keeps its model, to be restored when the robot returns to it.  Detection compares additive
corrections, so it needs an offset base learner.

:meth:`FloorMemory.floor_model` and :meth:`FloorMemory.restore` move one robot's model of one
floor in and out, so that :class:`~driftlab.model_store.ModelStore` keeps them between runs
(``ModelStore.save_floors`` / ``load_floors``: one stored model per robot and floor, the store's
own key).

>>> memory = FloorMemory(base="kalman").reset(1)
>>> memory.set_floor("carpet"); _ = [memory.update([[2.0, 0.0]]) for _ in range(5)]
>>> memory.set_floor("pvc"); _ = [memory.update([[-6.0, 1.0]]) for _ in range(5)]
>>> memory.set_floor("carpet"); memory.correction.round(1).tolist()      # carpet's model, as it was left
[[2.0, 0.0]]
"""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.learners.base import Learner
from driftlab.learners.registry import LEARNERS, make_learner

#: The floor of every stream before :meth:`FloorMemory.set_floor` is called.
DEFAULT_FLOOR = "default"
#: The change detector of ``detect=True`` (a registered learner, its defaults).
DETECTOR = "cusum"
#: The 99 % point of χ² with 2 degrees of freedom: below it a stored floor's model matches.
CHI2_MATCH = 9.21
#: Errors (and corrections) kept per stream: the errors since a change are averaged on both axes
#: over the alarmed axis's new segment, and the floor left is judged by its correction before the
#: change (the samples the detector needed to raise its alarm pulled it already).
HISTORY = 32
#: Samples after an alarm that must confirm it: the errors that raised it are extreme by selection
#: (a CUSUM alarm), so the change is judged on the ones after it.
CONFIRM = 4
#: Updates between two copies of the floor models' state: a floor left after a change gets its
#: state of before the change back (the newest copy at least that old; two are kept).
SNAPSHOT_EVERY = 16


class FloorMemory(Learner):
    """Any learner, kept once per floor: a robot back on a known floor gets that floor's model back.

    Args:
        base: the registry name of the learner kept per floor.
        base_params: its parameters.
    """

    name = "memory"

    def __init__(self, base: str = "huber", base_params: dict[str, Any] | None = None, detect: bool = False) -> None:
        super().__init__()
        if not isinstance(base, str) or base not in LEARNERS or base == self.name:
            choices = ", ".join(sorted(n for n in LEARNERS if n != self.name))
            raise DriftlabError(f"base must be a registered learner ({choices}), got {base!r}")
        if base_params is not None and not isinstance(base_params, dict):
            raise DriftlabError(f"base_params must be a dict of the base learner's parameters, got {base_params!r}")
        self.base = base
        self.base_params = dict(base_params or {})
        self._make = lambda: make_learner(self.base, **self.base_params)
        probe = self._make()  # validates the parameters now
        self.base_params = probe.params()
        self.correction_kind = probe.correction_kind
        if not isinstance(detect, (bool, np.bool_)):
            raise DriftlabError(f"detect must be true or false, got {detect!r}")
        self.detect = bool(detect)
        if self.detect and self.correction_kind != "offset":
            raise DriftlabError(f"detect needs an offset base learner: {base} turns and scales the command")
        self._detector: Learner | None = None
        self._alarms_seen: np.ndarray | None = None  # the detector's alarms per stream when last looked
        self._history: np.ndarray | None = None  # the last HISTORY errors, newest first
        self._history_before: np.ndarray | None = None  # the correction before each of them
        self._history_n: np.ndarray | None = None  # and the samples of the floor model behind it
        self._refs: dict[str, list[np.ndarray]] = {}  # floor → [correction, samples] when a stream left it
        self._pending: np.ndarray | None = None  # samples since an alarm not yet judged, −1: none
        self._pending_back: np.ndarray | None = None  # the change's age (samples) at the alarm
        self._steps, self._snapshots = 0, []  # updates so far; [(step, {floor: state copies})]
        self._floors: dict[str, Learner] = {}
        self._on: np.ndarray | None = None  # each stream's floor label (object array)
        self._single: str | None = None  # the one floor every stream is on, if they are

    def params(self) -> dict[str, Any]:
        return {"base": self.base, "base_params": dict(self.base_params), "detect": self.detect}

    # ------------------------------------------------------------------------- floors
    @property
    def floors(self) -> list[str]:
        """The floors with a model, in the order they were first met."""
        return list(self._floors)

    @property
    def floor(self) -> np.ndarray:
        """Each stream's floor label, ``batch`` (strings)."""
        _ = self.correction
        return self._on.copy()

    def _model(self, label: str) -> Learner:
        if label not in self._floors:
            self._floors[label] = self._make().reset(self.batch_shape)
        return self._floors[label]

    def set_floor(self, label: str | np.ndarray, mask: np.ndarray | None = None) -> None:
        """Put the streams (those of ``mask``, default all) on floor ``label`` (one label, or one
        per stream).  Each stream's correction becomes that floor's model's."""
        _ = self.correction
        labels = np.broadcast_to(np.asarray(label, dtype=object), self.batch_shape)
        if not all(isinstance(v, str) and v for v in labels.flat):
            raise DriftlabError(f"a floor label must be a non-empty string, got {label!r}")
        chosen = np.ones(self.batch_shape, bool) if mask is None else np.asarray(mask, bool)
        if chosen.shape != self.batch_shape:
            raise DriftlabError(f"mask must have shape {self.batch_shape}, got {chosen.shape}")
        self._on = np.where(chosen, labels, self._on)
        self._single = self._on.flat[0] if self._on.size and (self._on == self._on.flat[0]).all() else None
        self._sync()

    def _sync(self) -> None:
        """The correction of every stream from its floor's model."""
        if self._single is not None:  # every stream on one floor
            self._correction[...] = self._model(self._single).correction
            return
        labels = list(dict.fromkeys(self._on.flat))
        for label in labels:
            on = self._on == label
            self._correction[on] = self._model(label).correction[on]

    def floor_model(self, label: str, index: int | tuple[int, ...] = 0) -> Learner:
        """One stream's model of floor ``label``, as a learner of one stream (for the model store)."""
        if label not in self._floors:
            raise DriftlabError(f"no model of floor {label!r}; floors: {', '.join(self._floors) or 'none'}")
        model = self._floors[label].to_dict()
        one = self._make().reset(1)
        state = one.to_dict()["state"]
        for key, value in model["state"].items():
            if key == "batch_shape":
                continue
            whole = np.asarray(value)
            batch_axes = self._batch_axes(key, whole)
            picked = whole[batch_axes(index)]
            state[key] = np.expand_dims(picked, axis=batch_axes.first).tolist()
        return one.load_state(state)

    def restore(self, label: str, learner: Learner, index: int | tuple[int, ...] = 0) -> None:
        """Make ``learner`` (one stream, the base learner with the same parameters) stream
        ``index``'s model of floor ``label``."""
        if learner.name != self.base or learner.params() != self.base_params or learner.batch_shape != (1,):
            raise DriftlabError(f"a model to restore must be one stream of {self.base} {self.base_params}, "
                                f"got {learner!r} with batch {learner.batch_shape}")
        target = self._model(label)
        whole, one = target.to_dict()["state"], learner.to_dict()["state"]
        for key, value in one.items():
            if key == "batch_shape":
                continue
            full = np.array(whole[key])
            batch_axes = self._batch_axes(key, full)
            full[batch_axes(index)] = np.take(np.asarray(value), 0, axis=batch_axes.first)
            whole[key] = full.tolist()
        target.load_state(whole)
        self._sync()

    def _batch_axes(self, key: str, array: np.ndarray) -> Any:
        """An indexer for one stream of a saved state array whose batch axes follow a fixed prefix."""
        shape = self.batch_shape
        for first in range(array.ndim - len(shape) + 1):
            if array.shape[first:first + len(shape)] == shape:
                break
        else:  # pragma: no cover - every state array holds the batch
            raise DriftlabError(f"saved {self.base} state {key!r} does not hold the batch {shape}")

        def at(index: int | tuple[int, ...]) -> tuple:
            idx = index if isinstance(index, tuple) else (index,)
            return (slice(None),) * first + idx

        at.first = first  # type: ignore[attr-defined]
        return at

    # ------------------------------------------------------------------------- learning
    def _allocate(self, batch_shape: tuple[int, ...]) -> None:
        self._floors = {}
        self._on = np.full(batch_shape, DEFAULT_FLOOR, dtype=object)
        self._single = DEFAULT_FLOOR
        self._model(DEFAULT_FLOOR)
        if self.detect:
            self._detector = make_learner(DETECTOR).reset(batch_shape)
            self._alarms_seen = np.zeros(batch_shape, dtype=np.int64)
            self._history = np.zeros((HISTORY,) + batch_shape + (2,))
            self._history_before = np.zeros((HISTORY,) + batch_shape + (2,))
            self._history_n = np.zeros((HISTORY,) + batch_shape)
            self._pending = np.full(batch_shape, -1, dtype=np.int64)
            self._pending_back = np.zeros(batch_shape, dtype=np.int64)
            self._refs = {}
            self._steps, self._snapshots = 0, []

    def _update(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        if self.detect:
            self._snapshot()
            self._watch(errors, mask)
        self._learn(errors, mask)

    def _watch(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        """Feed the change detector; move each stream whose detector raised an alarm to the floor
        whose model matches the errors since the change, or to a new floor (module docstring)."""
        detector = self._detector
        assert detector is not None and self._alarms_seen is not None and self._history is not None
        # the last HISTORY errors and the corrections before them, newest first (streams that sample)
        chosen = np.ones(self.batch_shape, bool) if mask is None else mask
        for ring, value in ((self._history, errors), (self._history_before, self._correction),
                            (self._history_n, self._floor_samples())):
            rolled = np.roll(ring, 1, axis=0)
            rolled[0] = value
            ring[...] = np.where(chosen.reshape(chosen.shape + (1,) * (ring.ndim - 1 - chosen.ndim)), rolled, ring)
        detector.update(errors, mask=mask)
        alarms = detector.changes.sum(axis=-1)
        pending = self._pending  # samples since an alarm not yet judged (−1: none), and the change's age then
        alarmed = (alarms > self._alarms_seen) & (pending < 0)
        self._alarms_seen = alarms
        pending[alarmed] = 0
        self._pending_back[alarmed] = np.clip(detector.segment_samples.min(axis=-1)[alarmed], 1, HISTORY)
        pending[(pending >= 0) & chosen & ~alarmed] += 1
        noise = np.maximum(np.moveaxis(detector._state["dvar"], 0, -1) / 2.0, 1e-12)  # σ̂² = dvar / 2
        for index in map(tuple, np.argwhere(pending >= CONFIRM)):
            pending[index] = -1
            since = min(int(self._pending_back[index]) + CONFIRM, HISTORY - 1)  # the errors since the change
            before, n_before = self._history_before[(since, *index)], max(float(self._history_n[(since, *index)]), 1.0)

            def chi2(mean: np.ndarray, n_mean: float, recent: np.ndarray, n: int, index: tuple = index) -> float:
                """How far the mean ``recent`` of ``n`` errors is from ``mean`` (of ``n_mean``): χ², 2 dof."""
                return float(np.sum((recent - mean) ** 2 / (noise[index] * (1.0 / n + 1.0 / n_mean))))

            # the errors after the alarm (not those that raised it) against the floor's correction before
            # the change, not yet pulled by the samples since: those of before → a false alarm, no move
            fresh = self._history[(slice(0, CONFIRM), *index)].mean(axis=0)
            if chi2(before, n_before, fresh, CONFIRM) < CHI2_MATCH:
                continue
            here = self._on[index]
            refs = self._refs.setdefault(here, [np.zeros(self.batch_shape + (2,)), np.zeros(self.batch_shape)])
            refs[0][index], refs[1][index] = before, n_before
            best, best_chi2 = None, CHI2_MATCH
            for label, (means, counts) in self._refs.items():
                if label != here and counts[index] > 0:
                    value = chi2(means[index], float(counts[index]), fresh, CONFIRM)
                    if value < best_chi2:
                        best, best_chi2 = label, value
            if best is None:  # no stored model expects these errors: an environment not seen before
                k = 1
                while f"detected-{k}" == here or (f"detected-{k}" in self._refs
                                                   and self._refs[f"detected-{k}"][1][index] > 0):
                    k += 1
                best = f"detected-{k}"
            self._roll_back(here, index, since)
            moved = np.zeros(self.batch_shape, bool)
            moved[index] = True
            self.set_floor(best, mask=moved)
            detector.restart(moved)  # one change, whichever axis showed it first
            self._alarms_seen[index] = detector.changes[index].sum()
            self._history_before[(slice(None), *index)] = fresh  # the new floor's level
            self._history_n[(slice(None), *index)] = CONFIRM

    def _snapshot(self) -> None:
        """Every SNAPSHOT_EVERY samples, a copy of every floor model's state (the last two kept)."""
        self._steps += 1
        if self._steps % SNAPSHOT_EVERY:
            return
        copies = {label: (model._correction.copy(), model._count.copy(),
                          {k: np.array(v, copy=True) for k, v in model._extra_state().items()})
                  for label, model in self._floors.items()}
        self._snapshots = [*self._snapshots[-1:], (self._steps, copies)]

    def _roll_back(self, label: str, index: tuple, since: int) -> None:
        """Give stream ``index``'s model of floor ``label`` back its state of before the change
        (``since`` samples ago), from the newest snapshot at least that old: the samples the
        detector needed are not the floor's."""
        older = [copies for step, copies in self._snapshots if self._steps - step >= since and label in copies]
        if not older:
            return
        correction, count, extra = older[-1][label]
        model = self._floors[label]
        model._correction[index], model._count[index] = correction[index], count[index]
        live = model._extra_state()
        for key, saved in extra.items():
            at = self._batch_axes(key, saved)(index)
            live[key][at] = saved[at]
        model._load_extra_state(live)

    def _floor_samples(self) -> np.ndarray:
        """The samples each stream's current floor model has taken, ``batch``."""
        out = np.zeros(self.batch_shape)
        for label in dict.fromkeys(self._on.flat):
            on = self._on == label
            out[on] = self._model(label).count[on]
        return out

    def _learn(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        if self._single is not None:
            self._model(self._single).update(errors, mask=mask)
            self._sync()
            return
        chosen = np.ones(self.batch_shape, bool) if mask is None else mask
        for label in list(dict.fromkeys(self._on.flat)):
            on = (self._on == label) & chosen
            if on.any():
                self._model(label).update(errors, mask=on)
        self._sync()

    def apply_transform(self, vectors: np.ndarray) -> np.ndarray:
        """As the base learner's, with each stream's floor model (transform learners only)."""
        out = np.array(vectors, dtype=float)
        for label in dict.fromkeys(self._on.flat):
            on = self._on == label
            out[on] = self._model(label).apply_transform(out)[on]
        return out

    # ------------------------------------------------------------------------- saving
    def to_dict(self) -> dict[str, Any]:
        data = super().to_dict()
        if data["state"] is not None:
            data["state"]["floor"] = self._on.tolist()
            data["state"]["floors"] = {label: model.to_dict()["state"] for label, model in self._floors.items()}
            if self.detect:
                data["state"]["detector"] = self._detector.to_dict()["state"]
                data["state"]["alarms_seen"] = self._alarms_seen.tolist()
                data["state"]["pending"] = [self._pending.tolist(), self._pending_back.tolist()]
                data["state"]["history"] = [self._history.tolist(), self._history_before.tolist(),
                                            self._history_n.tolist()]
                data["state"]["references"] = {label: [means.tolist(), counts.tolist()]
                                               for label, (means, counts) in self._refs.items()}
        return data

    def load_state(self, state: dict[str, Any] | None) -> Learner:
        if state is None:
            self._correction = self._count = self._on = None
            self._floors = {}
            self._detector = self._alarms_seen = self._history = self._history_before = self._history_n = None
            self._refs = {}
            return self
        try:
            floors, on = state["floors"], state["floor"]
            if not isinstance(floors, dict):
                raise TypeError("floors must be a mapping")
            super().load_state({k: v for k, v in state.items()
                                if k not in ("floors", "floor", "detector", "alarms_seen", "history", "references",
                                              "pending")})
            if self.detect:
                self._detector = make_learner(DETECTOR).load_state(state["detector"])
                if self._detector.batch_shape != self.batch_shape:
                    raise ValueError(f"the detector holds {self._detector.batch_shape} streams")
                shape = self.batch_shape
                self._alarms_seen = np.array(state["alarms_seen"], dtype=np.int64).reshape(shape)
                pending, back = state["pending"]
                self._pending = np.array(pending, dtype=np.int64).reshape(shape)
                self._pending_back = np.array(back, dtype=np.int64).reshape(shape)
                history, history_before, history_n = state["history"]
                self._history = np.array(history, dtype=float).reshape((HISTORY,) + shape + (2,))
                self._history_before = np.array(history_before, dtype=float).reshape((HISTORY,) + shape + (2,))
                self._history_n = np.array(history_n, dtype=float).reshape((HISTORY,) + shape)
                self._refs = {str(label): [np.array(means, dtype=float).reshape(shape + (2,)),
                                           np.array(counts, dtype=float).reshape(shape)]
                              for label, (means, counts) in state["references"].items()}
            self._floors = {str(label): self._make().load_state(s) for label, s in floors.items()}
            for label, model in self._floors.items():
                if model.batch_shape != self.batch_shape:
                    raise ValueError(f"floor {label!r} holds {model.batch_shape} streams")
            self._on = np.array(on, dtype=object).reshape(self.batch_shape)
            self._single = self._on.flat[0] if self._on.size and (self._on == self._on.flat[0]).all() else None
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, DriftlabError):
                raise
            raise DriftlabError(f"saved memory learner state is malformed: {exc}") from None
        for label in dict.fromkeys(self._on.flat):
            self._model(str(label))
        self._sync()
        return self
