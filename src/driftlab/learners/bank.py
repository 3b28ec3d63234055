"""Several learners behind one interface: each serves its own group of robots.

A fleet (or a grid of simulated runs) often mixes learners — ATC on some robots, IAM on
others — while the controller wants one object holding every robot's correction.
:class:`LearnerBank` routes each robot's errors to its group's learner.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.kernel import fused
from driftlab.learners.atc import ATC
from driftlab.learners.base import Learner
from driftlab.learners.default import Default
from driftlab.learners.incremental import AIA, IAM, IncrementalAverage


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
        # One learner serving every robot in order: its arrays are the bank's, no gathering.
        self._whole = len(self.learners) == 1
        self._fused_kinds = [_FUSED_KINDS.get(type(learner)) for learner in self.learners]

    @property
    def members(self) -> list[np.ndarray]:
        """The robots each learner serves, ``learners[g]`` ↔ ``members[g]`` (indices)."""
        return list(self._members)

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
        if self._whole:
            return self.learners[0].correction
        out = np.zeros((len(self.group), 2))
        for learner, members, kind in zip(self.learners, self._members, self._fused_kinds):
            if len(members):  # (the running means' own array: no copy of it first)
                out[members] = learner._correction if kind is not None and learner.batch_shape else learner.correction
        return out

    @property
    def correction_kind(self) -> str:
        """``"offset"`` if every learner adds its correction to the command, else ``"transform"``
        (some turn and scale it: :attr:`transform_streams` says which robots)."""
        kinds = {learner.correction_kind for learner in self.learners}
        return "offset" if kinds == {"offset"} else "transform"

    @property
    def transform_streams(self) -> np.ndarray:
        """``(N,)`` True for the robots whose learner turns and scales the command."""
        out = np.zeros(len(self.group), bool)
        for learner, members in zip(self.learners, self._members):
            out[members] = learner.correction_kind == "transform"
        return out

    def apply_transform(self, vectors: np.ndarray) -> np.ndarray:
        """``(N, 2)`` the commands that make each robot move by ``vectors``: turned and scaled by
        a transform learner, unchanged for the others."""
        out = np.array(vectors, dtype=float)
        for learner, members in zip(self.learners, self._members):
            if learner.correction_kind == "transform":
                out[members] = learner.apply_transform(out[members])
        return out

    def frame_kernel_state(self) -> tuple | None:
        """Every group for :func:`driftlab.experiments.arena_sim_kernel.run_frames`: ``(kinds,
        alphas, periodic, members, corrections, counts, memories)`` — kinds 0 Default, 1 running
        mean, 2 ATC; the last four numba lists of the learners' own arrays — or None unless every
        learner is one of :data:`_FUSED_KINDS` with state for its members."""
        from numba.typed import List

        codes = {"default": 0, "incremental": 1, "atc": 2}
        if any(kind is None or learner.batch_shape != (len(members),)
               for learner, members, kind in zip(self.learners, self._members, self._fused_kinds)):
            return None
        kinds = np.array([codes[kind] for kind in self._fused_kinds], dtype=np.int64)
        alphas = np.array([float(getattr(learner, "alpha", 0.0)) for learner in self.learners])
        periodic = np.array([bool(getattr(learner, "periodic", False)) for learner in self.learners])
        memories = [learner._memory if kind == "atc" else np.zeros((0, 0, 2))
                    for learner, kind in zip(self.learners, self._fused_kinds)]
        return (kinds, alphas, periodic, List(self._members), List([learner._correction for learner in self.learners]),
                List([learner._count for learner in self.learners]), List(memories))

    def update(self, errors: np.ndarray, mask: np.ndarray | None = None,
               command: np.ndarray | None = None) -> np.ndarray:
        """Each group's errors to its learner; ``command`` (``(N, 2)``, the displacement each
        error was measured against) goes to the transform learners (:mod:`driftlab.learners.heading`).
        Returns the correction afterwards."""
        self.learn(errors, mask, command)
        return self.correction

    def learn(self, errors: np.ndarray, mask: np.ndarray | None = None, command: np.ndarray | None = None) -> None:
        """:meth:`update` without gathering the correction afterwards (the controller reads it
        once per frame anyway)."""
        errors = np.asarray(errors, dtype=float)
        mask = None if mask is None else np.asarray(mask, bool)
        command = None if command is None else np.asarray(command, dtype=float)
        fast = mask is not None and errors.shape == (len(self.group), 2) and fused(len(self.group))
        for learner, members, kind in zip(self.learners, self._members, self._fused_kinds):
            if fast and kind is not None and learner.batch_shape == (len(members),):
                _learn_fused(kind, learner, members, errors, mask)
                continue
            whole = self._whole
            m = None if mask is None else (mask if whole else mask[members])
            if m is None or m.any():
                e = errors if whole else errors[members]
                if command is not None and learner.correction_kind == "transform":
                    learner.update(e, mask=m, command=command if whole else command[members])
                else:
                    learner.update(e, mask=m)


#: The learners :meth:`LearnerBank.learn` updates with :mod:`driftlab.learners.bank_kernel` when
#: the kernels are fused: exactly these classes (a subclass may change the update).
_FUSED_KINDS = {Default: "default", IncrementalAverage: "incremental", AIA: "incremental", IAM: "incremental",
                ATC: "atc"}


def _learn_fused(kind: str, learner: Learner, members: np.ndarray, errors: np.ndarray, mask: np.ndarray) -> None:
    """One group's update with the fused kernel, on the learner's own state (it has state for
    its members); the same as ``learner.update(errors[members], mask=mask[members])``."""
    import driftlab.learners.bank_kernel as bank_kernel

    errors = np.ascontiguousarray(errors)
    if kind == "default":
        bank_kernel.count_only(learner._count, members, mask)
    elif kind == "incremental":
        bank_kernel.incremental(learner._correction, learner._count, float(learner.alpha), members, errors, mask)
    else:
        bank_kernel.atc(learner._correction, learner._count, learner._memory, bool(learner.periodic), members, errors,
                        mask)
