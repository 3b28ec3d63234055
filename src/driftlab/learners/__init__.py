"""Learners of the systematic motion error (thesis §4.2), and their registry by name.

>>> learner = make_learner("iam")
>>> learner.alpha
0.1
>>> sorted(LEARNERS)  # doctest: +NORMALIZE_WHITESPACE
['aia', 'atc', 'bocpd', 'bocpd-t', 'cusum', 'default', 'heading', 'heading-drift', 'huber', 'iam', 'kalman',
 'kalman-ar1', 'memory']
"""

from __future__ import annotations

from driftlab.learners.atc import ATC
from driftlab.learners.base import Learner
from driftlab.learners.bocpd import BOCPD
from driftlab.learners.bocpd_t import StudentBOCPD
from driftlab.learners.cusum import Cusum
from driftlab.learners.default import Default
from driftlab.learners.heading import Heading
from driftlab.learners.heading_drift import HeadingDrift
from driftlab.learners.huber import Huber
from driftlab.learners.incremental import AIA, IAM, IncrementalAverage
from driftlab.learners.kalman import Kalman
from driftlab.learners.kalman_ar1 import KalmanAR1
from driftlab.learners.memory import FloorMemory
from driftlab.learners.registry import (
    LEARNERS,
    learner_from_dict,
    learner_parameters,
    make_learner,
    register_learner,
)

for _cls in (Default, ATC, AIA, IAM, Kalman, KalmanAR1, Huber, Cusum, BOCPD, StudentBOCPD, Heading, HeadingDrift,
             FloorMemory):
    register_learner(_cls)


__all__ = [
    "AIA",
    "ATC",
    "BOCPD",
    "IAM",
    "LEARNERS",
    "StudentBOCPD",
    "Cusum",
    "Default",
    "FloorMemory",
    "Heading",
    "HeadingDrift",
    "Huber",
    "IncrementalAverage",
    "Kalman",
    "KalmanAR1",
    "Learner",
    "learner_from_dict",
    "learner_parameters",
    "make_learner",
    "register_learner",
]
