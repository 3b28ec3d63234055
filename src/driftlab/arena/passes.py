"""Passes between the measurement points: the arena experiment's samples (thesis §6.2).

A pass is one traversal from m1's target region (the circle of radius r around m1) to
m2's, or back.  It starts when the robot leaves the start region, at the last sample inside
it, and ends at the first sample inside the other region.  A robot that comes back into the
start region before reaching the other one starts afresh, so detours are not counted; the
loops beyond m1 and m2 (which leave and re-enter the same region) are no passes at all.

Samples are those of a :class:`~driftlab.arena.track.Track`: dropped frames (NaN rows) are
skipped, and the reported sample indices refer to the full track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from driftlab.arena.track import Track
from driftlab.arena.trajectory import Trajectory
from driftlab.errors import DriftlabError

DIRECTIONS = ("m1->m2", "m2->m1")
"""The two directions a pass can take."""

PASS_COLUMNS = ["robot", "floor", "periodic", "u", "r", "learner", "feed", "index", "direction", "d_px",
                "duration_s"]
"""The columns of every ``passes.csv`` driftlab writes (simulated arena, live runs, ROS): the
run's keys, then one pass."""

_ARRAY_FIELDS = ("index", "direction", "start_sample", "end_sample", "d_px", "duration_s")


@dataclass(frozen=True, eq=False)
class Passes:
    """The passes found in one robot's track, one entry per pass (n passes), in order.

    Attributes:
        index: (n,) int, the pass's number in the detection order (0, 1, …); kept through
            :meth:`select`, so a filtered set still tells which passes it holds.
        direction: (n,) str, ``"m1->m2"`` or ``"m2->m1"``.
        start_sample, end_sample: (n,) int, track indices of the last sample inside the
            start region and of the first sample inside the other region.
        d_px: (n,) float, driven path length between them in px: the sum of the steps
            along the track, not the straight-line distance (thesis §6.2).
        duration_s: (n,) float, time between them in s.
        radius_px: the target-region radius r the passes were detected with.
        reference_distance_px: |m2 − m1| of the trajectory, px (400 in the thesis).

    Arrays are stored read-only.  The two scalars travel with the passes so that the
    metrics (Eq. 6.2) always use the r and |m2 − m1| the passes were measured with.
    """

    index: np.ndarray
    direction: np.ndarray
    start_sample: np.ndarray
    end_sample: np.ndarray
    d_px: np.ndarray
    duration_s: np.ndarray
    radius_px: float
    reference_distance_px: float

    def __post_init__(self) -> None:
        dtypes = {"index": int, "direction": str, "start_sample": int, "end_sample": int}
        lengths = set()
        for name in _ARRAY_FIELDS:
            values = np.array(getattr(self, name), dtype=dtypes.get(name, float))
            if values.ndim != 1:
                raise DriftlabError(f"{name} has shape {values.shape}: expected (n,)")
            values.flags.writeable = False
            object.__setattr__(self, name, values)
            lengths.add(len(values))
        if len(lengths) > 1:
            raise DriftlabError(
                f"pass arrays have lengths {sorted(lengths)}: expected one length n for all"
            )
        unknown = set(self.direction.tolist()) - set(DIRECTIONS)
        if unknown:
            raise DriftlabError(f"direction {sorted(unknown)}: expected one of {DIRECTIONS}")
        for name in ("radius_px", "reference_distance_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise DriftlabError(f"{name} = {value}: expected a finite number > 0")

    def __len__(self) -> int:
        return len(self.index)

    def select(self, mask: np.ndarray) -> Passes:
        """The passes where the (n,) boolean ``mask`` is True, with their indices kept."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(self),):
            raise DriftlabError(f"mask has shape {mask.shape}: expected ({len(self)},)")
        arrays = {name: getattr(self, name)[mask] for name in _ARRAY_FIELDS}
        scalars = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in arrays}
        return Passes(**arrays, **scalars)


def detect_passes(track: Track, trajectory: Trajectory, radius_px: float) -> Passes:
    """All passes of one robot's ``track`` between the trajectory's m1 and m2 (§6.2).

    Args:
        track: the robot's frame times (T,) and positions (T, 2), px.
        trajectory: supplies m1, m2 and the reference distance |m2 − m1|.
        radius_px: target-region radius r, px (Table 6.1: 20 or 50); the two regions must
            not touch, so 0 < r < |m2 − m1| / 2.
    """
    reference_px = trajectory.reference_distance_px
    if not (math.isfinite(radius_px) and 0 < radius_px < reference_px / 2):
        raise DriftlabError(
            f"radius_px = {radius_px}: expected 0 < r < |m2 - m1| / 2 = {reference_px / 2:g} px"
        )
    sample, step_px, _ = track.valid_steps()
    positions = track.positions_px[sample]
    # Region of each valid sample: 0 outside both, 1 inside m1's, 2 inside m2's.
    region = np.zeros(len(sample), dtype=int)
    for label, m in ((1, trajectory.m1_px), (2, trajectory.m2_px)):
        region[np.linalg.norm(positions - m, axis=1) <= radius_px] = label

    # Consecutive in-region samples (k, l) in different regions delimit a pass:
    # k is the last sample inside the start region, l the first inside the other.
    in_region = np.flatnonzero(region)
    from_region = region[in_region[:-1]]
    crossing = from_region != region[in_region[1:]]
    first, last = in_region[:-1][crossing], in_region[1:][crossing]

    travelled_px = np.concatenate([[0.0], np.cumsum(step_px)])
    return Passes(
        index=np.arange(len(first)),
        direction=np.array(DIRECTIONS)[from_region[crossing] - 1],
        start_sample=sample[first],
        end_sample=sample[last],
        d_px=travelled_px[last] - travelled_px[first],
        duration_s=track.time_s[sample[last]] - track.time_s[sample[first]],
        radius_px=float(radius_px),
        reference_distance_px=reference_px,
    )
