"""The constants of the robust noise-scale estimate, shared by the NumPy reference
(:mod:`driftlab.learners.noise_scale`) and the fused kernels (which must not import the reference:
it imports them)."""

from __future__ import annotations

import math

#: Differences are clipped at this many standard deviations.
CLIP = 2.5
#: E[min(z², c²)] for z ~ N(0, 1) at c = CLIP: the clipped mean's bias factor under Gaussian noise.
KAPPA = (math.erf(CLIP / math.sqrt(2)) - 2 * CLIP * math.exp(-CLIP**2 / 2) / math.sqrt(2 * math.pi)
         + CLIP**2 * math.erfc(CLIP / math.sqrt(2)))
#: The smallest variance reported (errors that never vary would otherwise give 0).
MIN_VARIANCE = 1e-12
