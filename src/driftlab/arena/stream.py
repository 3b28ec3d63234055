"""Passes detected frame by frame for N robots: the streaming form of
:func:`~driftlab.arena.passes.detect_passes` and :class:`~driftlab.arena.outliers.OutlierFilter`.

A live run (or a long simulated one) cannot keep every frame of every robot, so
:class:`PassStream` keeps, per robot, only what a pass needs: the cumulative path length, the
last in-region sample and whether a jump happened since.  It finds exactly the passes the
offline functions find on the whole track, with the same lengths, durations and verdicts
(``tests/test_arena_stream.py`` checks this).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from driftlab.arena.outliers import OutlierFilter
from driftlab.arena.passes import DIRECTIONS
from driftlab.arena.trajectory import Trajectory
from driftlab.errors import DriftlabError
from driftlab.geometry import norm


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
        outlier_filter: the criteria for impossible passes.
    """

    def __init__(self, trajectory: Trajectory, radius_px: float | np.ndarray, n_robots: int,
                 outlier_filter: OutlierFilter = OutlierFilter()) -> None:
        n = int(n_robots)
        self.radius_px = np.broadcast_to(np.asarray(radius_px, dtype=float), (n,)).copy()
        half = trajectory.reference_distance_px / 2
        if not (np.isfinite(self.radius_px).all() and (self.radius_px > 0).all() and (self.radius_px < half).all()):
            raise DriftlabError(f"radius_px must be in (0, {half:g}) px, got {radius_px!r}")
        self._m = np.stack([trajectory.m1_px, trajectory.m2_px]).astype(float)
        self._filter = outlier_filter
        self.count = np.zeros(n, dtype=int)
        self._cum = np.zeros(n)
        self._last_p = np.full((n, 2), np.nan)
        self._last_t = np.full(n, np.nan)
        self._region = np.zeros(n, dtype=int)  # region of the last in-region sample (0: none yet)
        self._t_at = np.zeros(n)
        self._cum_at = np.zeros(n)
        self._jump = np.zeros(n, dtype=bool)  # a jump since the last in-region sample

    def update(self, time_s: float, positions_px: np.ndarray, valid: np.ndarray | None = None) -> CompletedPasses:
        """Take one frame; return the passes it completes."""
        p = np.asarray(positions_px, dtype=float)
        ok = np.isfinite(p).all(axis=1) if valid is None else np.asarray(valid, bool) & np.isfinite(p).all(axis=1)
        had = ok & np.isfinite(self._last_t)
        step = np.where(had, norm(p - np.where(had[:, None], self._last_p, p)), 0.0)
        dt = np.where(had, time_s - np.where(had, self._last_t, time_s), 0.0)
        self._jump |= had & (step > self._filter.max_speed_px_s * dt + self._filter.jump_margin_px)
        self._cum += step
        self._last_p[ok] = p[ok]
        self._last_t[ok] = time_s

        dist = norm(p[:, None, :] - self._m[None])  # (N, 2): to m1, to m2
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
        self._region[inside] = region[inside]
        self._t_at[inside] = time_s
        self._cum_at[inside] = self._cum[inside]
        self._jump[inside] = False
        return out
