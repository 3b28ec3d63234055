"""The point-mass simulation of thesis §5 (Algorithms 1–3 in its appendix), vectorised.

State: position ``p`` and target ``p_target``, both starting at (0, 0), one pair per
stream (repetition); the target moves by ``s_ref = (50, 0)`` cm after every step.  In the
thesis's **open loop** one step is::

    s      = p_target − p                 # commanded motion
    p_real = p + s + ε                    # ε: the environment's disturbance
    e      = p_target − p_real            # observed error (= −ε)
    μ_c    = learner.update(e)
    p      = p_real + μ_c                 # the correction is applied after the fact
    p_target += s_ref

(the printed loop conditions ``while t ≥ T`` mean ``while t < T``, thesis.md errata 3).
Because ``e = −ε`` whatever the correction, the learners there simply average the noise.

In the **closed loop** the correction is added to the command, as on a real robot
(thesis §6.1.1, thesis.md errata 5)::

    s      = p_target − p + μ_c           # the correction applied so far
    p_real = p + s + ε
    e_res  = p_target − p_real            # what a camera sees: −μ_c − ε
    feed   = e_res + μ_c  ("raw", driftlab's default: the reconstructed uncorrected error)
           | e_res        ("residual", the naive variant; AIA/IAM then converge to −μ/2)
    learner.update(feed);  p = p_real;  p_target += s_ref

Every array is time-major with the stream on the next axis: ``trace[t]`` is the
``batch_shape + (2,)`` state at step ``t``.  The ideal correction is ``−μ``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.learners import Learner
from driftlab.noise import NoiseModel
from driftlab.validate import check_int

LOOPS = ("open", "closed")
FEEDS = ("raw", "residual")
STEP_CM = (50.0, 0.0)  # s_ref, thesis §5.1


@dataclass(frozen=True)
class PointMassRun:
    """The trace of a point-mass run; every array is ``(n_steps,) + batch_shape + (2,)`` in cm.

    Attributes:
        targets_cm: ``p_target`` aimed for at each step.
        positions_cm: ``p`` at the end of each step (after the correction in open loop).
        errors_cm: the error fed to the learner at each step.
        corrections_cm: ``μ_c`` after each step's update.
    """

    targets_cm: np.ndarray
    positions_cm: np.ndarray
    errors_cm: np.ndarray
    corrections_cm: np.ndarray

    @property
    def final_correction_cm(self) -> np.ndarray:
        """``μ_c`` at the end of the run, ``batch_shape + (2,)``."""
        return self.corrections_cm[-1]


def run_point_mass(
    learner: Learner,
    disturbance_cm: np.ndarray,
    *,
    loop: str = "open",
    feed: str = "raw",
    step_cm: tuple[float, float] = STEP_CM,
) -> PointMassRun:
    """Run the point-mass simulation on a pre-drawn disturbance ``ε``.

    Args:
        learner: any learner; it is reset to the disturbance's batch shape.
        disturbance_cm: ``ε`` for every step and stream, ``(n_steps,) + batch_shape + (2,)``.
        loop: ``"open"`` (thesis Algorithm 1) or ``"closed"`` (correction in the command).
        feed: in closed loop, ``"raw"`` (reconstructed uncorrected error) or ``"residual"``.
        step_cm: ``s_ref``, how far the target moves per step.
    """
    eps = np.asarray(disturbance_cm, dtype=float)
    if eps.ndim < 2 or eps.shape[-1] != 2 or eps.shape[0] < 1:
        raise DriftlabError(f"disturbance must have shape (n_steps >= 1, ..., 2), got {eps.shape}")
    if loop not in LOOPS:
        raise DriftlabError(f"unknown loop {loop!r}; expected one of {', '.join(LOOPS)}")
    if feed not in FEEDS:
        raise DriftlabError(f"unknown feed {feed!r}; expected one of {', '.join(FEEDS)}")
    n_steps, batch = eps.shape[0], eps.shape[1:-1]
    learner.reset(batch)
    s_ref = np.asarray(step_cm, dtype=float)
    targets, positions, errors, corrections = (np.empty_like(eps) for _ in range(4))
    p = np.zeros(batch + (2,))
    target = np.zeros(batch + (2,))
    closed, raw = loop == "closed", feed == "raw"
    for t in range(n_steps):
        applied = learner.correction if closed else 0.0
        p_real = target + applied + eps[t]  # = p + s + ε with s = target − p (+ μ_c)
        e = target - p_real
        if closed and raw:
            e = e + applied
        c = learner.update(e)
        p = p_real if closed else p_real + c
        targets[t], positions[t], errors[t], corrections[t] = target, p, e, c
        target = target + s_ref
    return PointMassRun(targets, positions, errors, corrections)


def simulate(
    learner: Learner,
    noise: NoiseModel,
    *,
    n_steps: int,
    n_reps: int,
    rng: np.random.Generator,
    loop: str = "open",
    feed: str = "raw",
) -> PointMassRun:
    """Draw ``n_steps × n_reps`` disturbances from ``noise`` and run :func:`run_point_mass`.

    >>> from driftlab.learners import make_learner
    >>> from driftlab.noise import Gaussian
    >>> run = simulate(make_learner("atc"), Gaussian(-5, 1), n_steps=30, n_reps=100,
    ...                rng=np.random.default_rng(0))
    >>> bool(abs(run.final_correction_cm.mean() - 5.0) < 0.1)
    True
    """
    n_steps, n_reps = check_int("n_steps", n_steps, 1), check_int("n_reps", n_reps, 1)
    eps = noise.sample_steps(rng, n_steps, (n_reps,))
    return run_point_mass(learner, eps, loop=loop, feed=feed)
