"""Default: no correction, ``μ_c = 0`` (thesis §4.2) — the baseline every learner is held against."""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.learners.base import Learner


class Default(Learner):
    """No correction.  It counts the errors it is fed and never moves ``μ_c`` from 0.

    >>> Default().update([[1.0, 2.0]]).tolist()
    [[0.0, 0.0]]
    """

    name = "default"

    def params(self) -> dict[str, Any]:
        return {}

    def _allocate(self, batch_shape: tuple[int, ...]) -> None:
        pass

    def _update(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        pass

    def _update_sequence(self, errors: np.ndarray, feedback: float) -> np.ndarray:
        return np.zeros_like(errors)
