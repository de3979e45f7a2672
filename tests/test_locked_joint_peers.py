"""The locked-joint peers (EAIK, ik-geo) without per-seed rebuilds of the robot: the compiled
locked chain equals the Rodrigues rotation it replaces, the library caches change no answer and
stay bounded, and ``bench --overhead`` times both seed policies (figures printed, never
asserted)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import solvers
from solvers.locked_joint import SEED_CACHE_SIZE
from testbed import load_robot, random_reachable_targets, verify


def _need(name: str) -> None:
    if name not in solvers.available():
        pytest.skip(f"{name} unavailable here: {solvers.unavailable().get(name)}")


def _rodrigues_chain(axes, points, home, locked, keep, value):
    """The locked 6R chain by numpy: later axes, points and the tip rotated about the locked
    axis through its point (the reference of the compiled kernel)."""
    axis = axes[locked]
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + np.sin(value) * k + (1 - np.cos(value)) * (k @ k)
    centre = points[locked]
    axes, points = axes.copy(), points.copy()
    axes[locked + 1:] = axes[locked + 1:] @ rot.T
    points[locked + 1:] = (points[locked + 1:] - centre) @ rot.T + centre
    tip = rot @ (home[:3, 3] - centre) + centre
    kept = points[keep]
    offsets = np.vstack([kept[0], np.diff(kept, axis=0), tip - kept[-1]])
    return axes[keep], offsets, rot @ home[:3, :3]


@pytest.mark.parametrize("robot_name", ["nero", "iiwa14"])
def test_the_compiled_locked_chain_is_the_rodrigues_rotation(robot_name):
    _need("ik_geo")
    robot = load_robot(robot_name)
    solver = solvers.make("ik_geo", robot)
    for value in (0.0, 0.3, -2.0, 1.234, float(robot.upper[2])):
        expected = _rodrigues_chain(solver._axes, solver._ref_points, solver._home,
                                    solver._locked, solver._keep, value)
        for got, want in zip(solver.locked_chain(value, solver._ref_points), expected):
            np.testing.assert_allclose(got, want, atol=1e-15)


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_a_new_seed_per_call_gives_the_answers_of_a_fresh_solver(name, nero):
    """The caches hold library robots built at the exact locked value, so a solver that has
    seen other seeds answers bit for bit as a fresh one; the seeds' cache stays bounded and the
    scan grid's cache holds grid values only."""
    _need(name)
    solver = solvers.make(name, nero)
    targets, _ = random_reachable_targets(nero, SEED_CACHE_SIZE + 30, seed=3)
    seeds = nero.random_q(np.random.default_rng(7), len(targets))
    solved = 0
    for target, seed in zip(targets, seeds):
        result = solver.solve(target, seed)
        fresh = solvers.make(name, nero).solve(target, seed)
        assert result.status == fresh.status and result.iterations == fresh.iterations
        if result.q is None:
            assert fresh.q is None
            continue
        np.testing.assert_array_equal(result.q, fresh.q)
        assert result.q[2] == seed[2]  # locked at the seed's exact value
        if result.success:
            solved += 1
            assert verify(nero, target, result.q).success
        assert len(solver._cache) <= SEED_CACHE_SIZE
    assert solved > len(targets) // 2
    scan = solvers.make(name, nero, lock="scan")
    for target, seed in zip(targets[:20], seeds[:20]):
        scan.solve(target, seed)
    assert set(scan._grid_cache) <= set(scan._grid.tolist())


@pytest.mark.parametrize("name", ["eaik", "ik_geo"])
def test_a_fixed_seed_builds_its_library_robot_once(name, nero, monkeypatch):
    _need(name)
    solver = solvers.make(name, nero)
    built = []
    build = solver._build
    monkeypatch.setattr(solver, "_build", lambda value: built.append(value) or build(value))
    targets, _ = random_reachable_targets(nero, 10, seed=5)
    for target in targets:
        solver.solve(target, nero.neutral)
    assert built == [float(nero.neutral[2])]


def test_overhead_bench_times_both_seed_policies(tmp_path, capsys, monkeypatch):
    import testbed.overhead as overhead

    monkeypatch.setattr(overhead, "PEERS", ("eaik", "ik_geo", "trac_ik"))
    result = overhead.run_overhead("nero", 20, tmp_path)
    assert json.loads((tmp_path / "overhead.json").read_text()) == result
    assert set(result["peers"]) | set(result["skipped"]) == {"eaik", "ik_geo", "trac_ik"}
    assert set(result["load_average"]) == {"before", "after"}
    for name, row in result["peers"].items():
        new = row["random_seed"]
        assert new["wrapper_median_us"] > 0 and new["bare_median_us"] > 0, name
        assert new["vs_shared_seed"] > 0 and name in result["settings"]
        # the locked-joint peers also time the library built for the new value and called
        assert ("build_and_call_median_us" in new) == (name in ("eaik", "ik_geo")), name
    printed = capsys.readouterr().out
    assert "new÷shared" in printed and "build+call" in printed and "load average" in printed
