"""Near-S-R-S arms (issue 12): the axis tolerance applied, the closed form on the idealised
geometry, every answer refined and verified on the true model; exact arms untouched."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import solvers
from solvers import Status
from solvers.arm_angle import kernels as K
from solvers.arm_angle.geometry import (
    DEFAULT_AXIS_TOLERANCE,
    EXACT_TOLERANCE,
    srs_geometry,
    srs_summary,
)
from solvers.arm_angle.solver import ArmAngleSolver
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import SolverError

from .near_srs_arms import displaced_shoulder_robot

VENDOR_NERO = Path(__file__).with_name("data") / "nero_description.urdf"


@pytest.fixture(scope="module")
def vendor_nero():
    return load_robot(VENDOR_NERO)


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    folder = tmp_path_factory.mktemp("near_srs")
    return {(name, offset): displaced_shoulder_robot(name, offset, folder)
            for name in ("iiwa14", "nero") for offset in (1e-4, 4.36e-4, 1e-3)}


def _verified_claims(solver, targets, seeds=None):
    """(claimed successes, verified answers, false successes) of solve over ``targets``."""
    claimed = verified = false = 0
    for i, target in enumerate(targets):
        result = solver.solve(target, None if seeds is None else seeds[i])
        good = result.q is not None and verify(solver.robot, target, result.q).success
        claim = result.status in (Status.SOLVED, Status.SINGULAR)
        claimed += claim
        verified += good
        false += claim and not good
    return claimed, verified, false


def test_vendor_nero_urdf_loads_with_the_defaults_and_every_answer_verifies(vendor_nero):
    solver = solvers.make("arm_angle", vendor_nero)
    assert solver.near_srs and not solver.geometry.exact
    assert EXACT_TOLERANCE < solver.geometry.deviation.largest <= DEFAULT_AXIS_TOLERANCE
    targets, _ = random_reachable_targets(vendor_nero, 300, seed=0)
    claimed, verified, false = _verified_claims(solver, targets)
    assert (claimed, verified, false) == (300, 300, 0)
    result = solver.solve(targets[0])
    assert result.iterations == result.info["refine_steps"] >= 1
    assert result.info["true_position_error"] <= 5e-6
    assert "idealised" in result.info["geometry"] and "feasible" in result.info["geometry"]
    q, status = solver.solve_batch(targets, np.tile(vendor_nero.neutral, (300, 1)))
    assert np.all(status == K.ST_SOLVED)
    assert all(verify(vendor_nero, t, qi).success for t, qi in zip(targets, q))


def test_axis_tolerance_is_applied(arms):
    robot = arms[("iiwa14", 1e-4)]
    with pytest.raises(SolverError, match=r"shoulder axes .* do not meet .* within 1e-06 m"):
        solvers.make("arm_angle", robot)
    with pytest.raises(SolverError, match="within 1e-05 m"):
        solvers.make("arm_angle", robot, axis_tolerance=1e-5)
    solver = solvers.make("arm_angle", robot, axis_tolerance=1e-4)
    assert solver.near_srs and solver.geometry.tolerance == 1e-4
    # the class-level check takes the options too, and refuses nonsense tolerances
    ArmAngleSolver.check_robot(robot, ArmAngleSolver.parse_options(axis_tolerance=1e-4))
    with pytest.raises(SolverError):
        ArmAngleSolver.check_robot(robot)
    for bad in (0.0, -1e-3, float("nan")):
        with pytest.raises(SolverError, match="axis_tolerance"):
            solvers.make("arm_angle", robot, axis_tolerance=bad)


@pytest.mark.parametrize("name", ["iiwa14", "nero"])
@pytest.mark.parametrize("offset", [1e-4, 4.36e-4, 1e-3])
def test_displaced_shoulder_every_answer_verifies_on_the_true_model(arms, name, offset):
    """The issue's case: an iiwa14 whose shoulder axes miss by 0.436 mm, axis_tolerance 1e-3:
    every reachable target solved and verified on the true model, none falsely claimed."""
    robot = arms[(name, offset)]
    solver = solvers.make("arm_angle", robot, axis_tolerance=max(offset, 1e-3))
    targets, qs = random_reachable_targets(robot, 400, seed=1)
    claimed, verified, false = _verified_claims(solver, targets)
    assert false == 0
    assert verified == claimed == 400
    claimed, verified, false = _verified_claims(solver, targets, qs)  # seeds: the true q
    assert false == 0 and verified == 400
    q, status = solver.solve_batch(targets, np.tile(robot.neutral, (400, 1)))
    good = np.array([verify(robot, t, qi).success for t, qi in zip(targets, q)])
    assert np.all(good) and np.all(np.isin(status, (K.ST_SOLVED, K.ST_SINGULAR)))


def test_the_idealised_answer_alone_would_be_false(arms):
    """Bypassing the refinement (the closed form of the idealised geometry as it is) gives
    answers that miss the target on the true model: the refinement is what makes them exact."""
    robot = arms[("iiwa14", 1e-3)]
    solver = solvers.make("arm_angle", robot, axis_tolerance=1e-3)
    geo = solver._geo.copy()
    geo[K.G_REFINE] = 0.0
    targets, _ = random_reachable_targets(robot, 100, seed=2)
    state = np.full(K.STATE_SIZE, np.nan)
    misses = 0
    for target in targets:
        q = np.empty(7)
        K.solve_one(geo, target, robot.neutral, q, state)
        misses += not verify(robot, target, q).success
    assert misses > 90


def test_a_target_the_true_arm_cannot_reach_is_not_claimed(arms):
    """0.5 mm beyond the true reach (the idealised arm, whose reach slack covers it, still
    gives a start): the refinement cannot meet the tolerance, so nothing is claimed."""
    robot = arms[("iiwa14", 1e-3)]
    solver = solvers.make("arm_angle", robot, axis_tolerance=1e-3)
    q = np.array([0.3, 0.7, 0.0, 0.0, 0.2, 0.4, 0.1])  # straight elbow: the arm's full reach
    placements = robot.joint_placements(q)
    meet, wrist = placements[1][:3, 3], placements[5][:3, 3]  # axes 2, 3 meet; wrist centre
    reach = np.linalg.norm(wrist - meet)
    wrist = wrist + 5e-4 * (wrist - meet) / reach
    target = robot.fk(q)
    target[:3, 3] += wrist - placements[5][:3, 3]
    # out of reach for every shoulder configuration: only q1 moves the meeting point
    nearest = min(np.linalg.norm(robot.joint_placements(np.r_[a, q[1:]])[1][:3, 3] - wrist)
                  for a in np.linspace(-np.pi, np.pi, 721))
    assert nearest > reach + 4e-4
    result = solver.solve(target)
    assert result.status is Status.NOT_CONVERGED
    assert not verify(robot, target, result.q).success
    assert robot.within_limits(result.q, 1e-12)
    _, status = solver.solve_batch(target[None], robot.neutral[None])
    assert status[0] == K.ST_NOT_CONVERGED


def test_closed_form_tools_are_refined_on_the_true_model(arms):
    robot = arms[("nero", 1e-3)]
    solver = solvers.make("arm_angle", robot, axis_tolerance=1e-3)
    targets, qs = random_reachable_targets(robot, 5, seed=3)
    psis = np.linspace(-np.pi, np.pi, 181)
    for target, q in zip(targets, qs):
        label = solver.branch_of(q)
        for row in solver.branches(target, solver.arm_angle(q)):
            if np.all(np.isfinite(row)):
                assert verify(robot, target, row, "default").position_error <= 5e-6
        rows, within = solver.sweep(target, psis, label)
        assert within.any()
        for row in rows[within]:
            assert verify(robot, target, row).success
        path = solver.self_motion(target, psis, label)
        kept = path[~np.isnan(path[:, 0])]
        assert len(kept) > 0
        for row in kept[::10]:
            assert verify(robot, target, row).success


@pytest.mark.parametrize("name", ["nero", "iiwa14", "hu2020"])
def test_exact_arms_are_not_refined(name):
    robot = load_robot(name)
    solver = solvers.make("arm_angle", robot)
    assert solver.geometry.exact and not solver.near_srs
    assert "solve" not in vars(solver)  # the class's solve, not the near-S-R-S wrapper
    assert solver._geo[K.G_REFINE] == 0.0
    np.testing.assert_array_equal(solver.geometry.axes, solver.geometry.true_axes)
    result = solver.solve(robot.fk(robot.neutral))
    assert result.iterations == 0 and "refine_steps" not in result.info


def test_srs_summary_says_exact_near_or_not(vendor_nero):
    assert "S-R-S exactly" in srs_summary(load_robot("iiwa14"))
    assert "near-S-R-S, accepted within axis_tolerance = 1e-06" in srs_summary(vendor_nero)
    text = srs_summary(load_robot("xarm7"))
    assert "not S-R-S" in text and "smallest axis_tolerance" in text
    assert "needs 7 joints" in srs_summary(load_robot("ur5"))


def test_every_failing_srs_test_is_listed():
    """xArm7: its rounded rpy (axes perpendicular to 3.7e-6) and its 51 mm wrist offset are
    both named, not only the first failing test."""
    with pytest.raises(SolverError) as info:
        srs_geometry(load_robot("xarm7"), 1e-9)
    message = str(info.value)
    assert "not perpendicular" in message and "joint7 misses by 0.0507 m" in message
    assert "(5)" in message and "\n" not in message
    with pytest.raises(SolverError) as info:  # at the default tolerance only the offset
        solvers.make("arm_angle", load_robot("xarm7"), axis_tolerance=1e-5)
    assert "wrist axes" in str(info.value) and "perpendicular" not in str(info.value)


def test_cli_list_robot_reports_the_srs_verdict(capsys, vendor_nero):
    from testbed.cli import main

    assert main(["list", "--robot", str(VENDOR_NERO)]) == 0
    out = capsys.readouterr().out
    assert "near-S-R-S" in out and "1e-06" in out
    assert main(["list", "--robot", "panda"]) == 0
    assert "not S-R-S" in capsys.readouterr().out


@pytest.mark.parametrize("mode", ["greedy", "global", "none"])
def test_trajectories_are_refined_on_the_true_model(arms, mode):
    """The tracking kernels run on the idealised geometry; every configuration they return is
    refined on the true model (0.5 mm offsets left unrefined failed 1e-5 m)."""
    robot = arms[("iiwa14", 1e-3)]
    solver = solvers.make("arm_angle", robot, axis_tolerance=1e-3)
    _, qs = random_reachable_targets(robot, 2, seed=9)
    for q0 in qs:
        direction = np.random.default_rng(0).normal(size=7)
        path = [np.clip(q0 + 0.3 * s * direction / np.linalg.norm(direction), robot.lower,
                        robot.upper) for s in np.linspace(0, 1, 60)]
        targets = [robot.fk(q) for q in path]
        results = solver.solve_trajectory(targets, q0, continuity=mode)
        for target, result in zip(targets, results):
            assert result.status in (Status.SOLVED, Status.SINGULAR)
            assert verify(robot, target, result.q).success
            assert "refine_steps" in result.info
        answers = np.array([r.q for r in results])
        assert np.abs(np.diff(answers, axis=0)).max() < 0.1
