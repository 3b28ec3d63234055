"""Incremental averaging of the error: AIA (thesis Eq. 4.5) and IAM (thesis Eq. 4.6).

Both are the exponentially weighted running mean ``μ_c ← μ_c + α (e − μ_c)``, with
``μ_c`` starting at 0; they differ only in ``α`` (AIA 0.5, IAM 0.1, thesis §4.2 and
Table 6.1).  After ``n`` updates with errors of mean ``m`` the expected correction is
``m (1 − (1 − α)^n)``, and its stationary standard deviation for errors of standard
deviation ``σ`` is ``σ √(α / (2 − α))``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from driftlab.learners.base import Learner
from driftlab.validate import check_fraction


class IncrementalAverage(Learner):
    """``μ_c ← μ_c + α (e − μ_c)`` (thesis Eq. 4.5/4.6).

    Args:
        alpha: step size in (0, 1]; 1 follows the last error, small values average long.

    >>> learner = IncrementalAverage(alpha=0.5)
    >>> learner.update([[4.0, -2.0]]).tolist()
    [[2.0, -1.0]]
    """

    name = "incremental"
    default_alpha: ClassVar[float | None] = None

    def __init__(self, alpha: float | None = None) -> None:
        super().__init__()
        self.alpha = check_fraction("alpha", self.default_alpha if alpha is None else alpha)

    def params(self) -> dict[str, Any]:
        return {"alpha": self.alpha}

    def _allocate(self, batch_shape: tuple[int, ...]) -> None:
        pass

    def _update(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        step = self.alpha * (errors - self._correction)
        if mask is not None:
            step *= mask[..., None]
        self._correction += step

    def _update_sequence(self, errors: np.ndarray, feedback: float) -> np.ndarray:
        """``μ_c(t) = a μ_c(t−1) + α x_t`` with ``a = 1 − α + α·feedback``: a first-order linear
        filter, two NumPy operations per step over the whole batch (faster here than
        ``scipy.signal.lfilter``, which copies a strided batch)."""
        a = 1.0 - self.alpha + self.alpha * feedback
        out = np.multiply(errors, self.alpha, order="C")
        previous, scaled = self._correction, np.empty_like(self._correction)
        for t in range(len(out)):
            np.multiply(previous, a, out=scaled)
            np.add(out[t], scaled, out=out[t])
            previous = out[t]
        if len(out):
            self._correction[...] = out[-1]
        return out


class AIA(IncrementalAverage):
    """Algorithm with Incremental Averaging, thesis Eq. 4.5: ``α = 0.5``."""

    name = "aia"
    default_alpha = 0.5


class IAM(IncrementalAverage):
    """Incremental Alpha Method, thesis Eq. 4.6: ``α = 0.1``."""

    name = "iam"
    default_alpha = 0.1
