"""The peers (extra ``peers``): refusals with reasons, the settings that make their claims match
the default profile, the helpers they share, and ``bench --overhead`` end to end (its figures are
printed, never asserted). The conformance suite (tests/test_solver_conformance.py) runs every
available peer through the common checks as well."""

from __future__ import annotations

import json

import numpy as np
import pytest

import solvers
from solvers.locked_joint import nearest_inside, wrap_above
from solvers.peer_support import (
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
    assert "b3Warning" not in captured.out + captured.err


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
