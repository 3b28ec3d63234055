"""Disturbance models: Gaussian, empirical, scheduled, and the thesis's published presets."""

from driftlab.noise.base import NoiseModel
from driftlab.noise.empirical import Empirical, load_errors_csv
from driftlab.noise.gaussian import Gaussian
from driftlab.noise.presets import PRESETS, Preset, get_preset, parse_noise
from driftlab.noise.schedule import Schedule

__all__ = [
    "PRESETS",
    "Empirical",
    "Gaussian",
    "NoiseModel",
    "Preset",
    "Schedule",
    "get_preset",
    "load_errors_csv",
    "parse_noise",
]
