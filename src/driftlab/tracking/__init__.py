"""Pixels in, positions out: the OpenCV tracker of real or rendered camera frames (thesis §6.1.1).

Importing this package needs OpenCV (``pip install opencv-python-headless``); ``import
driftlab`` does not.
"""

from driftlab.tracking.mapping import ArenaMapping
from driftlab.tracking.sources import open_source, track_source
from driftlab.tracking.tracker import MAX_SPEED_PX_S, Tracker, TrackResult

__all__ = ["MAX_SPEED_PX_S", "ArenaMapping", "TrackResult", "Tracker", "open_source", "track_source"]
