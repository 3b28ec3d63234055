"""A schedule of noise models over steps: the changing environment (thesis §5.2.4)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.noise.base import NoiseModel, as_shape
from driftlab.validate import check_int


class Schedule(NoiseModel):
    """Noise model ``models[k]`` is in effect for ``steps_per_segment`` steps, then the next.

    The last model stays in effect after the schedule ends.  The thesis's changing
    environment is four models of 50 steps each.

    Args:
        models: the models in order (at least one).
        steps_per_segment: how many steps each model lasts (≥ 1).
    """

    def __init__(self, models: Sequence[NoiseModel], steps_per_segment: int) -> None:
        if not models:
            raise DriftlabError("a noise schedule needs at least one model")
        self.models = list(models)
        self.steps_per_segment = check_int("steps_per_segment", steps_per_segment, 1)
        self.label = " → ".join(m.label for m in self.models)

    def segment_of(self, steps: np.ndarray | int) -> np.ndarray:
        """Index of the model in effect at each (0-based) step."""
        return np.minimum(np.asarray(steps) // self.steps_per_segment, len(self.models) - 1)

    @property
    def mean_cm(self) -> np.ndarray:
        """Mean over the segments (each weighted equally)."""
        return np.mean([m.mean_cm for m in self.models], axis=0)

    @property
    def std_cm(self) -> np.ndarray:
        """Standard deviation of the mixture of the segments (each weighted equally)."""
        means = np.array([m.mean_cm for m in self.models])
        second = np.array([m.std_cm**2 for m in self.models]) + means**2
        return np.sqrt(second.mean(axis=0) - means.mean(axis=0) ** 2)

    def sample(self, rng: np.random.Generator, shape: int | tuple[int, ...] = ()) -> np.ndarray:
        """Draws from the first segment's model (a schedule is meant for :meth:`sample_steps`)."""
        return self.models[0].sample(rng, as_shape(shape))

    def sample_steps(
        self, rng: np.random.Generator, n_steps: int, batch_shape: tuple[int, ...] = (),
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        out = np.empty((n_steps, *batch_shape, 2)) if out is None else out
        segment = self.segment_of(np.arange(n_steps))
        for k, model in enumerate(self.models):
            steps = np.flatnonzero(segment == k)
            if steps.size:
                out[steps] = model.sample(rng, (steps.size, *batch_shape))
        return out

    def mean_at(self, steps: np.ndarray) -> np.ndarray:
        means = np.array([m.mean_cm for m in self.models])
        return means[self.segment_of(steps)]

    def __repr__(self) -> str:
        return f"Schedule({self.models!r}, steps_per_segment={self.steps_per_segment})"
