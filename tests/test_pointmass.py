"""The point-mass simulation of thesis §5 (Algorithm 1) and its closed-loop variant."""

from __future__ import annotations

import numpy as np
import pytest

from driftlab.errors import DriftlabError
from driftlab.learners import make_learner
from driftlab.noise import Gaussian
from driftlab.sim import run_point_mass, simulate


def test_open_loop_follows_algorithm_1():
    eps = np.random.default_rng(0).normal(3.0, 1.0, size=(6, 4, 2))
    run = run_point_mass(make_learner("aia"), eps)
    np.testing.assert_allclose(run.errors_cm, -eps, atol=1e-12)  # e = −ε whatever the correction
    steps = np.arange(6)[:, None]
    np.testing.assert_array_equal(run.targets_cm[:, 0], np.hstack([50.0 * steps, 0 * steps]))
    # p = p_real + μ_c = p_target + ε + μ_c
    np.testing.assert_allclose(run.positions_cm, run.targets_cm + eps + run.corrections_cm)


def test_closed_loop_applies_the_correction_in_the_command():
    eps = np.random.default_rng(1).normal(-2.0, 0.5, size=(5, 3, 2))
    for feed in ("raw", "residual"):
        run = run_point_mass(make_learner("iam"), eps, loop="closed", feed=feed)
        applied = np.concatenate([np.zeros((1, 3, 2)), run.corrections_cm[:-1]])
        np.testing.assert_allclose(run.positions_cm, run.targets_cm + applied + eps)
        residual = -applied - eps
        np.testing.assert_allclose(run.errors_cm, residual + applied if feed == "raw" else residual)


def test_default_learner_leaves_the_robot_where_the_noise_put_it():
    eps = np.full((3, 1, 2), 4.0)
    run = run_point_mass(make_learner("default"), eps)
    np.testing.assert_allclose(run.positions_cm - run.targets_cm, eps, atol=1e-12)


def test_same_seed_same_run():
    a = simulate(make_learner("atc"), Gaussian(1, 1), n_steps=40, n_reps=8, rng=np.random.default_rng(3))
    b = simulate(make_learner("atc"), Gaussian(1, 1), n_steps=40, n_reps=8, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(a.corrections_cm, b.corrections_cm)


@pytest.mark.parametrize("kwargs", [dict(n_steps=0, n_reps=1), dict(n_steps=5, n_reps=0),
                                    dict(n_steps=5, n_reps=2, loop="sideways"),
                                    dict(n_steps=5, n_reps=2, loop="closed", feed="both")])
def test_bad_arguments(kwargs):
    with pytest.raises(DriftlabError):
        simulate(make_learner("aia"), Gaussian(0, 1), rng=np.random.default_rng(0), **kwargs)
