"""Streaming trackers: the arm-angle tracker gives solve_trajectory's default answers, its
step_into allocates nothing, every tracker flags by one rule; exact singular answers are
claimed; the generic tracker of any solver warm-starts from its previous answer."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import solvers
from solvers.base import BATCH_CODES, Status
from testbed import load_robot, verify
from testbed.errors import InvalidInputError, InvalidPoseError
from testbed.metrics import pair_steps
from testbed.paths import joint_space_path


def sine_stream(robot, count, seed=5, rate=1000.0, amplitude=0.6):
    """q(t) = mid + amplitude·half-range·sin(2π f t + φ), f ~ U(0.05, 0.3) Hz per joint."""
    rng = np.random.default_rng(seed)
    frequency, phase = rng.uniform(0.05, 0.3, 7), rng.uniform(0.0, 2 * np.pi, 7)
    mid, half = 0.5 * (robot.lower + robot.upper), 0.5 * (robot.upper - robot.lower)
    t = np.arange(count + 1)[:, None] / rate
    return mid + amplitude * half * np.sin(2 * np.pi * frequency * t + phase)


@pytest.fixture(scope="module")
def nero():
    return load_robot("nero")


@pytest.fixture(scope="module")
def crossing(nero):
    """The first 1900 samples of the issue's 1 kHz NERO stream: a shoulder singular crossing
    with a nearly straight elbow at sample 1790 (the online mode used to pass beside it and
    jump 2.6 rad at 1855)."""
    joints = sine_stream(nero, 1900)
    return joints, np.stack([nero.fk(q) for q in joints[1:]])


def test_the_tracker_gives_solve_trajectorys_default_answers(nero, crossing):
    joints, targets = crossing
    solver = solvers.make("arm_angle", nero)
    results = solver.solve_trajectory(targets, joints[0])
    tracker = solver.tracker(joints[0])
    second = solver.tracker(joints[0])
    q_out = np.empty(7)
    for target, expected in zip(targets, results):
        result = tracker.step(target)
        np.testing.assert_array_equal(result.q, expected.q)
        assert result.status is expected.status and result.info == expected.info
        assert second.step_into(target, q_out) == BATCH_CODES[expected.status]
        np.testing.assert_array_equal(q_out, expected.q)
    np.testing.assert_array_equal(tracker.q, results[-1].q)


def test_the_tracker_crosses_the_singularity_smoothly_and_verifies(nero, crossing):
    joints, targets = crossing
    results = solvers.make("arm_angle", nero).solve_trajectory(targets, joints[0])
    assert all(r.status is Status.SOLVED and verify(nero, t, r.q).success
               for t, r in zip(targets, results))
    path = np.vstack([joints[:1], [r.q for r in results]])
    generating = pair_steps(nero, joints[:-1], joints[1:]).max()
    steps = pair_steps(nero, path[:-1], path[1:])
    assert steps.max() <= 10 * generating  # 2.6 rad before the singular-crossing rule
    assert not any(r.info["discontinuity"] for r in results)


def test_step_into_allocates_nothing(nero, crossing):
    joints, targets = crossing
    tracker = solvers.make("arm_angle", nero).tracker(joints[0])
    q_out = np.empty(7)
    rows = list(targets)  # the row views exist before the measurement
    for i in range(20):  # warm: compiled, q_out checked once
        tracker.step_into(rows[i], q_out)
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for i in range(20, len(rows)):
            tracker.step_into(rows[i], q_out)
        after, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # nothing kept, and nothing that grows with the number of calls (the peak is the loop's
    # own bookkeeping: an int or two)
    assert after - before <= 64 and peak - before < 512, (before, after, peak)


def test_the_tracker_refuses_bad_input_with_the_contracts_errors(nero):
    tracker = solvers.make("arm_angle", nero).tracker()
    bad = nero.fk(nero.neutral)
    bad[3, 3] = 2.0
    with pytest.raises(InvalidPoseError):
        tracker.step_into(bad, np.empty(7))
    with pytest.raises(InvalidPoseError):
        tracker.step(np.eye(3))
    with pytest.raises(InvalidInputError, match="q_out"):
        tracker.step_into(nero.fk(nero.neutral), np.empty(6))
    with pytest.raises(InvalidInputError, match="jump_threshold"):
        solvers.make("arm_angle", nero).tracker(jump_threshold=-1.0)


def test_unreachable_targets_are_results_and_tracking_resumes(nero, crossing):
    joints, targets = crossing
    tracker = solvers.make("arm_angle", nero).tracker(joints[0])
    far = targets[10].copy()
    far[:3, 3] += 5.0
    for target in targets[:10]:
        tracker.step(target)
    missed = tracker.step(far)
    assert missed.status is Status.UNREACHABLE and missed.q is None
    assert tracker.step_into(targets[10], np.empty(7)) == 0
    np.testing.assert_allclose(tracker.q, joints[11], atol=0.05)


def test_one_reporting_rule_a_step_above_the_threshold_is_flagged(nero):
    """Every step above jump_threshold is flagged, in both modes, and nothing else is (the
    issue: a 0.1067 rad step whose smallest possible step was 0.0967 went unflagged)."""
    solver = solvers.make("arm_angle", nero)
    a = np.array([2.5, 0.3, -0.5, 1.0, 0.4, 0.3, 0.2])
    b = np.array([-2.5, 0.3, -0.5, 1.0, 0.4, 0.3, 0.2])
    path = np.vstack([joint_space_path(np.array([a, a + 0.05]), 0.01),  # a jump between
                      joint_space_path(np.array([b, b + 0.05]), 0.01)])
    targets = np.stack([nero.fk(q) for q in path[1:]])
    for mode in ("greedy", "global"):
        results = solver.solve_trajectory(targets, path[0], continuity=mode)
        answers = np.vstack([path[:1], [r.q for r in results]])
        steps = pair_steps(nero, answers[:-1], answers[1:])
        flagged = np.array([r.info["discontinuity"] for r in results])
        np.testing.assert_array_equal(flagged, steps > 0.1)
        np.testing.assert_allclose([r.info["step"] for r in results], steps, atol=1e-12)
        assert flagged.any() and "jump" in results[int(np.argmax(flagged))].message


def test_an_exact_double_singularity_is_claimed_as_solved(nero):
    """The issue's NERO configuration (shoulder and wrist singular): its own FK was answered
    correctly with status 'singular' and success False."""
    q = np.array([1.19, 0.0, 1.47, 0.0, 0.63, 0.42, 0.44])
    solver = solvers.make("arm_angle", nero)
    result = solver.solve(nero.fk(q), q)
    assert result.status is Status.SOLVED and result.success and result.info["singular"]
    assert verify(nero, nero.fk(q), result.q).success
    _, codes = solver.solve_batch(nero.fk(q)[None], q[None])
    assert codes.tolist() == [BATCH_CODES[Status.SOLVED]]
    (tracked,) = solver.solve_trajectory([nero.fk(q)], q)
    assert tracked.status is Status.SOLVED and verify(nero, nero.fk(q), tracked.q).success


def test_every_solver_has_a_warm_started_tracker(nero):
    """The base class's tracker: each target solved from the previous answer, exactly what
    solve_trajectory does, with the step reported and flagged by the same rule."""
    dls = solvers.make("pinocchio_dls", nero)
    joints = joint_space_path(np.array([nero.neutral, nero.neutral + 0.2]), 0.02)
    targets = np.stack([nero.fk(q) for q in joints[1:]])
    expected = dls.solve_trajectory(targets, joints[0])
    tracker = dls.tracker(joints[0], jump_threshold=0.05)
    previous = joints[0]
    for target, reference in zip(targets, expected):
        result = tracker.step(target)
        np.testing.assert_allclose(result.q, reference.q, atol=1e-12)
        step = float(pair_steps(nero, previous[None], result.q[None])[0])
        assert result.info["step"] == pytest.approx(step)
        assert result.info["discontinuity"] == (step > 0.05)
        previous = result.q
    q_out = np.empty(7)
    assert tracker.step_into(targets[-1], q_out) == 0 and np.isfinite(q_out).all()
