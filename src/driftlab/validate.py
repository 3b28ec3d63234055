"""Checks of user-supplied values that several layers share (one-line errors)."""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.errors import DriftlabError


def check_int(name: str, value: Any, minimum: int) -> int:
    """Return ``value`` as an int, or raise a one-line error if it is not an int ≥ ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise DriftlabError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_fraction(name: str, value: Any) -> float:
    """Return ``value`` as a float in (0, 1], or raise a one-line error."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not 0.0 < v <= 1.0:
        raise DriftlabError(f"{name} must be a number in (0, 1], got {value!r}")
    return v
