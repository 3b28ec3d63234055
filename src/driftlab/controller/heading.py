"""Calibration of the robot's heading frame and the command angle (thesis §6.1.3).

The robot rolls at RCS heading 0 from ``p_origin`` to ``p_real``; the direction of
``p_calib = p_real − p_origin`` in the arena is the offset ``γ`` between the robot's heading
frame (RCS) and the arena.  To drive toward arena direction ``θ`` the robot is commanded the
RCS heading ``β``.

Sign convention: the thesis writes ``β = γ − θ`` with angles counter-clockwise in a y-up
camera frame, and the RCS clockwise.  driftlab measures arena angles with ``atan2`` on image
coordinates (y down), so they grow clockwise on the screen, as the RCS does, and the same
command is ``β = θ − γ``: identical headings, one sign flip of the frame.
"""

from __future__ import annotations

import numpy as np


def heading_offset_rad(origin_px: np.ndarray, end_px: np.ndarray) -> np.ndarray:
    """``γ``: arena direction (rad, from +x toward +y) of the calibration roll, shape ``(...,)``."""
    d = np.asarray(end_px, dtype=float) - np.asarray(origin_px, dtype=float)
    return np.arctan2(d[..., 1], d[..., 0])


def command_heading_deg_cw(theta_rad: np.ndarray, gamma_rad: np.ndarray) -> np.ndarray:
    """``β`` in RCS degrees clockwise, in [0, 360), to drive toward arena direction ``θ``."""
    return np.degrees(np.asarray(theta_rad) - np.asarray(gamma_rad)) % 360.0
