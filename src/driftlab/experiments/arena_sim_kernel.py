"""The fused form of the per-frame bookkeeping of :func:`driftlab.experiments.arena_sim.simulate_arena`
(numba): :func:`driftlab.experiments.arena_sim._tally` — the new calibrations, the heat map and
the orbit tracking — in one loop over the runs, every expression in the reference's order."""

from __future__ import annotations

import math

import numba
import numpy as np

import driftlab.arena.stream_kernel as stream_kernel
import driftlab.camera.model_kernel as model_camera_kernel
import driftlab.controller.waypoint_kernel as waypoint_kernel
import driftlab.learners.bank_kernel as bank_kernel
import driftlab.robot.model_kernel as model_kernel
from driftlab.controller.state import DRIVING, FLOAT_ROWS, INT_ROWS, PAIR_ROWS
from driftlab.geometry_kernel import atan2, remainder, within
from driftlab.kernel import JIT_OPTIONS


@numba.njit(**JIT_OPTIONS)
def tally(dt, observed, valid, ended, cells, rows, cols, cell_px, targets, target_index, positions, phase,
          calibrations, calibrated, orbit_s, turned, last_bearing, last_target, near_px, turn_rad, heat_run):
    """One frame of the runs not ``ended``, state updated in place; returns the runs that
    completed a calibration now.  ``cells`` is the ``(N, rows, cols)`` heat map as ``(N, rows ·
    cols)`` (each cell by its flat index, without a division); ``heat_run`` ``(2, N)``: each
    run's current cell and the frames counted in it not yet added (:func:`flush_heat` adds the rest)."""
    n = observed.shape[0]
    new = np.empty(n, np.int64)
    to_target = np.empty((3, n))  # the vector to the target and its bearing, in loops of their own (they vectorise)
    for i in range(n):
        t = target_index[i]
        to_target[0, i] = targets[t, 0] - positions[i, 0]
        to_target[1, i] = targets[t, 1] - positions[i, 1]
    for i in range(n):
        to_target[2, i] = atan2(to_target[1, i], to_target[0, i])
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
                        cells[i, heat_run[0, i]] += heat_run[1, i]
                    heat_run[0, i], heat_run[1, i] = cell, 1
        t = target_index[i]
        if phase[i] == DRIVING and within(to_target[0, i], to_target[1, i], near_px):
            bearing = to_target[2, i]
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
def flush_heat(cells, heat_run):
    """Add the frames :func:`tally` has not yet added to the heat map (``cells``, as in :func:`tally`)."""
    for i in range(cells.shape[0]):
        if heat_run[1, i]:
            cells[i, heat_run[0, i]] += heat_run[1, i]
            heat_run[1, i] = 0


#: What :func:`run_frames` returns as its status: the span ran to ``stop``; a progress report is
#: due after the frame it returned at; every run has ended; an output buffer may overflow in the
#: next frame; a position was not finite (the camera's check); a command was rejected (the roll's).
SPAN_DONE, SPAN_PROGRESS, SPAN_ALL_ENDED, SPAN_FULL, SPAN_BAD_POSITION, SPAN_BAD_COMMAND = range(6)
_PHASE, _TARGET, _SAMPLES, _PASSES_SINCE, _CALIBRATIONS = (
    INT_ROWS.index(name) for name in ("phase", "target_index", "samples", "passes_since_calibration", "calibrations"))
_GAMMA, _POSITION = FLOAT_ROWS.index("gamma_rad"), PAIR_ROWS.index("_position")


@numba.njit(**JIT_OPTIONS)
def _enqueue(queue_deg, queue_speed, queue_t, head, time_s, command_deg, command_speed):
    """:meth:`SpheroModel._enqueue <driftlab.robot.model.SpheroModel._enqueue>`: the queue slot
    of a command given at ``time_s`` (the newest), returned as the new head."""
    if queue_t[head] != time_s:
        nxt = (head + 1) % queue_t.shape[0]
        fresh = np.isfinite(queue_t[head])
        queue_deg[nxt] = queue_deg[head] if fresh else command_deg
        queue_speed[nxt] = queue_speed[head] if fresh else command_speed
        queue_t[nxt] = time_s
        head = nxt
    return head


@numba.njit(**JIT_OPTIONS)
def _learn(learners, errors, mask, correction):
    """:meth:`LearnerBank.learn <driftlab.learners.bank.LearnerBank.learn>` of bank learners
    (``kinds``: 0 Default, 1 running mean, 2 ATC), then the bank's correction into ``correction``."""
    kinds, alphas, periodic, members, corrections, counts, memories = learners
    for g in range(kinds.shape[0]):
        if kinds[g] == 0:
            bank_kernel.count_only(counts[g], members[g], mask)
        elif kinds[g] == 1:
            bank_kernel.incremental(corrections[g], counts[g], alphas[g], members[g], errors, mask)
        else:
            bank_kernel.atc(corrections[g], counts[g], memories[g], periodic[g], members[g], errors, mask)
        if kinds[g] != 0:
            group, mine = corrections[g], members[g]
            for j in range(mine.shape[0]):
                if mask[mine[j]]:
                    correction[mine[j], 0] = group[j, 0]
                    correction[mine[j], 1] = group[j, 1]


@numba.njit(**JIT_OPTIONS)
def run_frames(first, stop, every, dt, clock, plant, camera, control, learners, stream, book, out):
    """Frames ``first`` … ``stop − 1`` of :func:`driftlab.experiments.arena_sim.simulate_arena`'s
    loop — camera, session (controller, bank learners, passes), bookkeeping, the runs that
    ended, roll and step — each stage by its own kernel, in the loop's order, without returning
    to Python between frames.  The tuples hold the objects' own arrays (``arena_sim._FusedLoop``
    builds them); ``clock`` is ``(stream frame, model time, queue head, applied time)``.
    Returns ``(status, frame, clock, passes found, calibrations found)``: ``frame`` is the next
    frame to run (the last one run, for :data:`SPAN_ALL_ENDED`)."""
    frame_s, time_s, head, applied_t = clock
    (wobbly, delayed, uniform, keys, robot, floor, factors, p, psi, offset, charge, alive, v, command_deg,
     command_speed, gripping, grip_left, pending_kick, slip_state, words, queue_deg, queue_speed, queue_t,
     latency) = plant
    (k_drop, k_reflect, k_noise, k_xy, k_spot, px_per_cm, width_px, height_px, noise_px, drop_p, reflect_p,
     spotted, spots, observed, valid) = camera
    prm, code, targets, c_ints, c_floats, pairs, path, everyone, last_pass_px, correction = control
    radius, m, max_speed_px_s, margin_px, s_ints, s_floats, last_p, jump = stream
    (cells, rows, cols, cell_px, orbit_s, turned, last_bearing, last_target, near_px, turn_rad, heat_run, calibrated,
     ended, duration, samples_end, correction_end, alive_seen) = book
    (pass_robot, pass_index, pass_code, pass_d, pass_duration, pass_bad, cal_t, cal_robot, cal_gamma,
     cal_offset) = out
    n = p.shape[0]
    target_index, phase, calibrations = c_ints[_TARGET], c_ints[_PHASE], c_ints[_CALIBRATIONS]
    samples, passes_since, gamma = c_ints[_SAMPLES], c_ints[_PASSES_SINCE], c_floats[_GAMMA]
    positions = pairs[_POSITION]
    n_pass = n_cal = 0
    no_mask = np.empty(0, np.bool_)
    for frame in range(first, stop):
        if pass_robot.shape[0] - n_pass < n or cal_t.shape[0] - n_cal < n:
            return SPAN_FULL, frame, (frame_s, time_s, head, applied_t), n_pass, n_cal
        t = frame * dt
        frame_s += 1
        if not model_camera_kernel.observe(p, frame_s, k_drop, k_reflect, k_noise, k_xy, k_spot, px_per_cm,
                                           width_px, height_px, noise_px, drop_p, reflect_p, spotted, spots,
                                           observed, valid):
            return SPAN_BAD_POSITION, frame, (frame_s - 1, time_s, head, applied_t), n_pass, n_cal
        # the session: controller, learners, commands, passes
        n_sampled, sampled, _, _, errors, _, lost, u_aim = waypoint_kernel.observe_to_targets(
            t, observed, valid, prm, code, targets, c_ints, c_floats, pairs, False, path, False)
        if n_sampled:
            _learn(learners, errors, sampled, correction)
        heading, speed = waypoint_kernel.roll_commands(prm, code, targets, c_ints, c_floats, pairs, correction,
                                                       u_aim, everyone, lost, path, False)
        robots, index, direction, d_px, duration_s, impossible = stream_kernel.update_passes(
            t, observed, valid, radius, m, max_speed_px_s, margin_px, s_ints, s_floats, last_p, jump)
        n_alive = n - int(ended.sum())
        for k in range(robots.shape[0]):
            i = robots[k]
            passes_since[i] += 1
            if not impossible[k]:
                last_pass_px[i] = d_px[k]
            if n_alive == n or not ended[i]:
                pass_robot[n_pass], pass_index[n_pass], pass_code[n_pass] = i, index[k], direction[k]
                pass_d[n_pass], pass_duration[n_pass], pass_bad[n_pass] = d_px[k], duration_s[k], impossible[k]
                n_pass += 1
        # the bookkeeping, then the runs whose battery died
        new = tally(dt, observed, valid, ended, cells, rows, cols, cell_px, targets, target_index, positions, phase,
                    calibrations, calibrated, orbit_s, turned, last_bearing, last_target, near_px, turn_rad, heat_run)
        for k in range(new.shape[0]):
            i = new[k]
            cal_t[n_cal], cal_robot[n_cal], cal_gamma[n_cal] = t, i, gamma[i]
            cal_offset[n_cal] = (offset[i] + np.pi) % (2 * np.pi) - np.pi
            n_cal += 1
        living = 0
        for i in range(n):
            living += alive[i]
        if living != n_alive:
            for i in range(n):
                if not alive[i] and not ended[i]:
                    duration[i] = t
                    samples_end[i] = samples[i]
                    correction_end[i, 0], correction_end[i, 1] = correction[i, 0], correction[i, 1]
                    ended[i] = True
            if living == 0:
                return SPAN_ALL_ENDED, frame, (frame_s, time_s, head, applied_t), n_pass, n_cal
        due = every > 0 and frame % every == 0
        if due:  # (the progress report counts the runs alive before the step)
            alive_seen[:] = alive
        # roll and step (the model's latency queue first)
        if delayed:
            head = _enqueue(queue_deg, queue_speed, queue_t, head, time_s, command_deg, command_speed)
            ok = model_kernel.roll(heading, speed, no_mask, False, False, queue_deg[head], queue_speed[head])
        else:
            ok = model_kernel.roll(heading, speed, no_mask, False, False, command_deg, command_speed)
        if not ok:
            return SPAN_BAD_COMMAND, frame, (frame_s, time_s, head, applied_t), n_pass, n_cal
        if delayed:
            now = time_s + 0.5 * dt + 1e-9
            if uniform:
                applied_t = model_kernel.apply_due_uniform(queue_deg, queue_speed, queue_t, latency[0], now, applied_t,
                                                           command_deg, command_speed)
            else:
                model_kernel.apply_due(queue_deg, queue_speed, queue_t, latency, now, command_deg, command_speed)
        model_kernel.step(dt, frame_s, wobbly, keys, robot, floor, factors, p, psi, offset, charge, alive, v,
                          command_deg, command_speed, gripping, grip_left, pending_kick, slip_state, words)
        time_s += dt
        if due:
            return SPAN_PROGRESS, frame + 1, (frame_s, time_s, head, applied_t), n_pass, n_cal
    return SPAN_DONE, stop, (frame_s, time_s, head, applied_t), n_pass, n_cal
