"""A Kalman filter whose update is robust: one wild sample moves the correction by a bounded step.

Real error samples have heavy tails: a reflection makes the tracker jump, a robot is knocked,
a pass is cut short.  The Kalman filter (:class:`~driftlab.learners.kalman.Kalman`) moves by
``K ν`` for an innovation ``ν`` of any size, so a sample 10 σ off drags the correction 10 K σ —
and, worse, persuades it that the error jumped.  Here the innovation standardised by its
predictive standard deviation without a jump, ``z = ν / √(r S₀)``, passes through Huber's
influence function

    ψ_c(z) = max(−c, min(c, z))             (Huber, Ann. Math. Statist. 35, 1964)

before the update, ``b̂ ← b̂ + K √(r S₀) ψ_c(z)``, and the jump is weighed by the likelihood of
``ψ_c(z)`` rather than ``z``: within ``c`` standard deviations a sample is used exactly as by
the Kalman filter (ordinary samples are averaged the same way), beyond it it counts as a sample
``c`` σ off — evidence that saturates instead of a declared jump.  This is the M-estimation form
of the robust Kalman filter (Masreliez & Martin, IEEE Trans. Automatic Control 22(3), 1977;
Ruckdeschel, Spangl & Pupashenko, Statistical Papers 55, 2014, for the clipped update).  A real
step of the error still gets through: its samples keep coming, ``c`` σ at a time, each raising
the filter's variance, until its gain follows them.

Parameters as :class:`~driftlab.learners.kalman.Kalman`'s, and ``clip`` (``c``, in standard
deviations; 2.5 leaves a Gaussian sample untouched 99 % of the time).  Its jump prior is less
sceptical than the Kalman filter's (``jump_probability = 0.001``, ``jump_sd = 3``): a clipped
sample is evidence of at most ``c`` σ, so a real step must be believed sooner.

>>> from driftlab.learners.kalman import Kalman
>>> moves = []
>>> for learner in (Kalman(noise_sd=1.0, drift_sd=0.0), Huber(noise_sd=1.0, drift_sd=0.0)):
...     for e in [1.0, -1.0, 0.5, -0.5]:
...         before = learner.update([[e, 0.0]])[0, 0]
...     moves.append(round(float(learner.update([[10.0, 0.0]])[0, 0] - before), 2))
>>> moves           # a 10 σ sample after four: the mean moves by 10/5; Huber's by K √S c = 0.2 · 1.12 · 2.5
[2.0, 0.56]
"""

from __future__ import annotations

from typing import Any

import numpy as np

from driftlab.learners.kalman import Kalman
from driftlab.validate import check_number


class Huber(Kalman):
    """Robust Kalman filter: innovations clipped by Huber's ψ, so one wild sample moves it a bounded step.

    Args:
        clip: ``c``, where ψ clips the standardised innovation, in standard deviations.
        noise_sd, drift_sd, initial_sd, jump_probability, jump_sd, jump_persistence, memory: as
            :class:`~driftlab.learners.kalman.Kalman`.
    """

    name = "huber"

    def __init__(self, clip: float = 2.5, noise_sd: float | None = None, drift_sd: float | None = None,
                 initial_sd: float | None = None, jump_probability: float = 0.001, jump_sd: float = 3.0,
                 jump_persistence: float = 0.8, memory: int = 100) -> None:
        self.clip = check_number("clip", clip, low=0.0, low_open=True)
        super().__init__(noise_sd=noise_sd, drift_sd=drift_sd, initial_sd=initial_sd,
                         jump_probability=jump_probability, jump_sd=jump_sd, jump_persistence=jump_persistence,
                         memory=memory)
        self._clip = self.clip

    def params(self) -> dict[str, Any]:
        return {"clip": self.clip, **super().params()}

    def _innovation(self, nu: np.ndarray, s0: np.ndarray, inv_r: np.ndarray,
                    z2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sd = np.divide(inv_r, s0, out=self._work("huber_sd", nu.shape))
        np.sqrt(sd, out=sd)  # 1 / √(r S₀)
        psi = np.multiply(nu, sd, out=z2)
        np.clip(psi, -self.clip, self.clip, out=psi)
        moved = np.divide(psi, sd, out=nu)
        np.square(psi, out=psi)
        psi *= s0  # z² = ψ² S₀ = moved² / r
        return moved, psi
