"""Continuity of arm-angle trajectories: online (greedy) steps against dense sampling of every
branch, global tracking against the generating joint path and its certified lower bound,
jumps reported."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers.arm_angle import BRANCH_LABELS
from testbed import load_robot, verify
from testbed.errors import SolverError
from testbed.metrics import joint_steps
from testbed.paths import joint_space_path

EPS = 1.0  # the default tie_relative: a step is at most (1 + EPS) × the smallest + δ

# (robot, name, waypoints): paths through the degenerate places of each arm, continuous by
# construction (targets = FK of the joint path, steps ≤ 0.002 rad)
HARSH = [
    ("nero", "shoulder singularity, flipped shoulder within limits",
     [[-0.8, 0.3, -0.5, 1, 0.4, 0.3, 0.2], [-0.8, -0.3, -0.5, 1, 0.4, 0.3, 0.2]]),
    ("nero", "shoulder singularity, flipped shoulder beyond limits",
     [[0.3, 0.3, -0.5, 1, 0.4, 0.3, 0.2], [0.3, -0.3, -0.5, 1, 0.4, 0.3, 0.2]]),
    ("nero", "straight elbow",
     [[0.2, 0.5, 0.3, 0.6, 0.4, 0.3, 0.2], [0.2, 0.5, 0.3, -0.6, 0.4, 0.3, 0.2]]),
    ("nero", "wrist centre over axis 1",
     [[0.3, -0.2, 0.0, 1.083, 0.4, 0.3, 0.2], [0.3, -0.8, 0.0, 1.083, 0.4, 0.3, 0.2]]),
    ("iiwa14", "wrist singularity",
     [[0.3, 0.6, -0.5, 1, 0.4, 0.3, 0.2], [0.3, 0.6, -0.5, 1, 0.4, -0.3, 0.2]]),
    ("iiwa14", "shoulder singularity",
     [[-0.8, 0.3, -0.5, 1, 0.4, 0.3, 0.2], [-0.8, -0.3, -0.5, 1, 0.4, 0.3, 0.2]]),
]


def _path(robot_name, waypoints):
    robot = load_robot(robot_name)
    reference = joint_space_path(np.array(waypoints, dtype=float), 0.002)
    targets = np.stack([robot.fk(q) for q in reference[1:]])
    return robot, reference, targets


def _all_verified(robot, targets, results):
    """Every answer verified by the harness (FK and limits), whatever the solver claims."""
    return all(r.q is not None and verify(robot, t, r.q).success
               for t, r in zip(targets, results))


def _dense_smallest_step(solver, target, previous, count=20001):
    """The smallest L∞ step from ``previous`` over every branch at ``count`` arm angles."""
    psis = np.linspace(-np.pi, np.pi, count)
    best = np.inf
    for branch in BRANCH_LABELS:
        q, within = solver.sweep(target, psis, branch)
        if within.any():
            best = min(best, float(np.abs(q[within] - previous).max(axis=1).min()))
    return best


@pytest.mark.parametrize("robot_name, name, waypoints", HARSH, ids=[h[1] for h in HARSH])
def test_greedy_never_steps_more_than_any_branch_and_arm_angle_allow(robot_name, name,
                                                                   waypoints):
    robot, reference, targets = _path(robot_name, waypoints)
    solver = solvers.make("arm_angle", robot)
    results = solver.solve_trajectory(targets, reference[0], continuity="greedy")
    assert _all_verified(robot, targets, results)
    path = np.vstack([reference[:1], [r.q for r in results]])
    steps = joint_steps(robot, path)
    # the 12 largest steps, and 4 more: each within the tie bound of the densely sampled
    # smallest step, and the bound the tracker used below that smallest step
    largest = np.argsort(steps)[::-1][:12]
    for t in list(largest) + list(np.random.default_rng(0).choice(len(targets), 4, False)):
        dense = _dense_smallest_step(solver, targets[t], path[t])
        delta = results[t].info["tie_delta"]
        assert steps[t] <= (1 + EPS) * dense + delta + 1e-9, f"sample {t}: {steps[t]:.4g}"
        assert results[t].info.get("min_step_lower_bound", 0.0) <= dense + 1e-9
    generating = joint_steps(robot, reference).max()
    assert steps.max() <= 2.0 * generating + 1e-9  # 6× on these paths with the old rule
    assert not any(r.info["discontinuity"] for r in results)


@pytest.mark.parametrize("robot_name, name, waypoints", HARSH, ids=[h[1] for h in HARSH])
def test_global_tracking_stays_within_twice_the_generating_step(robot_name, name, waypoints):
    robot, reference, targets = _path(robot_name, waypoints)
    solver = solvers.make("arm_angle", robot)
    results = solver.solve_trajectory(targets, reference[0], continuity="global")
    assert _all_verified(robot, targets, results)
    path = np.vstack([reference[:1], [r.q for r in results]])
    generating = joint_steps(robot, reference).max()
    largest = joint_steps(robot, path).max()
    assert largest <= 2.0 * generating
    assert all(r.info["continuity"] == "global" for r in results)
    lower = results[0].info["path_lower_bound"]
    assert 0.0 < lower <= generating  # certified: the generating path's own largest step
    assert results[0].info["optimality_gap"] == pytest.approx(largest / lower)


def test_one_millimetre_through_the_shoulder_singularity_is_a_small_step():
    """The issue's example: q2 from +0.001 to −0.001 (a 1 mm tip move) moved 1.41 rad."""
    robot = load_robot("nero")
    solver = solvers.make("arm_angle", robot)
    seed = np.array([-0.8, 0.001, -0.5, 1, 0.4, 0.3, 0.2])
    moved = seed.copy()
    moved[1] = -0.001
    (greedy,) = solver.solve_trajectory([robot.fk(moved)], seed, continuity="greedy")
    (planned,) = solver.solve_trajectory([robot.fk(moved)], seed, continuity="global")
    assert verify(robot, robot.fk(moved), greedy.q) and verify(robot, robot.fk(moved), planned.q)
    assert np.abs(greedy.q - seed).max() <= (1 + EPS) * 0.002 + 1e-6
    assert np.abs(planned.q - seed).max() == pytest.approx(0.002, abs=1e-4)
    assert greedy.info["branch"][0] == -1  # the shoulder label flipped with q2
    (old,) = solver.solve_trajectory([robot.fk(moved)], seed, continuity="none")
    assert np.abs(old.q - seed).max() > 1.0  # Hu's rule as published keeps the label: a jump


def test_an_unavoidable_jump_is_reported_with_the_smallest_possible_step():
    robot = load_robot("nero")
    solver = solvers.make("arm_angle", robot)
    a = np.array([2.5, 0.3, -0.5, 1.0, 0.4, 0.3, 0.2])
    b = np.array([-2.5, 0.3, -0.5, 1.0, 0.4, 0.3, 0.2])  # far in task space too
    results = solver.solve_trajectory([robot.fk(a), robot.fk(b)], a, continuity="greedy")
    jump = results[1]
    assert verify(robot, robot.fk(b), jump.q) and jump.info["discontinuity"]
    assert jump.info["min_step_lower_bound"] > 0.1
    assert jump.info["step"] <= (1 + EPS) * jump.info["min_step_lower_bound"] + \
        jump.info["tie_delta"]
    assert "jump" in jump.message
    assert not results[0].info["discontinuity"]
    planned = solver.solve_trajectory([robot.fk(a), robot.fk(b)], a, continuity="global")
    assert planned[1].info["discontinuity"] and verify(robot, robot.fk(b), planned[1].q)
    assert planned[1].info["path_lower_bound"] > 0.1  # the jump is certified unavoidable


def test_continuity_none_is_solve_from_the_previous_answer():
    robot, reference, targets = _path("nero", HARSH[2][2])
    solver = solvers.make("arm_angle", robot)
    results = solver.solve_trajectory(targets[:50], reference[0], continuity="none")
    current = reference[0]
    for target, result in zip(targets[:50], results):
        expected = solver.solve(target, current)
        np.testing.assert_array_equal(result.q, expected.q)
        current = expected.q


def test_unreachable_samples_are_results_and_tracking_resumes():
    robot, reference, targets = _path("nero", HARSH[2][2])
    far = targets[10].copy()
    far[:3, 3] += 5.0
    targets = np.concatenate([targets[:10], far[None], targets[11:40]])
    solver = solvers.make("arm_angle", robot)
    for mode in ("greedy", "global"):
        results = solver.solve_trajectory(targets, reference[0], continuity=mode)
        assert results[10].status.value == "unreachable" and results[10].q is None
        assert all(verify(robot, targets[i], r.q) for i, r in enumerate(results) if i != 10)
        assert np.abs(results[11].q - results[9].q).max() < 0.01


def test_an_unknown_continuity_mode_is_refused():
    solver = solvers.make("arm_angle", load_robot("nero"))
    with pytest.raises(SolverError, match="continuity"):
        solver.solve_trajectory([solver.robot.fk(solver.robot.neutral)], continuity="smooth")


def test_arm_angle_tools_refuse_bad_arm_angles_branches_and_options():
    from testbed.errors import InvalidInputError

    robot = load_robot("nero")
    solver = solvers.make("arm_angle", robot)
    target = robot.fk(robot.neutral)
    for call in (lambda: solver.branches(target, "a"),
                 lambda: solver.sweep(target, [np.nan], (1, 1, 1)),
                 lambda: solver.sweep(target, [0.1], (1, 2, 1)),
                 lambda: solver.self_motion(target, [0.1], "x")):
        with pytest.raises(InvalidInputError):
            call()
    for options in ({"tie_relative": 1000.0}, {"delta_psi": 0.0}, {"tie_tolerance": -1.0},
                    {"jump_threshold": 0.0}):
        with pytest.raises(SolverError, match="out of bounds"):
            solvers.make("arm_angle", robot, **options)


def test_the_tie_bound_is_relative_on_a_slow_path():
    """A 0.0005 rad joint path: the old absolute 0.01 rad tolerance allowed 0.0107 rad steps
    (21×); the relative bound keeps every step within (1 + ε) × the smallest + δ."""
    robot, reference, _ = _path("nero", HARSH[0][2])
    reference = joint_space_path(reference[[0, -1]], 0.0005)[:400]
    targets = np.stack([robot.fk(q) for q in reference[1:]])
    results = solvers.make("arm_angle", robot).solve_trajectory(targets, reference[0])
    path = np.vstack([reference[:1], [r.q for r in results]])
    assert joint_steps(robot, path).max() <= (1 + EPS) * 0.0005 * 1.01


def test_a_small_cartesian_move_takes_a_small_step():
    """0.05 mm Cartesian moves: steps of 0.01 rad (2.4 mm at the elbow) with the old rule."""
    from testbed.paths import line_path

    robot = load_robot("iiwa14")
    start = np.array([0.3, 0.6, -0.5, 1.0, 0.4, 0.3, 0.2])
    targets = line_path(robot.fk(start), np.array([0.0, 0.01, 0.0]), 200, 0.25)
    results = solvers.make("arm_angle", robot).solve_trajectory(targets, start)
    path = np.vstack([start[None], [r.q for r in results]])
    assert all(verify(robot, t, r.q).success for t, r in zip(targets, results))
    assert joint_steps(robot, path).max() < 1e-3
