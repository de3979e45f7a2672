"""Online tracking with a lookahead (solvers.arm_angle.lookahead): lookahead 0 is the online
tracker bit for bit, answers depend only on targets up to L samples ahead, the 8 s NERO
stream's dead end (greedy jumps > 1 rad at samples ~7 740) is avoided with 64 samples of
foresight, every answer verified; bad values and unreachable targets are told apart."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers.base import Status
from testbed import load_robot, verify
from testbed.errors import InvalidInputError, InvalidPoseError
from testbed.metrics import verified_steps
from tests.test_tracker import sine_stream


@pytest.fixture(scope="module")
def nero():
    return load_robot("nero")


@pytest.fixture(scope="module")
def stream(nero):
    """The 8 s 1 kHz NERO stream of ``ik-testbed bench --stream`` (its targets and start)."""
    joints = sine_stream(nero, 8000)
    return joints[0], np.stack([nero.fk(q) for q in joints[1:]])


def _answers(tracker, targets):
    out = [r for r in (tracker.push(t) for t in targets) if r is not None]
    return out + tracker.flush()


def test_lookahead_zero_is_the_online_tracker(nero, stream):
    start, targets = stream[0], stream[1][:1200]
    solver = solvers.make("arm_angle", nero)
    greedy = solver.solve_trajectory(targets, start)
    pushed = _answers(solver.lookahead_tracker(start, lookahead=0), targets)
    assert len(pushed) == len(greedy)
    assert all(np.array_equal(a.q, b.q) and a.status == b.status for a, b in zip(greedy, pushed))
    assert not any(r.info["repaired"] for r in pushed)


def test_solve_trajectory_option_equals_the_tracker(nero, stream):
    targets = stream[1][7600:7900]
    seeded = solvers.make("arm_angle", nero).solve(stream[1][7599], None).q
    solver = solvers.make("arm_angle", nero, lookahead=32)
    planned = solver.solve_trajectory(targets, seeded)
    pushed = _answers(solver.lookahead_tracker(seeded), targets)
    assert all(np.array_equal(a.q, b.q) for a, b in zip(planned, pushed))
    assert {r.info["lookahead"] for r in planned} == {32}


def test_answers_depend_only_on_targets_within_the_lookahead(nero, stream):
    start, targets = stream[0], stream[1]
    solver = solvers.make("arm_angle", nero)
    lookahead = 64
    full = _answers(solver.lookahead_tracker(start, lookahead=lookahead), targets)
    k = 7760  # inside the region where the pending window is repaired
    tracker = solver.lookahead_tracker(start, lookahead=lookahead)
    early = [r for r in (tracker.push(t) for t in targets[:k + lookahead + 1]) if r is not None]
    assert len(early) == k + 1
    assert all(np.array_equal(a.q, b.q) for a, b in zip(early, full[:k + 1]))


def test_lookahead_avoids_the_streams_dead_end(nero, stream):
    start, targets = stream
    solver = solvers.make("arm_angle", nero)
    greedy = solver.solve_trajectory(targets, start)
    ahead = _answers(solver.lookahead_tracker(start, lookahead=64), targets)

    def largest(results):
        q = np.array([r.q for r in results])
        ok = np.array([bool(verify(nero, t, r.q)) for t, r in zip(targets, results)])
        assert ok.all()
        return float(np.nanmax(verified_steps(nero, start, q, ok)))

    assert largest(greedy) > 1.0  # the online tracker's dead end (docs/continuity.md)
    assert largest(ahead) <= 0.05
    assert any(r.info["repaired"] for r in ahead)
    assert not any(r.info["discontinuity"] for r in ahead)


@pytest.mark.parametrize("bad", [-1, 1.5, True, "8", 10**9])
def test_bad_lookahead_is_refused(nero, bad):
    solver = solvers.make("arm_angle", nero)
    with pytest.raises(InvalidInputError, match="lookahead"):
        solver.lookahead_tracker(None, lookahead=bad)


def test_bad_lookahead_option_is_refused(nero):
    with pytest.raises(Exception, match="lookahead"):
        solvers.make("arm_angle", nero, lookahead=-3)


def test_unreachable_target_is_a_result(nero, stream):
    start, targets = stream[0], stream[1][:40].copy()
    targets[20, :3, 3] = [5.0, 0.0, 0.0]  # far out of reach
    results = _answers(solvers.make("arm_angle", nero).lookahead_tracker(start, lookahead=8),
                       targets)
    assert results[20].status is Status.UNREACHABLE and results[20].q is None
    assert all(r.success for i, r in enumerate(results) if i != 20)


def test_a_target_that_breaks_the_contract_is_refused_and_changes_nothing(nero, stream):
    start, targets = stream[0], stream[1][:10]
    tracker = solvers.make("arm_angle", nero).lookahead_tracker(start, lookahead=4)
    for t in targets[:5]:
        tracker.push(t)
    sheared = targets[5].copy()
    sheared[0, 1] += 0.01  # not a rotation
    with pytest.raises(InvalidPoseError):
        tracker.push(sheared)
    assert tracker.pending == 4
    rest = [r for r in (tracker.push(t) for t in targets[5:]) if r is not None]
    reference = _answers(solvers.make("arm_angle", nero).lookahead_tracker(start, lookahead=4),
                         targets)
    assert all(np.array_equal(a.q, b.q) for a, b in zip(rest, reference[1:6]))
