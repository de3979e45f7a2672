"""Every solver over the real URDF files the tests hold: a robot a library cannot handle is
refused when the solver is built (``check_robot``, with the reason), never answered with an
error on every solve."""

from __future__ import annotations

from pathlib import Path

import pytest

import solvers
from testbed import load_robot, random_reachable_targets
from testbed.errors import SolverError

DATA = Path(__file__).with_name("data")
ROBOTS = {  # label: (file, base, tip)
    "nero_vendor": (DATA / "nero_description.urdf", None, None),
    "nero_vendor_base_link": (DATA / "nero_description.urdf", "base_link", None),
    "gen3_like": (DATA / "gen3_like.urdf", None, None),
    "srs7_continuous_wrist": (DATA / "srs7_continuous_wrist.urdf", None, None),
    "sawyer_like": (DATA / "sawyer_like.urdf", None, "right_hand"),
}


@pytest.mark.parametrize("label", sorted(ROBOTS))
def test_no_solver_errors_per_solve_on_the_test_urdfs(label):
    path, base, tip = ROBOTS[label]
    robot = load_robot(path, base=base, tip=tip)
    targets, _ = random_reachable_targets(robot, 3, seed=0)
    errors, refused = {}, {}
    for name in solvers.available():
        try:
            solver = solvers.make(name, robot)
        except SolverError as exc:
            refused[name] = str(exc)
            continue
        for target in targets:
            result = solver.solve(target, robot.neutral, time_budget=0.2)
            if result.status.value == "error":
                errors.setdefault(name, result.message)
    assert not errors, errors
    assert all(len(reason) > 20 for reason in refused.values()), refused


def test_pink_refuses_a_tip_named_like_a_joint_with_the_reason():
    robot = load_robot(DATA / "sawyer_like.urdf", tip="right_hand")
    if "pink" not in solvers.available():
        pytest.skip(f"pink is not available here: {solvers.unavailable().get('pink')}")
    with pytest.raises(SolverError, match=r"pink looks frames up by name.*2 frames named "
                                          r"'right_hand' \(fixed joint, link"):
        solvers.make("pink", robot)


def test_drake_refuses_a_chain_based_at_a_link_named_world_with_the_fix():
    robot = load_robot(DATA / "nero_description.urdf")
    if "drake" not in solvers.available():
        pytest.skip(f"drake is not available here: {solvers.unavailable().get('drake')}")
    assert robot.base == "world"
    with pytest.raises(SolverError, match=r"reserves the link name 'world'.*base = "
                                          r"\"base_link\""):
        solvers.make("drake", robot)
    fixed = load_robot(DATA / "nero_description.urdf", base="base_link")
    target, _ = random_reachable_targets(fixed, 1, seed=1)
    assert solvers.make("drake", fixed).solve(target[0], fixed.neutral).status.value != "error"


def test_a_run_shows_the_refusal_not_error_rows(tmp_path):
    import testbed

    if "pink" not in solvers.available():
        pytest.skip(f"pink is not available here: {solvers.unavailable().get('pink')}")
    config = tmp_path / "config.toml"
    config.write_text(f'''name = "refusal"
robots = [{{ urdf = "{DATA / 'sawyer_like.urdf'}", tip = "right_hand", name = "sawyer" }}]
[[solvers]]
name = "pink"
[[tasks]]
kind = "random_poses"
n = 5
''')
    frame = testbed.run(config, out=tmp_path / "run").frame
    assert list(frame["status"]) == ["refused"]
    assert "frames named 'right_hand'" in frame["message"].iloc[0]


def test_the_sawyer_like_fixture_is_current():
    from tests.gripper_arm import PATH, urdf_text

    assert PATH.read_text() == urdf_text(), "regenerate: python -m tests.gripper_arm"
