"""The streaming pass detector finds exactly what the offline detector and filter find."""

from __future__ import annotations

import numpy as np
import pytest

from driftlab.arena import OutlierFilter, Track, default_trajectory, detect_passes
from driftlab.arena.stream import PassStream
from driftlab.errors import DriftlabError


def shuttle_tracks(rng, n_robots, n_frames, dt=1 / 15):
    """Robots shuttling between m1 and m2 with wobble, noise, dropped frames and jumps."""
    t = np.arange(n_frames) * dt
    phase = rng.uniform(0, 2 * np.pi, n_robots)
    x = 700 + 260 * np.sin(0.25 * 2 * np.pi * t[:, None] * rng.uniform(0.8, 1.2, n_robots) + phase)
    y = 700 + 30 * np.sin(t[:, None] * 1.3 + phase)
    p = np.stack([x, y], axis=-1) + rng.normal(0, 1.0, (n_frames, n_robots, 2))
    p[rng.random((n_frames, n_robots)) < 0.03] = np.nan
    jumps = rng.random((n_frames, n_robots)) < 0.002
    p[jumps] = rng.uniform([0, 0], [1600, 1200], (jumps.sum(), 2))
    return t, p


@pytest.mark.parametrize("radius", [20.0, 50.0])
def test_stream_equals_offline(radius):
    rng = np.random.default_rng(3)
    trajectory = default_trajectory()
    t, p = shuttle_tracks(rng, 5, 3000)
    stream = PassStream(trajectory, radius, 5)
    found = [stream.update(ti, pi) for ti, pi in zip(t, p)]
    filt = OutlierFilter()
    total = 0
    for r in range(5):
        track = Track(t, p[:, r])
        offline = detect_passes(track, trajectory, radius)
        _, removed = filt.split(offline, track)
        mine = [(f.index[k], f.direction[k], f.d_px[k], f.duration_s[k], f.impossible[k])
                for f in found for k in range(len(f)) if f.robot[k] == r]
        assert len(mine) == len(offline) > 5
        total += len(mine)
        for (index, direction, d, dur, bad), i in zip(mine, range(len(offline))):
            assert index == offline.index[i] and direction == offline.direction[i]
            assert d == pytest.approx(offline.d_px[i]) and dur == pytest.approx(offline.duration_s[i])
            assert bad == (offline.index[i] in removed.index)
    assert total > 30
    assert any(f.impossible.any() for f in found) and not all(f.impossible.all() for f in found if len(f))


def test_stream_validates_radius():
    with pytest.raises(DriftlabError):
        PassStream(default_trajectory(), 250.0, 2)
