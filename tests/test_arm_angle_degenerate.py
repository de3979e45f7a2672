"""Degenerate geometry of the arm-angle solver (issue 12): the stretched arm, coinciding
singularities, a wrist centre on axis 1, exact limits, huge seeds. Every one of these failed
before the fix (the counts before and after are in the README, from
``python -m tests.degenerate_poses``)."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers import Status
from solvers.arm_angle import BRANCH_LABELS
from testbed import load_robot, random_reachable_targets, verify

from .degenerate_poses import KINDS, audit, configurations

ROBOTS = ("nero", "iiwa14", "hu2020")


@pytest.fixture(scope="module", params=ROBOTS)
def solver(request):
    return solvers.make("arm_angle", load_robot(request.param))


def _pose_error(a, b):
    return max(np.abs(a[:3, 3] - b[:3, 3]).max(), np.abs(a[:3, :3] - b[:3, :3]).max())


@pytest.mark.parametrize("kind", KINDS)
def test_degenerate_sets_are_solved_within_limits(solver, kind):
    """Reachable targets of each degenerate set: every solve (mid-range seed and the
    generating q) and batch row verified, no false success, and no configuration beyond a
    limit from branches at feasible arm angles, sweep rows flagged within limits or
    self-motion rows; sweeps agree with the intervals away from their ends."""
    qs = configurations(solver.robot, solver.geometry, kind, 60, seed=100 + KINDS.index(kind))
    counts = audit(solver, qs, psi_samples=24)
    assert counts.pop("targets") == len(qs)
    assert counts == dict.fromkeys(counts, 0)


def test_stretched_iiwa14_at_q0():
    """q = 0 (S, E, W on axis 1, all three singular): every branch is feasible at every ψ, and
    the joints at ψ = π are within the limits (q3 = q7 = −π before the fix), as is every
    self-motion row (up to 0.17 rad outside before)."""
    robot = load_robot("iiwa14")
    solver = solvers.make("arm_angle", robot)
    target = robot.fk(np.zeros(7))
    intervals = solver.feasible_intervals(target)
    assert intervals[(1, 1, 1)] == [(-np.pi, np.pi)]
    for q in solver.branches(target, np.pi):
        assert robot.within_limits(q, 1e-12)
        assert _pose_error(robot.fk(q), target) <= 1e-12
    psis = np.linspace(-np.pi, np.pi, 721)
    for label in BRANCH_LABELS:
        path = solver.self_motion(target, psis, label)
        assert not np.isnan(path).any()
        assert all(robot.within_limits(row, 1e-12) for row in path)
        # the split moves continuously along (−π, π] (ψ = −π is ψ = π, the end of the path)
        assert np.abs(np.diff(path[1:], axis=0)).max() < 0.05


def test_nero_straight_elbow_with_singular_shoulder_is_solved():
    """The issue's NERO case: solve returned joint_limits although the intervals are wide."""
    robot = load_robot("nero")
    solver = solvers.make("arm_angle", robot)
    target = robot.fk(np.array([1.19, 0.0, 1.47, 0.0, 0.63, 0.42, 0.44]))
    result = solver.solve(target)
    assert result.status in (Status.SOLVED, Status.SINGULAR)
    assert verify(robot, target, result.q).success


@pytest.mark.parametrize("huge", [1e160, -1e300, 1e5])
def test_a_huge_finite_seed_entry_is_handled(solver, huge):
    """A seed entry of 1e160 overflowed the distance to the other branches' answers: where the
    seed's branch is infeasible, joint_limits with uninitialised q. A joint is an angle: the
    kernel takes the seed modulo 2π into its range. Tested on the compiled kernels directly
    (the Python layer may refuse such seeds before they reach them) and, for 1e5, through
    ``solve``/``solve_batch``."""
    from solvers.arm_angle import kernels as K

    robot = solver.robot
    targets, _ = random_reachable_targets(robot, 300, seed=5)
    seed = robot.neutral.copy()
    seed[0] = huge
    state = np.full(K.STATE_SIZE, np.nan)
    switched = 0
    for target in targets:
        q = np.full(7, np.nan)
        code = K.solve_one(solver._geo, target, seed, q, state)
        switched += state[K.S_INFO + 4] == 1.0
        assert code in (K.ST_SOLVED, K.ST_SINGULAR)
        assert verify(robot, target, q).success
    assert switched >= 1  # the branch search, where the distance is computed, was exercised
    statuses = np.empty(len(targets), dtype=np.int64)
    q_all = np.full((len(targets), 7), np.nan)
    K.solve_many(solver._geo, targets, np.tile(seed, (len(targets), 1)), q_all, statuses)
    assert np.all(np.isin(statuses, (0, 3)))
    assert all(verify(robot, t, qi).success for t, qi in zip(targets, q_all))
    if abs(huge) <= 1e6:
        for target in targets[:50]:
            result = solver.solve(target, seed)
            assert result.status in (Status.SOLVED, Status.SINGULAR)
            assert verify(robot, target, result.q).success


def test_a_seed_shifted_by_2pi_gives_the_same_answer(solver):
    robot = solver.robot
    targets, qs = random_reachable_targets(robot, 50, seed=6)
    for target, q in zip(targets, qs):
        shifted = q + 2 * np.pi * np.random.default_rng(0).integers(-3, 4, 7)
        a, b = solver.solve(target, q), solver.solve(target, shifted)
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)  # (2π shifts round off)
