"""ATC, the Algorithm with Training Concept (thesis Eq. 4.4, §4.2; periodic variant §5.2.4).

The first ``T = |M|`` errors are stored in a memory ``M`` while no correction is applied
(``μ_c = 0``); then ``μ_c = mean(M)`` and it is kept.  In the *periodic* variant, used for
changing environments, the memory keeps the last ``T`` errors and ``μ_c`` is recomputed
from them whenever ``|M| mod T = 0``, i.e. after every ``T`` further errors.

The spread of the learned correction over repetitions is ``σ / √T`` for errors of standard
deviation ``σ`` (the standard error of a mean of ``T`` samples, thesis Table 5.1).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.learners.base import Learner
from driftlab.validate import check_int


class ATC(Learner):
    """Mean of the first ``training_size`` errors (or of every further block of that size).

    Args:
        training_size: ``T = |M|``, the number of errors averaged (thesis default 30).
        periodic: recompute ``μ_c`` from the last ``T`` errors after every ``T`` errors
            (thesis §5.2.4) instead of keeping the first estimate for good.

    >>> atc = ATC(training_size=2)
    >>> atc.update([[1.0, 0.0]]).tolist(), atc.update([[3.0, 2.0]]).tolist()
    ([[0.0, 0.0]], [[2.0, 1.0]])
    """

    name = "atc"

    def __init__(self, training_size: int = 30, periodic: bool = False) -> None:
        super().__init__()
        self.training_size = check_int("training_size", training_size, 1)
        if not isinstance(periodic, (bool, np.bool_)):
            raise DriftlabError(f"periodic must be true or false, got {periodic!r}")
        self.periodic = bool(periodic)
        self._memory: np.ndarray | None = None  # time-major ring: (T,) + batch_shape + (2,)

    def params(self) -> dict[str, Any]:
        return {"training_size": self.training_size, "periodic": self.periodic}

    def _allocate(self, batch_shape: tuple[int, ...]) -> None:
        self._memory = np.zeros((self.training_size,) + batch_shape + (2,))

    def _update(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        size = self.training_size
        count = self._count
        # Streams that store this error: all (periodic) or those still training.
        storing = np.ones(count.shape, bool) if self.periodic else count < size
        if mask is not None:
            storing &= mask
        if not storing.any():
            return
        slot = count % size
        if storing.all() and (count.size == 0 or (count == count.flat[0]).all()):
            self._memory[slot.flat[0]] = errors  # lock-step fast path
        else:
            index = slot[None, ..., None]
            old = np.take_along_axis(self._memory, index, axis=0)
            new = np.where(storing[None, ..., None], errors[None], old)
            np.put_along_axis(self._memory, index, new, axis=0)
        recompute = storing & ((count + 1) % size == 0)
        if recompute.all():
            self._correction[...] = self._memory.mean(axis=0)
        elif recompute.any():
            self._correction[recompute] = self._memory[:, recompute].mean(axis=0)

    def _update_sequence(self, errors: np.ndarray, feedback: float) -> np.ndarray | None:
        """Block by block: ``μ_c`` only changes when a block of ``T`` errors is complete."""
        count = self._count
        if count.size and not (count == count.flat[0]).all():
            return None  # streams out of step: one update per step
        start = int(count.flat[0]) if count.size else 0
        size, n = self.training_size, len(errors)
        out = np.zeros_like(errors)  # μ_c is 0 until the first block is complete: nothing to write
        c = self._correction.copy()
        j = 0
        while j < n:
            if not (self.periodic or start + j < size):
                if c.any():
                    out[j:] = c  # trained for good
                break
            stop = j + size - (start + j) % size  # one past the step that completes the block
            end = min(stop, n)
            block = errors[j:end] + feedback * c if feedback else errors[j:end]  # what is stored
            if c.any():
                out[j:end] = c
            if end == stop:
                if len(block) < size:  # the block began before this call: earlier errors are in memory
                    overwritten = self._memory[(start + np.arange(j, end)) % size].sum(axis=0)
                    c = self._memory.mean(axis=0) + (block.sum(axis=0) - overwritten) / size
                else:
                    c = block.mean(axis=0)
                out[stop - 1] = c
            if end > n - size:  # among the last T errors: keep them as state
                keep = max(j, n - size)
                self._memory[(start + np.arange(keep, end)) % size] = block[keep - j:]
            j = end
        self._correction[...] = c
        return out

    def _extra_state(self) -> dict[str, np.ndarray]:
        assert self._memory is not None
        return {"memory": self._memory}

    def _load_extra_state(self, state: dict[str, np.ndarray]) -> None:
        assert self._memory is not None
        memory = np.asarray(state.get("memory"), dtype=float)
        if memory.shape != self._memory.shape:
            raise DriftlabError(
                f"saved atc memory has shape {memory.shape}, expected {self._memory.shape}"
            )
        self._memory[...] = memory
