"""The lean solve path: ``arm_angle``'s ``solve`` answers bit for bit as the reference wrapper
(:mod:`tests.solve_reference`) on many targets and seeds, near-S-R-S arms and the baselines
included; ``solve_into`` gives the same answers without a result and allocates nothing; the
slotted :class:`~solvers.base.IKResult` behaves as the frozen dataclass it replaces. No
wall-clock time is asserted (the figures are ``ik-testbed bench --hot-path``'s)."""

from __future__ import annotations

import copy
import dataclasses
import pickle
import tracemalloc

import numpy as np
import pytest

import solvers
from solvers.arm_angle import kernels as K
from solvers.base import BATCH_CODES, IKResult, Solver, Status, deferred_result
from testbed import load_robot, random_reachable_targets
from testbed.errors import InvalidInputError

from .solve_reference import cases, record, reference_solve, reference_solvers


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """{name: solver} of the reference comparison: arm_angle on five robots (two near-S-R-S)
    and the two baselines on NERO."""
    out = reference_solvers(tmp_path_factory.mktemp("hot_path"))
    nero = load_robot("nero")
    out["arm_angle_fixed"] = solvers.make("arm_angle_fixed", nero)
    out["arm_angle_grid"] = solvers.make("arm_angle_grid", nero)
    return out


def _count(name: str) -> int:
    return 12 if name == "arm_angle_grid" else 200  # the grid scans 8 · 628 closed forms


@pytest.mark.parametrize("name", ["nero", "iiwa14", "hu2020", "vendor nero",
                                  "iiwa14 shoulder 4.36e-4", "arm_angle_fixed",
                                  "arm_angle_grid"])
def test_solve_answers_bit_for_bit_as_the_reference_wrapper(compared, name):
    solver = compared[name]
    assert solver.near_srs == (name in ("vendor nero", "iiwa14 shoulder 4.36e-4"))
    seen = set()
    for case, target, seed in cases(solver.robot, _count(name)):
        new = record(solver.solve, target, seed)
        old = record(reference_solve, solver, target, seed)
        assert new == old, (name, case)
        seen.add((case, new[0] == "raised" or new[1]))
    statuses = {s for _, s in seen}
    assert True in statuses  # refused input was compared
    assert Status.UNREACHABLE in statuses and Status.SOLVED in statuses


@pytest.mark.parametrize("name", ["nero", "vendor nero", "arm_angle_fixed"])
def test_solve_into_writes_solves_answer_and_returns_its_batch_code(compared, name):
    solver = compared[name]
    q_out = np.empty(7)
    for case, target, seed in cases(solver.robot, 100):
        expected = record(solver.solve, target, seed)
        q_out[:] = 7.0
        try:
            code = solver.solve_into(target, seed, q_out)
        except Exception as exc:
            assert expected == ("raised", type(exc).__name__, str(exc)), case
            assert (q_out == 7.0).all(), case  # untouched
            continue
        result = solver.solve(target, seed)
        assert code == BATCH_CODES[result.status], case
        if result.q is None:
            assert np.isnan(q_out).all(), case
        else:
            assert q_out.tobytes() == result.q.tobytes(), case


def test_solve_into_may_write_over_its_seed(nero):
    solver = solvers.make("arm_angle", nero)
    targets, _ = random_reachable_targets(nero, 50, seed=3)
    seeds = nero.random_q(np.random.default_rng(3), 50)
    for target, seed in zip(targets, seeds):
        q = seed.copy()
        code = solver.solve_into(target, q, q)
        result = solver.solve(target, seed)
        assert code == BATCH_CODES[result.status]
        assert q.tobytes() == result.q.tobytes()


def test_solve_into_checks_q_out_and_takes_any_writable_contiguous_float64(nero):
    solver = solvers.make("arm_angle", nero)
    target = nero.fk(nero.neutral + 0.2)
    expected = solver.solve(target, nero.neutral).q
    for bad in (np.empty(6), np.empty(7, dtype=np.float32), np.empty((1, 7)), [0.0] * 7,
                np.empty(14)[::2]):
        with pytest.raises(InvalidInputError, match="q_out"):
            solver.solve_into(target, nero.neutral, bad)
    readonly = np.empty(7)
    readonly.setflags(write=False)
    with pytest.raises(InvalidInputError, match="q_out"):
        solver.solve_into(target, nero.neutral, readonly)
    # a misaligned vector (not numba's aligned type) is answered through a scratch vector
    misaligned = np.frombuffer(bytearray(8 * 7 + 1), dtype=np.float64, count=7, offset=1)
    assert misaligned.flags.writeable and not misaligned.flags.aligned
    assert solver.solve_into(target, nero.neutral, misaligned) == 0
    assert misaligned.tobytes() == expected.tobytes()


def test_no_layout_compiles_another_specialisation(nero):
    solver = solvers.make("arm_angle", nero)
    target, seed = nero.fk(nero.neutral + 0.1), nero.neutral.copy()
    q_out = np.empty(7)
    solver.solve(target, seed)
    solver.solve_into(target, seed, q_out)
    counts = len(K.entry.signatures), len(K.entry_into.signatures)
    readonly = target.copy()
    readonly.setflags(write=False)
    seed_readonly = seed.copy()
    seed_readonly.setflags(write=False)
    for t, s in ((readonly, seed), (target, seed_readonly), (np.asfortranarray(target), seed),
                 (target.tolist(), seed.tolist())):
        reference = solver.solve(target, seed)
        assert solver.solve(t, s).q.tobytes() == reference.q.tobytes()
        assert solver.solve_into(t, s, q_out) == 0 and q_out.tobytes() == reference.q.tobytes()
    assert (len(K.entry.signatures), len(K.entry_into.signatures)) == counts


@pytest.mark.parametrize("robot", ["nero", "vendor"])
def test_repeated_solve_into_allocates_nothing(robot, compared, nero):
    solver = solvers.make("arm_angle", nero) if robot == "nero" else compared["vendor nero"]
    arm = solver.robot
    targets, _ = random_reachable_targets(arm, 200, seed=8)
    far = targets[0].copy()
    far[:3, 3] *= 3.0  # unreachable: a code, not an exception
    rows = [*targets, far]
    seeds = list(arm.random_q(np.random.default_rng(8), len(rows)))
    q_out = np.empty(7)
    for i in range(20):  # bind the compiled overload, fill the caches
        solver.solve_into(rows[i], seeds[i], q_out)
    codes = []
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for i in range(20, len(rows)):
            solver.solve_into(rows[i], seeds[i], q_out)
        after, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # nothing kept, and nothing that grows with the number of calls (the peak is the loop's
    # own bookkeeping: an int or two)
    assert after - before <= 64 and peak - before < 512, (before, after, peak)
    codes = [solver.solve_into(rows[i], seeds[i], q_out) for i in (len(rows) - 2, len(rows) - 1)]
    assert codes[1] == BATCH_CODES[Status.UNREACHABLE]


class _Echo(Solver):
    """A solver without a compiled path: the seed as the answer, none for a seed of zeros."""

    name = "echo_for_solve_into"
    description = "test double"

    def _solve(self, target, seed):
        if not seed.any():
            return IKResult(None, Status.NOT_CONVERGED, 3, "gave up")
        return IKResult(seed * 1.0, Status.SOLVED, 1, "echo", {"k": 1})


def test_the_generic_solve_into_copies_solves_answer(nero):
    solver = _Echo(nero)
    target = nero.fk(nero.neutral)
    q_out = np.empty(nero.nq)
    seed = nero.neutral + 0.1
    assert solver.solve_into(target, seed, q_out) == BATCH_CODES[Status.SOLVED]
    np.testing.assert_array_equal(q_out, seed)
    assert solver.solve_into(target, np.zeros(nero.nq), q_out) == \
        BATCH_CODES[Status.NOT_CONVERGED]
    assert np.isnan(q_out).all()
    with pytest.raises(InvalidInputError, match="q_out"):
        solver.solve_into(target, seed, np.empty(nero.nq + 1))


# ------------------------------------------------------------------ the result object
def test_ikresult_behaves_as_the_frozen_dataclass():
    q = np.arange(3.0)
    result = IKResult(q, Status.SOLVED, 2, "done", {"a": 1})
    assert (result.q is q and result.status is Status.SOLVED and result.iterations == 2
            and result.message == "done" and result.info == {"a": 1} and result.success)
    assert repr(result) == ("IKResult(q=array([0., 1., 2.]), status=<Status.SOLVED: 'solved'>,"
                            " iterations=2, message='done', info={'a': 1})")
    bare = IKResult(None, Status.UNREACHABLE)
    assert bare.info == {} and bare.iterations == 0 and bare.message == "" and not bare.success
    assert bare.info is not IKResult(None, Status.UNREACHABLE).info  # one dict per answer
    # == compares the fields in order as a tuple (so an array q compares as numpy decides)
    assert bare == IKResult(None, Status.UNREACHABLE)
    assert bare != IKResult(None, Status.UNREACHABLE, 1)
    assert result == IKResult(q, Status.SOLVED, 2, "done", {"a": 1})
    assert result != "something else"
    for field in ("q", "status", "iterations", "message", "info"):
        with pytest.raises(dataclasses.FrozenInstanceError, match=field):
            setattr(result, field, None)
    with pytest.raises(AttributeError):
        result.extra = 1  # type: ignore[attr-defined]
    with pytest.raises(TypeError):
        hash(result)  # info is a dict
    for again in (pickle.loads(pickle.dumps(result)), copy.deepcopy(result)):
        assert again.status is Status.SOLVED and again.info == {"a": 1}
        np.testing.assert_array_equal(again.q, q)
    match result:
        case IKResult(_, status, iterations, message, info):
            assert (status, iterations, message, info) == (Status.SOLVED, 2, "done", {"a": 1})


def test_a_deferred_result_builds_its_info_once_when_read():
    built = []

    def build(record):
        built.append(record)
        return {"record": record}

    result = deferred_result(None, Status.JOINT_LIMITS, 0, "m", build, (1, 2.5))
    assert built == [] and result.status is Status.JOINT_LIMITS
    info = result.info
    assert info == {"record": (1, 2.5)} and result.info is info and built == [(1, 2.5)]
    info["added"] = True  # a caller may add to it
    assert result.info["added"] and len(built) == 1
    assert result == IKResult(None, Status.JOINT_LIMITS, 0, "m", info)
    assert "info={'record': (1, 2.5), 'added': True}" in repr(result)
    assert pickle.loads(pickle.dumps(result)).info == info


def test_arm_angle_info_is_a_fresh_dict_per_answer(nero):
    solver = solvers.make("arm_angle", nero)
    target = nero.fk(nero.neutral + 0.1)
    first, second = solver.solve(target), solver.solve(target)
    first.info["mine"] = 1
    assert "mine" not in second.info and set(second.info) == {
        "psi", "branch", "branch_switched", "dangerous_joints", "singular"}
