"""The simulated Sphero's per-frame step and roll, fused (numba); the NumPy reference is
:class:`driftlab.robot.model.SpheroModel` (its module docstring has the maths).

A few loops over the robots do the seven stages of a step (each loop short enough for the
core to overlap robots; the heading's wrap and the midpoint's cosine, in loops of their own,
vectorise), with the random numbers computed in place from the counter-based streams
(:mod:`driftlab.noise.counter_kernel`): stream keys per site and robot, the frame, the column —
the numbers the reference draws from :class:`~driftlab.experiments.run_streams.RunStreams`,
whether or not the robot needs them this frame.  Every expression is the reference's, in the
same order, so the two agree to the last bit except where ``exp``/``log``/``sin``/``cos`` differ
in the last bit between NumPy and libm.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from driftlab.kernel import JIT_OPTIONS
from driftlab.noise.counter_kernel import counter_word, exponential, nasam, normal, normal_of
from driftlab.robot.params import HEADING_NOISE_SPEED_CM_S
from driftlab.robot.trig import C1, C2, C3, C4, C5, C6, INV_PIO2, P1, P2, P3, S1, S2, S3, S4, S5, S6
from driftlab.sphero import CM_S_PER_SPEED_UNIT, SPEED_MAX, SPEED_MIN

#: Rows of the robot parameter matrix, in this order.
ROBOT_ROWS = ("battery_idle_draw", "battery_runtime_min", "battery_fade_fraction", "speed_gain", "max_accel_cm_s2",
              "wheel_mismatch", "track_cm", "position_noise_cm_sqrt_m", "battery_speed_sag")
#: Rows of the floor parameter matrix, in this order.
FLOOR_ROWS = ("speed_factor", "stiction_speed_cm_s", "grip_delay_s", "start_kick_deg", "slip_sd",
              "heading_noise_deg_sqrt_s", "heading_noise_saturation_cm_s")
#: Rows of the matrix of per-robot factors of one step length ``dt`` (:func:`step_factors`).
STEP_ROWS = ("slip_rho", "slip_innovation", "turn_gain", "max_turn_rad", "drift_rad_deg", "walk_deg")
#: Rows of the stream-key matrix (the model's draw sites), in this order.
SITES = ("robot.grip_delay", "robot.start_kick", "robot.slip", "robot.rcs_walk", "robot.heading_noise",
         "robot.position_noise")

(_IDLE, _RUNTIME, _FADE, _GAIN, _ACCEL, _MISMATCH, _TRACK, _POS_NOISE, _SAG) = range(len(ROBOT_ROWS))
(_SPEED_FACTOR, _STICTION, _GRIP, _KICK, _SLIP_SD, _HEADING_NOISE, _SATURATION) = range(len(FLOOR_ROWS))
(_RHO, _INNOVATION, _TURN_GAIN, _MAX_TURN, _DRIFT, _WALK) = range(len(STEP_ROWS))
(_S_GRIP, _S_KICK, _S_SLIP, _S_WALK, _S_HEADING, _S_POSITION) = range(len(SITES))

_RAD = np.pi / 180.0  # np.radians(x) is x·(π/180), np.degrees(x) x·(180/π)
_DEG = 180.0 / np.pi

_jit = numba.njit(**JIT_OPTIONS)


@numba.njit(inline="always", **JIT_OPTIONS)
def cos_sin(x):
    """:func:`driftlab.robot.trig.cos_sin` of one angle, step for step (inlined: no libm call)."""
    fn = math.floor(x * INV_PIO2 + 0.5)
    y = ((x - fn * P1) - fn * P2) - fn * P3
    z = y * y
    s = y + (z * y) * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * (z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))))
    q = int(fn) & 3  # the quadrant, without a branch (it is random from robot to robot): swap, then sign (exact)
    odd = (q & 1) == 1
    a = s if odd else c
    b = c if odd else s
    return a * (1.0 - 2.0 * float(((q + 1) >> 1) & 1)), b * (1.0 - 2.0 * float((q >> 1) & 1))


@numba.njit(inline="always", **JIT_OPTIONS)
def mod360(x):
    """``x % 360.0`` with NumPy's (Python's) semantics, bit for bit, for finite ``|x| < 2⁴⁴``,
    without ``fmod`` (a libm loop whose cost grows with ``|x|``: the heading ``ψ`` is not wrapped,
    so a robot that has turned for an hour costs ≈ 20 ns a call).

    ``t = trunc(x / 360)`` is the quotient ``fmod`` uses, or one too large in magnitude when the
    division rounds up onto an integer (it never rounds below one); ``t·360`` is exact (360 has
    six significant bits) and ``x − t·360`` is exact by Sterbenz's lemma, so ``r`` is ``fmod(x, 360)``,
    or that less ``360`` towards zero — told by its sign — which adding ``±360`` undoes exactly.
    Then Python's rule: a negative remainder plus 360, +0 for a zero one (tested against ``%``
    on adversarial values, multiples of 360 and their neighbours included)."""
    t = math.trunc(x / 360.0)
    r = x - t * 360.0
    fm = r + math.copysign(360.0, x) if (r != 0.0 and (r < 0.0) != (x < 0.0)) else r
    return fm + 360.0 if fm < 0.0 else fm + 0.0


def step_factors(robot: dict[str, np.ndarray], floor: dict[str, np.ndarray], drift_rate: np.ndarray,
                 dt: float) -> np.ndarray:
    """The per-robot factors of a step of ``dt`` s that do not change from step to step
    (:data:`STEP_ROWS`), computed by NumPy with the reference's own expressions, so the kernel
    uses the reference's very values (and calls no ``exp`` per robot and step)."""
    rho = np.exp(-dt / floor["slip_correlation_s"])
    minutes = np.broadcast_to(dt, drift_rate.shape) / 60.0
    rows = (rho, np.sqrt(1.0 - rho**2), -np.expm1(-robot["heading_gain_per_s"] * dt),
            np.radians(robot["max_turn_rate_deg_s"]) * dt, drift_rate * floor["rcs_drift_scale"] * minutes,
            robot["rcs_random_walk_deg_sqrt_min"] * floor["rcs_drift_scale"] * np.sqrt(minutes))
    return np.ascontiguousarray(rows, dtype=float)


@_jit
def step(dt, frame, wobbly, keys, robot, floor, factors, p, psi, offset, charge, alive, v, command_deg,
         command_speed, gripping, grip_left, pending_kick, slip_state, words):
    """Advance every robot by ``dt`` s in place (the reference's :meth:`SpheroModel.step` after
    the latency queue); ``factors`` is :func:`step_factors` of the same ``dt``, ``words`` a
    ``(5, N)`` uint64 scratch: the first words of the five normals every robot draws, hashed in
    a loop of their own first (it vectorises)."""
    n = psi.shape[0]
    c0 = counter_word(frame, 0)
    c1 = counter_word(frame, 1)
    sqrt_dt = math.sqrt(dt)
    for i in range(n):
        words[0, i] = nasam(keys[_S_SLIP, i] ^ c0)
    for i in range(n):
        words[1, i] = nasam(keys[_S_WALK, i] ^ c0)
    for i in range(n):
        words[2, i] = nasam(keys[_S_HEADING, i] ^ c0)
    for i in range(n):
        words[3, i] = nasam(keys[_S_POSITION, i] ^ c0)
    for i in range(n):
        words[4, i] = nasam(keys[_S_POSITION, i] ^ c1)
    # The stages in loops of a few each, through per-robot scratch rows: one loop over every
    # stage was a chain of divisions and polynomials too long for the core to overlap robots.
    scratch = np.empty((4, n))
    fades, errors, sines, distances = scratch[0], scratch[1], scratch[2], scratch[3]
    idle_draw, runtime_min, fade_fraction = robot[_IDLE], robot[_RUNTIME], robot[_FADE]
    for i in range(n):  # 1. battery
        idle = idle_draw[i]
        draw = idle + (1.0 - idle) * command_speed[i] / SPEED_MAX
        charge[i] = max(charge[i] - draw * dt / (60.0 * runtime_min[i]), 0.0)
    for i in range(n):
        alive[i] = alive[i] and charge[i] > 0
    for i in range(n):
        fades[i] = min(charge[i] / fade_fraction[i], 1.0)
    for i in range(n):
        live = alive[i]
        fade = fades[i]

        # 2. target ground speed (the battery's sag)
        cm_s_per_unit = CM_S_PER_SPEED_UNIT * robot[_GAIN, i] * floor[_SPEED_FACTOR, i] * (
            1.0 - robot[_SAG, i] * (1.0 - charge[i]))
        v_command = command_speed[i] * cm_s_per_unit
        v_target = v_command if (live and v_command >= floor[_STICTION, i]) else 0.0
        v_target = min(v_target, fade * SPEED_MAX * cm_s_per_unit)

        # 3. breakaway
        v_old = v[i]
        start = live and v_old == 0 and v_target > 0 and not gripping[i]
        if start:
            grip_left[i] = floor[_GRIP, i] * exponential(keys[_S_GRIP, i], c0)
            pending_kick[i] = (floor[_KICK, i] * _RAD) * normal(keys[_S_KICK, i], c0)
        grip_left[i] -= dt
        grip = (gripping[i] or start) and v_target > 0
        gripped = grip and grip_left[i] <= 0
        if gripped:
            rolling = -grip_left[i]
            psi[i] += pending_kick[i]
        elif grip:
            rolling = 0.0
        else:
            rolling = dt
        gripping[i] = grip and not gripped

        # 4. speed and distance
        a = robot[_ACCEL, i]
        if live:
            v_new = v_old + min(max(v_target - v_old, -a * rolling), fade * a * rolling)
        else:
            v_new = 0.0
        v[i] = v_new
        slip = factors[_RHO, i] * slip_state[i] + factors[_INNOVATION, i] * normal_of(words[0, i])
        slip_state[i] = slip
        ground_fraction = max(1.0 - floor[_SLIP_SD, i] * slip, 0.0)
        distances[i] = (0.5 * (v_old + v_new) * rolling if live else 0.0) * ground_fraction

        # 5. RCS drift
        offset[i] += (factors[_DRIFT, i] + factors[_WALK, i] * normal_of(words[1, i])) * _RAD

    # 6. heading
    for i in range(n):
        errors[i] = (mod360(command_deg[i] - (psi[i] - offset[i]) * _DEG + 180.0) - 180.0) * _RAD
    for i in range(n):
        ds = distances[i]
        max_turn = factors[_MAX_TURN, i]
        turn = min(max(errors[i] * factors[_TURN_GAIN, i], -max_turn), max_turn)
        dpsi = (turn if alive[i] else 0.0) - robot[_MISMATCH, i] / robot[_TRACK, i] * ds
        if wobbly and ds > 0:  # (at rest the reference adds 0·Z)
            ground = max(ds / dt, 1e-9)
            ratio = HEADING_NOISE_SPEED_CM_S / ground
            cap = (HEADING_NOISE_SPEED_CM_S / floor[_SATURATION, i]) ** 2
            scale = min(ratio * ratio, cap)
            dpsi += (floor[_HEADING_NOISE, i] * _RAD) * scale * sqrt_dt * normal_of(words[2, i])
        errors[i] = psi[i] + 0.5 * dpsi  # (now the midpoint heading)
        psi[i] += dpsi

    # 7. position
    for i in range(n):
        errors[i], sines[i] = cos_sin(errors[i])  # (now the midpoint's cosine)
    for i in range(n):
        ds = distances[i]
        if ds != 0.0:  # (at rest the reference adds 0·cos + 0·Z)
            sd = robot[_POS_NOISE, i] * math.sqrt(ds / 100.0)
            p[i, 0] += ds * errors[i] + sd * normal_of(words[3, i])
            p[i, 1] += ds * sines[i] + sd * normal_of(words[4, i])


@_jit
def apply_due(queue_deg, queue_speed, queue_t, latency, now, command_deg, command_speed):
    """Per robot, put in force the newest queued command whose latency has passed by ``now``
    (the reference's ``_apply_due_commands`` for robots of different latencies)."""
    slots = queue_t.shape[0]
    for i in range(command_deg.shape[0]):
        best = -1
        best_t = -np.inf
        for k in range(slots):
            t = queue_t[k]
            if np.isfinite(t) and t + latency[i] <= now and t > best_t:
                best, best_t = k, t
        if best >= 0:
            command_deg[i] = queue_deg[best, i]
            command_speed[i] = queue_speed[best, i]


@_jit
def apply_due_uniform(queue_deg, queue_speed, queue_t, latency, now, applied_t, command_deg, command_speed):
    """The same for robots of one latency: the newest due slot, copied into the commands if it
    is not the one in force (``applied_t``, its time); returns the time of the one in force."""
    best = -1
    best_t = -np.inf
    for k in range(queue_t.shape[0]):
        t = queue_t[k]
        if np.isfinite(t) and t + latency <= now and t > best_t:
            best, best_t = k, t
    if best < 0 or best_t == applied_t:
        return applied_t
    command_deg[:] = queue_deg[best]
    command_speed[:] = queue_speed[best]
    return best_t


@_jit
def roll(heading, speed, mask, use_mask, stop, out_deg, out_speed):
    """Write the commands (``heading`` RCS degrees, ``speed`` 0–255) of the robots of ``mask``
    (all unless ``use_mask``) into ``out_deg``/``out_speed``; a stop writes speed 0 only.
    Returns False, writing nothing, if a value is not finite or a speed out of range."""
    n = out_deg.shape[0]
    if not stop:
        for i in range(n):
            if not (np.isfinite(heading[i]) and SPEED_MIN <= speed[i] <= SPEED_MAX):
                return False
    for i in range(n):
        if use_mask and not mask[i]:
            continue
        if stop:
            out_speed[i] = 0.0
        else:
            out_deg[i] = mod360(heading[i])
            out_speed[i] = speed[i]
    return True
