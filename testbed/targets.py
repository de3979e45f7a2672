"""Generators of reachable targets: a solution exists by construction (the generating q);
the seed of a task's targets (:func:`task_seed`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed.errors import InvalidInputError
from testbed.robots import Robot


def random_reachable_targets(
    robot: Robot, n: int, seed: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``n`` targets from configurations drawn uniformly within the limits (seeded).

    Returns ``(targets, q)``: targets of shape ``(n, 4, 4)`` (tip pose in the base frame) and the
    generating configurations of shape ``(n, nq)``.
    """
    if n < 0:
        raise InvalidInputError(f"n: expected a non-negative count, got {n}")
    rng = np.random.default_rng(seed)
    qs = robot.random_q(rng, n)
    if n == 0:
        return np.zeros((0, 4, 4)), qs
    from testbed.verify_batch import fk_rows

    targets = fk_rows(robot, qs)  # batched FK, equal to robot.fk to 1e-14 (its tests)
    return targets, qs


def task_seed(base: int, robot: str, task: str, repetition: int = 0) -> int:
    """Seed of a task's targets for one robot (and, with ``resample``, one repetition)."""
    words = [base, *map(ord, robot + "/" + task)] + ([repetition] if repetition else [])
    return int(np.random.SeedSequence(words).generate_state(1)[0])
