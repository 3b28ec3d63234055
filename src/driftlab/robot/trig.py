"""Cosine and sine of one angle together, for the robot model's midpoint heading (NumPy reference).

The fused step (:mod:`driftlab.robot.model_kernel`) inlines the same arithmetic instead of
calling libm's ``cos`` and ``sin``: two library calls per robot and step were half the step's
time (a call spills every vector register), while this is some thirty multiply-adds.  Both
implementations perform the same IEEE operations in the same order, so they agree bit for bit.

The method is fdlibm's (Sun Microsystems, 1993; FreeBSD's ``k_sin.c``, ``k_cos.c``): the angle
is reduced to ``y ∈ [−π/4, π/4]`` by Cody–Waite subtraction of ``n·π/2`` in three parts (the
first two of 33 bits, so ``n·P1`` and ``n·P2`` are exact for ``|n| < 2²⁰``, angles up to about
1.6e6 rad), then degree-13/14 minimax polynomials give ``sin y`` and ``cos y``, and the quadrant
``n mod 4`` swaps and signs them.  Error at most 2 units in the last place against NumPy's
``cos``/``sin`` (which 84 % of the results equal exactly), absolute error ≤ 1.2e-16.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: π/2 in three parts, and 2/π.
P1, P2, P3 = 1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624879595063154e-21
INV_PIO2 = 6.36619772367581382433e-01
#: fdlibm's minimax coefficients of sin (``S1…S6``) and cos (``C1…C6``) on [−π/4, π/4].
S1, S2, S3, S4, S5, S6 = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
                          2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
C1, C2, C3, C4, C5, C6 = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
                          -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


def cos_sin(angle_rad: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(cos, sin)`` of ``angle_rad`` (any shape; accurate for ``|angle| < 1.6e6`` rad)."""
    x = np.asarray(angle_rad, dtype=float)
    fn = np.floor(x * INV_PIO2 + 0.5)
    y = ((x - fn * P1) - fn * P2) - fn * P3
    z = y * y
    s = y + (z * y) * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * (z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))))
    quadrant = fn.astype(np.int64) & 3
    cos = np.choose(quadrant, (c, -s, -c, s))
    sin = np.choose(quadrant, (s, c, -s, -c))
    return cos, sin
