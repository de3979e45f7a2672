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


@pytest.mark.parametrize("huge", [1e6, -1e6, 1e5 + 0.3])
def test_a_large_seed_entry_is_taken_modulo_2pi(solver, huge):
    """Before, a seed entry of 1e160 overflowed the distance to the other branches' answers:
    where the seed's branch is infeasible, joint_limits with uninitialised q. The input contract
    now refuses |q| > 1e6 (below); within it the kernel takes each seed joint modulo 2π into
    its range (``kernels.normalise_seed``), so the branch search's distances and weights are
    those of the same angle within limits."""
    robot = solver.robot
    targets, _ = random_reachable_targets(robot, 300, seed=5)
    seed = robot.neutral.copy()
    seed[0] = huge
    switched = 0
    for target in targets:
        result = solver.solve(target, seed)
        switched += result.info["branch_switched"]
        assert result.status in (Status.SOLVED, Status.SINGULAR)
        assert verify(robot, target, result.q).success
    assert switched >= 1  # the branch search, where the distance is computed, was exercised
    q, status = solver.solve_batch(targets, np.tile(seed, (len(targets), 1)))
    assert np.all(np.isin(status, (0, 3)))
    assert all(verify(robot, t, qi).success for t, qi in zip(targets, q))


@pytest.mark.parametrize("huge", [1e160, -1e300])
def test_a_huge_seed_entry_is_refused_or_normalised(solver, huge):
    """1e160: refused with a clear error by solve, an invalid-input row in a batch; and the
    kernel's own normalisation maps it to an angle within the joint's range regardless."""
    from solvers.arm_angle import kernels as K
    from testbed.errors import InvalidJointsError

    robot = solver.robot
    target = robot.fk(robot.neutral)
    seed = robot.neutral.copy()
    seed[0] = huge
    with pytest.raises(InvalidJointsError, match="seed"):
        solver.solve(target, seed)
    _, status = solver.solve_batch(target[None], seed[None])
    assert status[0] == K.ST_BAD_INPUT
    out = np.empty(7)
    K.normalise_seed(solver._geo, seed, out)
    assert np.all(np.isfinite(out)) and robot.lower[0] <= out[0] <= robot.upper[0] + 2 * np.pi
    np.testing.assert_array_equal(out[1:], seed[1:])


def test_a_seed_shifted_by_2pi_gives_the_same_answer(solver):
    robot = solver.robot
    targets, qs = random_reachable_targets(robot, 50, seed=6)
    for target, q in zip(targets, qs):
        shifted = q + 2 * np.pi * np.random.default_rng(0).integers(-3, 4, 7)
        a, b = solver.solve(target, q), solver.solve(target, shifted)
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)  # (2π shifts round off)
