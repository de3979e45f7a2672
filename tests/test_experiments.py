"""Configs, runner and reports: verdicts recomputed from q, continuity metrics, bad configs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

import solvers
from solvers.base import IKResult, Solver, Status
from testbed import load_robot
from testbed.cli import main
from testbed.config import load_config
from testbed.metrics import elbow_steps, joint_steps, limit_margin, shifted_geometric_mean
from testbed.paths import arc_path, trapezoidal_profile
from testbed.poses import rot_x
from testbed.report import write_report
from testbed.runner import run_experiment


@dataclass(frozen=True)
class _NoOptions:
    pass


class LyingSolver(Solver):
    """Claims success on every target but returns the seed (a test double)."""

    name = "liar"
    description = "claims solved, returns the seed"
    Options = _NoOptions

    def _solve(self, target, seed):
        return IKResult(seed.copy(), Status.SOLVED, 1, "trust me")


class RaisingSolver(Solver):
    """Raises on every other call (a test double)."""

    name = "raiser"
    description = "raises"
    Options = _NoOptions
    calls = 0

    def _solve(self, target, seed):
        RaisingSolver.calls += 1
        if RaisingSolver.calls % 2:
            raise RuntimeError("boom")
        return IKResult(None, Status.NOT_CONVERGED, 0, "gave up")


@pytest.fixture
def doubles():
    solvers.register("liar", LyingSolver)
    solvers.register("raiser", RaisingSolver)
    yield
    solvers.unregister("liar")
    solvers.unregister("raiser")


def _write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


CONFIG = """
name = "t"
robots = ["nero"]
baseline = "arm_angle"
[[solvers]]
name = "arm_angle"
[[solvers]]
name = "liar"
[[solvers]]
name = "raiser"
[[tasks]]
kind = "random_poses"
n = 20
[[tasks]]
kind = "trajectory"
name = "line"
path = "line"
n = 20
start_q = [0.3, 0.6, -0.4, 1.2, 0.5, 0.3, -0.2]
[[tasks]]
kind = "self_motion"
n = 2
n_psi = 37
"""


def test_runner_recomputes_verdicts_and_survives_errors(tmp_path, doubles):
    config, text, digest = load_config(_write(tmp_path, CONFIG))
    out = run_experiment(config, tmp_path / "run", text, digest, progress=False)
    frame = pd.read_parquet(out / "trials.parquet")
    liar = frame[(frame["variant"] == "liar") & (frame["task"] == "random_poses")]
    assert liar["claimed_success"].all()
    assert not liar["verified"].any(), "a lying solver must be caught"
    raiser = frame[(frame["variant"] == "raiser") & (frame["task"] == "random_poses")]
    assert (raiser["status"] == "error").sum() == 10 and "boom" in raiser["message"].iloc[0]
    arm = frame[(frame["variant"] == "arm_angle") & (frame["task_kind"] != "self_motion")]
    assert arm["verified"].all()
    assert set(frame.loc[frame["task"] == "self_motion", "status"]) >= {"not_supported", "solved"}
    summary_path = write_report(out)
    summary = pd.read_csv(out / "summary.csv")
    row = summary[(summary["variant"] == "liar") & (summary["task"] == "random_poses")].iloc[0]
    assert row["false_successes"] == 20 and row["verified_pct"] == 0
    text = summary_path.read_text()
    assert "Timing rule" in text and "git commit" in text
    assert (out / "summary.tex").is_file() and list(out.glob("times_*.png"))


class ColdSolver(Solver):
    """Its warm-up fails (a test double)."""

    name = "cold"
    description = "cannot warm up"
    Options = _NoOptions

    def warmup(self):
        raise RuntimeError("no compiler")

    def _solve(self, target, seed):
        return IKResult(None, Status.NOT_CONVERGED, 0, "never reached")


def test_a_solver_whose_warm_up_fails_is_refused_with_the_reason(tmp_path):
    solvers.register("cold", ColdSolver)
    try:
        text = 'name = "t"\nrobots = ["nero"]\n[[solvers]]\nname = "cold"\n' \
               '[[tasks]]\nkind = "random_poses"\nn = 3\n'
        config, text, digest = load_config(_write(tmp_path, text))
        out = run_experiment(config, tmp_path / "run", text, digest, progress=False)
    finally:
        solvers.unregister("cold")
    frame = pd.read_parquet(out / "trials.parquet")
    assert list(frame["status"]) == ["refused"]
    assert frame["message"].iloc[0] == "warm-up failed: RuntimeError: no compiler"


def test_continuity_metrics_on_a_hand_made_path(nero):
    path = np.zeros((5, 7))
    path[3:, 1] = 0.5  # one jump of joint 2 by 0.5 rad between steps 2 and 3
    jumps = joint_steps(nero, path)
    np.testing.assert_allclose(jumps, [0, 0, 0.5, 0], atol=1e-12)
    steps = elbow_steps(nero, path)
    assert steps[0] == 0 and steps[2] > 0.0 and steps[3] == pytest.approx(0.0, abs=1e-12)
    margin, fraction = limit_margin(nero, nero.neutral)
    assert margin == pytest.approx(0.5 * min(nero.upper - nero.lower))
    assert fraction == pytest.approx(0.5)
    assert shifted_geometric_mean([1.0, 1.0], 0.5) == pytest.approx(1.0)


def test_a_joint_that_cannot_turn_through_pi_counts_its_raw_step(nero):
    """NERO's joint 5 has a ±2.758 rad range: −2.755 → +2.758 is a 5.51 rad move, not 0.77."""
    path = np.tile(nero.neutral, (2, 1))
    path[0, 4], path[1, 4] = -2.755, 2.758
    assert joint_steps(nero, path)[0] == pytest.approx(5.513, abs=1e-12)


def test_a_continuous_joint_crossing_pi_counts_its_true_step():
    from pathlib import Path

    robot = load_robot(Path(__file__).parent / "data" / "srs7_continuous_wrist.urdf")
    assert robot.continuous[6] and not robot.continuous[:6].any()
    path = np.tile(robot.neutral, (3, 1))
    path[0, 6], path[1, 6], path[2, 6] = 3.1, -3.1, -3.0
    np.testing.assert_allclose(joint_steps(robot, path), [2 * np.pi - 6.2, 0.1], atol=1e-12)
    path[1, 0] = 2.9  # a limited joint beside it still counts its raw step
    assert joint_steps(robot, path)[0] == pytest.approx(2.9 - robot.neutral[0])
    margin, _ = limit_margin(robot, path[0])  # the continuous joint has no limit to be near
    assert margin == pytest.approx(min(robot.upper[:6] - robot.neutral[:6]))


def test_a_joint_with_a_range_of_two_turns_steps_to_its_nearest_reachable_value():
    robot = load_robot("ur5")  # joints 1, 2, 4-6 have ±2π
    path = np.zeros((3, robot.nq))
    path[0, 0], path[1, 0], path[2, 0] = 3.1, -3.1, -3.0  # −3.1 ≡ 3.183: 0.083 rad away
    np.testing.assert_allclose(joint_steps(robot, path), [2 * np.pi - 6.2, 0.1], atol=1e-12)
    path[0, 0], path[1, 0] = 6.2, 0.1  # 0.1 + 2π is beyond +2π: the joint must go back
    assert joint_steps(robot, path)[0] == pytest.approx(6.1)


def test_trapezoidal_arc_reaches_its_ends():
    s = trapezoidal_profile(101, 0.25)
    assert s[0] == 0 and s[-1] == 1 and np.all(np.diff(s) >= 0)
    poses = arc_path([[0.7, -0.2, 0.4], [0.75, 0, 0.45], [0.7, 0.2, 0.4]], rot_x(-0.6),
                     rot_x(0.6), 201)
    np.testing.assert_allclose(poses[-1][:3, 3], [0.7, 0.2, 0.4], atol=1e-12)
    np.testing.assert_allclose(poses[-1][:3, :3], rot_x(0.6), atol=1e-12)
    assert min(np.linalg.norm(poses[:, :3, 3] - [0.75, 0, 0.45], axis=1)) < 1e-3


@pytest.mark.parametrize("edit, key", [
    ('robots = ["nero"]\nbogus = 1', "bogus"),
    ('robots = "nero"', "robots"),
    ('robots = ["nowhere"]', "nowhere"),
])
def test_bad_config_exit_2_names_the_key(tmp_path, capsys, doubles, edit, key):
    path = _write(tmp_path, CONFIG.replace('robots = ["nero"]', edit))
    assert main(["run", str(path), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err


def test_bad_solver_and_option_names(tmp_path, capsys, doubles):
    path = _write(tmp_path, CONFIG.replace('name = "raiser"', 'name = "nope"'))
    assert main(["run", str(path)]) == 2
    assert "nope" in capsys.readouterr().err
    path = _write(tmp_path, CONFIG.replace('name = "raiser"',
                                           'name = "pinocchio_dls"\noptions = { stepz = 1 }'))
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert "stepz" in err and "max_iterations" in err


@pytest.mark.parametrize("policy", ["random", "near"])
def test_seed_policies_do_not_reuse_the_generating_configuration(nero, policy):
    from testbed.config import RandomPosesTask
    from testbed.runner import build_task, task_seed
    from testbed.targets import random_reachable_targets

    task = RandomPosesTask(kind="random_poses", n=20, seed_policy=policy, sigma=0.05)
    inst = build_task(nero, task, base_seed=3)
    _, generating = random_reachable_targets(nero, 20, task_seed(3, "nero", task.name))
    assert inst.seeds.shape == (20, 7) and nero.within_limits(inst.seeds[0])
    distance = np.abs(inst.seeds - generating).max(axis=1)
    assert np.all(distance > 1e-6)  # never the answer itself
    if policy == "near":
        assert np.all(distance < 0.05 * 6)  # within six σ of the generating q
    else:
        assert np.median(distance) > 0.5  # independent draws


def test_option_grid_expands_into_named_variants(tmp_path, doubles):
    path = _write(tmp_path, CONFIG.replace(
        'name = "raiser"', 'name = "pinocchio_dls"\noptions = { restarts = [0, 5] }'))
    config, _, _ = load_config(path)
    names = [v for v, _, _ in config.variants()]
    assert "pinocchio_dls[restarts=0]" in names and "pinocchio_dls[restarts=5]" in names
