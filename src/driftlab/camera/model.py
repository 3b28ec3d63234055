"""A simulated overhead camera: arena centimetres in, noisy pixel detections out.

Thesis §6.1.1 (docs/model.md, Parts): one camera looks down on a 4 × 3 m arena and delivers
1600 × 1200 px images, i.e. 4 px/cm; the ``tracking`` node finds each Sphero in the image
and publishes its position ``p_real`` in pixels.  Reflections on the floor sometimes make a
detection jump to a wrong place (§6.3, §6.4), and a tracker can lose a robot for a frame.

Frames and units
    Arena centimetres and image pixels share one origin and one set of axes: the top-left
    corner of the image, x to the right, y **down** (as in an image).  So the mapping is a
    pure scale, ``px = px_per_cm · cm``.

What one observation does, per robot and frame (the draws are independent):
    1. A robot whose true position lies outside the image is not detected.
    2. A detected robot is *dropped* with probability ``drop_probability``: the tracker
       returns nothing (``valid`` False, position NaN).
    3. Otherwise the detection is a *reflection* with probability ``reflection_probability``:
       it lands on a wrong place, uniformly anywhere in the image when
       ``reflection_spots_px`` is None, else on one of those fixed spots (a lamp's glare on
       the floor), chosen uniformly.  The tracker cannot tell: ``valid`` stays True.
    4. Gaussian noise with standard deviation ``noise_std_px`` is added to every detection
       (true or reflected), independently per axis.

Defaults not published by the thesis, chosen and stated here: 30 fps (a common rate for a
1600 × 1200 camera); 1 px noise (a quarter of a centimetre: a blob centroid on a 30 px
robot); a reflection probability of 1e-4 per robot and frame (about ten jumps per robot
per hour at 30 fps, a few of which fall inside a measured pass: of the order of the "one
or two" outlier passes the thesis removed per file, §6.2); a drop probability of 1 %.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from driftlab.errors import DriftlabError
from driftlab.kernel import fused
from driftlab.noise.counter import is_counter_streams, site
from driftlab.sphero import ARENA_PX_PER_CM
from driftlab.validate import check_int, check_number

PX_PER_CM = ARENA_PX_PER_CM
"""Image scale of the thesis's arena: 1600 px over 400 cm (thesis §6.1.1; :mod:`driftlab.sphero`)."""


@dataclass(frozen=True)
class CameraModel:
    """Parameters of the simulated overhead camera (thesis §6.1.1, §6.3).

    Attributes:
        width_px, height_px: image size in pixels (1600 × 1200).
        px_per_cm: image scale (4 px/cm: 4 × 3 m arena).
        frame_rate_hz: frames per second (30, an assumption: the thesis gives none).
        noise_std_px: standard deviation of the Gaussian position noise per axis, px.
        reflection_probability: chance per robot and frame that the detection jumps to a
            reflection instead of the robot.
        reflection_spots_px: None for reflections uniformly anywhere in the image, or a
            sequence of fixed (x, y) spots in px, all inside the image; stored as a tuple
            of float pairs.
        drop_probability: chance per robot and frame that the tracker reports nothing.

    See the module docstring for the frame convention and the order of the effects.
    """

    width_px: int = 1600
    height_px: int = 1200
    px_per_cm: float = PX_PER_CM
    frame_rate_hz: float = 30.0
    noise_std_px: float = 1.0
    reflection_probability: float = 1e-4
    reflection_spots_px: tuple[tuple[float, float], ...] | None = None
    drop_probability: float = 0.01

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), 1))
        check_number("px_per_cm", self.px_per_cm, low=0.0, low_open=True)
        check_number("frame_rate_hz", self.frame_rate_hz, low=0.0, low_open=True)
        check_number("noise_std_px", self.noise_std_px, low=0.0)
        check_number("reflection_probability", self.reflection_probability, low=0.0, high=1.0)
        check_number("drop_probability", self.drop_probability, low=0.0, high=1.0)
        if self.reflection_spots_px is not None:
            spots = np.asarray(self.reflection_spots_px, dtype=float)
            if spots.ndim != 2 or spots.shape[0] == 0 or spots.shape[1] != 2:
                raise DriftlabError(
                    f"reflection_spots_px has shape {spots.shape}: expected (S, 2) with S >= 1"
                )
            if not np.all(self._in_image(spots)):
                raise DriftlabError(
                    f"reflection_spots_px = {spots.tolist()}: expected every spot "
                    f"inside the {self.width_px} × {self.height_px} px image"
                )
            object.__setattr__(self, "reflection_spots_px", tuple(map(tuple, spots.tolist())))

    @property
    def frame_interval_s(self) -> float:
        """Time between two frames, s (1 / frame_rate_hz)."""
        return 1.0 / self.frame_rate_hz

    def cm_to_px(self, values_cm: npt.ArrayLike) -> np.ndarray:
        """Arena centimetres to image pixels, any shape (positions (..., 2) or lengths).

        Same origin and axes in both frames (top-left, x right, y down), so this is exact
        scaling by ``px_per_cm``.
        """
        return np.asarray(values_cm, dtype=float) * self.px_per_cm

    def px_to_cm(self, values_px: npt.ArrayLike) -> np.ndarray:
        """Image pixels to arena centimetres, any shape; the inverse of :meth:`cm_to_px`."""
        return np.asarray(values_px, dtype=float) / self.px_per_cm

    def observe(
        self, positions_cm: npt.ArrayLike, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """What the tracker reports for robots at true positions ``positions_cm``.

        Args:
            positions_cm: true positions in arena cm, shape (N, 2) for one frame of N
                robots, or any (..., 2), e.g. (N, T, 2) for T frames at once.  Finite.
            rng: the only source of randomness.  Every call draws the same amount from it
                whatever happens, so equal seeds give equal outputs.  Counter-based streams
                (:class:`~driftlab.experiments.run_streams.RunStreams`, one frame per call) are
                drawn at the named sites ``camera.drop``, ``camera.reflect``, ``camera.noise``
                and ``camera.reflection_xy`` / ``camera.spot``, and for ``(N, 2)`` positions
                by the fused kernel (:mod:`driftlab.camera.model_kernel`) unless
                ``DRIFTLAB_KERNEL=numpy``, with the same numbers.

        Returns:
            ``(positions_px, valid)``: detections in px with shape (..., 2), NaN where not
            detected; and the (...,)-shaped boolean mask of detections (False for robots
            outside the image or dropped; True for reflections, which look valid).
        """
        true_cm = np.asarray(positions_cm, dtype=float)
        if true_cm.ndim < 1 or true_cm.shape[-1] != 2:
            raise DriftlabError(
                f"positions_cm has shape {true_cm.shape}: expected (N, 2) or (..., 2)"
            )
        counter = is_counter_streams(rng)
        if counter and true_cm.ndim == 2 and fused():
            out = self._observe_fused(true_cm, rng)
            if out is not None:
                return out
        if not np.all(np.isfinite(true_cm)):
            raise DriftlabError("positions_cm contains NaN or infinity: expected finite positions")
        true_px = self.cm_to_px(true_cm)
        shape = true_px.shape[:-1]

        dropped = rng.random(shape, **site(rng, "camera.drop")) < self.drop_probability
        reflected = rng.random(shape, **site(rng, "camera.reflect")) < self.reflection_probability
        noise_px = rng.normal(0.0, self.noise_std_px, true_px.shape, **site(rng, "camera.noise"))
        if self.reflection_spots_px is None:
            reflection_px = rng.uniform((0.0, 0.0), (self.width_px, self.height_px), true_px.shape,
                                        **site(rng, "camera.reflection_xy"))
        else:
            spots = np.asarray(self.reflection_spots_px)
            reflection_px = spots[rng.integers(len(spots), size=shape, **site(rng, "camera.spot"))]

        valid = self._in_image(true_px) & ~dropped
        detected_px = np.where(reflected[..., None], reflection_px, true_px) + noise_px
        return np.where(valid[..., None], detected_px, np.nan), valid

    def _observe_fused(self, true_cm: np.ndarray, rng: object) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`observe` of ``(N, 2)`` positions in the kernel; None (the NumPy path decides) if
        the batch is not the streams' or a position is not finite."""
        import driftlab.camera.model_kernel as model_kernel

        state = self.frame_kernel_state(rng, true_cm.shape[0])
        if state is None:
            return None
        out = np.empty((true_cm.shape[0], 2))
        valid = np.empty(true_cm.shape[0], dtype=bool)
        ok = model_kernel.observe(np.ascontiguousarray(true_cm, dtype=float), rng.frame,  # type: ignore[attr-defined]
                                  *state, out, valid)
        return (out, valid) if ok else None

    def frame_kernel_state(self, rng: object, n: int) -> tuple | None:
        """The arguments :func:`driftlab.camera.model_kernel.observe` takes besides the positions,
        the frame and its outputs, for ``n`` positions drawn from ``rng`` (None unless counter streams)."""
        import driftlab.camera.model_kernel as model_kernel

        if not is_counter_streams(rng):
            return None
        keys = [rng.site_keys(name) for name in model_kernel.SITES]  # type: ignore[attr-defined]
        if keys[0].shape[0] != n:
            return None
        spotted = self.reflection_spots_px is not None
        spots = np.asarray(self.reflection_spots_px if spotted else np.zeros((0, 2)), dtype=float)
        return (*keys, float(self.px_per_cm), float(self.width_px), float(self.height_px), float(self.noise_std_px),
                float(self.drop_probability), float(self.reflection_probability), spotted, spots)

    def _in_image(self, positions_px: np.ndarray) -> np.ndarray:
        """(...,) mask of positions (..., 2) px inside the image [0, width] × [0, height]."""
        x, y = positions_px[..., 0], positions_px[..., 1]
        return (x >= 0) & (x <= self.width_px) & (y >= 0) & (y <= self.height_px)
