"""The contract every registered learner is held to, through the package's own checks
(:mod:`driftlab.learners.checks`), and proof that those checks catch a broken learner."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from driftlab.errors import DriftlabError
from driftlab.learners import ATC, LEARNERS, Learner, make_learner
from driftlab.learners.checks import CHECKS, LearnerCheckError, check_learner, learner_factory
from driftlab.learners.checks import check_parameters as check_parameters_rule

NAMES = sorted(LEARNERS)
#: Parameter values that must be rejected, per learner, beyond the generic wrong kinds the
#: checks try by themselves (a string or NaN for a number, a string for a flag).
BAD_PARAMS: dict[str, list[dict[str, Any]]] = {
    "default": [],
    "atc": [{"training_size": 0}, {"training_size": -3}, {"training_size": 2.5}, {"training_size": True}],
    "aia": [{"alpha": 0.0}, {"alpha": -0.1}, {"alpha": 1.5}, {"alpha": float("inf")}],
    "iam": [{"alpha": 0.0}, {"alpha": 2.0}],
    "kalman": [{"noise_sd": 0.0}, {"noise_sd": "x"}, {"drift_sd": -1.0}, {"initial_sd": 1.0},
               {"jump_probability": 0.0}, {"jump_probability": 0.9}, {"jump_sd": 0.0},
               {"jump_persistence": 1.0}, {"jump_persistence": 0.0001}, {"memory": 1}, {"memory": 2.5}],
    "kalman-ar1": [{"drift_ratio": -0.1}, {"correlation": 1.0}, {"correlation": -0.2}, {"max_correlation": 1.0},
                   {"memory": 1}, {"memory": 2.5}, {"shrink": -0.5}],
    "huber": [{"clip": 0.0}, {"noise_sd": -1.0}, {"memory": 1}],
    "cusum": [{"drift": -0.5}, {"threshold": 0.0}, {"min_samples": 0}, {"noise_sd": 0.0}, {"memory": True}],
    "bocpd": [{"hazard": 0.0}, {"hazard": 1.0}, {"slots": 1}, {"prior_sd": 0.0}, {"noise_sd": float("nan")}],
    "bocpd-t": [{"hazard": 0.0}, {"slots": 1}, {"prior_sd": -1.0}, {"prior_dof": 0.0}, {"noise_sd": 0.0},
                {"memory": 1}],
    "heading": [{"forgetting": 0.0}, {"forgetting": 1.5}, {"reference_length": 0.0}, {"prior_samples": -1.0},
                {"clip": 0.0}],
    "heading-drift": [{"forgetting": 0.0}, {"rate_prior": -1.0}, {"clip": 0.0}, {"reference_length": -5.0}],
    "memory": [{"base": "nope"}, {"base": "memory"}, {"base": 3}, {"base_params": "x"},
               {"base_params": {"alpha": 0.5}}, {"detect": "yes"}, {"base": "heading", "detect": True}],
}
#: Unknown parameters: refused by make_learner with a DriftlabError.
UNKNOWN_PARAMS = {"default": {"alpha": 0.5}, "atc": {"alpha": 0.1}, "aia": {"training_size": 3},
                  "iam": {"training_size": 3}, "kalman": {"alpha": 0.1}, "kalman-ar1": {"noise_sd": 1.0},
                  "huber": {"hazard": 0.1},
                  "cusum": {"alpha": 0.1}, "bocpd": {"threshold": 5.0}, "bocpd-t": {"alpha0": 1.0},
                  "heading": {"alpha": 0.1},
                  "heading-drift": {"alpha": 0.1},
                  "memory": {"alpha": 0.1}}


def small(name: str, **params: Any) -> Learner:
    """A learner whose state changes within a few updates (ATC with |M| = 3)."""
    return make_learner(name, training_size=3, **params) if name == "atc" else make_learner(name, **params)


VARIANTS = [(name, small(name)) for name in NAMES] + [("atc", make_learner("atc", training_size=4, periodic=True))]


def test_every_learner_has_bad_parameter_cases():
    assert set(BAD_PARAMS) >= set(LEARNERS) and set(UNKNOWN_PARAMS) >= set(LEARNERS)


@pytest.mark.parametrize(("rule", "check"), CHECKS, ids=[rule for rule, _ in CHECKS])
@pytest.mark.parametrize(("name", "learner"), VARIANTS, ids=[repr(v) for _, v in VARIANTS])
def test_registered_learner_keeps_the_rule(name, learner, rule, check):
    make, rng = learner_factory(learner), np.random.default_rng(0)
    if check is check_parameters_rule:
        check(make, rng, BAD_PARAMS[name])
    else:
        check(make, rng)


@pytest.mark.parametrize("name", NAMES)
def test_check_learner_passes_every_registered_learner(name):
    check_learner(small(name), bad_params=BAD_PARAMS[name])


@pytest.mark.parametrize("name", NAMES)
def test_make_learner_refuses_unknown_parameters(name):
    with pytest.raises(DriftlabError, match=f"learner '{name}'"):
        make_learner(name, **UNKNOWN_PARAMS[name])


def test_a_class_is_checked_with_the_parameters_given():
    check_learner(ATC, training_size=2)
    with pytest.raises(TypeError, match="instance"):
        check_learner(ATC(), training_size=2)


def test_unknown_learner_names_the_choices():
    names = "aia, atc, bocpd, bocpd-t, cusum, default, heading, heading-drift, huber, iam, kalman, kalman-ar1, memory"
    with pytest.raises(DriftlabError, match=f"unknown learner 'xyz'.*{names}"):
        make_learner("xyz")


# -- broken user learners: the checks must catch each -------------------------------------------


class _Mean(Learner):
    """A user's learner: the running mean of the errors (correct, unless a flaw is switched on)."""

    name = "user-mean"

    def __init__(self, flaw: str = "") -> None:
        super().__init__()
        if not isinstance(flaw, str):
            raise DriftlabError(f"flaw must be a string, got {flaw!r}")
        self.flaw = flaw

    def params(self) -> dict[str, Any]:
        return {"flaw": self.flaw}

    def _allocate(self, batch_shape: tuple[int, ...]) -> None:
        pass

    def _update(self, errors: np.ndarray, mask: np.ndarray | None) -> None:
        step = (errors - self._correction) / (self._count[..., None] + 1)
        if mask is not None and self.flaw != "ignores mask":
            step *= mask[..., None]
        if self.flaw == "couples streams":
            step = np.broadcast_to(step.mean(axis=tuple(range(step.ndim - 1))), step.shape)
        self._correction += step

    def _update_sequence(self, errors: np.ndarray, feedback: float) -> np.ndarray | None:
        if self.flaw == "sequence ignores feedback":
            out = np.empty_like(errors)
            for t in range(len(errors)):
                self._update(errors[t], None)
                self._count += 1
                out[t] = self._correction
            self._count -= len(errors)  # the caller counts them
            return out
        return None

    def _extra_state(self) -> dict[str, np.ndarray]:
        return {"lost": np.zeros(1)} if self.flaw == "loses count" else {}

    def _load_extra_state(self, state: dict[str, np.ndarray]) -> None:
        if self.flaw == "loses count":
            self._count[...] = 0


def test_a_correct_user_learner_passes():
    check_learner(_Mean())


@pytest.mark.parametrize(("flaw", "rule"), [
    ("ignores mask", "mask"),
    ("couples streams", "independent streams"),
    ("sequence ignores feedback", "update_sequence"),
    ("loses count", "round trip"),
])
def test_a_broken_user_learner_fails_the_check(flaw, rule):
    with pytest.raises(AssertionError, match=rf"^_Mean\(flaw='{flaw}'\): {rule}: ") as info:
        check_learner(_Mean(flaw))
    assert isinstance(info.value, LearnerCheckError) and f": {rule}: " in str(info.value)
    assert "\n" not in str(info.value)


def test_a_learner_that_accepts_bad_parameters_fails_the_check():
    class Lax(_Mean):
        name = "lax"

        def __init__(self, flaw: Any = "") -> None:
            Learner.__init__(self)
            self.flaw = flaw

    with pytest.raises(AssertionError, match=r"parameters: .*flaw=1.*accepted"):
        check_learner(Lax(), bad_params=[{"flaw": 1}])
