"""The peers (extra ``peers``): refusals with reasons, the settings that make their claims match
the default profile, the helpers they share, and ``bench --overhead`` end to end (its figures are
printed, never asserted). The conformance suite (tests/test_solver_conformance.py) runs every
available peer through the common checks as well."""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import numpy as np
import pytest

import solvers
from solvers import Status
from solvers.locked_joint import lock_value_in_limits, nearest_inside, wrap_above
from solvers.peer_support import (
    SETUP_OUTPUT,
    check_library_limits,
    check_library_model,
    import_peer,
    missing_module,
)
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import SolverError, SolverUnavailableError

NEW_PEERS = ["rtb_lm", "rtb_nr", "rtb_gn", "ikpy", "pybullet", "pink", "drake"]
ALL_PEERS = ["trac_ik", "eaik", "ik_geo", *NEW_PEERS]


def _need(name: str) -> None:
    if name not in solvers.available():
        pytest.skip(f"{name} unavailable here: {solvers.unavailable().get(name)}")


def test_every_peer_is_registered():
    assert set(ALL_PEERS) <= set(solvers.registered())


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
@pytest.mark.parametrize("robot_name", ["panda", "xarm7"])
def test_locked_joint_peers_refuse_arms_they_cannot_solve(name, robot_name):
    _need(name)
    with pytest.raises(SolverError, match="cannot solve"):
        solvers.make(name, load_robot(robot_name))
    with pytest.raises(SolverError, match="cannot solve"):
        solvers.solver_class(name).check_robot(load_robot(robot_name))


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_locked_joint_peers_refuse_six_joint_arms(name):
    _need(name)
    with pytest.raises(SolverError, match="7-DoF"):
        solvers.make(name, load_robot("ur5"))


def test_ik_geo_refuses_a_lock_outside_its_family(nero):
    _need("ik_geo")
    with pytest.raises(SolverError, match="only joints"):
        solvers.make("ik_geo", nero, locked_joint=4)
    assert solvers.make("ik_geo", nero, locked_joint=1)  # shoulder locks are in the family


def test_nearest_inside_matches_a_numpy_reference():
    rng = np.random.default_rng(0)
    lower, upper = np.full(7, -2.5), np.full(7, 4.0)
    lower[3] = -np.pi - 0.5
    for _ in range(200):
        qs = rng.uniform(-np.pi, np.pi, size=(rng.integers(0, 9), 7))
        seed = rng.uniform(lower, upper)
        for wrap in (False, True):
            cand = wrap_above(qs, lower) if wrap else qs
            inside = ((cand >= lower) & (cand <= upper)).all(axis=1)
            dist = np.where(inside, ((cand - seed) ** 2).sum(axis=1), np.inf)
            expected = int(np.argmin(dist)) if inside.any() else -1
            assert nearest_inside(qs, lower, upper, seed, wrap, -1) == expected
        # rows without a locked joint (here joint 2): the same ranking on the other joints
        sub = np.delete(qs, 2, axis=1)
        keep = [0, 1, 3, 4, 5, 6]
        inside = ((sub >= lower[keep]) & (sub <= upper[keep])).all(axis=1)
        dist = np.where(inside, ((sub - seed[keep]) ** 2).sum(axis=1), np.inf)
        expected = int(np.argmin(dist)) if inside.any() else -1
        assert nearest_inside(sub, lower, upper, seed, False, 2) == expected


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_scan_reuses_the_library_robots_of_a_fixed_grid(name, nero):
    _need(name)
    solver = solvers.make(name, nero, lock="scan")
    targets, _ = random_reachable_targets(nero, 20, seed=4)
    rng = np.random.default_rng(1)
    seeds = nero.random_q(rng, len(targets))
    for target, seed in zip(targets, seeds):
        result = solver.solve(target, seed)
        assert not result.success or verify(nero, target, result.q).success
    allowed = set(solver._grid.tolist()) | {float(s[2]) for s in seeds}
    assert set(solver._cache) <= allowed


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_locked_joint_answer_is_the_nearest_in_limits_solution(name, nero):
    """Locking joint 3 at the true value, the answer is the exact solution nearest the seed: with
    the seed at the configuration the target came from, that configuration itself."""
    _need(name)
    solver = solvers.make(name, nero)
    targets, qs = random_reachable_targets(nero, 20, seed=8)
    for target, q_true in zip(targets, qs):
        result = solver.solve(target, q_true)
        assert result.success
        np.testing.assert_allclose(result.q, q_true, atol=1e-7)


def test_trac_ik_limits_are_float32_values_inside_the_robots(nero):
    from solvers.trac_ik import limits_inside_float32

    lo, hi = limits_inside_float32(nero.lower, nero.upper)
    assert np.all(lo >= nero.lower) and np.all(hi <= nero.upper)
    assert np.all(lo.astype(np.float32).astype(np.float64) == lo)
    assert np.all(hi.astype(np.float32).astype(np.float64) == hi)
    assert np.all(lo - nero.lower < 3e-7) and np.all(nero.upper - hi < 3e-7)


def test_trac_ik_answers_near_limits_stay_inside_without_clipping(nero):
    _need("trac_ik")
    solver = solvers.make("trac_ik", nero)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = nero.random_q(rng)
        joints = rng.choice(7, size=2, replace=False)
        q[joints] = np.where(rng.random(2) < 0.5, nero.lower[joints] + 1e-9,
                             nero.upper[joints] - 1e-9)
        result = solver.solve(nero.fk(q), q)
        if result.success:
            assert nero.within_limits(result.q, 0.0)
            assert verify(nero, nero.fk(q), result.q, "default").success


@pytest.mark.parametrize("name", ["trac_ik", "rtb_lm"])
def test_acceptance_settings_imply_the_default_profile(name, nero):
    """TRAC-IK's eps and the toolbox's tol are chosen so that what they accept passes the
    default profile (1e-5 m, 1e-4 rad), not a looser one."""
    _need(name)
    solver = solvers.make(name, nero)
    assert solver.tolerance == "default"
    targets, _ = random_reachable_targets(nero, 60, seed=21)
    for target in targets:
        result = solver.solve(target)
        if result.success:
            assert verify(nero, target, result.q, "default").success


def test_library_model_mismatch_is_refused(nero):
    check_library_model("same", nero, nero.fk)
    with pytest.raises(SolverError, match="differ"):
        check_library_model("shifted", nero, lambda q: nero.fk(q) + 1e-6)


def test_availability_is_checked_without_importing():
    assert missing_module("numpy", "numpy") is None
    assert "not installed" in missing_module("not-a-package", "not_a_package_xyz")
    with pytest.raises(SolverUnavailableError, match="failed to import"):
        import_peer("not-a-package", "not_a_package_xyz")


def test_pybullet_loads_silently(nero, capfd):
    _need("pybullet")
    capfd.readouterr()
    solvers.make("pybullet", nero)
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == ""


def test_rtb_variants_share_settings_but_not_methods(nero):
    for name in ("rtb_lm", "rtb_nr", "rtb_gn"):
        _need(name)
    methods = {solvers.solver_class(n).method for n in ("rtb_lm", "rtb_nr", "rtb_gn")}
    assert methods == {"ik_LM", "ik_NR", "ik_GN"}


def test_overhead_bench_prints_a_ratio_per_peer(tmp_path, capsys):
    from testbed.overhead import PEERS, run_overhead

    result = run_overhead("nero", 20, tmp_path)
    assert json.loads((tmp_path / "overhead.json").read_text()) == result
    assert set(result["peers"]) | set(result["skipped"]) == set(PEERS)
    for name, row in result["peers"].items():
        assert row["wrapper_median_us"] > 0 and row["bare_median_us"] > 0, name
    printed = capsys.readouterr().out
    for name in result["peers"]:
        assert name in printed


# ------------------------------------------------ a locked joint's value from an out-of-range seed
def test_lock_value_in_limits_keeps_the_angle_or_takes_the_nearest_limit():
    lo, hi = -2.757621, 2.757621  # NERO joint 3: a range of 5.5 rad, under 2π
    assert lock_value_in_limits(1.0, lo, hi) == (1.0, "within")
    assert lock_value_in_limits(hi, lo, hi) == (hi, "within")
    value, how = lock_value_in_limits(1.0 + 2 * math.pi * 60342, lo, hi)
    assert how == "the same angle" and value == pytest.approx(1.0, abs=1e-9)
    assert lock_value_in_limits(hi + 0.1, lo, hi) == (hi, "the nearest limit")
    assert lock_value_in_limits(lo - 0.1, lo, hi) == (lo, "the nearest limit")
    assert lock_value_in_limits(math.pi + 0.3, lo, hi) == (lo, "the nearest limit")  # −π + 0.3
    rng = np.random.default_rng(5)
    for value in rng.uniform(-1e6, 1e6, 2000):
        for lo, hi in ((-2.757621, 2.757621), (-1.0, 0.5), (-4.0, 3.0), (-math.pi, math.pi)):
            inside, how = lock_value_in_limits(float(value), lo, hi)
            assert lo <= inside <= hi
            turns = (value - inside) / (2 * math.pi)
            assert (abs(turns - round(turns)) < 1e-6) == (how != "the nearest limit")


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_a_seed_locked_value_outside_the_limits_is_locked_within_them(name, nero):
    """The fuzz run's false successes: a valid seed (|q| ≤ 1e6) whose locked joint is outside
    its limits (q3 = −379 143 rad) was locked there, and ik_geo returned that value as part of a
    "solved" answer. The value is now represented within the limits: by whole turns when the
    same angle is within them (the answer is then the configuration the target came from),
    else at the nearest limit; the answer says so."""
    _need(name)
    solver = solvers.make(name, nero)
    targets, qs = random_reachable_targets(nero, 10, seed=8)
    for target, q_true in zip(targets, qs):
        seed = q_true.copy()
        seed[2] = q_true[2] - 2 * math.pi * 60342  # −379 143 rad, the same angle
        result = solver.solve(target, seed)
        assert result.success and nero.within_limits(result.q, 0.0)
        np.testing.assert_allclose(result.q, q_true, atol=1e-7)
        assert result.info["seed_lock_value"] == seed[2]
        assert "outside its limits" in result.message and "the same angle" in result.message
    for q_true in qs[:5]:  # beyond the limit, no whole turn within it: locked at the limit
        q_at_limit = q_true.copy()
        q_at_limit[2] = nero.upper[2]
        seed = q_at_limit.copy()
        seed[2] = nero.upper[2] + 0.3
        result = solver.solve(nero.fk(q_at_limit), seed)
        assert result.success and nero.within_limits(result.q, 0.0)
        np.testing.assert_allclose(result.q, q_at_limit, atol=1e-7)
        assert "the nearest limit" in result.message
    for seed_value in (-379143.43457593466, 1e6, -1e6, 3.0, -3.14):
        seed = nero.neutral.copy()
        seed[2] = seed_value
        for target in targets:
            for lock in ("seed", "scan"):
                result = solvers.make(name, nero, lock=lock).solve(target, seed)
                if result.success:
                    assert nero.within_limits(result.q, 0.0), (seed_value, result.q)
                    assert verify(nero, target, result.q).success


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_the_scan_grid_lies_within_the_limits(name, nero):
    _need(name)
    for step in (0.05, 1e-3, (nero.upper[2] - nero.lower[2]) / 7):  # the last divides the range
        grid = solvers.make(name, nero, lock="scan", step=step)._grid
        assert grid.min() >= nero.lower[2] and grid.max() <= nero.upper[2]
        assert grid[0] == nero.lower[2] and nero.upper[2] - grid[-1] < step


# ------------------------------------------------ answers a hair beyond a limit, claimed solved
def _targets_with_joints_at_limits(robot, n, seed):
    """FK of configurations with about 60 % of the joints exactly at a limit."""
    rng = np.random.default_rng(seed)
    u = rng.random((n, robot.nq))
    pick = rng.random((n, robot.nq))
    u[pick < 0.3], u[pick > 0.7] = 0.0, 1.0
    return [robot.fk(robot.lower + row * (robot.upper - robot.lower)) for row in u]


def test_drake_claims_only_answers_within_the_limits(nero):
    """With SNOPT's default minor feasibility tolerance (1e-6), bounds on the joints were held to
    1e-6 only: 8 fuzz-run answers and 6 of the 85 claims here were 3e-8 to 5e-7 rad beyond a
    limit and claimed solved. Now none is beyond a limit at all (85 claims, all verified)."""
    _need("drake")
    solver = solvers.make("drake", nero)
    claimed = 0
    for target in _targets_with_joints_at_limits(nero, 120, seed=3):
        result = solver.solve(target)
        if result.success:
            claimed += 1
            assert nero.limit_violation(result.q) == 0.0, result.q
            assert verify(nero, target, result.q).success
    assert claimed >= 70  # measured 85 of 120 before and after: nothing good is refused


def test_drake_clips_an_excess_within_snopts_bound_tolerance(nero):
    """With the minor tolerance back at SNOPT's 1e-6, answers up to 1e-6 beyond a limit are
    clipped into the limits (reported in info) before a success is claimed."""
    _need("drake")
    solver = solvers.make("drake", nero, minor_feasibility_tolerance=1e-6)
    clipped = 0
    for target in _targets_with_joints_at_limits(nero, 120, seed=3):
        result = solver.solve(target)
        if result.success:
            assert nero.limit_violation(result.q) == 0.0
            assert verify(nero, target, result.q).success
            clipped += "clipped" in result.info
    assert clipped > 0


class _FakeSnopt:
    """Stands in for pydrake's SnoptSolver: "feasible", with the joints it is given."""

    def __init__(self, q):
        self._q = q

    def Solve(self, program, seed, options):  # pydrake's method names
        return self

    def GetSolution(self, variables):
        return self._q.copy()

    def get_solution_result(self):
        return Status.SOLVED

    def is_success(self):
        return True


def test_drake_refuses_to_claim_an_answer_beyond_its_bound_tolerance(nero, monkeypatch):
    _need("drake")
    solver = solvers.make("drake", nero)
    q = nero.neutral.copy()
    q[5] = nero.lower[5] - 1e-7  # 100× SNOPT's tolerance on bounds
    monkeypatch.setattr(solver, "_snopt", _FakeSnopt(q))
    result = solver.solve(nero.fk(q))
    assert result.status is Status.JOINT_LIMITS and "beyond a joint limit" in result.message


def test_ikpy_claims_only_answers_within_the_limits(nero, monkeypatch):
    """IKPy has no success flag: the claim is the wrapper's. An answer on the target but beyond
    a limit (here one returned by a stand-in optimiser) is not claimed solved."""
    _need("ikpy")
    solver = solvers.make("ikpy", nero)
    q = nero.neutral.copy()
    q[6] = nero.upper[6] + 1e-8
    full = solver._full.copy()
    full[solver._active] = q
    monkeypatch.setattr(solver.chain, "inverse_kinematics_frame", lambda *a, **k: full.copy())
    result = solver.solve(nero.fk(q))
    assert result.status is Status.JOINT_LIMITS and "beyond a joint limit" in result.message
    assert solvers.make("ikpy", nero).solve(nero.fk(nero.neutral)).success


@pytest.mark.parametrize("name", ALL_PEERS)
def test_no_peer_claims_an_answer_beyond_a_limit(name, nero):
    """Targets with joints exactly at their limits, seeds within, outside and far outside the
    limits (up to 1e6 rad): no claimed answer is beyond a limit, by any amount."""
    _need(name)
    solver = solvers.make(name, nero)
    rng = np.random.default_rng(12)
    for i, target in enumerate(_targets_with_joints_at_limits(nero, 24, seed=13)):
        seed = None if i % 3 == 0 else nero.random_q(rng)
        if i % 3 == 2:
            seed[rng.integers(7)] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(0.5, 6.0)
        result = solver.solve(target, seed)
        if result.success:
            assert nero.limit_violation(result.q) == 0.0, (result.q, result.message)
            assert verify(nero, target, result.q, solver.tolerance).success


def test_library_limits_wider_than_the_robots_are_refused(nero):
    check_library_limits("same", nero, nero.lower, nero.upper)
    check_library_limits("narrower", nero, nero.lower + 1e-9, nero.upper - 1e-9)
    wider = nero.upper.copy()
    wider[4] = np.nextafter(wider[4], np.inf)
    with pytest.raises(SolverError, match=r"joint5 of nero.*wider"):
        check_library_limits("one ulp", nero, nero.lower, wider)
    with pytest.raises(SolverError, match="shape"):
        check_library_limits("short", nero, nero.lower[:6], nero.upper[:6])


# ------------------------------------------------ option bounds
def _numeric_fields(name):
    return [f for f in dataclasses.fields(solvers.solver_class(name).Options)
            if isinstance(f.default, (int, float)) and not isinstance(f.default, bool)]


@pytest.mark.parametrize("name", ALL_PEERS)
def test_every_numeric_peer_option_has_bounds_around_its_default(name):
    fields = _numeric_fields(name)
    assert fields, name
    for f in fields:
        lo, hi = f.metadata["bounds"]
        assert (lo is None or lo <= f.default) and (hi is None or f.default <= hi), f.name
        assert "≤" in f.metadata["help"]  # shown by `ik-testbed list --options`


@pytest.mark.parametrize(("name", "key", "value"), [
    ("rtb_lm", "slimit", 10**9), ("rtb_nr", "ilimit", 0), ("rtb_gn", "tol", 0.0),
    ("pybullet", "max_calls", 10**9), ("pybullet", "iterations", 0),
    ("pink", "max_iterations", 10**9), ("pink", "dt", 0.0), ("pink", "limit_gain", 2.0),
    ("drake", "major_iterations", 10**9), ("drake", "minor_iterations", 0),
    ("drake", "feasibility_tolerance", 0.0), ("drake", "seed_cost", -1.0),
    ("ikpy", "optimizer_budget", 10**9), ("ikpy", "position_tolerance", float("nan")),
    ("eaik", "locked_joint", 0), ("ik_geo", "locked_joint", 8), ("eaik", "step", 1e-12),
    ("trac_ik", "timeout", 1e9),
])
def test_absurd_peer_options_are_refused_with_the_bound(name, key, value):
    with pytest.raises(SolverError, match=f"option {key}=.*(out of bounds; expected .*{key}"
                                          f"|must be a finite number)"):
        solvers.solver_class(name).parse_options(**{key: value})


# ------------------------------------------------ one stdout capture
def test_import_peer_captures_what_a_library_prints(tmp_path, monkeypatch, capfd):
    (tmp_path / "noisy_peer_xyz.py").write_text(
        "import os, sys\nprint('python banner')\nos.write(1, b'C banner\\n')\n"
        "os.write(2, b'C warning\\n')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    capfd.readouterr()
    try:
        import_peer("noisy", "noisy_peer_xyz")
    finally:
        sys.modules.pop("noisy_peer_xyz", None)
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == ""
    text = SETUP_OUTPUT["import noisy_peer_xyz"]
    assert "python banner" in text and "C banner" in text and "C warning" in text


def test_pybullet_setup_output_is_kept(nero):
    _need("pybullet")
    solvers.make("pybullet", nero)
    assert "b3Warning" in SETUP_OUTPUT["pybullet nero"]
    assert solvers.solver_class("pybullet").captures_stdout
