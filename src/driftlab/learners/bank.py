"""Several learners behind one interface: each serves its own group of robots.

A fleet (or a grid of simulated runs) often mixes learners — ATC on some robots, IAM on
others — while the controller wants one object holding every robot's correction.
:class:`LearnerBank` routes each robot's errors to its group's learner.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.learners.base import Learner


class LearnerBank:
    """``learners[g]`` learns for the robots where ``group == g``.

    Args:
        learners: one learner per group.
        group: ``(N,)`` group index of each robot.
    """

    def __init__(self, learners: Sequence[Learner], group: np.ndarray) -> None:
        self.learners = list(learners)
        self.group = np.asarray(group, dtype=int)
        if self.group.ndim != 1 or (self.group < 0).any() or (self.group >= len(self.learners)).any():
            raise DriftlabError(f"group must be (N,) indices into {len(self.learners)} learners")
        self._members = [np.flatnonzero(self.group == g) for g in range(len(self.learners))]

    @property
    def batch_shape(self) -> tuple[int, ...] | None:
        if any(learner.batch_shape is None for learner in self.learners):
            return None
        return (len(self.group),)

    def reset(self, batch_shape: int | tuple[int, ...] = ()) -> LearnerBank:
        n = batch_shape if isinstance(batch_shape, int) else int(np.prod(batch_shape))
        if n != len(self.group):
            raise DriftlabError(f"this bank serves {len(self.group)} robots, not {n}")
        for learner, members in zip(self.learners, self._members):
            learner.reset(len(members))
        return self

    @property
    def correction(self) -> np.ndarray:
        out = np.zeros((len(self.group), 2))
        for learner, members in zip(self.learners, self._members):
            out[members] = learner.correction
        return out

    def update(self, errors: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        errors = np.asarray(errors, dtype=float)
        for learner, members in zip(self.learners, self._members):
            m = None if mask is None else np.asarray(mask, bool)[members]
            if m is None or m.any():
                learner.update(errors[members], mask=m)
        return self.correction
