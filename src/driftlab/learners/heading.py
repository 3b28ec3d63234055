"""A heading offset and a speed gain, learned by recursive least squares: a correction that turns with the robot.

A rolling robot's systematic error is mostly not an additive vector: it heads ``δθ`` off the
commanded direction (a heading-reference offset, a wheel mismatch) and covers ``k`` times the
commanded distance (grip, battery).  Written with complex numbers for the plane, the commanded
displacement ``c`` becomes the observed displacement

    o = g c + noise,     g = k e^{iδθ}

— one complex gain, whatever the direction of travel.  Its least-squares estimate with
exponential forgetting ``λ`` (recursive least squares, e.g. Ljung & Söderström, *Theory and
Practice of Recursive Identification*, 1983, §2.6; here the regression is one complex
parameter, so the recursion is two running sums)::

    N ← λ N + o c̄,     D ← λ D + |c|²,     ĝ = N / D

Two guards make it safe to apply in a closed loop, where a wild first sample (a robot still
turning after its calibration) would otherwise set the turn it is sent with: the sums start
from ``prior_samples`` samples of ``g = 1`` (of ``reference_length``; forgotten like any
sample), and a sample more than ``clip`` (relative to the command's length; 0.25 ≈ 14°) off
what ``ĝ`` predicts is weighed down to Huber's ``min(1, clip/|ρ|)``, so one sample moves ``ĝ``
a bounded step.

The correction is applied by rotating and scaling the command, ``c' = c / ĝ`` (the controller
turns its forward vector by ``−δθ`` and shortens it by ``1/k``; ``correction_kind =
"transform"``), so a learned offset turns with the robot: on a straight driven both ways an
error that turns with the direction of travel — the robot veering to its own left either way —
is corrected on both legs, where an additive correction in the arena frame averages to nothing.
It loses where the error does *not* turn with the robot: a tilted floor pushes every leg the
same way in the arena, which a rotation and a gain cannot express.

Errors are fed as everywhere in driftlab, ``e = commanded − observed`` displacement (thesis
§5: ``p_target − p_real``), with the command of that sample (``update(errors, command=…)``);
without one the command is taken as ``(reference_length, 0)``: the controller's error samples
are in the path frame of the aim, scaled to ``u`` px, so the command there is along x.  The
correction reported is ``(δθ, k − 1)`` (radians counter-clockwise, and the gain's excess),
``0`` before any sample; :meth:`Heading.offset_for` gives the additive correction it amounts
to for a given command, ``(1 − ĝ) c``.

The step is written twice (:mod:`driftlab.kernel`): the NumPy reference, and a fused loop
(:mod:`driftlab.learners.heading_kernel`) for big batches; the two are tested equal.

>>> learner = Heading(prior_samples=0)                          # no prior: the first sample taken whole
>>> c = learner.update([[0.0, -5.0]], command=[[50.0, 0.0]])   # sent 50 ahead, went 5 off to the side
>>> round(float(np.degrees(c[0, 0])), 2), round(float(c[0, 1]), 4)
(5.71, 0.005)
>>> learner.offset_for([[-50.0, 0.0]]).round(2).tolist()           # sent back: off to its own side again
[[0.0, 5.0]]
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from driftlab.errors import DriftlabError
from driftlab.learners.noise_scale import use_fused
from driftlab.learners.stateful import ArrayLearner, Layout
from driftlab.validate import check_number


def _as_complex(pairs: np.ndarray) -> np.ndarray:
    """``batch + (2,)`` float (x, y) pairs as ``batch`` complex numbers ``x + iy`` — a view when
    ``pairs`` is C-contiguous (the learner's own arrays), a copy otherwise."""
    pairs = np.ascontiguousarray(pairs, dtype=float)
    return pairs.reshape(-1, 2).view(np.complex128).reshape(pairs.shape[:-1])


class Heading(ArrayLearner):
    """Heading offset δθ and speed gain k by recursive least squares; corrects by rotating and scaling the command.

    Args:
        forgetting: ``λ`` in (0, 1], the weight of the past per sample (1: all samples alike;
            0.98 remembers about the last 100).
        reference_length: the length of the command assumed when none is given (the
            controller's ``u``, the point-mass step of 50 cm), in the errors' unit.
        prior_samples: the prior's weight, in samples of ``g = 1``.
        clip: the relative residual ``|o − ĝc| / |c|`` beyond which a sample is weighed down.
    """

    name = "heading"
    correction_kind: ClassVar[str] = "transform"

    def __init__(self, forgetting: float = 0.98, reference_length: float = 50.0, prior_samples: float = 0.5,
                 clip: float = 0.25) -> None:
        super().__init__()
        self.forgetting = check_number("forgetting", forgetting, low=0.0, high=1.0, low_open=True)
        self.reference_length = check_number("reference_length", reference_length, low=0.0, low_open=True)
        self.prior_samples = check_number("prior_samples", prior_samples, low=0.0)
        self.clip = check_number("clip", clip, low=0.0, low_open=True)
        self._command: np.ndarray | None = None

    def params(self) -> dict[str, Any]:
        return {"forgetting": self.forgetting, "reference_length": self.reference_length,
                "prior_samples": self.prior_samples, "clip": self.clip}

    def _layout(self) -> Layout:
        # num: (re, im) pairs, batch + (2,) (viewed as complex: one complex number per stream); den: batch.
        return {"num": ((), (2,)), "den": ((), ())}

    def _initialise(self, state: dict[str, np.ndarray]) -> None:
        prior = self.prior_samples * self.reference_length**2  # g = 1, as if seen this many times
        state["num"][..., 0], state["den"][...] = prior, prior

    # ------------------------------------------------------------------------- feeding
    def update(self, errors: np.ndarray, mask: np.ndarray | None = None,
               command: np.ndarray | None = None) -> np.ndarray:
        """Feed one error per stream with the command it was measured against (default
        ``(reference_length, 0)``); see :meth:`Learner.update <driftlab.learners.base.Learner.update>`."""
        if command is not None:
            command = np.asarray(command, dtype=float)
            if command.shape != np.shape(errors):
                raise DriftlabError(f"command must have the errors' shape {np.shape(errors)}, got {command.shape}")
        self._command = command
        try:
            return super().update(errors, mask)
        finally:
            self._command = None

    def update_sequence(self, errors: np.ndarray, feedback: float = 0.0,
                        command: np.ndarray | None = None) -> np.ndarray:
        """A whole run, as :meth:`Learner.update_sequence <driftlab.learners.base.Learner.update_sequence>`,
        with the command of every step (``(n_steps,) + batch + (2,)``, default along x)."""
        if command is None:
            return super().update_sequence(errors, feedback)
        x, command = np.asarray(errors, dtype=float), np.asarray(command, dtype=float)
        if command.shape != x.shape:
            raise DriftlabError(f"command must have the errors' shape {x.shape}, got {command.shape}")
        out = np.empty_like(x)
        for t in range(len(x)):
            fed = x[t] if not feedback or self._correction is None else x[t] + feedback * self._correction
            out[t] = self.update(fed, command=command[t])
        return out

    def _update(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        command = self._command
        self._on_streams(mask, lambda select, correction, state:
                         self._learn(errors[select], None if command is None else command[select], correction, state))

    def _step(self, errors: np.ndarray, count: np.ndarray, correction: np.ndarray,
              state: dict[str, np.ndarray]) -> None:  # pragma: no cover - _update calls _learn
        self._learn(errors, None, correction, state)

    def _complex_work(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        return _as_complex(self._work(name, shape + (2,)))

    def _learn(self, errors: np.ndarray, command: np.ndarray | None, correction: np.ndarray,
               state: dict[str, np.ndarray]) -> None:
        shape = errors.shape[:-1]
        streams = int(np.prod(shape))
        if use_fused(streams) and correction.flags.c_contiguous and state["num"].flags.c_contiguous:
            import driftlab.learners.heading_kernel as heading_kernel

            flat = (streams, 2)
            heading_kernel.learn(np.ascontiguousarray(errors, dtype=float).reshape(flat),
                                 np.zeros((0, 2)) if command is None
                                 else np.ascontiguousarray(command, dtype=float).reshape(flat),
                                 self.reference_length, self.forgetting, self.clip, state["num"].reshape(flat),
                                 state["den"].reshape(streams), correction.reshape(flat))
            return
        # The plane as complex numbers, one per stream: views of the (x, y) pairs, no copies.
        o = self._complex_work("o", shape)  # the observed displacement o = c − e
        if command is None:  # (reference_length, 0)
            np.subtract(self.reference_length, _as_complex(errors), out=o)
            c: np.ndarray | complex = complex(self.reference_length)
            c2: np.ndarray | float = self.reference_length**2
        else:
            c = _as_complex(command)
            np.subtract(c, _as_complex(errors), out=o)
            cxy = np.ascontiguousarray(command)
            c2 = self._work("c2", shape)
            np.square(cxy[..., 0], out=c2)
            c2 += np.square(cxy[..., 1])
        num = _as_complex(state["num"])
        den = state["den"]
        lam = self.forgetting
        # The weight of this sample: 1, or less if it is more than `clip` (relative) off what ĝ
        # predicts — Huber's weight min(1, c/|ρ|) = √min(1, c²|c|²/|ρ c|²), so one wild sample
        # moves ĝ a bounded step.
        g = self._gain(num, den, out=self._complex_work("g", shape))
        res = g
        res *= c
        np.subtract(o, res, out=res)  # ρ c = o − ĝ c
        rf = res.reshape(-1).view(float).reshape(shape + (2,))
        r2 = self._work("r2", shape)
        np.square(rf[..., 0], out=r2)
        r2 += np.square(rf[..., 1])
        np.maximum(r2, 1e-300, out=r2)
        weight = np.divide(c2, r2, out=r2)
        weight *= self.clip**2
        np.minimum(weight, 1.0, out=weight)
        np.sqrt(weight, out=weight)
        # N ← λ N + w o c̄,  D ← λ D + w |c|²
        if command is not None:
            o *= np.conjugate(c)
        else:
            o *= self.reference_length
        o *= weight
        num *= lam
        num += o
        den *= lam
        den += weight * c2
        g = self._gain(num, den, out=self._complex_work("g", shape))
        gf = g.reshape(-1).view(float).reshape(shape + (2,))
        np.arctan2(gf[..., 1], gf[..., 0], out=correction[..., 0])
        np.abs(g, out=correction[..., 1])
        correction[..., 1] -= 1.0

    @staticmethod
    def _gain(num: np.ndarray, den: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``ĝ`` as complex numbers, ``batch``; 1 where nothing was commanded yet."""
        if den.size and den.min() > 0:
            return np.divide(num, den, out=out)
        known = den > 0
        g = np.divide(num, np.where(known, den, 1.0), out=out)
        g[~known] = 1.0
        return g

    # ------------------------------------------------------------------------- using it
    @property
    def gain(self) -> np.ndarray:
        """``ĝ = k e^{iδθ}`` as ``(re, im)``, ``batch + (2,)``."""
        _ = self.correction
        g = self._gain(_as_complex(self._state["num"]), self._state["den"])
        return np.stack([g.real, g.imag], axis=-1)

    @property
    def heading_offset_rad(self) -> np.ndarray:
        """``δθ``, ``batch``: radians counter-clockwise from the command to the observed motion."""
        return self.correction[..., 0]

    @property
    def speed_gain(self) -> np.ndarray:
        """``k``, ``batch``: observed distance per commanded distance."""
        return self.correction[..., 1] + 1.0

    def apply_transform(self, vectors: np.ndarray) -> np.ndarray:
        """The commands that make the robot move by ``vectors`` (``batch + (2,)``): ``c / ĝ``,
        i.e. turned by ``−δθ`` and scaled by ``1/k``."""
        v = np.asarray(vectors, dtype=float)
        g = self.gain
        g2 = np.square(g).sum(axis=-1)
        # v / g = v ḡ / |g|²
        return np.stack([(v[..., 0] * g[..., 0] + v[..., 1] * g[..., 1]) / g2,
                         (v[..., 1] * g[..., 0] - v[..., 0] * g[..., 1]) / g2], axis=-1)

    def offset_for(self, command: np.ndarray) -> np.ndarray:
        """The additive correction the learned gain amounts to for ``command``: ``(1 − ĝ) c``,
        the expected error ``e = c − ĝ c`` (``batch + (2,)``, comparable with an offset learner's μ_c)."""
        c = np.asarray(command, dtype=float)
        g = self.gain
        gc = np.stack([g[..., 0] * c[..., 0] - g[..., 1] * c[..., 1], g[..., 0] * c[..., 1] + g[..., 1] * c[..., 0]],
                      axis=-1)
        return c - gc
