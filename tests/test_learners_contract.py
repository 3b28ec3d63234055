"""The contract every registered learner is held to (shapes, masks, reset, state, validation)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from driftlab.errors import DriftlabError
from driftlab.learners import LEARNERS, learner_from_dict, make_learner

NAMES = sorted(LEARNERS)
#: Parameters that must be rejected, per learner (each a dict of constructor arguments).
BAD_PARAMS = {
    "default": [{"alpha": 0.5}],
    "atc": [{"training_size": 0}, {"training_size": -3}, {"training_size": 2.5},
            {"training_size": True}, {"periodic": "yes"}, {"alpha": 0.1}],
    "aia": [{"alpha": 0.0}, {"alpha": -0.1}, {"alpha": 1.5}, {"alpha": float("nan")}, {"alpha": "x"}],
    "iam": [{"alpha": 0.0}, {"alpha": 2.0}, {"training_size": 3}],
}


def small(name: str):
    """A learner whose state changes within a few updates (ATC with |M| = 3)."""
    return make_learner(name, training_size=3) if name == "atc" else make_learner(name)


@pytest.fixture(params=NAMES)
def name(request) -> str:
    return request.param


def errors(rng, shape, n):
    return rng.normal(2.0, 1.0, size=(n, *shape, 2))


def test_every_learner_has_bad_parameter_cases():
    assert set(BAD_PARAMS) >= set(LEARNERS)


@pytest.mark.parametrize("shape", [(), (5,), (3, 4)])
def test_batch_shapes_are_kept(name, shape):
    learner = small(name)
    for e in errors(np.random.default_rng(0), shape, 7):
        c = learner.update(e)
        assert c.shape == shape + (2,)
    assert learner.batch_shape == shape
    assert learner.count.shape == shape and (learner.count == 7).all()


def test_streams_are_independent(name):
    """A batch update equals updating each stream on its own."""
    rng = np.random.default_rng(1)
    e = errors(rng, (4,), 9)
    batch = small(name)
    for step in e:
        batch.update(step)
    for i in range(4):
        single = small(name)
        for step in e[:, i]:
            single.update(step)
        np.testing.assert_allclose(batch.correction[i], single.correction)


def test_mask_updates_only_selected_streams(name):
    rng = np.random.default_rng(2)
    e = errors(rng, (3,), 8)
    masks = rng.random((8, 3)) < 0.6
    masked = small(name)
    masked.reset(3)
    for step, m in zip(e, masks):
        masked.update(step, mask=m)
    for i in range(3):
        single = small(name)
        single.reset()
        for step, m in zip(e[:, i], masks[:, i]):
            if m:
                single.update(step)
        np.testing.assert_allclose(masked.correction[i], single.correction)
        assert masked.count[i] == masks[:, i].sum()


def test_correction_starts_at_zero_and_reset_forgets(name):
    learner = small(name).reset((2,))
    np.testing.assert_array_equal(learner.correction, np.zeros((2, 2)))
    for e in errors(np.random.default_rng(3), (2,), 6):
        learner.update(e)
    learner.reset((2,))
    np.testing.assert_array_equal(learner.correction, np.zeros((2, 2)))
    assert (learner.count == 0).all()


def test_correction_is_a_copy(name):
    learner = small(name).reset(())
    c = learner.correction
    c += 100.0
    assert (learner.correction == 0).all()


def test_state_round_trips_through_json(name):
    """Saved mid-run, reloaded from JSON text, the learner continues identically."""
    rng = np.random.default_rng(4)
    e = errors(rng, (3,), 10)
    original = small(name)
    for step in e[:5]:
        original.update(step)
    restored = learner_from_dict(json.loads(json.dumps(original.to_dict())))
    assert type(restored) is type(original) and restored.params() == original.params()
    for step in e[5:]:
        np.testing.assert_array_equal(original.update(step), restored.update(step))
    np.testing.assert_array_equal(original.count, restored.count)


def test_fresh_learner_round_trips(name):
    restored = learner_from_dict(small(name).to_dict())
    assert restored.batch_shape is None


def test_no_state_gives_a_clear_error(name):
    with pytest.raises(DriftlabError, match="no state"):
        _ = small(name).correction


def test_shape_mismatch_is_rejected(name):
    learner = small(name).reset((3,))
    with pytest.raises(DriftlabError, match="batch shape"):
        learner.update(np.zeros((4, 2)))
    with pytest.raises(DriftlabError, match=r"\(\.\.\., 2\)"):
        learner.update(np.zeros((3, 3)))
    with pytest.raises(DriftlabError, match="mask"):
        learner.update(np.zeros((3, 2)), mask=np.ones(4, bool))


def test_bad_parameters_are_rejected_at_construction(name):
    for params in BAD_PARAMS[name]:
        with pytest.raises(DriftlabError):
            make_learner(name, **params)


def test_malformed_saved_state_is_rejected(name):
    data = small(name).reset((2,)).to_dict()
    data["state"]["correction"] = [[1.0, 2.0, 3.0]]
    with pytest.raises(DriftlabError, match="malformed|shape"):
        learner_from_dict(data)


def test_unknown_learner_names_the_choices():
    with pytest.raises(DriftlabError, match="unknown learner 'xyz'.*aia, atc, default, iam"):
        make_learner("xyz")


@pytest.mark.parametrize("feedback", [0.0, -1.0, 0.5])
def test_update_sequence_equals_step_updates_in_any_chunks(name, feedback):
    """A run fed in chunks of any length equals one update per step (with feedback)."""
    rng = np.random.default_rng(5)
    x = errors(rng, (3,), 23)
    for learner_factory in (lambda: small(name),
                            lambda: make_learner(name, training_size=4, periodic=True) if name == "atc" else small(name)):
        stepped, chunked = learner_factory().reset(3), learner_factory().reset(3)
        expected = np.array([stepped.update(e + feedback * stepped.correction) for e in x])
        cuts = np.sort(rng.choice(np.arange(1, len(x)), size=4, replace=False))
        got = np.concatenate([chunked.update_sequence(part, feedback=feedback) for part in np.split(x, cuts)])
        np.testing.assert_allclose(got, expected, atol=1e-12)
        np.testing.assert_array_equal(chunked.count, stepped.count)
        # and the state left behind continues identically
        np.testing.assert_allclose(chunked.update(x[0]), stepped.update(x[0]), atol=1e-12)


def test_update_sequence_after_masked_updates(name):
    """Streams out of step (after masked updates) still get the step-by-step answer."""
    rng = np.random.default_rng(6)
    x = errors(rng, (2,), 9)
    a, b = small(name).reset(2), small(name).reset(2)
    for learner in (a, b):
        learner.update(x[0], mask=np.array([True, False]))
    got = a.update_sequence(x[1:])
    expected = np.array([b.update(e) for e in x[1:]])
    np.testing.assert_allclose(got, expected, atol=1e-12)
