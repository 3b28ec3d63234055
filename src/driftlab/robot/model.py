"""The simulated Sphero, vectorised over robots (thesis §1, §3.1, §4.1.1, §6.3.2).

Frames, at every boundary of this module:

- **arena**: cm, x right, y down (the overhead camera's image convention).  Arena headings are
  radians measured from +x toward +y; with y down that is *clockwise on the screen*.
- **RCS**, the robot's own heading frame (thesis §1): degrees clockwise, 0 = the direction the
  robot faced at power-on (or at the last :meth:`SpheroModel.reset_heading`).  The Sphero's
  roll command takes this angle.
- The map between them: ``arena_heading_rad = rcs_offset_rad + radians(rcs_heading_deg)``.
  Both angles grow clockwise on the screen, so there is no sign flip; the offset is unknown to
  a user (calibration, thesis §6.1.3, estimates it) and drifts during a run (§6.3.2).

Commands (:meth:`SpheroModel.roll`, :meth:`SpheroModel.stop`) reach each robot
``command_latency_s`` after they are given: they wait in a short queue, and a step applies the
newest command whose time has come (at the step's midpoint, so the latency is rounded to the
nearest step).  With no latency a command acts from the next step on, as before.

One :meth:`SpheroModel.step` of length ``dt`` advances all N robots with NumPy operations:

1. battery: ``charge −= (idle + (1 − idle)·s/255)·dt/runtime`` (see
   :class:`~driftlab.robot.params.RobotParams`); at 0 the robot stops for good; below the fade
   fraction the speed and acceleration limits scale with ``fade = charge/fade_fraction``;
2. target speed ``v* = s·(200/255)·speed_gain·speed_factor·(1 − sag·(1 − charge))`` (Eq. 4.1–4.3;
   the speed law and the range 0–255 are in :mod:`driftlab.sphero`; ``sag`` the battery's
   ``battery_speed_sag``), 0 below the floor's stiction speed, at most that with ``s = 255·fade``;
3. breakaway: a robot at rest asked to move waits an exponential dead time (the floor's grip
   delay, slip) and, when the shell grips, its heading jumps by a normal kick (lateral scatter);
4. speed: ``v ← v + clip(v* − v, −a·dt, fade·a·dt)``, the bounded acceleration; the distance
   rolled in the step is the trapezoid ``(v_old + v)/2·dt`` (exact for a linear ramp), less the
   rolling slip: ``ds = (v_old + v)/2·dt·(1 − slip_sd·u)`` with ``u`` a unit Ornstein–Uhlenbeck
   process, ``u ← ρ·u + √(1 − ρ²)·Z``, ``ρ = e^{−dt/τ}`` (exact discretisation);
5. RCS drift: ``offset += c·rate·dt + c·walk·√dt·Z``, each robot's ``rate`` drawn once at
   construction, ``rcs_drift_deg_min + rcs_drift_sd_deg_min·Z`` (drawn only when some robot
   has a spread, so robots without one draw exactly what they drew before it existed), ``c`` the
   floor's ``rcs_drift_scale`` (1 but on PGW's ideal floor: the numbers are unchanged by it);
6. heading: the proportional yaw controller on the gyro heading ``h = degrees(ψ − offset)``,
   discretised exactly, ``Δψ_c = clip(radians(wrap(h* − h))·(1 − e^{−K·dt}), ±ω_max·dt)``, plus
   the wheel-mismatch turn ``Δψ_d = −mismatch/track·ds`` (curvature, so the path of a robot
   without heading control is a circle of radius ``track/|mismatch|`` whatever its speed), plus
   the floor's heading noise ``radians(noise)·min((20/v)², (20/v_sat)²)·√dt·Z`` at ground speed
   ``v`` cm/s, ``v_sat`` the floor's ``heading_noise_saturation_cm_s`` (drawn only on floors that
   have it);
7. position: ``p += ds·(cos, sin)(ψ + Δψ/2) + noise``, the midpoint heading, so a circle of
   radius ``R`` is followed with a radius error below ``R·Δψ²/24`` per step (cos and sin by
   :func:`driftlab.robot.trig.cos_sin`, which the fused kernel inlines).

Implementations: this module's NumPy code is the definition; with counter-based streams
(:class:`~driftlab.experiments.run_streams.RunStreams`) :meth:`SpheroModel.step`, ``roll`` and
``stop`` run the fused loop of :mod:`driftlab.robot.model_kernel` instead (unless
``DRIFTLAB_KERNEL=numpy``), which gives the same numbers bit for bit: every draw has a named
site (``robot.slip``, ``robot.position_noise``, …), and its value depends on the run, the site
and the frame only.  With a plain ``numpy.random.Generator`` the NumPy code runs, drawing in
the order it always did.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from driftlab.errors import DriftlabError
from driftlab.kernel import fused
from driftlab.noise.counter import is_counter_streams, site
from driftlab.robot.params import HEADING_NOISE_SPEED_CM_S, RobotParams, Surface, stack
from driftlab.robot.trig import cos_sin
from driftlab.sphero import CM_S_PER_SPEED_UNIT, SPEED_MAX, SPEED_MIN
from driftlab.validate import check_number, check_numbers

#: Commands a robot keeps in flight (its latency queue): 32 commands, 2 s at 15 frames/s.
_QUEUE = 32

#: Nominal ground speed per speed unit, cm/s (:data:`driftlab.sphero.CM_S_PER_SPEED_UNIT`,
#: thesis Eq. 4.1–4.3); the old name, kept for importers.
SPEED_CM_S_PER_UNIT = CM_S_PER_SPEED_UNIT


def check_speed(speed: ArrayLike) -> NDArray[np.float64]:
    """The speed command as floats, or DriftlabError unless every value is in [0, 255] (thesis §1)."""
    return check_numbers("speed", speed, low=SPEED_MIN, high=SPEED_MAX)


def speed_to_cm_s(speed: ArrayLike) -> NDArray[np.float64]:
    """Nominal ground speed in cm/s of a speed value in [0, 255] (thesis Eq. 4.1–4.3, 1 unit ≈ 0.784 cm/s)."""
    return check_speed(speed) * CM_S_PER_SPEED_UNIT


def wrap_deg(angle_deg: ArrayLike) -> NDArray[np.float64]:
    """Angles wrapped to [−180, 180) degrees."""
    return (np.asarray(angle_deg, dtype=float) + 180.0) % 360.0 - 180.0


def rcs_drift_rad(
    rate_deg_min: ArrayLike, random_walk_deg_sqrt_min: ArrayLike, dt_s: ArrayLike, rng: np.random.Generator,
    site_name: str = "robot.rcs_walk", scale: ArrayLike = 1.0,
) -> NDArray[np.float64]:
    """Change of the RCS-to-arena offset over ``dt_s`` seconds, radians (thesis §1, §6.3.2).

    ``Δoffset = radians(c·rate·dt/60 + c·walk·√(dt/60)·Z)`` with ``Z ~ N(0, 1)``: a deterministic
    drift (deg/min) plus a random walk (deg/√min), both scaled by the floor's share ``c``
    (``scale``, :attr:`Surface.rcs_drift_scale <driftlab.robot.params.Surface>`); positive is
    clockwise on the screen.  The arguments broadcast against each other; one standard normal is
    drawn per element (from the draw site ``site_name`` of counter-based streams).
    """
    arrays = (np.asarray(a, dtype=float) for a in (rate_deg_min, random_walk_deg_sqrt_min, dt_s, scale))
    rate, walk, dt, c = np.broadcast_arrays(*arrays)
    minutes = dt / 60.0
    z = rng.standard_normal(rate.shape, **site(rng, site_name))
    return np.radians(rate * c * minutes + walk * c * np.sqrt(minutes) * z)


class SpheroModel:
    """N simulated Spheros on a floor, advanced together (thesis §1; module docstring for the maths).

    Args:
        params: one :class:`RobotParams` per robot (N of them).
        surface: the floor, one for all robots or one per robot.
        rng: the only source of randomness; the same seed gives identical trajectories.  A
            plain ``numpy.random.Generator`` runs the NumPy step; counter-based streams
            (:class:`~driftlab.experiments.run_streams.RunStreams`, one frame per step) run the
            fused kernel (:mod:`driftlab.robot.model_kernel`) unless ``DRIFTLAB_KERNEL=numpy``,
            with the same numbers.
        position_cm: ``(N, 2)`` start positions in the arena frame, cm (default: all at 0).
        heading_rad: ``(N,)`` arena headings at power-on, radians from +x toward +y (default 0).
            This is also the initial RCS offset: RCS 0 points where the robot faced.
        battery_fraction: ``(N,)`` initial charge in (0, 1] (default: full).
    """

    def __init__(
        self,
        params: Sequence[RobotParams],
        surface: Surface | Sequence[Surface],
        rng: np.random.Generator,
        position_cm: ArrayLike | None = None,
        heading_rad: ArrayLike | None = None,
        battery_fraction: ArrayLike | None = None,
    ) -> None:
        if isinstance(params, RobotParams):
            raise DriftlabError("params must be a sequence of RobotParams, one per robot, got a single RobotParams")
        self._n = len(params)
        self._robot = stack(params)
        surfaces = [surface] * self._n if isinstance(surface, Surface) else list(surface)
        if len(surfaces) != self._n:
            raise DriftlabError(f"need one surface or {self._n} (one per robot), got {len(surfaces)}")
        self._floor = stack(surfaces)
        self._rng = rng
        n = self._n
        self._p = self._array("position_cm", 0.0 if position_cm is None else position_cm, (n, 2)).copy()
        self._psi = self._array("heading_rad", 0.0 if heading_rad is None else heading_rad, (n,)).copy()
        self._offset = self._psi.copy()
        charge = 1.0 if battery_fraction is None else battery_fraction
        self._charge = self._array("battery_fraction", charge, (n,)).copy()
        check_numbers("battery_fraction", self._charge, low=0.0, high=1.0, low_open=True)
        self._alive = np.ones(n, dtype=bool)
        self._v = np.zeros(n)
        self._command_deg = np.zeros(n)
        self._command_speed = np.zeros(n)
        self._gripping = np.zeros(n, dtype=bool)
        self._grip_left_s = np.zeros(n)
        self._pending_kick_rad = np.zeros(n)
        self._slip_state = rng.standard_normal(n, **site(rng, "robot.slip_init"))
        self._time_s = 0.0
        self._wobbly = bool(self._floor["heading_noise_deg_sqrt_s"].any())
        spread = self._robot["rcs_drift_sd_deg_min"]
        self._drift_rate = self._robot["rcs_drift_deg_min"].copy()
        if spread.any():
            self._drift_rate += spread * rng.standard_normal(n, **site(rng, "robot.drift_rate"))
        # Commands in flight (latency): slots oldest → newest, the time each was given.
        self._latency = self._robot["command_latency_s"]
        self._delayed = bool(self._latency.any())
        self._uniform_latency = bool(np.all(self._latency == self._latency[0]))
        self._queue_deg = np.zeros((_QUEUE, n))  # a ring: slot _head holds the newest command
        self._queue_speed = np.zeros((_QUEUE, n))
        self._queue_t = np.full(_QUEUE, -np.inf)
        self._head = _QUEUE - 1
        self._applied_t = -np.inf  # uniform latency: the time of the command in force
        self._counter = is_counter_streams(rng)
        self._stepped_frame = -1  # counter streams: the frame of the last step
        self._kernel: dict[str, np.ndarray] = {}  # fused: parameter matrices and stream keys
        self._wrapped_offset: NDArray[np.float64] | None = None

    def set_surfaces(self, surface: Surface | Sequence[Surface], mask: ArrayLike | None = None) -> None:
        """Put the robots (those of ``mask``, default all) on another floor from now on — a run
        whose floor changes (carpet to PVC and back; ``driftlab bench learners --arena``).
        ``surface``: one for all, or one per robot (only the masked ones are used)."""
        surfaces = [surface] * self._n if isinstance(surface, Surface) else list(surface)
        if len(surfaces) != self._n:
            raise DriftlabError(f"need one surface or {self._n} (one per robot), got {len(surfaces)}")
        chosen = self._mask(mask)
        new = stack(surfaces)
        for name, values in self._floor.items():
            values[chosen] = new[name][chosen]
        self._wobbly = bool(self._floor["heading_noise_deg_sqrt_s"].any())
        self._kernel.pop("floor", None)  # (and the step factors with it)

    # -- commands (the Sphero's own API, RCS degrees clockwise) --------------------------------

    def roll(self, heading_deg_cw: ArrayLike, speed: ArrayLike, mask: ArrayLike | None = None) -> None:
        """Sphero roll: turn to ``heading_deg_cw`` (RCS, degrees clockwise) and roll at ``speed`` (0–255).

        Both broadcast to ``(N,)``; ``mask`` (N,) selects the robots commanded (default all).
        """
        if self._counter and fused() and self._roll_fused(heading_deg_cw, speed, mask, stop=False):
            return
        heading = self._array("heading_deg_cw", heading_deg_cw, (self._n,))
        speed_value = check_speed(self._array("speed", speed, (self._n,)))
        m = self._mask(mask)
        if not self._delayed:
            self._command_deg[m] = heading[m] % 360.0
            self._command_speed[m] = speed_value[m]
            return
        deg, spd = self._enqueue()
        deg[m] = heading[m] % 360.0
        spd[m] = speed_value[m]

    def stop(self, mask: ArrayLike | None = None) -> None:
        """Sphero stop: speed 0 at the current commanded heading; the robot brakes at its acceleration bound."""
        if self._counter and fused() and self._roll_fused(None, None, mask, stop=True):
            return
        m = self._mask(mask)
        if not self._delayed:
            self._command_speed[m] = 0.0
            return
        self._enqueue()[1][m] = 0.0

    def _roll_fused(self, heading_deg_cw: ArrayLike | None, speed: ArrayLike | None, mask: ArrayLike | None,
                    stop: bool) -> bool:
        """:meth:`roll` / :meth:`stop` in the kernel, for ``(N,)`` float arrays; False (nothing
        done) for anything else or a bad value, which the NumPy path then reports."""
        import driftlab.robot.model_kernel as model_kernel

        n = self._n
        if stop:
            heading = speed_value = np.empty(0)
        else:
            heading, speed_value = (np.asarray(a) for a in (heading_deg_cw, speed))
            if heading.shape != (n,) or speed_value.shape != (n,) or heading.dtype != np.float64 \
                    or speed_value.dtype != np.float64:
                return False
        m = np.empty(0, dtype=bool) if mask is None else self._mask(mask)
        if self._delayed:
            deg, spd = self._enqueue()
        else:
            deg, spd = self._command_deg, self._command_speed
        return bool(model_kernel.roll(heading, speed_value, m, mask is not None, stop, deg, spd))

    def _enqueue(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A queue slot for a command given now, holding each robot's newest command; returns
        its (heading, speed) rows to overwrite.  Commands given at the same time share a slot."""
        head = self._head
        if self._queue_t[head] != self._time_s:
            nxt = (head + 1) % _QUEUE
            # The oldest slot leaves the ring.  Nothing is lost: every slot holds each robot's
            # newest command at its time, so the newer slots supersede it, and a ripe one was put
            # in force by the step it ripened in.  (Putting it in force here would bring back a
            # command older than the one in force: a robot once stopped would roll again.)
            fresh = np.isfinite(self._queue_t[head])
            self._queue_deg[nxt] = self._queue_deg[head] if fresh else self._command_deg
            self._queue_speed[nxt] = self._queue_speed[head] if fresh else self._command_speed
            self._queue_t[nxt] = self._time_s
            self._head = head = nxt
        return self._queue_deg[head], self._queue_speed[head]

    def _apply_due_commands(self, dt_s: float) -> None:
        """Put in force, per robot, the newest queued command whose latency has passed by the
        middle of the coming step."""
        now = self._time_s + 0.5 * dt_s + 1e-9
        if self._uniform_latency and self._counter and fused():
            import driftlab.robot.model_kernel as model_kernel

            self._applied_t = model_kernel.apply_due_uniform(
                self._queue_deg, self._queue_speed, self._queue_t, float(self._latency[0]), now, self._applied_t,
                self._command_deg, self._command_speed)
            return
        if self._uniform_latency:
            due = np.isfinite(self._queue_t) & (self._queue_t + self._latency[0] <= now)
            if due.any():
                newest = int(np.argmax(np.where(due, self._queue_t, -np.inf)))
                if self._queue_t[newest] != self._applied_t:
                    self._applied_t = self._queue_t[newest]
                    self._command_deg = self._queue_deg[newest].copy()
                    self._command_speed = self._queue_speed[newest].copy()
            return
        if self._counter and fused():
            import driftlab.robot.model_kernel as model_kernel

            model_kernel.apply_due(self._queue_deg, self._queue_speed, self._queue_t, self._latency, now,
                                   self._command_deg, self._command_speed)
            return
        due = np.isfinite(self._queue_t)[:, None] & (self._queue_t[:, None] + self._latency[None, :] <= now)
        any_due = due.any(axis=0)
        newest = np.argmax(np.where(due, self._queue_t[:, None], -np.inf), axis=0)
        cols = np.arange(self._n)
        self._command_deg = np.where(any_due, self._queue_deg[newest, cols], self._command_deg)
        self._command_speed = np.where(any_due, self._queue_speed[newest, cols], self._command_speed)

    def reset_heading(self, mask: ArrayLike | None = None) -> None:
        """Sphero set-heading / reset-aim: the current heading becomes RCS 0 (thesis §6.1.3).

        The offset becomes the current arena heading and the commanded heading 0, so the robot
        does not turn.
        """
        m = self._mask(mask)
        self._offset[m] = self._psi[m]
        self._command_deg[m] = 0.0
        self._wrapped_offset = None

    # -- dynamics -------------------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance all robots by ``dt_s`` seconds (the seven stages of the module docstring)."""
        self._check_dt(dt_s)
        r, f, n = self._robot, self._floor, self._n
        self._wrapped_offset = None
        if self._counter:
            if self._rng.frame == self._stepped_frame:
                raise DriftlabError("SpheroModel.step twice in one frame of its streams: tick() them between steps")
            self._stepped_frame = self._rng.frame
        if self._delayed:
            self._apply_due_commands(dt_s)
        if self._counter and fused():
            self._step_fused(dt_s)
            return

        # 1. battery
        draw = r["battery_idle_draw"] + (1.0 - r["battery_idle_draw"]) * self._command_speed / SPEED_MAX
        self._charge = np.maximum(self._charge - draw * dt_s / (60.0 * r["battery_runtime_min"]), 0.0)
        self._alive &= self._charge > 0
        fade = np.minimum(self._charge / r["battery_fade_fraction"], 1.0)

        # 2. target ground speed (Eq. 4.1–4.3), the sagging battery, stiction and the fading battery
        cm_s_per_unit = CM_S_PER_SPEED_UNIT * r["speed_gain"] * f["speed_factor"] * (
            1.0 - r["battery_speed_sag"] * (1.0 - self._charge))
        v_command = self._command_speed * cm_s_per_unit
        v_target = np.where(self._alive & (v_command >= f["stiction_speed_cm_s"]), v_command, 0.0)
        v_target = np.minimum(v_target, fade * SPEED_MAX * cm_s_per_unit)

        # 3. breakaway: grip delay (slip) and heading kick (lateral scatter), both drawn when the
        #    robot starts, so the kick does not depend on the step in which the shell grips
        start = self._alive & (self._v == 0) & (v_target > 0) & ~self._gripping
        if start.any():
            delay_s = f["grip_delay_s"] * self._rng.standard_exponential(n, **site(self._rng, "robot.grip_delay"))
            kick_rad = np.radians(f["start_kick_deg"]) * self._rng.standard_normal(
                n, **site(self._rng, "robot.start_kick"))
            self._grip_left_s = np.where(start, delay_s, self._grip_left_s)
            self._pending_kick_rad = np.where(start, kick_rad, self._pending_kick_rad)
        self._grip_left_s -= dt_s
        self._gripping = (self._gripping | start) & (v_target > 0)
        gripped = self._gripping & (self._grip_left_s <= 0)
        rolling_s = np.where(gripped, -self._grip_left_s, np.where(self._gripping, 0.0, dt_s))
        self._psi += np.where(gripped, self._pending_kick_rad, 0.0)
        self._gripping &= ~gripped

        # 4. speed with bounded acceleration; distance over the ground (trapezoid less rolling slip)
        a = r["max_accel_cm_s2"]
        v_old = self._v
        self._v = np.where(self._alive, v_old + np.clip(v_target - v_old, -a * rolling_s, fade * a * rolling_s), 0.0)
        rho = np.exp(-dt_s / f["slip_correlation_s"])
        innovation = self._rng.standard_normal(n, **site(self._rng, "robot.slip"))
        self._slip_state = rho * self._slip_state + np.sqrt(1.0 - rho**2) * innovation
        ds = np.where(self._alive, 0.5 * (v_old + self._v) * rolling_s, 0.0) * self._ground_fraction()

        # 5. RCS drift
        self._offset += rcs_drift_rad(self._drift_rate, r["rcs_random_walk_deg_sqrt_min"], dt_s, self._rng,
                                      scale=f["rcs_drift_scale"])

        # 6. heading: proportional yaw controller on the gyro heading, plus the wheel mismatch
        error_rad = np.radians(wrap_deg(self._command_deg - np.degrees(self._psi - self._offset)))
        max_turn = np.radians(r["max_turn_rate_deg_s"]) * dt_s
        turn = np.clip(error_rad * -np.expm1(-r["heading_gain_per_s"] * dt_s), -max_turn, max_turn)
        dpsi = np.where(self._alive, turn, 0.0) - r["wheel_mismatch"] / r["track_cm"] * ds
        if self._wobbly:  # the floor's heading noise while rolling, stronger the slower the shell
            ground = np.maximum(ds / dt_s, 1e-9)
            cap = (HEADING_NOISE_SPEED_CM_S / f["heading_noise_saturation_cm_s"]) ** 2
            scale = np.where(ds > 0, np.minimum((HEADING_NOISE_SPEED_CM_S / ground) ** 2, cap), 0.0)
            dpsi += np.radians(f["heading_noise_deg_sqrt_s"]) * scale * np.sqrt(dt_s) * self._rng.standard_normal(
                n, **site(self._rng, "robot.heading_noise"))

        # 7. position along the midpoint heading, plus process noise growing with √distance
        mid = self._psi + 0.5 * dpsi
        noise = (r["position_noise_cm_sqrt_m"] * np.sqrt(ds / 100.0))[:, None] * self._rng.standard_normal(
            (n, 2), **site(self._rng, "robot.position_noise"))
        self._p += ds[:, None] * np.column_stack(cos_sin(mid)) + noise  # (driftlab.robot.trig: the kernel's cos, sin)
        self._psi += dpsi
        self._time_s += dt_s

    def _step_fused(self, dt_s: float) -> None:
        """The step after the latency queue, in the kernel (:mod:`driftlab.robot.model_kernel`)."""
        import driftlab.robot.model_kernel as mk

        k = self._kernel_arrays(dt_s)
        mk.step(float(dt_s), self._rng.frame, self._wobbly, k["keys"], k["robot"], k["floor"], k["factors"],
                self._p, self._psi, self._offset, self._charge, self._alive, self._v, self._command_deg,
                self._command_speed, self._gripping, self._grip_left_s, self._pending_kick_rad, self._slip_state,
                k["words"])
        self._time_s += dt_s

    def _check_dt(self, dt_s: float) -> None:
        """A step length must be a positive number of seconds (checked once per length; NaN is
        never equal to the last one checked, so it is always checked)."""
        if dt_s != self._kernel.get("checked_dt"):
            check_number("dt_s", dt_s, low=0.0, low_open=True, unit="s")
            self._kernel["checked_dt"] = dt_s

    def _kernel_arrays(self, dt_s: float) -> dict[str, np.ndarray]:
        """The kernel's parameter matrices, stream keys and scratch for steps of ``dt_s`` (made
        once, the floor's again after :meth:`set_surfaces`)."""
        import driftlab.robot.model_kernel as mk

        k = self._kernel
        if "robot" not in k:
            k["robot"] = np.ascontiguousarray([self._robot[name] for name in mk.ROBOT_ROWS], dtype=float)
            k["keys"] = np.ascontiguousarray([self._rng.site_keys(site) for site in mk.SITES], dtype=np.uint64)
            k["words"] = np.empty((5, self._n), dtype=np.uint64)
        if "floor" not in k:
            k["floor"] = np.ascontiguousarray([self._floor[name] for name in mk.FLOOR_ROWS], dtype=float)
            k.pop("factors", None)
        if k.get("dt") != dt_s or "factors" not in k:
            k["factors"], k["dt"] = mk.step_factors(self._robot, self._floor, self._drift_rate, dt_s), dt_s
        return k

    def frame_kernel_state(self, dt_s: float) -> tuple | None:
        """What :func:`driftlab.experiments.arena_sim_kernel.run_frames` rolls and steps, the
        model's own arrays (updated in place): None unless the model draws from counter streams
        (the kernels' numbers).  :meth:`frame_kernel_clock` and :meth:`frame_kernel_done` carry
        the scalars in and out."""
        if not self._counter:
            return None
        self._check_dt(dt_s)
        k = self._kernel_arrays(dt_s)
        return (self._wobbly, self._delayed, self._uniform_latency, k["keys"], k["robot"], k["floor"], k["factors"],
                self._p, self._psi, self._offset, self._charge, self._alive, self._v, self._command_deg,
                self._command_speed, self._gripping, self._grip_left_s, self._pending_kick_rad, self._slip_state,
                k["words"], self._queue_deg, self._queue_speed, self._queue_t, self._latency)

    def frame_kernel_clock(self) -> tuple[float, int, float]:
        """``(time, queue head, time of the queued command in force)``."""
        return self._time_s, self._head, self._applied_t

    def frame_kernel_done(self, time_s: float, head: int, applied_t: float, stepped_frame: int | None) -> None:
        """Take back the scalars after the kernel's frames; ``stepped_frame``: the streams' frame
        of its last step (None: it stepped none)."""
        self._time_s, self._head, self._applied_t = float(time_s), int(head), float(applied_t)
        if stepped_frame is not None:
            self._stepped_frame = int(stepped_frame)
            self._wrapped_offset = None

    # -- observed and true state -----------------------------------------------------------------

    @property
    def n_robots(self) -> int:
        """N, the number of robots."""
        return self._n

    @property
    def time_s(self) -> float:
        """Simulated time since construction, s."""
        return self._time_s

    @property
    def position_cm(self) -> NDArray[np.float64]:
        """``(N, 2)`` true positions, arena frame, cm (x right, y down)."""
        return self._p.copy()

    @property
    def heading_rad(self) -> NDArray[np.float64]:
        """``(N,)`` true arena headings, radians from +x toward +y (clockwise on screen), in [−π, π)."""
        return (self._psi + np.pi) % (2 * np.pi) - np.pi

    @property
    def rcs_heading_deg(self) -> NDArray[np.float64]:
        """``(N,)`` the robot's own (gyro) heading, RCS degrees clockwise, in [0, 360)."""
        return np.degrees(self._psi - self._offset) % 360.0

    @property
    def rcs_offset_rad(self) -> NDArray[np.float64]:
        """``(N,)`` the true arena heading of RCS 0, radians (hidden on a real robot), in [−π, π).

        Read-only, computed once per state (a caller may index it robot by robot)."""
        if self._wrapped_offset is None:
            self._wrapped_offset = (self._offset + np.pi) % (2 * np.pi) - np.pi
            self._wrapped_offset.flags.writeable = False
        return self._wrapped_offset

    @property
    def speed_cm_s(self) -> NDArray[np.float64]:
        """``(N,)`` the speed the wheels drive the shell at, cm/s (before rolling slip)."""
        return self._v.copy()

    @property
    def velocity_cm_s(self) -> NDArray[np.float64]:
        """``(N, 2)`` ground velocity (after rolling slip), arena frame, cm/s."""
        return (self._v * self._ground_fraction())[:, None] * np.column_stack((np.cos(self._psi), np.sin(self._psi)))

    @property
    def moving(self) -> NDArray[np.bool_]:
        """``(N,)`` True where the wheels drive the shell (speed > 0)."""
        return self._v > 0

    @property
    def battery_fraction(self) -> NDArray[np.float64]:
        """``(N,)`` remaining charge in [0, 1] (hidden on a real robot)."""
        return self._charge.copy()

    @property
    def battery_alive(self) -> NDArray[np.bool_]:
        """``(N,)`` False once the battery has run empty; the robot then never moves again."""
        return self._alive.copy()

    @property
    def battery_charged(self) -> NDArray[np.bool_]:
        """``(N,)`` what a real Sphero reports (thesis §1): True above the fade fraction, else "empty"."""
        return self._charge > self._robot["battery_fade_fraction"]

    # -- helpers ---------------------------------------------------------------------------------

    def _array(self, name: str, value: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
        return check_numbers(name, value, shape=shape)

    def _ground_fraction(self) -> NDArray[np.float64]:
        """``(N,)`` the fraction of the wheels' motion the shell makes over the ground (rolling slip)."""
        return np.maximum(1.0 - self._floor["slip_sd"] * self._slip_state, 0.0)

    def _mask(self, mask: ArrayLike | None) -> NDArray[np.bool_]:
        if mask is None:
            return np.ones(self._n, dtype=bool)
        m = np.asarray(mask)
        if m.dtype != bool or m.shape != (self._n,):
            raise DriftlabError(f"mask must be a boolean array of shape ({self._n},), got {m.dtype} {m.shape}")
        return m
