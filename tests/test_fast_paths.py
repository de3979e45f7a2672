"""The compiled fast paths of the solver interface and of the locked-joint peers decide as the
slow ones do: the input contract (``solvers.fast_contract``), the finite check of an answer,
and the locked-joint candidate pick (limits, nearest to the seed, claim checked by forward
kinematics)."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers.base import IKResult, Solver, Status, _checked_result
from solvers.fast_contract import contract_ok
from solvers.locked_joint import (
    INEXACT,
    NO_CANDIDATE,
    OUTSIDE_LIMITS,
    _meets_tolerance,
    nearest_inside,
    pick,
    pick_constants,
)
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import InvalidJointsError, InvalidPoseError
from testbed.poses import MAX_JOINT_ABS, MAX_TRANSLATION, check_pose, pose_defect, rot_x


class _Echo(Solver):
    """Returns the seed as a solved answer (the interface's own cost and checks only)."""

    name = "echo"
    description = "returns the seed"

    def _solve(self, target, seed):
        return IKResult(seed, Status.SOLVED, 0, "echo")


# ------------------------------------------------------------------ the input contract
def test_compiled_contract_equals_the_python_check(nero):
    rng = np.random.default_rng(5)
    targets, _ = random_reachable_targets(nero, 300, seed=3)
    seed = nero.neutral.copy()
    disagreements = rejected = 0
    for k, target in enumerate(targets):
        for scale in (3e-10, 4.5e-10, 5e-10, 5.5e-10, 2e-9):
            t = target.copy()
            t[:3, :3] += rng.normal(size=(3, 3)) * scale
            if k % 5 == 0:
                t[3, rng.integers(4)] = np.nextafter(t[3, 0], 1.0)
            if k % 7 == 0:
                t[rng.integers(3), 3] = rng.choice([-1.0, 1.0]) * np.nextafter(
                    MAX_TRANSLATION, rng.choice([0.0, np.inf]))
            if k % 11 == 0:
                t[rng.integers(3), rng.integers(4)] = rng.choice([np.nan, np.inf, -np.inf])
            python_ok = pose_defect(t) is None
            disagreements += python_ok != contract_ok(t, seed)
            rejected += not python_ok
    assert disagreements == 0
    assert 300 < rejected < 1300  # both sides of the boundary were exercised
    for value, ok in ((MAX_JOINT_ABS, True), (np.nextafter(MAX_JOINT_ABS, np.inf), False),
                      (-MAX_JOINT_ABS, True), (np.nan, False), (-np.inf, False)):
        for nq in (6, 7):
            s = np.zeros(nq)
            s[nq - 1] = value
            assert contract_ok(targets[0], s) == ok


def test_solve_raises_the_python_checks_errors_on_compiled_layout_input(nero):
    solver = _Echo(nero)
    good = nero.fk(nero.neutral)
    for i, j, v in ((0, 3, np.nan), (3, 2, 1e-12), (1, 1, 2.0), (2, 3, 1e10)):
        bad = good.copy()
        bad[i, j] = v
        with pytest.raises(InvalidPoseError) as info:
            solver.solve(bad, nero.neutral)
        with pytest.raises(InvalidPoseError) as expected:
            check_pose(bad, "target")
        assert str(info.value) == str(expected.value)
    reflected = good.copy()
    reflected[:3, :3] = reflected[:3, :3] @ np.diag([1.0, 1.0, -1.0])
    with pytest.raises(InvalidPoseError, match="reflection"):
        solver.solve(reflected)
    seed = nero.neutral.copy()
    seed[3] = np.nan
    with pytest.raises(InvalidJointsError, match=r"seed\[3\]"):
        solver.solve(good, seed)
    with pytest.raises(InvalidJointsError, match="expected 7"):
        solver.solve(good, np.zeros(6))
    assert solver.solve(good, np.zeros((1, 7))).success  # any shape of nq entries
    assert solver.solve(good).q is nero.neutral
    assert solver.solve(good, seed=nero.neutral).q is nero.neutral  # no copy on the fast path


def test_the_finite_check_of_an_answer_keeps_its_verdicts():
    big = np.array([1e308, 1e308, 0.0])  # finite, though its sum overflows: kept
    assert _checked_result(IKResult(big, Status.SOLVED), 3).status is Status.SOLVED
    for bad in (np.array([0.0, np.nan, 1.0]), np.array([np.inf, -np.inf, 0.0]),
                np.zeros(2), np.zeros(3, dtype=np.float32) + np.inf):
        result = _checked_result(IKResult(bad, Status.SOLVED), 3)
        assert result.q is None and result.status is Status.ERROR
    kept = _checked_result(IKResult([0.0, 1.0, 2.0], Status.SOLVED), 3)  # a list is accepted
    assert kept.status is Status.SOLVED


# ------------------------------------------------------------------ the locked-joint pick
def _consts(robot, solver, tol_position=1e-5, tol_rotation=1e-4):
    return pick_constants(robot.lower, robot.upper, solver._axes, solver._points, solver._home,
                          solver._wrap, -1, solver._locked, tol_position, tol_rotation)


@pytest.mark.parametrize("robot_name", ["nero", "iiwa14"])
def test_the_picks_forward_kinematics_is_pinocchios(robot_name):
    pytest.importorskip("eaik")
    robot = load_robot(robot_name)
    solver = solvers.make("eaik", robot)
    tight = _consts(robot, solver, 1e-12, 1e-12)
    default = _consts(robot, solver)
    rng = np.random.default_rng(2)
    for q in robot.random_q(rng, 200):
        target = robot.fk(q)
        assert _meets_tolerance(q, target, tight)
        moved = target.copy()
        direction = rng.normal(size=3)
        moved[:3, 3] += 1.5e-5 * direction / np.linalg.norm(direction)
        assert not _meets_tolerance(q, moved, default)
        near = target.copy()
        near[1, 3] += 0.5e-5
        assert _meets_tolerance(q, near, default)
        turned = target.copy()
        turned[:3, :3] = turned[:3, :3] @ rot_x(1.5e-4)
        assert not _meets_tolerance(q, turned, default)
        turned[:3, :3] = target[:3, :3] @ rot_x(0.5e-4)
        assert _meets_tolerance(q, turned, default)


def test_the_pick_ranks_as_nearest_inside_on_the_librarys_solutions(nero):
    pytest.importorskip("eaik")
    solver = solvers.make("eaik", nero)
    consts = _consts(nero, solver)
    targets, _ = random_reachable_targets(nero, 60, seed=9)
    rng = np.random.default_rng(4)
    out = np.empty(7)
    compared = 0
    for target, seed in zip(targets, nero.random_q(rng, len(targets))):
        value = float(seed[2])
        solution = solver.library_for(value).calculate_IK(target)
        qs = np.ascontiguousarray(solution.Q)[~solution.is_LS]
        expected = nearest_inside(qs, nero.lower, nero.upper, seed, solver._wrap, -1)
        code = pick(qs, np.zeros(0, dtype=bool), seed, value, target, consts, out)
        if expected >= 0:
            assert code == expected
            np.testing.assert_array_equal(out[[0, 1, 3, 4, 5, 6]], qs[code][[0, 1, 3, 4, 5, 6]])
            assert out[2] == value
            compared += 1
        elif len(qs):
            assert code in (OUTSIDE_LIMITS, INEXACT)
        else:
            assert code == NO_CANDIDATE
    assert compared > 20


def test_the_pick_passes_over_a_candidate_flagged_exact_that_misses_the_target(nero):
    pytest.importorskip("eaik")
    solver = solvers.make("eaik", nero)
    consts = _consts(nero, solver)
    q_true = nero.neutral + 0.1
    target = nero.fk(q_true)
    off = q_true.copy()
    off[5] += 1e-3  # nearer to the seed, but 1e-3 rad away from the target's configuration
    seed = off.copy()
    out = np.empty(7)
    no_flags = np.zeros(0, dtype=bool)
    value = q_true[2]
    assert pick(np.array([off, q_true]), no_flags, seed, value, target, consts, out) == 1
    np.testing.assert_array_equal(out, q_true)
    assert pick(np.array([off]), no_flags, seed, value, target, consts, out) == INEXACT
    assert pick(np.array([off, q_true]), np.array([False, True]), seed, value, target, consts,
                out) == INEXACT
    assert pick(np.array([q_true]), np.array([True]), seed, value, target, consts,
                out) == NO_CANDIDATE
    assert pick(np.zeros((0, 7)), no_flags, seed, value, target, consts, out) == NO_CANDIDATE
    narrow = consts.copy()
    narrow[5, 1] = q_true[5] - 1e-6  # the exact solution a hair beyond joint 6's upper limit
    assert pick(np.array([off, q_true]), no_flags, seed, value, target, narrow,
                out) == OUTSIDE_LIMITS


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_a_library_solution_that_misses_the_target_is_not_claimed(name, nero, monkeypatch):
    """A library answer flagged exact whose forward kinematics misses the target (simulated)
    is not claimed: the solve ends unreachable and says so."""
    pytest.importorskip("eaik" if name == "eaik" else "ik_geo")
    solver = solvers.make(name, nero)
    targets, qs = random_reachable_targets(nero, 5, seed=1)
    original = type(solver)._candidates

    def perturbed(self, library, target):
        rows, flags = original(self, library, target)
        return rows + 1e-3, flags

    for target, q_true in zip(targets, qs):
        assert solver.solve(target, q_true).success
    monkeypatch.setattr(type(solver), "_candidates", perturbed)
    for target, q_true in zip(targets, qs):
        result = solver.solve(target, q_true)
        assert result.status is Status.UNREACHABLE and result.q is None
        assert result.info["inexact_solutions"] == 1 and "miss the pose tolerance" in \
            result.message


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_locked_joint_claims_verify(name, nero):
    pytest.importorskip("eaik" if name == "eaik" else "ik_geo")
    targets, _ = random_reachable_targets(nero, 200, seed=12)
    rng = np.random.default_rng(6)
    for lock in ("seed", "scan"):
        solver = solvers.make(name, nero, lock=lock, step=0.3)
        claims = 0
        for target, seed in zip(targets, nero.random_q(rng, len(targets))):
            result = solver.solve(target, seed)
            if result.success:
                claims += 1
                assert verify(nero, target, result.q).success
        assert claims > 100
