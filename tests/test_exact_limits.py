"""Exact at the limits: joints held exactly on their limits (as a clamped joint path produces)
make a feasible set that is one arm angle; it must survive round-off in the feasible
intervals, the box sets, the online tracker and global planning.

Witness rule: solved from the generating configuration q_{k−1}, the smallest step to target k
is at most |q_k − q_{k−1}| + WITNESS_TOL (the generating configuration is a witness), and the
online step with ε = 0 is at most that smallest step + 0.1 % (its bisection) + δ."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from testbed import load_robot, verify
from testbed.metrics import pair_steps
from testbed.paths import joint_space_path

WITNESS_TOL = 1e-6  # rad: the smallest step's bisection resolution (tracking.STEP_RESOLUTION)


def clamped_path(robot_name, free, middle, seed=1):
    """Joints 1 and 6 at their upper limits, joint 3 at its lower one (the URDF values), the
    others drawn at random, joint 2 from 0.5 to −0.4 (through the shoulder singularity)."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.8 * robot.lower, 0.8 * robot.upper)
    a[free] = middle
    a[0], a[2], a[5] = robot.upper[0], robot.lower[2], robot.upper[5]
    a[1] = 0.5
    b = a.copy()
    b[1] = -0.4
    joints = joint_space_path(np.array([a, b]), 0.002)
    return robot, joints, np.stack([robot.fk(q) for q in joints[1:]])


# the iiwa14 case and draws that exposed the lost zero-width sets (seed 1: draws 2,
# 5, 6 and 8 of its first twelve; the parameters below reproduce them)
CASES = [("iiwa14", [3, 4, 6], [-0.325, -1.408, 1.224]),
         ("iiwa14", [3, 4, 6], [0.032, 0.052, -1.721]),
         ("iiwa14", [3, 4, 6], [-0.094, -1.073, 0.712]),
         ("nero", [3, 4, 6], [1.0, 0.4, 0.2])]


@pytest.mark.parametrize("name, free, middle", CASES)
def test_the_generating_arm_angle_is_in_the_feasible_intervals(name, free, middle):
    robot, joints, targets = clamped_path(name, free, middle)
    solver = solvers.make("arm_angle", robot)
    for k, target in enumerate(targets):
        branch, psi = solver.branch_of(joints[k + 1]), solver.arm_angle(joints[k + 1])
        intervals = solver.feasible_intervals(target)[branch]
        near = [(lo, hi) for lo, hi in intervals if lo - 1e-6 <= psi <= hi + 1e-6]
        assert near, f"sample {k}: ψ {psi!r} of the generating q not in {intervals}"
        q = dict(solver.branches(target, near[0][0], labels=True))[branch]
        assert verify(robot, target, q).success


@pytest.mark.parametrize("name, free, middle", CASES)
def test_witness_steps_from_the_generating_configuration(name, free, middle):
    robot, joints, targets = clamped_path(name, free, middle)
    solver = solvers.make("arm_angle", robot)
    witness = pair_steps(robot, joints[:-1], joints[1:])
    tracker = solver.tracker(tie_relative=0.0, tie_tolerance=0.0)
    for k in range(0, len(targets), 5):
        tracker.reset(joints[k])
        result = tracker.step(targets[k])
        assert result.status.value == "solved" and verify(robot, targets[k], result.q).success
        bound = result.info["min_step_lower_bound"]
        assert bound <= witness[k] + WITNESS_TOL
        assert result.info["step"] <= witness[k] * 1.001 + WITNESS_TOL, k


@pytest.mark.parametrize("name, free, middle", CASES)
@pytest.mark.parametrize("mode", ["greedy", "global"])
def test_clamped_paths_are_tracked_at_the_generating_step(name, free, middle, mode):
    robot, joints, targets = clamped_path(name, free, middle)
    results = solvers.make("arm_angle", robot).solve_trajectory(targets, joints[0],
                                                                continuity=mode)
    assert all(verify(robot, t, r.q).success for t, r in zip(targets, results))
    path = np.vstack([joints[:1], [r.q for r in results]])
    generating = pair_steps(robot, joints[:-1], joints[1:]).max()
    assert pair_steps(robot, path[:-1], path[1:]).max() <= 2.0 * generating + 1e-9
    assert not any(r.info["discontinuity"] for r in results)


def test_on_the_limits_or_1e9_rad_inside_gives_the_same_steps():
    """The issue: 1e-9 rad inside the limits both modes were at 1.0×, exactly on them 650×."""
    robot, joints, _ = clamped_path(*CASES[0])
    inside = joints.copy()
    inside[:, [0, 5]] -= 1e-9
    inside[:, 2] += 1e-9
    solver = solvers.make("arm_angle", robot)
    largest = []
    for path in (joints, inside):
        tgt = np.stack([robot.fk(q) for q in path[1:]])
        res = solver.solve_trajectory(tgt, path[0])
        answers = np.vstack([path[:1], [r.q for r in res]])
        largest.append(pair_steps(robot, answers[:-1], answers[1:]).max())
    assert largest[0] <= 1.01 * largest[1] + 1e-9


def test_a_point_set_at_a_touch_is_settled_on_the_joints():
    """A zero-width arc whose ends come from different equations is kept as the arm angle of
    least limit violation, within the limits (intervals.settle_point)."""
    from solvers.arm_angle import intervals as IV

    robot, joints, targets = clamped_path(*CASES[1])
    solver = solvers.make("arm_angle", robot)
    k = 263
    branch = solver.branch_of(joints[k + 1])
    table = solver._table(targets[k], branch[1])
    q = np.empty(7)
    psi = solver.arm_angle(joints[k + 1])
    found, worst = IV.settle_point(table, solver._geo, float(branch[0]), float(branch[2]),
                                   psi - 2e-8, psi + 2e-8, q)
    assert worst <= IV.SETTLE_EPS and abs(found - psi) < 1e-7
