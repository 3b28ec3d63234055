"""The arena experiment (thesis §6.2): trajectory, passes between m1 and m2, measures."""

from driftlab.arena.metrics import PassMetrics, metrics_of, pass_metrics
from driftlab.arena.outliers import SPHERO_TOP_SPEED_PX_S, OutlierFilter
from driftlab.arena.passes import DIRECTIONS, PASS_COLUMNS, Passes, detect_passes
from driftlab.arena.track import Track
from driftlab.arena.trajectory import (
    DEFAULT_CONTROL_POINTS_PX,
    M1_PX,
    M2_PX,
    Trajectory,
    default_trajectory,
)

__all__ = [
    "DEFAULT_CONTROL_POINTS_PX",
    "DIRECTIONS",
    "M1_PX",
    "M2_PX",
    "SPHERO_TOP_SPEED_PX_S",
    "OutlierFilter",
    "PASS_COLUMNS",
    "PassMetrics",
    "Passes",
    "Track",
    "Trajectory",
    "default_trajectory",
    "detect_passes",
    "metrics_of",
    "pass_metrics",
]
