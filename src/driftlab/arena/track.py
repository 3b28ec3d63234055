"""One robot's observed track: frame times and tracked positions (thesis §6.1.1, §6.2).

Positions are arena pixels as the camera reports them (origin top-left, x right, y down).
A frame in which the tracker lost the robot is a row with NaN (any non-finite coordinate);
such rows are skipped, so a step joins two consecutive *valid* samples and may span several
frames.  Tracks of a fleet differ in length, so a fleet is a list of :class:`Track`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from driftlab.errors import DriftlabError


@dataclass(frozen=True, eq=False)
class Track:
    """Frame times ``time_s`` (T,) and positions ``positions_px`` (T, 2) of one robot.

    ``time_s`` must be finite and strictly increasing.  Both arrays are stored as read-only
    float copies.
    """

    time_s: np.ndarray
    positions_px: np.ndarray

    def __post_init__(self) -> None:
        time = np.array(self.time_s, dtype=float)
        positions = np.array(self.positions_px, dtype=float)
        if time.ndim != 1:
            raise DriftlabError(f"time_s has shape {time.shape}: expected (T,)")
        if positions.shape != (len(time), 2):
            raise DriftlabError(
                f"positions_px has shape {positions.shape}: expected (T, 2) = ({len(time)}, 2)"
            )
        if not np.all(np.isfinite(time)):
            raise DriftlabError("time_s contains NaN or infinity: expected finite times")
        backwards = np.flatnonzero(np.diff(time) <= 0)
        if backwards.size:
            k = backwards[0]
            raise DriftlabError(
                f"time_s[{k + 1}] = {time[k + 1]} after time_s[{k}] = {time[k]}: "
                "expected strictly increasing times"
            )
        time.flags.writeable = False
        positions.flags.writeable = False
        object.__setattr__(self, "time_s", time)
        object.__setattr__(self, "positions_px", positions)

    def __len__(self) -> int:
        return len(self.time_s)

    @property
    def valid(self) -> np.ndarray:
        """(T,) bool: True where the robot was detected (both coordinates finite)."""
        return np.all(np.isfinite(self.positions_px), axis=1)

    def valid_steps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The valid samples and the steps between consecutive ones.

        Returns:
            ``(sample, step_px, step_s)``: indices (V,) of the valid samples into the track;
            length (V − 1,) in px and duration (V − 1,) in s of each step from
            ``sample[k]`` to ``sample[k + 1]``.
        """
        sample = np.flatnonzero(self.valid)
        step_px = np.linalg.norm(np.diff(self.positions_px[sample], axis=0), axis=1)
        step_s = np.diff(self.time_s[sample])
        return sample, step_px, step_s
