"""Noise models: moments, validation, the recorded-error loader, schedules and presets."""

from __future__ import annotations

import numpy as np
import pytest

from driftlab.errors import DriftlabError
from driftlab.noise import PRESETS, Empirical, Gaussian, Schedule, get_preset, load_errors_csv, parse_noise


def test_gaussian_moments_per_axis():
    g = Gaussian((15.0, -5.0), (7.0, 2.5))
    x = g.sample(np.random.default_rng(0), 20000)
    assert x.shape == (20000, 2)
    se = g.std_cm / np.sqrt(len(x))
    assert np.all(np.abs(x.mean(axis=0) - g.mean_cm) < 4 * se)
    np.testing.assert_allclose(x.std(axis=0, ddof=1), g.std_cm, rtol=4 / np.sqrt(2 * len(x)))


@pytest.mark.parametrize("mean, std", [(0, -1), (0, (1, -0.1)), (float("nan"), 1), (0, "a"), ((1, 2, 3), 1)])
def test_gaussian_rejects_bad_parameters(mean, std):
    with pytest.raises(DriftlabError):
        Gaussian(mean, std)


def test_sample_steps_shape_and_seed():
    g = Gaussian(1.0, 1.0)
    a = g.sample_steps(np.random.default_rng(5), 7, (3, 4))
    b = g.sample_steps(np.random.default_rng(5), 7, (3, 4))
    assert a.shape == (7, 3, 4, 2)
    np.testing.assert_array_equal(a, b)


def write(tmp_path, text, name="errors.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_load_errors_csv_reads_x_y_and_ignores_other_columns(tmp_path):
    path = write(tmp_path, "run,x,y\n1,1.5,-2\n2, 3 ,4e0\n")
    np.testing.assert_array_equal(load_errors_csv(path), [[1.5, -2.0], [3.0, 4.0]])


@pytest.mark.parametrize("text, message", [
    ("a,b\n1,2\n3,4\n", "line 1: missing column.*x, y"),
    ("x\n1\n2\n", "missing column.*y"),
    ("x,y\n1,2\n3,abc\n", "line 3: y = 'abc' is not a number"),
    ("x,y\n1,2\nnan,4\n", "line 3: x = 'nan' is not a finite number"),
    ("x,y\n1,2\n", "at least 2 rows"),
    ("x,y\n1,2\n3,\n", "line 3: y = '' is not a number"),
])
def test_load_errors_csv_names_file_and_line(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(DriftlabError, match=message) as info:
        load_errors_csv(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_load_errors_csv_missing_file(tmp_path):
    with pytest.raises(DriftlabError, match="cannot read"):
        load_errors_csv(tmp_path / "absent.csv")


def test_empirical_resamples_recorded_rows():
    samples = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0]])
    model = Empirical(samples)
    draws = model.sample(np.random.default_rng(1), 3000)
    assert {tuple(r) for r in draws} == {tuple(r) for r in samples}  # rows kept together
    counts = np.unique(draws[:, 0], return_counts=True)[1]
    p, n = 1 / 3, len(draws)
    assert np.all(np.abs(counts - n * p) < 4 * np.sqrt(n * p * (1 - p)))
    np.testing.assert_allclose(model.mean_cm, [2.0, 20.0])


def test_schedule_switches_models_and_keeps_the_last():
    s = Schedule([Gaussian(0.0, 0.0), Gaussian(5.0, 0.0)], steps_per_segment=3)
    x = s.sample_steps(np.random.default_rng(0), 8, (2,))
    np.testing.assert_array_equal(x[:, 0, 0], [0, 0, 0, 5, 5, 5, 5, 5])
    np.testing.assert_array_equal(s.mean_at(np.arange(8))[:, 0], [0, 0, 0, 5, 5, 5, 5, 5])
    with pytest.raises(DriftlabError):
        Schedule([], 3)
    with pytest.raises(DriftlabError):
        Schedule([Gaussian(0, 1)], 0)


def test_presets_cover_table_4_3_and_the_three_files():
    expected = {f"{r}-{f}-{d}" for r, f, d in [
        ("pgw", "ideal", 50), ("pgw", "pvc", 50), ("pgw", "pvc", 100), ("yrb", "pvc", 50),
        ("yrb", "pvc", 100), ("pgw", "mat", 50), ("pgw", "mat", 100), ("yrb", "mat", 50),
        ("yrb", "mat", 100)]} | {"file1", "file2", "file3"}
    assert set(PRESETS) == expected
    assert get_preset("yrb-pvc-50").mean_cm == (11.48, 30.87)
    assert get_preset("file2").alias_of == "yrb-mat-50" and get_preset("file3").alias_of == "pgw-pvc-50"
    for preset in PRESETS.values():
        assert "Gaussian reconstruction" in preset.description
        np.testing.assert_array_equal(preset.model().std_cm, preset.std_cm)


def test_parse_noise_forms(tmp_path):
    assert parse_noise("PGW-Mat-100").label == "pgw-mat-100"
    np.testing.assert_array_equal(parse_noise("normal:-5,1").mean_cm, [-5, -5])
    g = parse_noise("normal:15,-5:7,2.5")
    np.testing.assert_array_equal(g.mean_cm, [15, -5])
    np.testing.assert_array_equal(g.std_cm, [7, 2.5])
    path = write(tmp_path, "x,y\n1,2\n3,4\n")
    assert isinstance(parse_noise(str(path)), Empirical)
    for bad in ("unknown", "normal:1", "normal:a,b", "normal:1,2:3"):
        with pytest.raises(DriftlabError):
            parse_noise(bad)
