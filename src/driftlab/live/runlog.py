"""The run log: every frame's positions, every command, error sample and pass, appended to
MCAP files with JSON channels as the run goes, so a run killed at any moment keeps all it
had written (thesis §6 experiments took up to an hour per run).

Each session of a run writes its own segment, ``log-000.mcap``, ``log-001.mcap`` (a resumed
run adds a segment), without chunking, and flushes after every sample and pass and at
least once a second: a truncated segment loses at most its last unflushed frames.
:func:`read_run_log` reads every segment in order and stops quietly at a truncated tail.

Channels (``/<robot>`` is the robot's name):

- ``/<robot>/pose`` — ``foxglove.PoseInFrame`` (Foxglove shows it in 3D/plot panels):
  position in arena **metres** (x right, y down, as on the camera image), frame ``arena``;
- ``/<robot>/tracking`` — ``{"t", "x_px", "y_px", "status"}`` (``ok`` / ``lost``);
- ``/<robot>/command`` — ``{"t", "heading_deg_cw", "speed"}``;
- ``/<robot>/sample`` — ``{"t", "residual_px", "raw_px", "correction_px"}``;
- ``/<robot>/pass`` — ``{"t", "index", "direction", "d_px", "duration_s", "impossible"}``;
- ``/run/event`` — ``{"t", "event", ...}`` (start, calibration, stop, error).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

POSE_SCHEMA = {
    "title": "foxglove.PoseInFrame",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {
            "position": {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}},
            "orientation": {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}},
        }},
    },
}
KINDS = ("tracking", "command", "sample", "pass")
FLUSH_INTERVAL_S = 1.0
PX_PER_M = 400.0


def segments(run_dir: Path) -> list[Path]:
    """The run's log segments in order."""
    return sorted(Path(run_dir).glob("log-*.mcap"))


class RunLog:
    """Appends one session of a run to ``run_dir/log-NNN.mcap``.

    Args:
        run_dir: the run's directory (created if needed).
        robots: the robots' names (one set of channels each).
    """

    def __init__(self, run_dir: str | Path, robots: list[str]) -> None:
        from mcap.writer import Writer

        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.run_dir / f"log-{len(segments(self.run_dir)):03d}.mcap"
        self._file = self.path.open("xb")
        self._writer = Writer(self._file, use_chunking=False, use_statistics=False, use_summary_offsets=False)
        self._writer.start(profile="", library="driftlab")
        pose = self._writer.register_schema("foxglove.PoseInFrame", "jsonschema", json.dumps(POSE_SCHEMA).encode())
        self._channels: dict[str, int] = {}
        for robot in robots:
            self._channels[f"/{robot}/pose"] = self._writer.register_channel(f"/{robot}/pose", "json", pose)
            for kind in KINDS:
                self._channels[f"/{robot}/{kind}"] = self._writer.register_channel(f"/{robot}/{kind}", "json", 0)
        self._channels["/run/event"] = self._writer.register_channel("/run/event", "json", 0)
        self._last_flush = time.monotonic()
        self._closed = False

    def _write(self, topic: str, t: float, message: dict[str, Any]) -> None:
        ns = int(round(t * 1e9))
        self._writer.add_message(self._channels[topic], log_time=ns, publish_time=ns,
                                 data=json.dumps(message, allow_nan=True).encode())

    def frame(self, t: float, robots: list[str], positions_px, status: list[str]) -> None:
        """Every robot's tracked position at one frame."""
        sec, nsec = int(t), int(round((t - int(t)) * 1e9))
        for robot, (x, y), s in zip(robots, positions_px, status):
            ok = s == "ok"
            self._write(f"/{robot}/tracking", t, {"t": t, "x_px": float(x) if ok else None,
                                                 "y_px": float(y) if ok else None, "status": s})
            if ok:
                self._write(f"/{robot}/pose", t, {
                    "timestamp": {"sec": sec, "nsec": nsec}, "frame_id": "arena",
                    "pose": {"position": {"x": float(x) / PX_PER_M, "y": float(y) / PX_PER_M, "z": 0.0},
                             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}})
        if time.monotonic() - self._last_flush > FLUSH_INTERVAL_S:
            self.flush()

    def command(self, t: float, robot: str, heading_deg_cw: float, speed: float) -> None:
        self._write(f"/{robot}/command", t, {"t": t, "heading_deg_cw": float(heading_deg_cw), "speed": float(speed)})

    def sample(self, t: float, robot: str, residual_px, raw_px, correction_px) -> None:
        self._write(f"/{robot}/sample", t, {"t": t, "residual_px": [float(v) for v in residual_px],
                                            "raw_px": [float(v) for v in raw_px],
                                            "correction_px": [float(v) for v in correction_px]})
        self.flush()

    def passed(self, t: float, robot: str, index: int, direction: str, d_px: float, duration_s: float,
               impossible: bool) -> None:
        self._write(f"/{robot}/pass", t, {"t": t, "index": int(index), "direction": str(direction),
                                          "d_px": float(d_px), "duration_s": float(duration_s),
                                          "impossible": bool(impossible)})
        self.flush()

    def event(self, t: float, event: str, **fields: Any) -> None:
        self._write("/run/event", t, {"t": t, "event": event, **fields})
        self.flush()

    def flush(self) -> None:
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_run_log(run_dir: str | Path) -> Iterator[tuple[str, dict[str, Any]]]:
    """``(topic, message)`` of every message of every segment, in order; a truncated segment
    (a run killed while writing) is read up to its last complete record."""
    from mcap.exceptions import McapError
    from mcap.reader import StreamReader
    from mcap.records import Channel, Message

    for path in segments(Path(run_dir)):
        with path.open("rb") as fh:
            channels: dict[int, str] = {}
            try:
                for record in StreamReader(fh, skip_magic=False).records:
                    if isinstance(record, Channel):
                        channels[record.id] = record.topic
                    elif isinstance(record, Message):
                        yield channels[record.channel_id], json.loads(record.data)
            except (McapError, EOFError, ValueError, json.JSONDecodeError):
                continue  # the truncated tail of a killed run
