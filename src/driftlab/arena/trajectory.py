"""The cyclic arena trajectory and its two measurement points (thesis §6.2, docs/arena.md).

Frame: arena pixels as the camera sees them, origin at the image's top-left corner, x to
the right, y **down**; the arena is 1600 × 1200 px = 4 × 3 m at 4 px/cm.

The thesis drives each robot around a closed spline through 8 control points, sampled to
50 points, past two measurement points ``m1 = (500, 700)`` and ``m2 = (900, 700)`` px,
400 px = 1 m apart.  Only the points on the left and right curves are sent as targets, so
between m1 and m2 the robot drives 1 m straight with no intermediate target; each cycle
passes that straight twice, once each way (two samples per cycle).  The thesis did not
publish its control points.

Design decision (ours).  A stadium would pass the straight only once per cycle, so the loop
is a chain of three loops, mirror-symmetric about x = 700, that runs the m1–m2 straight in both
directions: m1 → m2 eastwards, a loop right of m2 back into m2, m2 → m1 westwards, a loop
left of m1 back into m1.  The 8 control points, in driving order, are therefore

    ======  ============  ===============================
    index   (x, y) px     role
    ======  ============  ===============================
    0       (500, 700)    m1, start of the eastward pass
    1       (900, 700)    m2, end of the eastward pass
    2       (1250, 450)   right curve, upper point
    3       (1250, 950)   right curve, lower point
    4       (900, 700)    m2, start of the westward pass
    5       (500, 700)    m1, end of the westward pass
    6       (150, 950)    left curve, lower point
    7       (150, 450)    left curve, upper point
    ======  ============  ===============================

so m1 and m2 are each visited twice per cycle and the path crosses itself there.  The
spline (periodic cubic, parametrised by chord length: ``scipy.interpolate.CubicSpline``
with ``bc_type="periodic"``) spans x ≈ 86–1314 px and y ≈ 443–957 px, about 3700 px
(9.2 m) per cycle, and is symmetric under a half turn about (700, 700).  Its two strands
between m1 and m2 bow about 67 px off y = 700, one on each side: they are drawn, never
driven, because no target lies on them.

Sampling.  The loop is cut into arcs at every visit of m1 or m2.  Each arc gets one sample
on its first point, and the remaining samples are shared among the arcs in proportion to
their length (largest-remainder rounding); within an arc the samples are evenly spaced in
arc length.  So m1 and m2 are samples themselves (the targets nearest them are exactly m1
and m2), and the default loop's spacing is 70–75 px, wider than the largest target radius
r = 50 px of Table 6.1.  An arc that runs from m1 to m2 (or back) with no control point
between is the straight: its interior samples are not targets.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from os import PathLike

import numpy as np
import numpy.typing as npt
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import CubicSpline

from driftlab.errors import DriftlabError
from driftlab.validate import check_int

M1_PX = (500.0, 700.0)
"""Measurement point m1, px (thesis §6.2)."""
M2_PX = (900.0, 700.0)
"""Measurement point m2, px (thesis §6.2), 400 px = 1 m right of m1."""
DEFAULT_CONTROL_POINTS_PX = (
    M1_PX, M2_PX, (1250.0, 450.0), (1250.0, 950.0),
    M2_PX, M1_PX, (150.0, 950.0), (150.0, 450.0),
)  # fmt: skip
"""The 8 control points of :func:`default_trajectory`, px, in driving order (see above)."""
DEFAULT_N_POINTS = 50
"""Number of samples along the spline (thesis §6.2)."""

_DENSE_PER_CONTROL_POINT = 200  # spline evaluations per control point for arc lengths
_CSV_COLUMNS = ("x_px", "y_px")


def _as_points(value: npt.ArrayLike, name: str, min_rows: int) -> np.ndarray:
    """``value`` as a read-only finite float array (K, 2) with K >= min_rows."""
    points = np.array(value, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < min_rows:
        raise DriftlabError(
            f"{name} has shape {points.shape}: expected (K, 2) with K >= {min_rows}"
        )
    if not np.all(np.isfinite(points)):
        raise DriftlabError(f"{name} contains NaN or infinity: expected finite pixel positions")
    points.flags.writeable = False
    return points


def _as_point(value: npt.ArrayLike, name: str) -> np.ndarray:
    """``value`` as a read-only finite float array (2,)."""
    point = np.array(value, dtype=float)
    if point.shape != (2,) or not np.all(np.isfinite(point)):
        raise DriftlabError(f"{name} = {point.tolist()}: expected one finite (x, y) point")
    point.flags.writeable = False
    return point


def _is_point(points: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(K,) mask of the rows of ``points`` (K, 2) equal to ``point`` (2,)."""
    return np.all(points == point, axis=1)


def _require_among(points: np.ndarray, what: str, name: str, point: np.ndarray) -> None:
    """Raise unless ``point`` (2,) is a row of ``points`` (K, 2), called ``what``."""
    if not np.any(_is_point(points, point)):
        raise DriftlabError(
            f"{name} = {point.tolist()} is not among the {what}: expected the spline and "
            "the targets to pass through both measurement points"
        )


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A cyclic arena trajectory (thesis §6.2), all positions in px (x right, y down).

    Attributes:
        control_points_px: (C, 2) points the closed path is built through, driving order.
        points_px: (P, 2) samples of the closed path, driving order, the last one joining
            back to the first (50 for the thesis's spline).
        targets_px: (K, 2) the targets sent to the robot in one cycle, driving order: the
            samples minus the interior of the m1–m2 straight.  The cycle repeats after the
            last target.
        m1_px, m2_px: (2,) the measurement points; both must be among the targets.

    Build one with :meth:`from_control_points`, :meth:`from_targets`, :meth:`from_csv` or
    :func:`default_trajectory`.  Arrays are stored as read-only float copies.
    """

    control_points_px: np.ndarray
    points_px: np.ndarray
    targets_px: np.ndarray
    m1_px: np.ndarray
    m2_px: np.ndarray

    def __post_init__(self) -> None:
        for name, min_rows in (("control_points_px", 2), ("points_px", 2), ("targets_px", 2)):
            object.__setattr__(self, name, _as_points(getattr(self, name), name, min_rows))
        for name in ("m1_px", "m2_px"):
            object.__setattr__(self, name, _as_point(getattr(self, name), name))
            _require_among(self.targets_px, "targets", name, getattr(self, name))
        if np.array_equal(self.m1_px, self.m2_px):
            raise DriftlabError(
                f"m1_px = m2_px = {self.m1_px.tolist()}: expected two distinct points"
            )

    @property
    def reference_distance_px(self) -> float:
        """|m2 − m1| in px, the straight's length (400 px = 1 m in the thesis, Eq. 6.2)."""
        return float(np.linalg.norm(self.m2_px - self.m1_px))

    @classmethod
    def from_control_points(
        cls,
        control_points_px: npt.ArrayLike,
        m1_px: npt.ArrayLike = M1_PX,
        m2_px: npt.ArrayLike = M2_PX,
        n_points: int = DEFAULT_N_POINTS,
    ) -> Trajectory:
        """The closed spline through ``control_points_px`` (C, 2), sampled to ``n_points``.

        m1 and m2 must both be control points, and consecutive control points (including
        last → first) must differ.  Sampling and the choice of targets are described in the
        module docstring (thesis §6.2).
        """
        control = _as_points(control_points_px, "control_points_px", 3)
        m1, m2 = _as_point(m1_px, "m1_px"), _as_point(m2_px, "m2_px")
        _require_among(control, "control points", "m1_px", m1)
        _require_among(control, "control points", "m2_px", m2)
        closed = np.vstack([control, control[:1]])
        chord_px = np.linalg.norm(np.diff(closed, axis=0), axis=1)
        if np.any(chord_px == 0):
            k = int(np.flatnonzero(chord_px == 0)[0])
            raise DriftlabError(
                f"control points {k} and {(k + 1) % len(control)} are both "
                f"{control[k].tolist()}: expected consecutive control points to differ"
            )
        # The loop is cut into arcs at every visit of m1 or m2.
        cuts = np.flatnonzero(_is_point(control, m1) | _is_point(control, m2))
        n_points = check_int("n_points (one sample per arc at least)", n_points, len(cuts))

        knot = np.concatenate([[0.0], np.cumsum(chord_px)])
        spline = CubicSpline(knot, closed, bc_type="periodic", axis=0)
        dense = np.linspace(0.0, knot[-1], _DENSE_PER_CONTROL_POINT * len(control) + 1)
        speed = np.linalg.norm(spline(dense, 1), axis=1)  # |dpoint/dknot|
        arc_dense = cumulative_trapezoid(speed, dense, initial=0.0)
        arc_at_cut = np.interp(knot[cuts], dense, arc_dense)
        loop_length = arc_dense[-1]
        arc_length = np.diff(np.append(arc_at_cut, arc_at_cut[0] + loop_length))

        per_arc = _share(n_points, arc_length)
        arc_of_sample = np.repeat(np.arange(len(cuts)), per_arc)
        rank_in_arc = np.arange(n_points) - np.repeat(np.cumsum(per_arc) - per_arc, per_arc)
        fraction = rank_in_arc / per_arc[arc_of_sample]
        arc_sample = arc_at_cut[arc_of_sample] + fraction * arc_length[arc_of_sample]
        arc_sample %= loop_length
        points = spline(np.interp(arc_sample, arc_dense, dense))
        # A cut's own sample is m1 or m2 exactly, not the spline's rounding of it.
        points[rank_in_arc == 0] = control[cuts]

        next_cut = np.roll(cuts, -1)
        is_straight = (next_cut - cuts) % len(control) == 1
        interior = is_straight[arc_of_sample] & (rank_in_arc > 0)
        return cls(control, points, points[~interior], m1, m2)

    @classmethod
    def from_targets(
        cls,
        targets_px: npt.ArrayLike,
        m1_px: npt.ArrayLike = M1_PX,
        m2_px: npt.ArrayLike = M2_PX,
    ) -> Trajectory:
        """A waypoint loop: the robot drives straight from target to target of ``targets_px``
        (K, 2), in order, and from the last back to the first.

        There is no spline: the targets are also the trajectory's control points and samples.
        m1 and m2 must be among the targets.
        """
        targets = _as_points(targets_px, "targets_px", 2)
        return cls(targets, targets, targets, m1_px, m2_px)

    @classmethod
    def from_csv(
        cls,
        path: str | PathLike[str],
        m1_px: npt.ArrayLike = M1_PX,
        m2_px: npt.ArrayLike = M2_PX,
    ) -> Trajectory:
        """A trajectory given as its target list: a CSV file with header ``x_px,y_px``.

        One target per row, in driving order for one cycle; other columns are ignored, blank
        lines skipped.  m1 and m2 must appear among the targets.  A target list has no
        spline: the robot drives straight from target to target, so the targets are also
        the trajectory's control points and samples.

        Raises:
            DriftlabError: naming the file (and line) for an unreadable file, a missing
                column, a value that is not a finite number, or fewer than 2 targets.
        """
        rows: list[tuple[float, float]] = []
        try:
            with open(path, newline="", encoding="utf-8-sig") as file:  # a byte-order mark is no column
                reader = csv.DictReader(file)
                if reader.fieldnames is None:
                    raise DriftlabError(f"{path}: empty file: expected a header line x_px,y_px")
                missing = [c for c in _CSV_COLUMNS if c not in reader.fieldnames]
                if missing:
                    raise DriftlabError(
                        f"{path}:1: header {','.join(reader.fieldnames)} lacks "
                        f"{', '.join(missing)}: expected columns x_px,y_px"
                    )
                for row in reader:
                    x, y = (_read_coordinate(row, c, path, reader.line_num) for c in _CSV_COLUMNS)
                    rows.append((x, y))
        except (OSError, UnicodeDecodeError, csv.Error) as error:
            raise DriftlabError(f"{path}: cannot read trajectory CSV ({error})") from error
        if len(rows) < 2:
            raise DriftlabError(f"{path}: {len(rows)} target row(s): expected at least 2")
        try:
            return cls.from_targets(rows, m1_px, m2_px)
        except DriftlabError as error:
            raise DriftlabError(f"{path}: {error}") from error


def _read_coordinate(row: dict[str, str | None], column: str, path: object, line: int) -> float:
    """The finite float in ``row[column]``, else a DriftlabError naming file and line."""
    text = row.get(column)
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise DriftlabError(f"{path}:{line}: {column} = {text!r}: expected a number") from None
    if not np.isfinite(value):
        raise DriftlabError(f"{path}:{line}: {column} = {text!r}: expected a finite number")
    return value


def _share(total: int, weights: np.ndarray) -> np.ndarray:
    """Split ``total`` items into len(weights) whole shares, each >= 1, proportional to
    ``weights`` otherwise (largest-remainder rounding of the ``total − len`` left over)."""
    quota = (total - len(weights)) * weights / weights.sum()
    share = np.floor(quota).astype(int)
    left_over = total - len(weights) - share.sum()
    share[np.argsort(share - quota, kind="stable")[:left_over]] += 1
    return share + 1


def default_trajectory() -> Trajectory:
    """The thesis-like loop of the module docstring: 8 control points, 50 samples, m1, m2."""
    return Trajectory.from_control_points(DEFAULT_CONTROL_POINTS_PX)
