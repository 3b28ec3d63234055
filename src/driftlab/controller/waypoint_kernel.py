"""The fused form of :meth:`driftlab.controller.waypoint.Controller.update` (numba).

The NumPy phases of :class:`~driftlab.controller.waypoint.Controller` are the definition; this
module does the same per robot in two loops, split around the learner (a Python object):

1. :func:`observe_to_targets` — observe, calibrate, accumulate the sub-steps, complete the
   samples (returning what the learner is fed) and move on to the next target;
2. the caller feeds the learner the robots that sampled and reads its correction;
3. :func:`roll_commands` — every robot's heading and speed.

Moving :meth:`~driftlab.controller.waypoint.Controller._advance_targets` before the learner's
update changes nothing: it reads positions, targets and passes only.  Every expression is
written in the reference's order of operations, so the two agree to the last bit.  The state
is the controller's packed blocks (``_ints``, ``_floats``, ``_pairs``, rows named in
:mod:`driftlab.controller.waypoint`), updated in place.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from driftlab.controller.state import (
    ALIGNING,
    CALIBRATING,
    DRIVING,
    FLOAT_ROWS,
    INT_ROWS,
    KERNEL_PARAMS,
    PAIR_ROWS,
    SETTLING,
)
from driftlab.geometry_kernel import atan2, remainder, within
from driftlab.geometry_kernel import length as _length
from driftlab.kernel import JIT_OPTIONS

_U, _RADIUS, _MIN_SPEED, _MAX_SPEED, _DIS_MAX, _PERIODIC, _RECAL, _ALIGN, _CAL_SPEED, _CAL_TIME, _SETTLE, \
    _MIN_CAL, _LOST, _FEED_RAW, _SUBSTEP, _COS_STRAIGHT = range(len(KERNEL_PARAMS))
_PHASE, _TARGET, _SAMPLES, _SAMPLES_SINCE, _PASSES_SINCE, _CALIBRATIONS = range(len(INT_ROWS))
_GAMMA, _START, _LAST_SEEN, _TRAVELLED = range(len(FLOAT_ROWS))
_ORIGIN, _POSITION, _ANCHOR, _AIM, _COMMAND, _ACC_RES, _ACC_RAW, _ACC_CMD_RAW, _ACC_CMD_RES = range(len(PAIR_ROWS))
_DEG_PER_RAD = 180.0 / math.pi


@numba.njit(**JIT_OPTIONS)
def _maximum(a, b):
    """``np.maximum`` of two floats (NaN wins)."""
    return a if (a >= b or a != a) else b


@numba.njit(**JIT_OPTIONS)
def _minimum(a, b):
    """``np.minimum`` of two floats (NaN wins)."""
    return a if (a <= b or a != a) else b


@numba.njit(**JIT_OPTIONS)
def _path_add(acc, k, i, v0, v1, a0, a1):
    """``acc[k, i] += to_path_frame(v, a)``."""
    acc[k, i, 0] += v0 * a0 + v1 * a1
    acc[k, i, 1] += -v0 * a1 + v1 * a0


@numba.njit(**JIT_OPTIONS)
def observe_to_targets(time_s, pos, valid, prm, code, targets, ints, floats, pairs, one_at_a_time, path, transform):
    """Phase 1 of the module docstring; returns ``(n_sampled, sampled, residual, raw, errors,
    command, lost, u_aim)``: the samples (``errors`` what the learner is fed, 0 elsewhere;
    ``command`` what a transform learner is fed with them), the lost robots and ``u·a`` after
    the targets moved on (what a transform learner turns; both ``(0, 2)`` without one)."""
    n = pos.shape[0]
    n_targets = targets.shape[0]
    seen = np.empty(n, np.bool_)
    lost = np.empty(n, np.bool_)
    sampled = np.zeros(n, np.bool_)
    residual = np.full((n, 2), np.nan)
    raw = np.full((n, 2), np.nan)
    errors = np.zeros((n, 2))
    m = n if transform else 0
    command = np.empty((m, 2))
    u_aim = np.empty((m, 2))
    position = pairs[_POSITION]
    for i in range(n):  # _observe
        s = valid[i] and np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1])
        seen[i] = s
        if s:
            position[i, 0] = pos[i, 0]
            position[i, 1] = pos[i, 1]
            floats[_LAST_SEEN, i] = time_s
        lost[i] = time_s - floats[_LAST_SEEN, i] > prm[_LOST, code[i]]
    chosen = -1  # one at a time: the only robot that may begin, if none is busy
    if one_at_a_time:
        busy = False
        for i in range(n):
            if ints[_PHASE, i] < DRIVING and not np.isnan(floats[_START, i]):
                busy = True
        if not busy:
            for i in range(n):
                if ints[_PHASE, i] == ALIGNING and np.isnan(floats[_START, i]) and seen[i]:
                    chosen = i
                    break
    n_sampled = 0
    for i in range(n):
        c = code[i]
        p0, p1 = position[i, 0], position[i, 1]
        phase, start = ints[_PHASE, i], floats[_START, i]
        # _calibrate
        if one_at_a_time:
            begin = i == chosen
        else:
            begin = phase == ALIGNING and np.isnan(start) and seen[i]
        if begin:
            start = time_s
        if phase == ALIGNING and time_s - start >= prm[_ALIGN, c] and seen[i]:
            phase, start = CALIBRATING, time_s
            pairs[_ORIGIN, i, 0], pairs[_ORIGIN, i, 1] = p0, p1
        if phase == CALIBRATING and time_s - start >= prm[_CAL_TIME, c]:
            phase, start = SETTLING, time_s
        calibrated = False
        if phase == SETTLING and time_s - start >= prm[_SETTLE, c] and seen[i]:
            d0, d1 = p0 - pairs[_ORIGIN, i, 0], p1 - pairs[_ORIGIN, i, 1]
            if _length(d0, d1) >= prm[_MIN_CAL, c]:
                calibrated = True
                floats[_GAMMA, i] = math.atan2(d1, d0)
                ints[_CALIBRATIONS, i] += 1
                phase = DRIVING
                ints[_SAMPLES_SINCE, i] = 0
                ints[_PASSES_SINCE, i] = 0
                pairs[_ANCHOR, i, 0], pairs[_ANCHOR, i, 1] = p0, p1
                floats[_TRAVELLED, i] = 0.0
                for k in (_ACC_RES, _ACC_RAW, _ACC_CMD_RAW, _ACC_CMD_RES):
                    pairs[k, i, 0] = 0.0
                    pairs[k, i, 1] = 0.0
            else:
                phase, start = ALIGNING, np.nan
        if phase == DRIVING and seen[i] and not calibrated:
            u = prm[_U, c]
            # _accumulate
            s0, s1 = p0 - pairs[_ANCHOR, i, 0], p1 - pairs[_ANCHOR, i, 1]
            length = _length(s0, s1)
            if length >= prm[_SUBSTEP, c]:
                t = ints[_TARGET, i]
                v0, v1 = targets[t, 0] - p0, targets[t, 1] - p1
                size = _length(v0, v1)
                n0, n1 = (v0 / size, v1 / size) if size > 0 else (1.0, 0.0)
                a0, a1 = pairs[_AIM, i, 0], pairs[_AIM, i, 1]
                if a0 * n0 + a1 * n1 >= prm[_COS_STRAIGHT, c]:
                    c0, c1 = pairs[_COMMAND, i, 0], pairs[_COMMAND, i, 1]
                    if path:
                        _path_add(pairs, _ACC_RES, i, length * a0 - s0, length * a1 - s1, a0, a1)
                        _path_add(pairs, _ACC_RAW, i, length * c0 - s0, length * c1 - s1, a0, a1)
                    else:
                        pairs[_ACC_RES, i, 0] += length * a0 - s0
                        pairs[_ACC_RES, i, 1] += length * a1 - s1
                        pairs[_ACC_RAW, i, 0] += length * c0 - s0
                        pairs[_ACC_RAW, i, 1] += length * c1 - s1
                    if transform:
                        if path:
                            _path_add(pairs, _ACC_CMD_RAW, i, length * c0, length * c1, a0, a1)
                            _path_add(pairs, _ACC_CMD_RES, i, length * a0, length * a1, a0, a1)
                        else:
                            pairs[_ACC_CMD_RAW, i, 0] += length * c0
                            pairs[_ACC_CMD_RAW, i, 1] += length * c1
                            pairs[_ACC_CMD_RES, i, 0] += length * a0
                            pairs[_ACC_CMD_RES, i, 1] += length * a1
                    floats[_TRAVELLED, i] += length
                pairs[_ANCHOR, i, 0], pairs[_ANCHOR, i, 1] = p0, p1
            # _sample
            travelled = floats[_TRAVELLED, i]
            if travelled >= u:
                sampled[i] = True
                n_sampled += 1
                scale = u / travelled
                for j in range(2):
                    residual[i, j] = pairs[_ACC_RES, i, j] * scale
                    raw[i, j] = pairs[_ACC_RAW, i, j] * scale
                    errors[i, j] = raw[i, j] if prm[_FEED_RAW, c] != 0.0 else residual[i, j]
                if transform:
                    per_u = u / _maximum(travelled, 1e-12)
                    k = _ACC_CMD_RAW if prm[_FEED_RAW, c] != 0.0 else _ACC_CMD_RES
                    for j in range(2):
                        command[i, j] = pairs[k, i, j] * per_u
                        pairs[_ACC_CMD_RAW, i, j] = 0.0
                        pairs[_ACC_CMD_RES, i, j] = 0.0
                ints[_SAMPLES, i] += 1
                ints[_SAMPLES_SINCE, i] += 1
                floats[_TRAVELLED, i] = 0.0
                for j in range(2):
                    pairs[_ACC_RES, i, j] = 0.0
                    pairs[_ACC_RAW, i, j] = 0.0
            elif transform:
                command[i, 0], command[i, 1] = u * 1.0, u * 0.0
            # _advance_targets
            t = ints[_TARGET, i]
            if within(targets[t, 0] - p0, targets[t, 1] - p1, prm[_RADIUS, c]):
                t = (t + 1) % n_targets
                ints[_TARGET, i] = t
                if prm[_PERIODIC, c] != 0.0 and t == 0 and ints[_PASSES_SINCE, i] >= prm[_RECAL, c]:
                    phase, start = ALIGNING, np.nan
        elif transform:
            u = prm[_U, c]
            command[i, 0], command[i, 1] = u * 1.0, u * 0.0
        ints[_PHASE, i], floats[_START, i] = phase, start
        if transform:  # u·a toward the (new) target, as _roll_commands computes it
            u = prm[_U, c]
            t = ints[_TARGET, i]
            v0, v1 = targets[t, 0] - p0, targets[t, 1] - p1
            size = _length(v0, v1)
            a0, a1 = (v0 / size, v1 / size) if size > 0 else (1.0, 0.0)
            u_aim[i, 0], u_aim[i, 1] = u * a0, u * a1
    return n_sampled, sampled, residual, raw, errors, command, lost, u_aim


@numba.njit(**JIT_OPTIONS)
def roll_commands(prm, code, targets, ints, floats, pairs, correction, transformed, streams, lost, path, transform):
    """Phase 3 of the module docstring: ``(heading_deg_cw, speed)``, both ``(N,)``;
    ``transformed`` is the transform learner's turn of ``u·a`` for the ``streams`` it serves."""
    n = ints.shape[1]
    heading = np.empty(n)
    speed = np.empty(n)
    # The direction to the target and its distance first, and the headings' angles last, in loops
    # of their own (they vectorise): in the loop of the rest they were chains too long to overlap.
    aim = np.empty((3, n))
    forward = np.zeros((2, n))
    position = pairs[_POSITION]
    target = ints[_TARGET]
    for i in range(n):
        t = target[i]
        aim[0, i] = targets[t, 0] - position[i, 0]
        aim[1, i] = targets[t, 1] - position[i, 1]
    for i in range(n):
        v0, v1 = aim[0, i], aim[1, i]
        distance = _length(v0, v1)
        aim[2, i] = distance
        aim[0, i], aim[1, i] = (v0 / distance, v1 / distance) if distance > 0 else (1.0, 0.0)
    for i in range(n):
        c = code[i]
        p0, p1 = pairs[_POSITION, i, 0], pairs[_POSITION, i, 1]
        phase = ints[_PHASE, i]
        if phase == DRIVING:
            a0, a1, distance = aim[0, i], aim[1, i], aim[2, i]
            w0, w1 = correction[i, 0], correction[i, 1]
            if path:
                mu0, mu1 = w0 * a0 - w1 * a1, w0 * a1 + w1 * a0
            else:
                mu0, mu1 = w0, w1
            u = prm[_U, c]
            if transform and streams[i]:
                mu0, mu1 = transformed[i, 0] - u * a0, transformed[i, 1] - u * a1
            if not within(mu0, mu1, u):  # the cap; below it min(1, u / max(|μ|, 1e-12)) is exactly 1
                cap = _minimum(1.0, u / _maximum(_length(mu0, mu1), 1e-12))
                mu0, mu1 = mu0 * cap, mu1 * cap
            f0, f1 = u * a0 + mu0, u * a1 + mu1
            # speed_law(distance), clamped to max_speed
            max_speed, dis_max = prm[_MAX_SPEED, c], prm[_DIS_MAX, c]
            if distance <= dis_max - max_speed:
                law = _minimum((max_speed - prm[_MIN_SPEED, c]) / (dis_max - distance) * max_speed
                               + prm[_MIN_SPEED, c], max_speed)
            else:
                law = max_speed
            pairs[_AIM, i, 0], pairs[_AIM, i, 1] = a0, a1
            size = _length(f0, f1)
            pairs[_COMMAND, i, 0], pairs[_COMMAND, i, 1] = (f0 / size, f1 / size) if size > 0 else (1.0, 0.0)
            forward[0, i], forward[1, i] = f0, f1
            speed[i] = _minimum(law, max_speed)
        else:  # RCS 0 throughout the calibration
            speed[i] = prm[_CAL_SPEED, c] if phase == CALIBRATING else 0.0
        if lost[i] or not (np.isfinite(p0) and np.isfinite(p1)):
            speed[i] = 0.0
    gamma = floats[_GAMMA]
    for i in range(n):
        heading[i] = (atan2(forward[1, i], forward[0, i]) - gamma[i]) * _DEG_PER_RAD
    for i in range(n):
        heading[i] = remainder(heading[i], 360.0) if ints[_PHASE, i] == DRIVING else 0.0
    return heading, speed
