"""A base for learners whose learned state is a few NumPy arrays (Kalman, Huber, CUSUM, BOCPD, heading).

Each state array has the shape ``prefix + batch_shape + suffix`` — e.g. ``(M,) + batch + (2,)``
for M filter models per axis, or ``batch + (2,)`` for one value per axis — so that one update
advances every stream at once and the hypothesis axis (models, run lengths) comes first, where
NumPy reduces over it fastest.  Subclasses declare the layout in :meth:`ArrayLearner._layout`,
fill the initial values in :meth:`ArrayLearner._initialise` and write one step,
:meth:`ArrayLearner._step`, for the streams that take an error; this base does the masking
(the step sees only the selected streams), the saving and the shape checks on loading.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable
from types import EllipsisType

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.learners.base import Learner

#: name → (prefix, suffix): the array's shape is ``prefix + batch_shape + suffix``.
Layout = dict[str, tuple[tuple[int, ...], tuple[int, ...]]]


class ArrayLearner(Learner):
    """A learner whose state is the arrays named by :meth:`_layout` (module docstring)."""

    def __init__(self) -> None:
        super().__init__()
        self._state: dict[str, np.ndarray] = {}
        self._buffers: dict[tuple[str, tuple[int, ...]], np.ndarray] = {}

    @abstractmethod
    def _layout(self) -> Layout:
        """The state arrays: name → (prefix, suffix) around the batch shape."""

    def _initialise(self, state: dict[str, np.ndarray]) -> None:  # noqa: B027 (optional hook: zeros are fine)
        """Set the initial values of freshly allocated (zero) state arrays."""

    @abstractmethod
    def _step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
              state: dict[str, np.ndarray]) -> None:
        """Take one error per stream, in place.

        Args:
            errors: ``batch + (2,)`` — only the streams that take an error (a flat batch after a mask).
            count: ``batch`` errors each stream has taken before this one.
            correction: ``batch + (2,)`` the correction, to be updated in place.
            state: the state arrays of those streams, to be updated in place.
        """

    def _work(self, name: str, shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
        """A scratch array ``name`` of ``shape`` (uninitialised), kept between steps so that a step in
        the steady state allocates nothing; a masked step (another shape) gets its own."""
        key = (name, shape)
        buffer = self._buffers.get(key)
        if buffer is None:
            if len(self._buffers) > 64:  # masks of many sizes: do not hoard
                self._buffers.clear()
            buffer = self._buffers[key] = np.empty(shape, dtype=dtype)
        return buffer

    #: The state arrays kept in another type than float64 (name → dtype).
    _dtypes: dict[str, type] = {}

    def _allocate(self, batch_shape: tuple[int, ...]) -> None:
        self._buffers = {}
        self._state = {name: np.zeros(prefix + batch_shape + suffix, dtype=self._dtypes.get(name, np.float64))
                       for name, (prefix, suffix) in self._layout().items()}
        self._initialise(self._state)

    def _update(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        self._on_streams(mask, lambda select, correction, state:
                         self._step(errors[select], self._count[select], correction, state))

    def _on_streams(self, mask: np.ndarray | None,
                    step: Callable[[np.ndarray | EllipsisType, np.ndarray, dict[str, np.ndarray]], None]) -> None:
        """Run ``step(select, correction, state)`` on the streams ``mask`` selects: with no mask on the
        learner's own arrays (``select`` is ``...``), else on copies of the selected streams'
        correction and state — contiguous, as the fused steps' vector loads need them — written back
        after it (``select`` is the mask, for the caller's per-stream inputs)."""
        if mask is None:
            step(..., self._correction, self._state)
            return
        index = {name: (slice(None),) * len(prefix) + (mask,) for name, (prefix, _) in self._layout().items()}
        state = {name: np.ascontiguousarray(self._state[name][index[name]]) for name in self._state}
        correction = self._correction[mask]
        step(mask, correction, state)
        self._correction[mask] = correction
        for name, values in state.items():
            self._state[name][index[name]] = values

    def _extra_state(self) -> dict[str, np.ndarray]:
        return dict(self._state)

    def _load_extra_state(self, state: dict[str, np.ndarray]) -> None:
        for name, current in self._state.items():
            if name not in state:
                raise DriftlabError(f"saved {self.name} learner state has no {name!r}")
            values = np.asarray(state[name], dtype=float)
            if values.shape != current.shape:
                raise DriftlabError(f"saved {self.name} {name!r} has shape {values.shape}, expected {current.shape}")
            current[...] = values
