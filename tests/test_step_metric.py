"""The harness's step metric of tracked paths: the seed→first step counts like every other,
a jump across failed samples is measured between their verified neighbours, and unverified
configurations never enter a step (testbed.metrics.verified_steps)."""

from __future__ import annotations

import numpy as np
import pytest

from testbed import load_robot
from testbed.metrics import previous_verified, verified_elbow_steps, verified_steps


@pytest.fixture(scope="module")
def nero():
    return load_robot("nero")


def test_previous_verified_points_at_the_last_good_row_or_the_seed():
    np.testing.assert_array_equal(previous_verified([True, False, False, True, True]),
                                  [-1, 0, 0, 0, 3])
    np.testing.assert_array_equal(previous_verified([False, True]), [-1, -1])


def test_the_first_step_is_measured_from_the_seed(nero):
    seed = nero.neutral.copy()
    path = np.tile(seed, (3, 1))
    path[:, 2] += [0.3, 0.31, 0.32]  # the first answer jumps 0.3 rad from the seed
    steps = verified_steps(nero, seed, path, [True, True, True])
    np.testing.assert_allclose(steps, [0.3, 0.01, 0.01], atol=1e-12)


def test_a_jump_across_failed_samples_is_measured_between_verified_neighbours(nero):
    seed = nero.neutral.copy()
    path = np.tile(seed, (5, 1))
    path[1, 1] = np.nan  # no answer
    path[2, 1] = seed[1] + 0.05  # an answer the harness did not verify
    path[3:, 1] = seed[1] + 0.9  # the path moved 0.9 rad across the two failures
    steps = verified_steps(nero, seed, path, [True, False, False, True, True])
    assert np.isnan(steps[1]) and np.isnan(steps[2])  # unverified q enters no step
    assert steps[3] == pytest.approx(0.9) and steps[4] == pytest.approx(0.0)
    elbow = verified_elbow_steps(nero, seed, path, [True, False, False, True, True])
    assert np.isnan(elbow[1]) and elbow[3] > 0.0 and elbow[4] == pytest.approx(0.0, abs=1e-12)


def test_the_trajectory_task_counts_the_seed_step_and_jumps_across_failures(nero):
    """A solver that fails one sample and jumps there: both the jump across the failure and
    a first step away from the seed are in jumps_over."""
    from solvers.base import IKResult, Solver, Status
    from testbed.tasks.base import RunContext, TaskInstance
    from testbed.tasks.trajectory import Trajectory
    from testbed.verify import TOLERANCES

    qs = np.tile(nero.neutral, (6, 1))
    qs[:, 0] += np.linspace(0.0, 0.01, 6)
    qs[3:, 0] += 0.5  # the generating path itself jumps at sample 3 (after a failure at 2)
    targets = np.stack([nero.fk(q) for q in qs])
    seed = nero.neutral.copy()
    seed[2] += 0.2  # 0.2 rad from the first answer

    class Replay(Solver):
        name, description = "replay", "returns the generating configurations"

        def _solve(self, target, seed_q):
            i = int(np.argmin(np.abs(targets - target).reshape(len(targets), -1).sum(1)))
            return IKResult(None if i == 2 else qs[i].copy(),
                            Status.UNREACHABLE if i == 2 else Status.SOLVED)

    inst = TaskInstance("t", "trajectory", targets, 0, start=seed,
                        extra={"jump_threshold": 0.1})
    cols = Trajectory().run(Replay(nero), inst, (0, len(targets)),
                            RunContext(TOLERANCES["default"], 1.0))
    np.testing.assert_allclose(cols["step_jump"][[0, 1, 3, 4, 5]],
                               [0.2, 0.002, 0.504, 0.002, 0.002], atol=1e-9)
    assert np.isnan(cols["step_jump"][2])
    assert cols["jump_exceeds"].tolist() == [True, False, False, True, False, False]
