"""The robots file: which robots take part in a run and the LED colour each one shows.

A TOML file with one ``[[robot]]`` table per robot (thesis §6.1.1: the tracker tells the
Spheros apart by colour)::

    [[robot]]
    name = "left"              # required, unique (case-insensitive)
    colour = "#00ff00"         # required: "#rrggbb", a name of COLOUR_NAMES, or [r, g, b] 0-255
    bluetooth = "SB-1234"      # a real Sphero: its Bluetooth name ...
    start_px = [400, 600]      # optional: where it stands at the start, image px

    [[robot]]
    name = "sim"
    colour = "blue"
    virtual = "GPR"            # ... or a simulated robot with a fleet robot's parameters

Exactly one of ``bluetooth`` / ``virtual`` per robot.  The colours must be told apart by hue
alone (the tracker classifies pixels by hue, :mod:`driftlab.tracking.tracker`), so every colour
must be saturated and bright (:data:`MIN_SATURATION`, :data:`MIN_VALUE`) and any two hues at
least :data:`MIN_HUE_SEPARATION_DEG` apart.  White, and the blinking colour triples of the
thesis's names (GPR = green, purple, red), cannot be told apart that way: a robot shows one
steady colour here.
"""

from __future__ import annotations

import colorsys
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from driftlab.errors import DriftlabError
from driftlab.robot.fleet import FLEET

RGB = tuple[int, int, int]

MIN_HUE_SEPARATION_DEG = 30.0
"""Smallest hue difference between two robots' colours, degrees (at most 12 robots)."""

MIN_SATURATION = 0.75
"""Smallest HSV saturation (0-1) of a robot's colour: paler colours have no reliable hue."""

MIN_VALUE = 0.75
"""Smallest HSV value (brightness, 0-1) of a robot's colour: a dim LED does not glow."""

#: LED colours by name, RGB 0-255, all fully saturated and bright (CSS-like, but "green" is
#: the LED's full green, CSS "lime", and "purple" is a violet the LED can show brightly).
COLOUR_NAMES: dict[str, RGB] = {
    "red": (255, 0, 0),
    "orange": (255, 165, 0),
    "yellow": (255, 255, 0),
    "green": (0, 255, 0),
    "cyan": (0, 255, 255),
    "blue": (0, 0, 255),
    "purple": (128, 0, 255),
    "magenta": (255, 0, 255),
    "pink": (255, 0, 128),
}

# 8-bit colours miss most hues by a fraction of a degree (30° steps fall between them) and the
# tracker sees hue in OpenCV's 2° steps: separations this much short of the minimum still count.
_HUE_SLACK_DEG = 0.5
_KEYS = ("name", "colour", "bluetooth", "virtual", "start_px")
_HEX = re.compile(r"#[0-9a-fA-F]{6}")


@dataclass(frozen=True)
class RobotSpec:
    """One robot of a robots file.

    Attributes:
        name: unique name, used in the tracker's output.
        colour_rgb: LED colour, RGB 0-255.
        bluetooth: Bluetooth name of a real Sphero, or None for a virtual robot.
        virtual: fleet robot (:data:`driftlab.robot.fleet.FLEET`, upper case) whose parameters
            a simulated robot uses, or None for a real robot.
        start_px: (x, y) image px where the robot stands at the start, or None if unknown.
    """

    name: str
    colour_rgb: RGB
    bluetooth: str | None = None
    virtual: str | None = None
    start_px: tuple[float, float] | None = None


def hue_deg(colour_rgb: Sequence[int]) -> float:
    """HSV hue of an RGB 0-255 colour, degrees in [0, 360)."""
    return 360.0 * colorsys.rgb_to_hsv(*(c / 255 for c in colour_rgb))[0]


def hue_distance_deg(a_deg: float, b_deg: float) -> float:
    """Distance between two hues around the colour circle, degrees in [0, 180]."""
    d = abs(a_deg - b_deg) % 360.0
    return min(d, 360.0 - d)


def check_trackable(colours_rgb: Sequence[Sequence[int]], labels: Sequence[str]) -> None:
    """Raise DriftlabError unless the colours can be told apart by hue.

    Each colour needs saturation >= :data:`MIN_SATURATION` and value >= :data:`MIN_VALUE`, and
    every two hues must be at least :data:`MIN_HUE_SEPARATION_DEG` apart; ``labels`` name the
    colours in the message (e.g. "robot 'left'").
    """
    hues = []
    for label, colour in zip(labels, colours_rgb, strict=True):
        hue, saturation, value = colorsys.rgb_to_hsv(*(c / 255 for c in colour))
        if saturation < MIN_SATURATION or value < MIN_VALUE:
            raise DriftlabError(
                f"{label} colour {list(colour)} has saturation {saturation:.2f} and value "
                f"{value:.2f}: expected both >= {MIN_SATURATION} (a saturated, bright colour "
                "with a hue the tracker can see)"
            )
        hues.append(360.0 * hue)
    for i in range(len(hues)):
        for j in range(i):
            gap = hue_distance_deg(hues[i], hues[j])
            if gap < MIN_HUE_SEPARATION_DEG - _HUE_SLACK_DEG:
                raise DriftlabError(
                    f"{labels[i]} colour {list(colours_rgb[i])} (hue {hues[i]:.0f}°) is "
                    f"{gap:.0f}° from {labels[j]} colour {list(colours_rgb[j])} (hue "
                    f"{hues[j]:.0f}°): expected hues at least {MIN_HUE_SEPARATION_DEG:.0f}° apart"
                )


def default_colours(n: int) -> tuple[RGB, ...]:
    """``n`` fully saturated, bright colours with hues evenly spread from red (0°), RGB 0-255.

    At most ``360 / MIN_HUE_SEPARATION_DEG`` = 12 robots can be told apart by hue.
    """
    most = int(360 // MIN_HUE_SEPARATION_DEG)
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= most:
        raise DriftlabError(f"number of colours {n!r}: expected an integer from 1 to {most}")
    colours = []
    for k in range(n):
        r, g, b = (round(255 * c) for c in colorsys.hsv_to_rgb(k / n, 1.0, 1.0))
        colours.append((r, g, b))
    return tuple(colours)


def parse_colour(value: Any) -> RGB:
    """A colour from a robots file: "#rrggbb", a name of :data:`COLOUR_NAMES` or [r, g, b] 0-255."""
    if isinstance(value, str):
        if _HEX.fullmatch(value):
            return int(value[1:3], 16), int(value[3:5], 16), int(value[5:7], 16)
        if value.lower() in COLOUR_NAMES:
            return COLOUR_NAMES[value.lower()]
    elif (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in value)
    ):
        return value[0], value[1], value[2]
    raise DriftlabError(
        f"colour {value!r}: expected \"#rrggbb\", [r, g, b] with integers 0-255, or one of "
        f"{', '.join(COLOUR_NAMES)}"
    )


def load_robots_file(path: str | Path) -> list[RobotSpec]:
    """The robots of a robots file (format in the module docstring), in file order.

    Raises:
        DriftlabError: one line starting with the file name (and naming the robot and key
            where there is one) for an unreadable file, invalid TOML (with its line), a
            missing, unknown or ill-typed key, a duplicate name or Bluetooth name, an unknown
            fleet robot, or colours that cannot be told apart by hue.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            document = tomllib.load(fh)
    except OSError as exc:
        raise DriftlabError(f"{path}: cannot read the robots file ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DriftlabError(f"{path}: invalid TOML: {exc}") from None
    try:
        return _parse(document)
    except DriftlabError as exc:
        raise DriftlabError(f"{path}: {exc}") from None


def _parse(document: dict[str, Any]) -> list[RobotSpec]:
    extra = sorted(set(document) - {"robot"})
    if extra:
        raise DriftlabError(f"unknown top-level key {extra[0]!r}: expected only [[robot]] tables")
    tables = document.get("robot")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise DriftlabError("expected at least one [[robot]] table")
    robots = [_robot(k, table) for k, table in enumerate(tables, start=1)]
    for key in ("name", "bluetooth"):
        seen: set[str] = set()
        for robot in robots:
            value = getattr(robot, key)
            if value is None:
                continue
            if value.lower() in seen:
                raise DriftlabError(f"robot {robot.name!r}: duplicate {key} {value!r}")
            seen.add(value.lower())
    check_trackable([r.colour_rgb for r in robots], [f"robot {r.name!r}" for r in robots])
    return robots


def _robot(number: int, table: dict[str, Any]) -> RobotSpec:
    name = table.get("name")
    if not isinstance(name, str) or not name.strip():
        raise DriftlabError(f"robot #{number}: expected a non-empty string 'name'")
    where = f"robot {name!r}"
    unknown = sorted(set(table) - set(_KEYS))
    if unknown:
        raise DriftlabError(f"{where}: unknown key {unknown[0]!r}, expected {', '.join(_KEYS)}")
    if "colour" not in table:
        raise DriftlabError(f"{where}: missing key 'colour'")
    try:
        colour = parse_colour(table["colour"])
    except DriftlabError as exc:
        raise DriftlabError(f"{where}: {exc}") from None
    links = [key for key in ("bluetooth", "virtual") if key in table]
    if len(links) != 1:
        raise DriftlabError(f"{where}: expected exactly one of 'bluetooth' or 'virtual', got {len(links)}")
    link = table[links[0]]
    if not isinstance(link, str) or not link.strip():
        raise DriftlabError(f"{where}: {links[0]} {link!r}: expected a non-empty string")
    if links[0] == "virtual" and link.upper() not in FLEET:
        raise DriftlabError(f"{where}: virtual {link!r}: expected a fleet robot, one of {', '.join(FLEET)}")
    start = table.get("start_px")
    if start is not None and not (
        isinstance(start, list)
        and len(start) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v < float("inf") for v in start)
    ):
        raise DriftlabError(f"{where}: start_px {start!r}: expected [x, y], two numbers >= 0")
    return RobotSpec(
        name=name,
        colour_rgb=colour,
        bluetooth=link if links[0] == "bluetooth" else None,
        virtual=link.upper() if links[0] == "virtual" else None,
        start_px=None if start is None else (float(start[0]), float(start[1])),
    )
