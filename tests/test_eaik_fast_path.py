"""EAIK's hot path (``lock = "seed"``, no time budget) answers bit for bit as the interface's
own :meth:`solvers.base.Solver.solve`, and anything else goes through the interface."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers.base import Solver, Status

pytestmark = pytest.mark.skipif("eaik" not in solvers.available(),
                                reason="EAIK (extra: peers) is not installed")


def _same(a, b) -> None:
    assert (a.q is None) == (b.q is None)
    if a.q is not None:
        assert a.q.tobytes() == b.q.tobytes()
    assert (a.status, a.iterations, a.message, dict(a.info)) == \
        (b.status, b.iterations, b.message, dict(b.info))


@pytest.mark.parametrize("robot_name", ["nero", "iiwa14"])
def test_the_hot_path_answers_as_the_interface(robot_name):
    from testbed import load_robot, random_reachable_targets

    robot = load_robot(robot_name)
    fast, reference = solvers.make("eaik", robot), solvers.make("eaik", robot)
    targets, _ = random_reachable_targets(robot, 150, seed=11)
    rng = np.random.default_rng(4)
    seeds = robot.random_q(rng, 150)
    seeds[::10, 2] += 7.0  # the locked joint's seed value outside its limits
    far = targets[:10].copy()
    far[:, :3, 3] += 5.0  # unreachable
    cases = [(t, s) for t, s in zip(targets, seeds)] + \
        [(t, robot.neutral) for t in targets[:20]] + [(t, None) for t in far]
    statuses = set()
    for target, seed in cases:
        got = fast.solve(target, seed)
        _same(got, Solver.solve(reference, target, seed))
        statuses.add(got.status)
    assert Status.SOLVED in statuses and Status.UNREACHABLE in statuses


def test_other_calls_go_through_the_interface(nero, monkeypatch):
    from testbed import random_reachable_targets

    solver = solvers.make("eaik", nero)
    target = random_reachable_targets(nero, 1, seed=2)[0][0]
    with monkeypatch.context() as patched:  # the hot path does not enter the interface
        patched.setattr(Solver, "_run", lambda *a, **k: pytest.fail("took the slow path"))
        assert solver.solve(target, nero.neutral).status is Status.SOLVED
    # a time budget: the interface's deadline bookkeeping is in the answer
    assert "elapsed_s" in solver.solve(target, nero.neutral, time_budget=0.05).info
    # another memory layout and a list: checked and solved as the interface does
    _same(solver.solve(np.asfortranarray(target), list(nero.neutral)),
          Solver.solve(solver, target, nero.neutral))
    # a solve that raises is contained and reported by the interface
    def broken(library, target):
        raise RuntimeError("library failure")

    monkeypatch.setattr(solver, "_candidates", broken)
    result = solver.solve(target, nero.neutral)
    assert result.status is Status.ERROR and "library failure" in result.message
    assert result.info["exception"] == "RuntimeError"
    # a scan is the interface's too
    scan = solvers.make("eaik", nero, lock="scan")
    _same(scan.solve(target, nero.neutral), Solver.solve(scan, target, nero.neutral))
