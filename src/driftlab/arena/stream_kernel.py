"""The fused form of :meth:`driftlab.arena.stream.PassStream.update` (numba): the same per
robot in one loop, every expression in the reference's order of operations; the state is the
stream's packed arrays, updated in place."""

from __future__ import annotations

import numba
import numpy as np

from driftlab.geometry_kernel import length as _length
from driftlab.geometry_kernel import within
from driftlab.kernel import JIT_OPTIONS


@numba.njit(**JIT_OPTIONS)
def update_passes(time_s, p, valid, radius, m, max_speed_px_s, jump_margin_px, ints, floats, last_p, jump):
    """One frame; returns the completed passes ``(robot, index, direction code (0: m1->m2),
    d_px, duration_s, impossible)``, one entry per pass, in robot order."""
    n = p.shape[0]
    count, region_of, label = ints[0], ints[1], ints[2]
    cum, last_t, t_at, cum_at = floats[0], floats[1], floats[2], floats[3]
    robots = np.empty(n, np.int64)
    index = np.empty(n, np.int64)
    code = np.empty(n, np.int64)
    d_px = np.empty(n)
    duration = np.empty(n)
    impossible = np.empty(n, np.bool_)
    k = 0
    for i in range(n):
        ok = valid[i] and np.isfinite(p[i, 0]) and np.isfinite(p[i, 1])
        step = 0.0
        if ok and np.isfinite(last_t[i]):
            step = _length(p[i, 0] - last_p[i, 0], p[i, 1] - last_p[i, 1])
            if step > max_speed_px_s * (time_s - last_t[i]) + jump_margin_px:
                jump[i] = True
        cum[i] += step
        region = 0
        if ok:
            last_p[i, 0], last_p[i, 1] = p[i, 0], p[i, 1]
            last_t[i] = time_s
            if within(p[i, 0] - m[0, 0], p[i, 1] - m[0, 1], radius[i]):
                region = 1
            elif within(p[i, 0] - m[1, 0], p[i, 1] - m[1, 1], radius[i]):
                region = 2
        if region > 0:
            if region_of[i] > 0 and region != region_of[i]:  # a pass completed
                robots[k], index[k], code[k] = i, count[i], region_of[i] - 1
                d_px[k] = cum[i] - cum_at[i]
                duration[k] = time_s - t_at[i]
                impossible[k] = jump[i] or d_px[k] > max_speed_px_s * duration[k]
                count[i] += 1
                k += 1
            if region != label[i]:  # a new visit begins
                t_at[i] = time_s
                cum_at[i] = cum[i]
                jump[i] = False
            region_of[i] = region
        if ok:
            label[i] = region
    return robots[:k].copy(), index[:k].copy(), code[:k].copy(), d_px[:k].copy(), duration[:k].copy(), \
        impossible[:k].copy()
