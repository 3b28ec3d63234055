"""Synthetic overhead-camera footage: what the thesis's camera would film (thesis §6.1.1, §6.3).

:class:`FootageRenderer` draws, for given true robot centres, the 1600 × 1200 px image of the
arena: a textured floor, every visible Sphero as a glowing disk of its LED colour, floor
reflections, optical blur and sensor noise; and it returns the ground truth beside each frame.
It is the test bench of the OpenCV tracker (:mod:`driftlab.tracking`).

Image convention
    ``uint8`` arrays of shape (height, width, 3) in **BGR** channel order (OpenCV's), origin
    top-left, x right, y down; pixel (x, y) is the one at ``image[y, x]`` and its centre has
    the integer coordinates (x, y) (OpenCV's image-moment convention, so a centroid of a
    rendered disk is its true centre).  Colours are given in RGB, like the LED's.

What one frame shows, using the :class:`~driftlab.camera.model.CameraModel`'s fields:
    - the frame is *dropped* (the camera delivers nothing: ``image`` None) with probability
      ``drop_probability`` per frame (the model's per-detection rate, applied to whole frames);
    - each visible robot is a disk of the Sphero shell's diameter (7.62 cm, §3.1: 30.5 px at
      4 px/cm), brightest at its centre, in a soft glow that decays exponentially over
      ``glow_px`` onto the floor;
    - each visible robot is *reflected* with probability ``reflection_probability``: a second
      disk of its colour, drawn exactly like the robot (the worst case for a tracker), uniformly
      anywhere in the image or on one of ``reflection_spots_px``;
    - a Gaussian blur (optics, motion) of ``blur_sigma_px`` and Gaussian sensor noise of
      ``sensor_noise_std`` grey levels.  The camera's ``noise_std_px`` is not used: position
      noise in footage comes from the image noise.

Speed
    The floor is rendered once; a frame is one of a few pre-rendered noisy copies of it, with
    the robots drawn (and their noise drawn afresh) only in windows around them.  Rendering is
    NumPy and SciPy; OpenCV is imported only by :func:`write_footage` to write PNG and video.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from driftlab.camera.model import CameraModel
from driftlab.errors import DriftlabError
from driftlab.output import staged_directory

if TYPE_CHECKING:
    import cv2

SHELL_DIAMETER_CM = 7.62
"""Diameter of a Sphero 2.0's shell (thesis §3.1)."""

_GLOW_PEAK = 0.6  # opacity of the glow at the shell's rim
_GLOW_EXTENT = 5.0  # glow drawn out to this many glow_px beyond the rim (0.4 % of its peak)
_EDGE_SHADE = 0.75  # LED brightness at the rim relative to the centre
_FLOOR_TINT_BGR = np.array([0.92, 1.0, 1.08], dtype=np.float32)  # a warm grey (saturation 0.15)
_NOISE_VARIANTS = 3  # pre-rendered noisy floors a frame starts from
_VIDEO_CODECS = {".avi": "MJPG", ".mp4": "mp4v"}


@dataclass(frozen=True)
class Frame:
    """One rendered frame and its ground truth.

    Attributes:
        image: (H, W, 3) uint8 BGR image, or None when the camera dropped the frame.
        truth_px: (N, 2) true robot centres, px (the positions rendered, visible or not).
        visible: (N,) bool, True for the robots drawn in the frame.
        reflection_robot: (R,) int, the robot each reflection in the frame belongs to.
        reflection_px: (R, 2) centres of those reflections, px.
    """

    image: np.ndarray | None
    truth_px: np.ndarray
    visible: np.ndarray
    reflection_robot: np.ndarray
    reflection_px: np.ndarray

    @property
    def dropped(self) -> bool:
        """True when the camera delivered no image."""
        return self.image is None


class FootageRenderer:
    """Renders the overhead camera's frames of N robots (module docstring: what and how).

    Args:
        colours_rgb: (N, 3) LED colours, RGB 0-255, one row per robot.
        camera: image size, scale (shell size), frame drops and reflections.
        rng: the only source of randomness (floor texture, noise, drops, reflections): the
            same seed and the same calls give the same frames.
        floor_brightness: mean grey level of the floor as a fraction of white, in (0, 1].
        texture_contrast: relative amplitude of the floor's texture (smooth patches and
            carpet-like grain), in [0, 1).
        sensor_noise_std: standard deviation of the sensor noise, 8-bit grey levels, >= 0.
        blur_sigma_px: standard deviation of the Gaussian blur, px, >= 0 (0: sharp).
        glow_px: decay length of the glow around a shell, px, > 0.
    """

    def __init__(
        self,
        colours_rgb: npt.ArrayLike,
        camera: CameraModel,
        rng: np.random.Generator,
        *,
        floor_brightness: float = 0.45,
        texture_contrast: float = 0.15,
        sensor_noise_std: float = 4.0,
        blur_sigma_px: float = 0.0,
        glow_px: float = 6.0,
    ) -> None:
        colours = np.asarray(colours_rgb, dtype=float)
        if colours.ndim != 2 or colours.shape[1] != 3 or not np.all((colours >= 0) & (colours <= 255)):
            raise DriftlabError(f"colours_rgb has shape {colours.shape}: expected (N, 3) RGB values in 0-255")
        _check_range("floor_brightness", floor_brightness, 0.0, 1.0, low_open=True)
        _check_range("texture_contrast", texture_contrast, 0.0, 1.0, high_open=True)
        _check_range("sensor_noise_std", sensor_noise_std, 0.0, math.inf)
        _check_range("blur_sigma_px", blur_sigma_px, 0.0, math.inf)
        _check_range("glow_px", glow_px, 0.0, math.inf, low_open=True)
        self.colours_bgr = colours[:, ::-1].astype(np.float32)
        self.camera = camera
        self.rng = rng
        self.sensor_noise_std = float(sensor_noise_std)
        self.blur_sigma_px = float(blur_sigma_px)
        self.glow_px = float(glow_px)
        self.shell_radius_px = float(camera.cm_to_px(SHELL_DIAMETER_CM)) / 2
        self._half_window_px = math.ceil(
            self.shell_radius_px + _GLOW_EXTENT * glow_px + 3 * blur_sigma_px + 2
        )
        self._floor = _floor_texture(camera.height_px, camera.width_px, floor_brightness, texture_contrast, rng)
        self._floor_blurred = self._blur(self._floor)
        self._noisy_floors = [self._add_noise(self._floor_blurred) for _ in range(_NOISE_VARIANTS)]

    def render(self, positions_px: npt.ArrayLike, visible: npt.ArrayLike | None = None) -> Frame:
        """The frame showing the robots at ``positions_px`` ((N, 2) px); ``visible`` (N,) bool
        selects the robots drawn (default: all).  Robots partly outside the image are cut."""
        n = len(self.colours_bgr)
        truth = np.asarray(positions_px, dtype=float)
        if truth.shape != (n, 2) or not np.all(np.isfinite(truth)):
            raise DriftlabError(f"positions_px has shape {truth.shape}: expected ({n}, 2) finite px")
        shown = np.ones(n, bool) if visible is None else np.asarray(visible, dtype=bool)
        if shown.shape != (n,):
            raise DriftlabError(f"visible has shape {shown.shape}: expected ({n},)")
        no_reflections = np.zeros(0, int), np.zeros((0, 2))
        if self.rng.random() < self.camera.drop_probability:
            return Frame(None, truth, shown, *no_reflections)
        reflected = np.flatnonzero(shown & (self.rng.random(n) < self.camera.reflection_probability))
        reflection_px = self._reflection_spots(len(reflected))
        image = self._noisy_floors[self.rng.integers(_NOISE_VARIANTS)].copy()
        robots = np.flatnonzero(shown)
        self._draw(image, np.concatenate([truth[robots], reflection_px]), np.concatenate([robots, reflected]))
        return Frame(image, truth, shown, reflected, reflection_px)

    def render_footage(
        self, tracks_px: npt.ArrayLike, visible: npt.ArrayLike | None = None
    ) -> Iterator[Frame]:
        """The frames of robots moving along ``tracks_px`` ((T, N, 2) px, one row per frame),
        with ``visible`` (T, N) bool per frame and robot (default: all), one per
        ``camera.frame_interval_s``."""
        tracks = np.asarray(tracks_px, dtype=float)
        if tracks.ndim != 3:
            raise DriftlabError(f"tracks_px has shape {tracks.shape}: expected (T, N, 2)")
        shown = np.ones(tracks.shape[:2], bool) if visible is None else np.asarray(visible, dtype=bool)
        if shown.shape != tracks.shape[:2]:
            raise DriftlabError(f"visible has shape {shown.shape}: expected {tracks.shape[:2]}")
        for positions, visible_now in zip(tracks, shown):
            yield self.render(positions, visible_now)

    def _reflection_spots(self, count: int) -> np.ndarray:
        spots = self.camera.reflection_spots_px
        if spots is None:
            size = (self.camera.width_px, self.camera.height_px)
            return self.rng.uniform((0.0, 0.0), size, (count, 2))
        return np.asarray(spots)[self.rng.integers(len(spots), size=count)]

    def _draw(self, image: np.ndarray, centres_px: np.ndarray, robots: np.ndarray) -> None:
        """Draw disks of the robots' colours at ``centres_px`` (in this order, later ones in
        front) into ``image``; overlapping windows are drawn together so that they blend."""
        height, width = image.shape[:2]
        half = self._half_window_px
        boxes = [
            (max(int(x) - half, 0), max(int(y) - half, 0), min(int(x) + half + 1, width), min(int(y) + half + 1, height))
            for x, y in centres_px
        ]
        for box, members in _merge_overlapping(boxes):
            x0, y0, x1, y1 = box
            if x0 >= x1 or y0 >= y1:
                continue  # wholly outside the image
            floor = self._floor[y0:y1, x0:x1]
            scene = floor.copy()
            yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
            for k in members:
                cx, cy = centres_px[k]
                alpha, emitted = self._disk(np.hypot(xx - cx, yy - cy))
                scene += alpha[..., None] * (emitted[..., None] * self.colours_bgr[robots[k]] - scene)
            window = self._floor_blurred[y0:y1, x0:x1] + self._blur(scene - floor, mode="constant")
            image[y0:y1, x0:x1] = self._add_noise(window)

    def _disk(self, distance_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Opacity and LED brightness (0-1) of a glowing shell at ``distance_px`` from its centre."""
        radius = self.shell_radius_px
        shell = np.clip(radius + 0.5 - distance_px, 0.0, 1.0)  # anti-aliased rim
        glow = _GLOW_PEAK * np.exp(-np.maximum(distance_px - radius, 0.0) / self.glow_px)
        alpha = shell + (1.0 - shell) * glow
        emitted = 1.0 - (1.0 - _EDGE_SHADE) * np.minimum(distance_px / radius, 1.0) ** 2
        return alpha, emitted

    def _blur(self, image: np.ndarray, mode: str = "reflect") -> np.ndarray:
        if self.blur_sigma_px == 0:
            return image
        return ndimage.gaussian_filter(image, (self.blur_sigma_px, self.blur_sigma_px, 0), mode=mode)

    def _add_noise(self, image: np.ndarray) -> np.ndarray:
        noise = self.rng.standard_normal(image.shape, dtype=np.float32) * self.sensor_noise_std
        return np.clip(image + noise + 0.5, 0, 255).astype(np.uint8)


def wandering_tracks(
    rng: np.random.Generator, n_frames: int, n_robots: int, camera: CameraModel, *, top_speed_px_s: float = 720.0
) -> np.ndarray:
    """(T, N, 2) smooth random paths in px, one row per frame of ``camera``: test footage.

    The image is divided into a grid of N or a few more near-square cells; robot k wanders
    around the centre of cell k (three random sinusoids of 0.2-1 Hz per axis) up to a quarter
    of the cell's size along each axis, so robots stay at least half a cell apart, never
    faster than ``top_speed_px_s`` at the frame times (default 90 % of a Sphero's 800 px/s, thesis §3.1).
    """
    width, height = camera.width_px, camera.height_px
    columns = math.ceil(math.sqrt(n_robots * width / height))
    rows = math.ceil(n_robots / columns)
    cell = np.array([width / columns, height / rows])
    k = np.arange(n_robots)
    centres = (np.stack([k % columns, k // columns], axis=1) + 0.5) * cell
    t_s = np.arange(n_frames) * camera.frame_interval_s
    freq_hz = rng.uniform(0.2, 1.0, (n_robots, 3, 2))
    angle = 2 * np.pi * freq_hz * t_s[:, None, None, None] + rng.uniform(0, 2 * np.pi, (n_robots, 3, 2))
    weight = rng.uniform(0.5, 1.0, (n_robots, 3, 2))
    offset = np.einsum("nkd,tnkd->tnd", weight, np.sin(angle))
    velocity = np.einsum("nkd,tnkd->tnd", weight * 2 * np.pi * freq_hz, np.cos(angle))
    to_px = (cell / 4) / np.abs(offset).max(axis=0)  # (N, 2): peak offset a quarter cell
    slower = np.minimum(1.0, top_speed_px_s / np.linalg.norm(velocity * to_px, axis=2).max(axis=0))
    return centres + offset * to_px * slower[:, None]


def write_footage(
    frames: Iterable[Frame],
    out_dir: str | Path,
    *,
    frame_rate_hz: float,
    names: Sequence[str],
    pngs: bool = True,
    video: str | None = None,
) -> int:
    """Write rendered frames and their ground truth into ``out_dir``; returns the frames written.

    Writes (all or nothing: built in a temporary directory, moved into place at the end):
        - ``frames/frame_KKKKKK.png``: one PNG per delivered frame if ``pngs``; ``KKKKKK``
          is the frame's number in ``frames`` (counting dropped ones), so file names sort in
          time and a dropped frame leaves a gap;
        - ``video`` (e.g. ``"footage.avi"``, Motion-JPEG, or ``"footage.mp4"``, MPEG-4 part 2)
          if given: the delivered frames at ``frame_rate_hz``.  As with a real camera that
          drops frames, a reader timing frames by position sees those after a drop early;
        - ``truth.csv``: ``frame,time_s,robot,x_px,y_px,visible``, one row per delivered
          frame and robot: the frame's number, its capture time (number / frame_rate_hz),
          the robot's name from ``names``, its true centre and whether it was drawn (0/1).
    """
    if not pngs and video is None:
        raise DriftlabError("write_footage: expected PNG frames, a video file, or both")
    if video is not None and (Path(video).name != video or Path(video).suffix.lower() not in _VIDEO_CODECS):
        raise DriftlabError(f"video {video!r}: expected a file name ending in {' or '.join(_VIDEO_CODECS)}")
    _check_range("frame_rate_hz", frame_rate_hz, 0.0, math.inf, low_open=True)
    import cv2  # OpenCV only for writing files

    truth = io.StringIO()
    rows = csv.writer(truth, lineterminator="\n")
    rows.writerow(["frame", "time_s", "robot", "x_px", "y_px", "visible"])
    written = 0
    writer = None
    with staged_directory(out_dir) as tmp:
        if pngs:
            (tmp / "frames").mkdir()
        try:
            for number, frame in enumerate(frames):
                image = frame.image
                if image is None:
                    continue  # dropped
                if len(names) != len(frame.truth_px):
                    raise DriftlabError(f"names has {len(names)} entries: expected one per robot ({len(frame.truth_px)})")
                if pngs and not cv2.imwrite(str(tmp / "frames" / f"frame_{number:06d}.png"), image):
                    raise DriftlabError(f"cannot write PNG frame {number} into {out_dir}")
                if video is not None:
                    if writer is None:
                        writer = _video_writer(tmp / video, frame_rate_hz, image.shape)
                    writer.write(image)
                for name, (x, y), shown in zip(names, frame.truth_px, frame.visible):
                    rows.writerow([number, f"{number / frame_rate_hz:.6f}", name, f"{x:.3f}", f"{y:.3f}", int(shown)])
                written += 1
        finally:
            if writer is not None:
                writer.release()
        (tmp / "truth.csv").write_text(truth.getvalue(), encoding="utf-8")
    return written


def _video_writer(path: Path, frame_rate_hz: float, shape: tuple[int, ...]) -> cv2.VideoWriter:
    import cv2

    fourcc = cv2.VideoWriter.fourcc(*_VIDEO_CODECS[path.suffix.lower()])
    writer = cv2.VideoWriter(str(path), fourcc, frame_rate_hz, (shape[1], shape[0]))
    if not writer.isOpened():
        raise DriftlabError(f"cannot open a video writer for {path.name} (codec {_VIDEO_CODECS[path.suffix.lower()]})")
    return writer


def _floor_texture(
    height: int, width: int, brightness: float, contrast: float, rng: np.random.Generator
) -> np.ndarray:
    """A (height, width, 3) float32 BGR floor, 0-255: smooth patches plus carpet-like grain."""
    cell = 32  # px per cell of the smooth pattern
    coarse = ndimage.gaussian_filter(rng.standard_normal((height // cell + 2, width // cell + 2)), 1.0)
    smooth = ndimage.zoom(coarse, cell, order=1)[:height, :width]
    grain = ndimage.gaussian_filter(rng.standard_normal((height, width), dtype=np.float32), (0.6, 1.8))
    texture = 0.6 * smooth / smooth.std() + 0.4 * grain / grain.std()
    grey = (255.0 * brightness) * (1.0 + contrast * texture.astype(np.float32))
    return np.clip(grey[..., None] * _FLOOR_TINT_BGR, 0, 255)


def _merge_overlapping(boxes: list[tuple[int, int, int, int]]) -> list[tuple[tuple[int, int, int, int], list[int]]]:
    """Group boxes (x0, y0, x1, y1) that overlap, directly or through others: (union box, sorted member indices)."""
    groups = [(box, [k]) for k, box in enumerate(boxes)]
    merged = True
    while merged:
        merged = False
        for i in range(len(groups)):
            for j in range(i):
                (a, a_members), (b, b_members) = groups[i], groups[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    union = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))
                    groups[j] = (union, sorted(a_members + b_members))
                    del groups[i]
                    merged = True
                    break
            if merged:
                break
    return groups


def _check_range(
    name: str, value: float, low: float, high: float, *, low_open: bool = False, high_open: bool = False
) -> None:
    """Raise DriftlabError unless ``value`` is a finite number in the range (``high`` may be inf)."""
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    ok = (
        number
        and math.isfinite(value)
        and (value > low if low_open else value >= low)
        and (value < high if high_open else value <= high)
    )
    if not ok:
        lo, hi = "(" if low_open else "[", ")" if high_open else "]"
        raise DriftlabError(f"{name} = {value!r}: expected a finite number in {lo}{low}, {high}{hi}")
