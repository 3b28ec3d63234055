"""The disturbance-model contract: draw 2-D errors ``ε`` (cm) for many streams at once."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class NoiseModel(ABC):
    """A distribution of the environment's disturbance ``ε`` in cm (thesis §5, Algorithm 1).

    ``sample(rng, shape)`` returns ``shape + (2,)`` draws, x and y on the last axis.
    ``sample_steps(rng, n_steps, batch_shape)`` returns a whole run, ``(n_steps,) +
    batch_shape + (2,)``; for a stationary model that is the same as ``sample``, and a
    :class:`~driftlab.noise.schedule.Schedule` changes model between steps.
    """

    label: str

    @property
    @abstractmethod
    def mean_cm(self) -> np.ndarray:
        """Mean of the disturbance, shape ``(2,)``."""

    @property
    @abstractmethod
    def std_cm(self) -> np.ndarray:
        """Standard deviation of the disturbance per axis, shape ``(2,)``."""

    @abstractmethod
    def sample(self, rng: np.random.Generator, shape: int | tuple[int, ...] = ()) -> np.ndarray:
        """Draw ``shape + (2,)`` disturbances."""

    def sample_steps(
        self, rng: np.random.Generator, n_steps: int, batch_shape: tuple[int, ...] = (),
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """Draw a run of ``n_steps`` disturbances per stream: ``(n_steps,) + batch_shape + (2,)``.

        ``out``, if given, is filled and returned (the draws are the same as without it).
        """
        draws = self.sample(rng, (n_steps, *batch_shape))
        if out is None:
            return draws
        out[...] = draws
        return out

    def mean_at(self, steps: np.ndarray) -> np.ndarray:
        """Mean disturbance in effect at each step, shape ``steps.shape + (2,)``."""
        return np.broadcast_to(self.mean_cm, np.shape(steps) + (2,)).copy()

    def pdf(self, values_cm: np.ndarray, axis: int) -> np.ndarray:
        """Probability density of the ``axis`` component (0 = x, 1 = y) at ``values_cm``."""
        raise NotImplementedError


def as_shape(shape: int | tuple[int, ...]) -> tuple[int, ...]:
    """Normalise an int-or-tuple shape argument."""
    return (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(n) for n in shape)
