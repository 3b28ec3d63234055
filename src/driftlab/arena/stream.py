"""Passes detected frame by frame for N robots: the streaming form of
:func:`~driftlab.arena.passes.detect_passes` and :class:`~driftlab.arena.outliers.OutlierFilter`.

A live run (or a long simulated one) cannot keep every frame of every robot, so
:class:`PassStream` keeps, per robot, only what a pass needs: the cumulative path length, the
last in-region sample and whether a jump happened since.  It finds exactly the passes the
offline functions find on the whole track, with the same lengths, durations and verdicts
(``tests/test_arena_stream.py`` checks this).  :meth:`PassStream.update` runs as one loop in
:mod:`driftlab.arena.stream_kernel` unless ``DRIFTLAB_KERNEL=numpy`` (:mod:`driftlab.kernel`);
the NumPy code here is the definition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from driftlab.arena.outliers import OutlierFilter
from driftlab.arena.passes import DIRECTIONS
from driftlab.arena.trajectory import Trajectory
from driftlab.errors import DriftlabError
from driftlab.geometry import length
from driftlab.kernel import fused
from driftlab.validate import check_numbers

_DIRECTIONS = np.array(DIRECTIONS)


@dataclass(frozen=True)
class CompletedPasses:
    """The passes completed at one frame; each array has one entry per pass (k of them).

    Attributes:
        robot: ``(k,)`` robot index; index: ``(k,)`` the pass's number for that robot.
        direction: ``(k,)`` ``"m1->m2"`` or ``"m2->m1"``.
        d_px, duration_s: ``(k,)`` driven path length and duration.
        impossible: ``(k,)`` the outlier filter's verdict (a tracking jump, thesis §6.2).
    """

    robot: np.ndarray
    index: np.ndarray
    direction: np.ndarray
    d_px: np.ndarray
    duration_s: np.ndarray
    impossible: np.ndarray

    def __len__(self) -> int:
        return len(self.robot)


class PassStream:
    """Frame-by-frame pass detection for N robots between the trajectory's m1 and m2.

    Args:
        trajectory: supplies m1, m2.
        radius_px: ``r``, scalar or ``(N,)``; ``0 < r < |m2 − m1| / 2``.
        n_robots: N.
        outlier_filter: the criteria for impossible passes (default: :class:`OutlierFilter`'s).
    """

    def __init__(self, trajectory: Trajectory, radius_px: float | np.ndarray, n_robots: int,
                 outlier_filter: OutlierFilter | None = None) -> None:
        n = int(n_robots)
        half = trajectory.reference_distance_px / 2
        self.radius_px = check_numbers("radius_px", radius_px, shape=(n,), low=0.0, high=half, low_open=True,
                                       high_open=True, unit="px").copy()
        self._m = np.stack([trajectory.m1_px, trajectory.m2_px]).astype(float)
        self._filter = outlier_filter or OutlierFilter()
        # The state, packed for the fused kernel (:mod:`driftlab.arena.stream_kernel`); rows are views.
        self._ints = np.zeros((3, n), dtype=np.int64)
        self._floats = np.zeros((4, n))
        self.count = self._ints[0]
        self._region = self._ints[1]  # region of the last in-region sample (0: none yet)
        self._label = self._ints[2]  # region of the last valid sample (0: outside both)
        self._cum = self._floats[0]
        self._last_t = self._floats[1]
        self._t_at = self._floats[2]  # time and path length at the first sample of the last visit
        self._cum_at = self._floats[3]
        self._last_t[:] = np.nan
        self._last_p = np.full((n, 2), np.nan)
        self._jump = np.zeros(n, dtype=bool)  # a jump since the last visit began
        self._all_valid = np.ones(n, dtype=bool)

    def update(self, time_s: float, positions_px: np.ndarray, valid: np.ndarray | None = None) -> CompletedPasses:
        """Take one frame; return the passes it completes."""
        if fused(len(self._last_p)):
            return self._update_fused(time_s, positions_px, valid)
        p = np.asarray(positions_px, dtype=float)
        ok = np.isfinite(p).all(axis=1) if valid is None else np.asarray(valid, bool) & np.isfinite(p).all(axis=1)
        had = ok & np.isfinite(self._last_t)
        step = np.where(had, length(p - np.where(had[:, None], self._last_p, p)), 0.0)
        dt = np.where(had, time_s - np.where(had, self._last_t, time_s), 0.0)
        self._jump |= had & (step > self._filter.max_speed_px_s * dt + self._filter.jump_margin_px)
        self._cum += step
        self._last_p[ok] = p[ok]
        self._last_t[ok] = time_s

        dist = length(p[:, None, :] - self._m[None])  # (N, 2): to m1, to m2
        region = np.where(ok & (dist[:, 0] <= self.radius_px), 1, np.where(ok & (dist[:, 1] <= self.radius_px), 2, 0))
        inside = region > 0
        done = inside & (self._region > 0) & (region != self._region)
        robots = np.flatnonzero(done)
        d_px = self._cum[robots] - self._cum_at[robots]
        duration = time_s - self._t_at[robots]
        too_fast = d_px > self._filter.max_speed_px_s * duration
        out = CompletedPasses(robot=robots, index=self.count[robots].copy(),
                              direction=np.array(DIRECTIONS)[self._region[robots] - 1],
                              d_px=d_px, duration_s=duration, impossible=self._jump[robots] | too_fast)
        self.count[robots] += 1
        # A new visit begins where a valid sample lies in a region the previous one did not.
        entered = inside & (region != self._label)
        self._region[inside] = region[inside]
        self._t_at[entered] = time_s
        self._cum_at[entered] = self._cum[entered]
        self._jump[entered] = False
        self._label[ok] = region[ok]
        return out

    def frame_kernel_state(self) -> tuple:
        """The stream's packed state and criteria for :func:`driftlab.arena.stream_kernel.update_passes`
        (besides the time and the positions), its own arrays, updated in place."""
        return (self.radius_px, self._m, self._filter.max_speed_px_s, self._filter.jump_margin_px, self._ints,
                self._floats, self._last_p, self._jump)

    def _update_fused(self, time_s: float, positions_px: np.ndarray, valid: np.ndarray | None) -> CompletedPasses:
        """:meth:`update` with the fused kernel (:mod:`driftlab.arena.stream_kernel`)."""
        import driftlab.arena.stream_kernel as stream_kernel

        p = np.ascontiguousarray(positions_px, dtype=float)
        if p.shape != self._last_p.shape:
            raise DriftlabError(f"positions_px must have shape {self._last_p.shape}, got {p.shape}")
        ok = self._all_valid if valid is None else np.ascontiguousarray(valid, dtype=bool)
        robots, index, code, d_px, duration, impossible = stream_kernel.update_passes(
            float(time_s), p, ok, *self.frame_kernel_state())
        return CompletedPasses(robot=robots, index=index, direction=_DIRECTIONS[code], d_px=d_px,
                               duration_s=duration, impossible=impossible)
