"""Reachability known, not guessed: every trajectory target classified reachable / unreachable
/ unknown before any solver runs, counted in its own column, marked in figures; default starts
away from singularities; a refused path suggests the fix."""

from __future__ import annotations

import textwrap
import warnings

import numpy as np
import pytest

import solvers
from testbed import load_robot
from testbed.errors import ConfigError
from testbed.runner import build_task
from testbed.tasks import TrajectorySpec
from testbed.tasks.reachability import classify_poses, counts
from testbed.verify import verify


def _circle(robot, radius: float, n: int = 60, start_q=None) -> TrajectorySpec:
    extra = {} if start_q is None else {"start_q": [float(v) for v in start_q]}
    return TrajectorySpec(kind="trajectory", name="circle", path="circle", radius=radius, n=n,
                          **extra)


def test_the_classes_agree_with_the_exact_solver_and_no_solver_verifies_an_unreachable_target(
        nero):
    """A 0.3 m circle around the mid-range pose of NERO leaves its reach: every target the
    geometry calls reachable is solved by arm_angle (verified by the harness), none of the
    unreachable ones by arm_angle or by DLS with 20 restarts."""
    inst = build_task(nero, _circle(nero, 0.3, start_q=nero.neutral), 0)
    found = counts(inst.reachability)
    assert found["reachable"] > 10 and found["unreachable"] > 10 and found["unknown"] == 0
    arm = solvers.make("arm_angle", nero)
    dls = solvers.make("pinocchio_dls", nero, restarts=20)
    for target, kind in zip(inst.targets, inst.reachability):
        answer = arm.solve(target, nero.neutral)
        solved = answer.q is not None and verify(nero, target, answer.q).success
        assert solved == (kind == "reachable")
        if kind == "unreachable":
            other = dls.solve(target, nero.neutral)
            assert other.q is None or not verify(nero, target, other.q).success


def test_joint_space_samples_are_reachable_where_their_configuration_is_within_limits(nero):
    beyond = np.array(nero.neutral)
    beyond[5] = nero.upper[5] + 0.3  # the path leaves joint 6's limit and comes back
    spec = TrajectorySpec(kind="trajectory", name="out_and_back", path="joints",
                          waypoints=[list(nero.neutral), list(beyond), list(nero.neutral)],
                          max_step=0.02)
    inst = build_task(nero, spec, 0)
    inside = np.array([nero.within_limits(q) for q in inst.extra["reference"]])
    assert (inst.reachability[inside] == "reachable").all() and (~inside).any()
    assert (inst.reachability[~inside] == classify_poses(nero, inst.targets[~inside])).all()


def test_a_robot_that_is_not_srs_has_unknown_pose_targets_and_reachable_joint_paths():
    panda = load_robot("panda")
    assert set(build_task(panda, _circle(panda, 0.05, n=20), 0).reachability) == {"unknown"}
    spec = TrajectorySpec(kind="trajectory", name="sweep", path="random_joints",
                          waypoint_count=2, max_step=0.05)
    assert set(build_task(panda, spec, 0).reachability) == {"reachable"}


@pytest.mark.parametrize("name", ["nero", "iiwa14", "hu2020"])
def test_default_starts_keep_away_from_singularities_and_the_circle_stays_reachable(name):
    """The default start bends the elbow (iiwa14's mid-range q4 = 0 is the straight,
    singular elbow) and keeps the wrist inside the reach by the circle's radius: the
    documented circle (r = 0.05 m, n = 200) is wholly reachable for seeds 0-9."""
    from testbed.tasks.trajectory import SINGULAR_MARGIN, srs_solver

    robot = load_robot(name)
    geometry = srs_solver(robot).geometry
    for seed in range(10):
        inst = build_task(robot, _circle(robot, 0.05, n=200), seed)
        elbow = abs(np.sin(inst.start[3] - geometry.q4_straight))
        assert elbow >= np.sin(SINGULAR_MARGIN) - 1e-12
        assert counts(inst.reachability)["unreachable"] == 0, (name, seed)


def _config(tmp_path, task: str):
    path = tmp_path / "config.toml"
    path.write_text(textwrap.dedent('''
        name = "reach"
        robots = ["nero"]
        [[solvers]]
        name = "arm_angle"
        [[tasks]]
        kind = "trajectory"
        name = "circle"
        path = "circle"
        ''') + task)
    return path


def test_a_path_whose_first_point_is_unreachable_is_refused_with_the_fix(tmp_path):
    from testbed.config import load_config

    with pytest.raises(ConfigError, match=r"tasks\[0\].*first point.*out of reach.*start_q.*"
                                          r"radius smaller than 2 m.*another seed"):
        load_config(_config(tmp_path, "radius = 2.0\n"))


def test_unreachable_points_are_warned_about_counted_and_marked(tmp_path, nero):
    import testbed
    from testbed.tasks.trajectory import ReachabilityWarning

    start = ", ".join(repr(float(v)) for v in nero.neutral)
    path = _config(tmp_path, f"radius = 0.3\nn = 60\nplane = \"xz\"\nstart_q = [{start}]\n")
    with pytest.warns(ReachabilityWarning, match=r"38 of 60 points .* unreachable on nero.*"
                                                 r"to avoid them choose start_q"):
        frame = testbed.run(path, out=tmp_path / "run").frame
    assert (frame["reachability"] == "unreachable").sum() == 38
    testbed.write_report(tmp_path / "run")
    summary = (tmp_path / "run" / "summary.csv").read_text().splitlines()
    header, row = summary[0].split(","), summary[1].split(",")
    values = dict(zip(header, row))
    assert values["unreachable"] == "38" and float(values["verified_pct"]) == 100.0
    assert float(values["verified_all_pct"]) == pytest.approx(100 * 22 / 60)
    assert values["failures"] == "0" and values["verified_unreachable"] == "0"
    text = (tmp_path / "run" / "summary.md").read_text()
    assert "**Unreachable targets**" in text
    assert (tmp_path / "run" / "trajectory_nero_circle.png").exists()


def test_the_documented_circle_has_no_unreachable_point_and_no_warning(tmp_path):
    from testbed.config import load_config

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_config(_config(tmp_path, "radius = 0.05\nn = 200\n"))
