"""Conformance suite, parametrised over every solver available here."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers import Status
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import SolverError
from testbed.poses import make_pose

ROBOTS = ["nero", "iiwa14"]
# Verified answers expected out of 30 near-seeded targets. arm_angle_fixed never changes the
# seed's arm angle, so it is incomplete by design (its claims must still be true).
MIN_VERIFIED = {"arm_angle_fixed": 15}


@pytest.fixture(scope="module", params=solvers.available())
def solver_name(request):
    return request.param


def _make(name, robot_name):
    """The test checks what a solver finds, not how fast this shared, often loaded machine is:
    DLS gets restarts and no clock (its iteration caps end every solve), TRAC-IK, whose only
    stopping rule is its clock, a timeout far beyond a solve (it returns at its first answer;
    its 5 ms default found 26 of 30 at a load average above 4)."""
    options = {"pinocchio_dls": {"restarts": 20},
               "trac_ik": {"timeout": 2.0}}.get(name, {})
    return solvers.make(name, load_robot(robot_name), **options)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_random_reachable_targets_are_solved_and_verified(solver_name, robot_name):
    solver = _make(solver_name, robot_name)
    robot = solver.robot
    targets, qs = random_reachable_targets(robot, 30, seed=11)
    verified = 0
    for target, q_true in zip(targets, qs):
        seed = np.clip(q_true + 0.1, robot.lower, robot.upper)
        result = solver.solve(target, seed)
        verdict = verify(robot, target, result.q, solver.tolerance)
        verified += verdict.success
        if not result.success:
            continue
        assert robot.within_limits(result.q, 1e-9), "a claimed solution must respect limits"
        assert verdict.success, f"claimed success not verified: {verdict.reason}"
    assert verified >= MIN_VERIFIED.get(solver_name, 27)  # seeds are near a solution


def test_deterministic_for_a_given_seed(solver_name):
    """Equal (target, seed) give equal answers. No time budget is given and no clock option
    set, so iterative solvers stop on their iteration caps only (a clock is not
    deterministic, and would make this fail on a loaded machine)."""
    solver = solvers.make(solver_name, load_robot("nero"))
    assert not solver.clock_limited(None)
    targets, _ = random_reachable_targets(solver.robot, 3, seed=5)
    for target in targets:
        a = solver.solve(target, solver.robot.neutral)
        b = solver.solve(target, solver.robot.neutral)
        if not solver.is_deterministic():  # TRAC-IK, rtb: only the truth of claims is required
            for r in (a, b):
                assert not r.success or verify(solver.robot, target, r.q,
                                               solver.tolerance).success
            continue
        assert a.status == b.status
        np.testing.assert_array_equal(a.q, b.q)


def test_unreachable_target_is_a_normal_result(solver_name):
    solver = _make(solver_name, "nero")
    result = solver.solve(make_pose(translation=[2.0, 0.0, 0.5]))
    assert result.status in (Status.UNREACHABLE, Status.NOT_CONVERGED)
    assert not result.success


def test_trajectory_warm_start(solver_name):
    solver = _make(solver_name, "nero")
    robot = solver.robot
    q0 = robot.neutral
    path = [robot.fk(q0 + 0.01 * k) for k in range(5)]
    results = solver.solve_trajectory(path, q0)
    assert len(results) == 5
    assert all(verify(robot, t, r.q).success for t, r in zip(path, results))


def test_bad_input_is_a_clear_error(solver_name):
    solver = _make(solver_name, "nero")
    with pytest.raises(ValueError, match="target"):
        solver.solve(np.eye(3))
    with pytest.raises(ValueError, match="seed"):
        solver.solve(np.eye(4), np.zeros(3))


def test_unknown_names_and_options_list_valid_ones(nero):
    with pytest.raises(SolverError, match="pinocchio_dls"):
        solvers.make("nope", nero)
    with pytest.raises(SolverError, match="max_iterations"):
        solvers.make("pinocchio_dls", nero, bogus=1)
    with pytest.raises(SolverError, match="expects int"):
        solvers.make("pinocchio_dls", nero, max_iterations="many")
    with pytest.raises(SolverError, match="not one of"):
        solvers.make("mink", nero, qp_solver="cplex")


def test_missing_dependency_is_listed_not_raised(nero):
    from solvers.base import missing_package
    from testbed.errors import SolverUnavailableError

    class NeedsPackage(solvers.Solver):
        name = "needs_package"
        description = "depends on a package that is not installed"

        @classmethod
        def skip(cls):
            return missing_package("not-a-package", "No module named 'not_a_package'")

        def _solve(self, target, seed):  # pragma: no cover - never built
            raise AssertionError

    solvers.register("needs_package", NeedsPackage)
    solvers.register("broken_import", "no_such_module:Thing")
    try:
        assert "needs_package" not in solvers.available()
        assert "not-a-package" in solvers.unavailable()["needs_package"]
        assert "import failed" in solvers.unavailable()["broken_import"]
        with pytest.raises(SolverUnavailableError, match="unavailable"):
            solvers.make("needs_package", nero)
    finally:
        solvers.unregister("needs_package")
        solvers.unregister("broken_import")
