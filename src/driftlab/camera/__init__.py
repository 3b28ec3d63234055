"""The simulated overhead camera (thesis §6.1.1): arena cm to noisy pixel detections."""

from driftlab.camera.model import PX_PER_CM, CameraModel

__all__ = ["PX_PER_CM", "CameraModel"]
