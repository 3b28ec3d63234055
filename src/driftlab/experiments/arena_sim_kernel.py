"""The fused form of the per-frame bookkeeping of :func:`driftlab.experiments.arena_sim.simulate_arena`
(numba): :func:`driftlab.experiments.arena_sim._tally` — the new calibrations, the heat map and
the orbit tracking — in one loop over the runs, every expression in the reference's order."""

from __future__ import annotations

import math

import numba
import numpy as np

from driftlab.controller.state import DRIVING
from driftlab.controller.waypoint_kernel import remainder
from driftlab.kernel import JIT_OPTIONS


@numba.njit(**JIT_OPTIONS)
def _length(x, y):
    """:func:`driftlab.geometry.length` of ``(x, y)``: ``sqrt(x² + y²)``."""
    return math.sqrt(x * x + y * y)


@numba.njit(**JIT_OPTIONS)
def tally(dt, observed, valid, ended, heat, cell_px, targets, target_index, positions, phase, calibrations,
          calibrated, orbit_s, turned, last_bearing, last_target, near_px, turn_rad, heat_run):
    """One frame of the runs not ``ended``, state updated in place; returns the runs that
    completed a calibration now.  ``heat_run`` ``(2, N)``: each run's current cell (flat index)
    and the frames counted in it not yet added to ``heat`` (:func:`flush_heat` adds the rest)."""
    n = observed.shape[0]
    rows, cols = heat.shape[1], heat.shape[2]
    new = np.empty(n, np.int64)
    k = 0
    for i in range(n):
        if calibrations[i] > calibrated[i] and not ended[i]:
            new[k] = i
            k += 1
            calibrated[i] = calibrations[i]
        if rows and valid[i] and not ended[i]:
            x, y = math.floor(observed[i, 0] / cell_px), math.floor(observed[i, 1] / cell_px)
            if 0 <= x < cols and 0 <= y < rows:
                cell = int(y) * cols + int(x)
                if cell == heat_run[0, i]:
                    heat_run[1, i] += 1
                else:
                    if heat_run[1, i]:
                        heat[i, heat_run[0, i] // cols, heat_run[0, i] % cols] += heat_run[1, i]
                    heat_run[0, i], heat_run[1, i] = cell, 1
        t = target_index[i]
        v0, v1 = targets[t, 0] - positions[i, 0], targets[t, 1] - positions[i, 1]
        if _length(v0, v1) <= near_px and phase[i] == DRIVING:
            bearing = math.atan2(v1, v0)
            if t == last_target[i] and np.isfinite(last_bearing[i]):
                turned[i] = turned[i] + abs(remainder(bearing - last_bearing[i] + math.pi, 2 * math.pi) - math.pi)
            else:
                turned[i] = 0.0
            last_bearing[i] = bearing
        else:
            turned[i] = 0.0
            last_bearing[i] = np.nan
        if turned[i] > turn_rad and not ended[i]:
            orbit_s[i] += dt
        last_target[i] = t
    return new[:k].copy()


@numba.njit(**JIT_OPTIONS)
def flush_heat(heat, heat_run):
    """Add the frames :func:`tally` has not yet added to ``heat``."""
    cols = heat.shape[2]
    for i in range(heat.shape[0]):
        if heat_run[1, i]:
            heat[i, heat_run[0, i] // cols, heat_run[0, i] % cols] += heat_run[1, i]
            heat_run[1, i] = 0
