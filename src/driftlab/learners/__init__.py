"""Learners of the systematic motion error (thesis §4.2), and their registry by name.

>>> learner = make_learner("iam")
>>> learner.alpha
0.1
>>> sorted(LEARNERS)
['aia', 'atc', 'default', 'iam']
"""

from __future__ import annotations

from typing import Any

from driftlab.errors import DriftlabError
from driftlab.learners.atc import ATC
from driftlab.learners.base import Learner
from driftlab.learners.default import Default
from driftlab.learners.incremental import AIA, IAM, IncrementalAverage

LEARNERS: dict[str, type[Learner]] = {}


def register_learner(cls: type[Learner]) -> type[Learner]:
    """Add a learner class to the registry under ``cls.name`` (usable as a decorator)."""
    LEARNERS[cls.name] = cls
    return cls


for _cls in (Default, ATC, AIA, IAM):
    register_learner(_cls)


def make_learner(name: str, **params: Any) -> Learner:
    """Build the learner registered as ``name`` with ``params`` (validated by the learner)."""
    try:
        cls = LEARNERS[name]
    except KeyError:
        raise DriftlabError(f"unknown learner {name!r}; expected one of {', '.join(sorted(LEARNERS))}") from None
    try:
        return cls(**params)
    except TypeError as exc:
        raise DriftlabError(f"bad parameters for learner {name!r}: {exc}") from None


def learner_from_dict(data: dict[str, Any]) -> Learner:
    """Rebuild a learner, parameters and learned state, from :meth:`Learner.to_dict`."""
    try:
        name, params, state = data["name"], data.get("params", {}), data.get("state")
    except (KeyError, TypeError):
        raise DriftlabError("a saved learner needs a 'name' and 'params'") from None
    return make_learner(name, **params).load_state(state)


__all__ = [
    "AIA",
    "ATC",
    "IAM",
    "LEARNERS",
    "Default",
    "IncrementalAverage",
    "Learner",
    "learner_from_dict",
    "make_learner",
    "register_learner",
]
