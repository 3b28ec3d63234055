"""The simulated camera's observation, fused (numba); the NumPy reference is
:meth:`driftlab.camera.model.CameraModel.observe` (its module docstring has the effects).

One loop over the robots: in image, dropped, reflected, noise — with the random numbers
computed in place from the counter-based streams (:mod:`driftlab.noise.counter_kernel`) at the
reference's draw sites, so the two agree bit for bit (the kernel computes the reflection and
noise numbers only for the robots that use them; a number's value does not depend on that).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from driftlab.kernel import JIT_OPTIONS
from driftlab.noise.counter_kernel import counter_word, nasam, normal_of, uniform, uniform_of

#: The draw sites, in the order :func:`observe` takes their keys.
SITES = ("camera.drop", "camera.reflect", "camera.noise", "camera.reflection_xy", "camera.spot")


@numba.njit(**JIT_OPTIONS)
def observe(true_cm, frame, k_drop, k_reflect, k_noise, k_xy, k_spot, px_per_cm, width_px, height_px, noise_std_px,
            drop_probability, reflection_probability, spotted, spots, out, valid):
    """Fill ``out`` (N, 2) px (NaN where not detected) and ``valid`` (N,); False if a position is not finite."""
    n = true_cm.shape[0]
    for i in range(n):
        if not (np.isfinite(true_cm[i, 0]) and np.isfinite(true_cm[i, 1])):
            return False
    c0 = counter_word(frame, 0)
    c1 = counter_word(frame, 1)
    n_spots = spots.shape[0]
    words = np.empty((4, n), dtype=np.uint64)  # the numbers every robot needs, hashed first (a loop that vectorises)
    for i in range(n):
        words[0, i] = nasam(k_drop[i] ^ c0)
    for i in range(n):
        words[1, i] = nasam(k_reflect[i] ^ c0)
    for i in range(n):
        words[2, i] = nasam(k_noise[i] ^ c0)
    for i in range(n):
        words[3, i] = nasam(k_noise[i] ^ c1)
    for i in range(n):
        x = true_cm[i, 0] * px_per_cm
        y = true_cm[i, 1] * px_per_cm
        inside = x >= 0 and x <= width_px and y >= 0 and y <= height_px
        ok = inside and not (uniform_of(words[0, i]) < drop_probability)
        valid[i] = ok
        if not ok:
            out[i, 0] = math.nan
            out[i, 1] = math.nan
            continue
        if uniform_of(words[1, i]) < reflection_probability:
            if spotted:
                k = min(0 + int(math.floor(uniform(k_spot[i], c0) * (n_spots - 0))), n_spots - 1)
                x, y = spots[k, 0], spots[k, 1]
            else:
                x = 0.0 + (width_px - 0.0) * uniform(k_xy[i], c0)
                y = 0.0 + (height_px - 0.0) * uniform(k_xy[i], c1)
        out[i, 0] = x + (0.0 + noise_std_px * normal_of(words[2, i]))
        out[i, 1] = y + (0.0 + noise_std_px * normal_of(words[3, i]))
    return True
