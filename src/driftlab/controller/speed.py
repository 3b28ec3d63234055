"""The speed law of thesis §6.1.4, Eq. 6.1."""

from __future__ import annotations

import numpy as np


def speed_law(distance_px: np.ndarray | float, min_speed: float = 10.0, max_speed: float = 60.0,
              dis_max_px: float = 200.0) -> np.ndarray:
    """Sphero speed value (0–255) for a robot ``distance_px`` from its target (Eq. 6.1).

    ``s(d) = (maxSpeed − minSpeed) / (disMax − d) · maxSpeed + minSpeed`` while it is below
    ``maxSpeed``, i.e. for ``d ≤ disMax − maxSpeed`` (140 px with the thesis's values), and
    ``maxSpeed`` beyond: continuous, ``s(0) = 25`` and ``s(140) = 60`` for the defaults
    (minSpeed 10, maxSpeed 60, disMax 200).  The robot therefore never slows below
    ``s(0)`` — "with minSpeed 10 only 25 can be reached" (§6.1.4).

    >>> speed_law([0.0, 140.0, 500.0]).tolist()
    [25.0, 60.0, 60.0]
    """
    d = np.asarray(distance_px, dtype=float)
    knee = dis_max_px - max_speed
    with np.errstate(divide="ignore"):
        ramp = (max_speed - min_speed) / (dis_max_px - np.minimum(d, knee)) * max_speed + min_speed
    return np.where(d <= knee, np.minimum(ramp, max_speed), max_speed)
