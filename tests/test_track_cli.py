"""``driftlab track`` on rendered footage written to real files."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np

from driftlab.camera import CameraModel
from driftlab.camera.render import FootageRenderer, wandering_tracks, write_footage
from driftlab.robots_file import default_colours

NAMES = ["GPR", "PGW", "WBR"]


def robots_toml(path, colours):
    path.write_text("".join(f'[[robot]]\nname = "{n}"\ncolour = [{c[0]}, {c[1]}, {c[2]}]\nvirtual = "{n}"\n\n'
                            for n, c in zip(NAMES, colours)))
    return path


def test_track_a_video_file(tmp_path):
    rng = np.random.default_rng(4)
    camera = CameraModel(drop_probability=0.0, reflection_probability=0.0)
    colours = default_colours(3)
    tracks = wandering_tracks(rng, 60, 3, camera)
    renderer = FootageRenderer(np.array(colours), camera, rng, blur_sigma_px=1.0)
    write_footage(renderer.render_footage(tracks), tmp_path / "footage", frame_rate_hz=camera.frame_rate_hz,
                  names=NAMES, pngs=True, video="footage.avi")
    robots = robots_toml(tmp_path / "robots.toml", colours)
    for source in ("footage/frames", "footage/footage.avi"):
        out = tmp_path / "tracks.csv"
        proc = subprocess.run([sys.executable, "-m", "driftlab", "track", str(tmp_path / source), "--robots",
                               str(robots), "--out", str(out)], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        rows = list(csv.DictReader(out.open()))
        assert len(rows) == 60 * 3 and {r["status"] for r in rows} == {"ok"}
        got = np.array([[float(r["x_px"]), float(r["y_px"])] for r in rows]).reshape(60, 3, 2)
        error = np.linalg.norm(got - tracks, axis=2)
        assert np.median(error) < 1.0 and error.max() < 3.0  # video compression costs a little


def test_track_bad_input(tmp_path):
    robots = robots_toml(tmp_path / "robots.toml", default_colours(3))
    for args, message in (([str(tmp_path / "missing.avi"), "--robots", str(robots)], "missing.avi"),
                          ([str(tmp_path), "--robots", str(tmp_path / "none.toml")], "none.toml")):
        proc = subprocess.run([sys.executable, "-m", "driftlab", "track", *args, "--out", str(tmp_path / "t.csv")],
                              capture_output=True, text=True)
        assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1
        assert not (tmp_path / "t.csv").exists()
