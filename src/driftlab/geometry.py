"""Plane geometry on ``(..., 2)`` arrays: unit vectors and the path frame.

Arena frame: image pixels (or cm), x right, y down.  The **path frame** of a direction
``a`` has its first axis along ``a`` and its second axis ``perp(a)``, ``a`` turned by +90°
from +x toward +y — with y down, that is to the *right* of the direction of travel.  It is
the frame of the thesis's motion analysis (§4.1: x along the drive direction, y lateral).
"""

from __future__ import annotations

import numpy as np


def norm(v: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis."""
    return np.hypot(v[..., 0], v[..., 1])


def unit(v: np.ndarray) -> np.ndarray:
    """``v / |v|``; zero vectors give (1, 0) so that a direction is always defined."""
    return _divide(v, norm(v))


def _divide(v: np.ndarray, size: np.ndarray) -> np.ndarray:
    """``v / size``, (1, 0) where ``size`` is not positive (zero or NaN vectors)."""
    size = size[..., None]
    safe = np.where(size > 0, size, 1.0)
    return np.where(size > 0, v / safe, np.array([1.0, 0.0]))


def length(v: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis as ``sqrt(x² + y²)``: :func:`norm` without ``hypot``'s
    guard against overflow, the same to an ulp at arena scales and several times cheaper.  The
    per-frame arena step (controller, pass stream) uses it, so that its fused kernels can
    compute the very same numbers."""
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])


def direction(v: np.ndarray) -> np.ndarray:
    """:func:`unit` with :func:`length`: ``v / |v|``, zero (or NaN) vectors give (1, 0)."""
    return _divide(v, length(v))


def perp(a: np.ndarray) -> np.ndarray:
    """``a`` turned by +90° (from +x toward +y): ``(−a_y, a_x)``."""
    return np.stack([-a[..., 1], a[..., 0]], axis=-1)


def to_path_frame(v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Components of ``v`` along the unit direction ``a`` and along ``perp(a)``."""
    return np.stack([v[..., 0] * a[..., 0] + v[..., 1] * a[..., 1],
                     -v[..., 0] * a[..., 1] + v[..., 1] * a[..., 0]], axis=-1)


def from_path_frame(w: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The arena vector whose path-frame components along ``a`` are ``w``."""
    return np.stack([w[..., 0] * a[..., 0] - w[..., 1] * a[..., 1],
                     w[..., 0] * a[..., 1] + w[..., 1] * a[..., 0]], axis=-1)
