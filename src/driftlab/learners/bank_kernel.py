"""Fused updates of the thesis's running-mean learners for :class:`~driftlab.learners.bank.LearnerBank`
(numba): what :meth:`Learner.update <driftlab.learners.base.Learner.update>` does for
:class:`~driftlab.learners.default.Default`, :class:`~driftlab.learners.incremental.IncrementalAverage`
(AIA, IAM) and :class:`~driftlab.learners.atc.ATC`, on the learner's own state arrays, for the
robots of one group that have a new error — without gathering the group's errors, masks and
corrections in NumPy first.  Each expression is the learner's own, in its order of operations
(ATC's mean is NumPy's: the ring summed in order, then divided by ``T``); the learners'
``update`` remains the definition, and the bank uses these only for learners of exactly these
types (a subclass may change the rule)."""

from __future__ import annotations

import numba

from driftlab.kernel import JIT_OPTIONS


@numba.njit(**JIT_OPTIONS)
def count_only(count, members, mask):
    """Default: ``count += mask`` (the correction stays 0)."""
    for j in range(members.shape[0]):
        if mask[members[j]]:
            count[j] += 1


@numba.njit(**JIT_OPTIONS)
def incremental(correction, count, alpha, members, errors, mask):
    """AIA/IAM: ``μ_c ← μ_c + α (e − μ_c)`` where ``mask``; ``errors`` and ``mask`` are the bank's
    (N, 2) and (N,), ``members`` the group's robots."""
    for j in range(members.shape[0]):
        i = members[j]
        if mask[i]:
            correction[j, 0] += alpha * (errors[i, 0] - correction[j, 0])
            correction[j, 1] += alpha * (errors[i, 1] - correction[j, 1])
            count[j] += 1


@numba.njit(**JIT_OPTIONS)
def atc(correction, count, memory, periodic, members, errors, mask):
    """ATC: store the error in the ring while training (always, ``periodic``) and take the mean
    of the ring after every ``T`` stored errors."""
    size = memory.shape[0]
    for j in range(members.shape[0]):
        i = members[j]
        if not mask[i]:
            continue
        c = count[j]
        if periodic or c < size:
            slot = c % size
            memory[slot, j, 0] = errors[i, 0]
            memory[slot, j, 1] = errors[i, 1]
            if (c + 1) % size == 0:
                for k in range(2):
                    total = memory[0, j, k]
                    for t in range(1, size):
                        total += memory[t, j, k]
                    correction[j, k] = total / size
        count[j] = c + 1
