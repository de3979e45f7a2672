"""The interface time budget (``solve(..., time_budget=...)``), over every available solver.

No assertion here reads the test's own wall clock. The stopping rule is tested with a fake
clock (``solvers.base._clock`` replaced by a counter that advances a fixed step per read), so
"stops at the first check after the deadline" is exact whatever the load on the machine; the
real 1 ms budget is checked on what the solve recorded (it stopped on the deadline, not before
it) and on the work it did (iterations, searches, calls) against the same solve without a
budget; TRAC-IK, whose deadline is its own C++ clock, on the timeout it was given.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import solvers
import solvers.base as base
from solvers import IKResult, Solver, Status
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import InvalidInputError
from testbed.poses import make_pose

BUDGET = 1e-3
# options under which an unbudgeted solve of a far target runs long (many units of work)
LONG = {"pinocchio_dls": {"restarts": 50}, "eaik": {"lock": "scan", "step": 0.002},
        "ik_geo": {"lock": "scan", "step": 0.002}}
FAR = make_pose(translation=[2.0, 0.0, 0.5])  # 2 m from NERO's base: out of reach
# how each solver counts the units of work between two deadline checks
WORK = {"rtb_lm": "searches", "rtb_nr": "searches", "rtb_gn": "searches",
        "pybullet": "calls", "eaik": "lock_attempts", "ik_geo": "lock_attempts"}


@pytest.fixture(scope="module", params=solvers.available())
def solver(request):
    return solvers.make(request.param, load_robot("nero"), **LONG.get(request.param, {}))


class FakeClock:
    """A clock advancing ``step`` seconds at every read; counts its reads."""

    def __init__(self, step: float) -> None:
        self.step, self.now, self.reads = step, 1000.0, 0

    def __call__(self) -> float:
        self.reads += 1
        self.now += self.step
        return self.now


def _work(name: str, result: IKResult) -> int:
    key = WORK.get(name)
    return int(result.info[key]) if key and key in result.info else result.iterations


# ---------------------------------------------------------------- bad values
@pytest.mark.parametrize("value", [0, 0.0, -1e-3, math.nan, math.inf, -math.inf, 3600.5,
                                   "0.05", True, [0.05]])
def test_bad_time_budget_is_refused_naming_it(solver, nero, value):
    target = nero.fk(nero.neutral)
    calls = [lambda: solver.solve(target, nero.neutral, time_budget=value),
             lambda: solver.solve_batch(target[None], nero.neutral, time_budget=value),
             lambda: solver.solve_trajectory([target], nero.neutral, time_budget=value)]
    for call in calls:
        with pytest.raises(InvalidInputError, match="time_budget"):
            call()


def test_check_time_budget_accepts_numbers_up_to_an_hour():
    assert base.check_time_budget(None) is None
    assert base.check_time_budget(1) == 1.0 and isinstance(base.check_time_budget(1), float)
    assert base.check_time_budget(np.float32(0.5)) == 0.5
    assert base.check_time_budget(3600) == 3600.0


# ---------------------------------------------------------------- the stopping rule
def test_stops_at_the_first_check_after_the_deadline(solver, monkeypatch):
    """Fake clock, 0.1 ms per read, 1 ms budget: the deadline passes at the 11th read after the
    start. A solver that honours it stops there: at most 2 more reads (the base class's elapsed
    time, plus at most one more check of the solver's), and only ~10 units of work."""
    name = solver.name
    if not solver.clock_limited(BUDGET):  # closed forms, eaik/ik_geo lock=seed: no deadline
        result = solver.solve(FAR, solver.robot.neutral, time_budget=BUDGET)
        assert not result.info.get("deadline_hit", False)
        assert solver.is_deterministic(BUDGET) == solver.deterministic
        return
    if name == "trac_ik":
        pytest.skip("TRAC-IK's timeout runs on its own C++ clock (tested below on the "
                    "timeout it is given)")
    unlimited = solver.solve(FAR, solver.robot.neutral)
    clock = FakeClock(BUDGET / 10)
    monkeypatch.setattr(base, "_clock", clock)
    result = solver.solve(FAR, solver.robot.neutral, time_budget=BUDGET)
    monkeypatch.undo()
    assert result.status is Status.NOT_CONVERGED
    assert "time budget" in result.message
    assert result.info["deadline_hit"] is True
    assert 12 <= clock.reads <= 14, clock.reads  # start, 10-11 checks before, 1 past it, end
    assert result.info["elapsed_s"] == pytest.approx((clock.reads - 1) * BUDGET / 10)
    assert not solver.is_deterministic(BUDGET)
    if name != "drake":  # SNOPT's work is its evaluations: counted by the clock reads above
        assert 1 <= _work(name, result) <= 12  # one unit of work per check
        if name != "ikpy":  # IKPy reports no count of its own unbudgeted work
            assert _work(name, result) < _work(name, unlimited)


# ---------------------------------------------------------------- a real 1 ms budget
def test_a_real_1_ms_budget_stops_the_solve_on_its_deadline(solver):
    """A real 1 ms budget on a far target: the solve records that it stopped on the deadline,
    its own recorded time is at least the budget (it did not give up early; load can only
    lengthen it), and it did a fraction of the work of the same solve without a budget. How
    little a solver may overrun the deadline is tested exactly with the fake clock above; the
    wall-clock overrun itself depends on the machine's load and is a benchmark figure
    (``ik-testbed bench``), not asserted here."""
    if not solver.clock_limited(BUDGET):
        pytest.skip(f"{solver.name} ends in one closed form: the budget does not apply")
    robot = solver.robot
    result = solver.solve(FAR, robot.neutral, time_budget=BUDGET)
    assert not result.success
    assert result.info["deadline_hit"] is True, result.message
    assert result.info["elapsed_s"] >= BUDGET
    if solver.name not in ("drake", "trac_ik", "ikpy"):  # no unbudgeted iteration count
        unlimited = solver.solve(FAR, robot.neutral)
        assert _work(solver.name, result) < _work(solver.name, unlimited)


def test_trac_ik_runs_with_the_budget_as_its_timeout(monkeypatch):
    """TRAC-IK's deadline is its own C++ timeout: the library solver a budgeted solve calls is
    the one built with that budget as its timeout (recorded, not timed); a budget above the
    option's timeout leaves the option's solver."""
    if "trac_ik" not in solvers.available():
        pytest.skip("trac_ik is not installed (extra 'peers')")
    import solvers.trac_ik as module

    solver = solvers.make("trac_ik", load_robot("nero"))
    called = []
    real = module.pytracik.ik
    monkeypatch.setattr(module.pytracik, "ik", lambda s, *a: called.append(s) or real(s, *a))
    result = solver.solve(FAR, solver.robot.neutral, time_budget=BUDGET)
    assert called == [solver._solvers[BUDGET]] and result.info["deadline_hit"] is True
    solver.solve(FAR, solver.robot.neutral, time_budget=1.0)
    assert called[1] is solver._solvers[solver.options.timeout] is solver._solver


def test_a_reachable_target_is_still_solved_within_a_generous_budget(solver, nero):
    """A budget far beyond any solve (10 min; iteration caps end every solve first) changes
    nothing but the recorded time: no deadline is hit, claims still verify."""
    robot = solver.robot
    targets, qs = random_reachable_targets(robot, 3, seed=7)
    for target, q_true in zip(targets, qs):
        seed = np.clip(q_true + 0.05, robot.lower, robot.upper)
        result = solver.solve(target, seed, time_budget=600.0)
        if solver.clock_limited(600.0):
            assert result.info["deadline_hit"] is False
            assert result.info["elapsed_s"] > 0.0
        if result.success:
            assert verify(robot, target, result.q, solver.tolerance).success


# ---------------------------------------------------------------- determinism
def test_deterministic_without_a_budget_by_iteration_caps(solver, monkeypatch):
    """With no budget (interface None, no clock option), every solver but the randomised ones
    (TRAC-IK's timeout, the toolbox's global generator) stops on iteration caps: equal
    (target, seed) give equal answers, however loaded the machine; the deadline clock is not
    even read."""
    assert not solver.clock_limited(None)
    clock = FakeClock(1.0)
    monkeypatch.setattr(base, "_clock", clock)
    solver.solve(FAR, solver.robot.neutral)
    assert clock.reads == 0
    assert solver.is_deterministic() == solver.deterministic
    if not solver.is_deterministic():
        assert solver.name in ("trac_ik", "rtb_lm", "rtb_nr", "rtb_gn")
        return
    targets, _ = random_reachable_targets(solver.robot, 2, seed=5)
    for target in [*targets, FAR]:
        a = solver.solve(target, solver.robot.neutral)
        b = solver.solve(target, solver.robot.neutral)
        assert a.status == b.status and a.iterations == b.iterations
        np.testing.assert_array_equal(a.q, b.q)
        assert "deadline_hit" not in a.info


@pytest.mark.parametrize("name", ["pinocchio_dls", "mink"])
def test_a_clock_option_makes_the_solver_non_deterministic(nero, name):
    assert solvers.make(name, nero).is_deterministic()
    timed = solvers.make(name, nero, time_budget=0.05)
    assert not timed.is_deterministic()
    assert timed.option_time_budget() == 0.05


# ---------------------------------------------------------------- the plumbing
class Recorder(Solver):
    """Records what ``_solve`` sees of the deadline."""

    name = "recorder"
    description = "test double"
    honours_deadline = True
    own: float | None = None

    def option_time_budget(self) -> float | None:
        return self.own

    def _solve(self, target, seed):
        self.seen = getattr(self, "seen", [])
        self.seen.append((self.time_budget, self.deadline, self._time_left()))
        return IKResult(seed.copy(), Status.NOT_CONVERGED, 1, "recorded")


def test_the_deadline_reaches_solve_batch_and_trajectory_rows(nero, monkeypatch):
    clock = FakeClock(0.0)  # a clock that stands still: deadline = start + budget exactly
    monkeypatch.setattr(base, "_clock", clock)
    solver = Recorder(nero)
    target = nero.fk(nero.neutral)
    solver.solve(target, time_budget=0.25)
    solver.solve_batch(np.stack([target] * 2), time_budget=0.5)
    solver.solve_trajectory([target] * 2, time_budget=0.75)
    solver.solve(target)
    now = clock.now
    assert solver.seen == [(0.25, now + 0.25, 0.25), (0.5, now + 0.5, 0.5),
                           (0.5, now + 0.5, 0.5), (0.75, now + 0.75, 0.75),
                           (0.75, now + 0.75, 0.75), (None, None, math.inf)]
    assert solver.deadline is None and solver.time_budget is None  # reset after each solve


def test_the_earlier_of_interface_and_option_deadlines_wins(nero, monkeypatch):
    monkeypatch.setattr(base, "_clock", FakeClock(0.0))
    solver = Recorder(nero)
    solver.own = 0.1
    target = nero.fk(nero.neutral)
    for budget in (None, 0.05, 1.0):
        solver.solve(target, time_budget=budget)
    assert [left for _, _, left in solver.seen] == pytest.approx([0.1, 0.05, 0.1], abs=1e-9)
    assert [b for b, _, _ in solver.seen] == [None, 0.05, 1.0]


def test_a_budgeted_result_records_its_time_and_keeps_its_info(nero, monkeypatch):
    monkeypatch.setattr(base, "_clock", FakeClock(0.002))
    result = solvers.make("pinocchio_dls", nero).solve(FAR, time_budget=0.01)
    assert result.info["restarts_used"] == 0
    assert result.info["deadline_hit"] is True
    assert result.info["elapsed_s"] == pytest.approx(result.iterations * 0.002, abs=0.0021)


def test_an_unset_clock_option_takes_numbers_or_none_only(nero):
    from testbed.errors import SolverError

    assert solvers.solver_class("pinocchio_dls").parse_options(time_budget=1).time_budget == 1.0
    assert solvers.solver_class("mink").parse_options(time_budget=None).time_budget is None
    for bad in ("0.05", True):
        with pytest.raises(SolverError, match="time_budget expects a number or None"):
            solvers.solver_class("pinocchio_dls").parse_options(time_budget=bad)
