"""ROS 2 bags that show the robot by themselves: written with ``export_bag``, read back with
rosbags, the tip frame composed from ``/tf`` (+ ``/tf_static``) equals the harness's FK of the
same joint state at every stamp, and the description parses with the project's loader
(skipped without the 'ros' extra)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="extra 'ros' (rosbags) not installed")

import solvers
from testbed import random_reachable_targets
from testbed.bag import export_bag, read_bag, run_track
from testbed.cli import main
from testbed.robots import load_robot
from testbed.ros_scene import compose

DATA = Path(__file__).parent / "data"
ROBOTS = ["nero", "iiwa14", str(DATA / "gen3_like.urdf")]
REPO = Path(__file__).resolve().parents[1]


def _links(urdf: str) -> set[str]:
    return {link.get("name") for link in ET.fromstring(urdf).iter("link")}


@pytest.mark.parametrize("name", ROBOTS, ids=["nero", "iiwa14", "gen3_like_urdf"])
def test_tf_of_every_stamp_composes_to_the_fk_of_its_joint_state(tmp_path, name):
    robot = load_robot(name)
    path = robot.random_q(np.random.default_rng(5), 30)
    path[7, 2] = np.nan  # a frame without joints is skipped, not written
    summary = export_bag(tmp_path / "path.mcap", robot, path, period=0.05)
    assert summary.frames == 29 and summary.skipped == 1
    bag = read_bag(summary.folder)

    assert bag.names == list(robot.joint_names)
    np.testing.assert_array_equal(bag.positions, np.delete(path, 7, axis=0))
    assert np.all(np.diff(bag.stamps) % 50_000_000 == 0) and bag.stamps[0] == 1_000_000_000
    assert set(bag.tf) == set(bag.stamps.tolist())  # a /tf message at every joint state
    for q, stamp in zip(bag.positions, bag.stamps):
        pose = compose(bag.tf[stamp] + bag.static, robot.base, robot.tip)
        fk = robot.fk(q)
        assert np.abs(pose[:3, 3] - fk[:3, 3]).max() <= 1e-9
        assert np.abs(pose[:3, :3] - fk[:3, :3]).max() <= 1e-9

    # latched description and static frames; frame names are the URDF's links
    assert bag.durability["/robot_description"] == ["TRANSIENT_LOCAL"]
    assert bag.durability["/tf"] == []
    if bag.static:
        assert bag.durability["/tf_static"] == ["TRANSIENT_LOCAL"]
    frames = {f for parent, child, _ in bag.static + bag.tf[bag.stamps[0]]
              for f in (parent, child)}
    assert frames == _links(robot.chain.urdf)
    assert bag.msgtypes["/tf"] == "tf2_msgs/msg/TFMessage"
    assert bag.msgtypes["/arm_angle_markers"] == "visualization_msgs/msg/MarkerArray"

    # the description parses with the project's loader into the same chain
    urdf = tmp_path / "description.urdf"
    urdf.write_text(bag.description)
    again = load_robot(urdf)
    assert (again.joint_names, again.base, again.tip) == (robot.joint_names, robot.base,
                                                          robot.tip)
    for q in robot.random_q(np.random.default_rng(6), 5):
        np.testing.assert_allclose(again.fk(q), robot.fk(q), atol=1e-12)
    assert "<visual>" in bag.description  # something to draw without mesh files


def test_iiwa14_and_gen3_fixed_tip_joint_is_static():
    """Robots whose tip hangs on a fixed joint put it in /tf_static, not /tf."""
    from testbed.ros_scene import FrameTree

    tree = FrameTree(load_robot("iiwa14"))
    assert [(e.parent, e.child) for e in tree.fixed] == [("link7", "flange")]
    assert len(tree.moving) == 7


def test_self_motion_bag_shows_the_elbow_moving_with_the_tip_still(tmp_path):
    nero = load_robot("nero")
    solver = solvers.make("arm_angle", nero)
    targets, qs = random_reachable_targets(nero, 1, seed=2)
    path = solver.self_motion(targets[0], np.linspace(-np.pi, np.pi, 61),
                              solver.branch_of(qs[0]))
    frames = np.isfinite(path).all(axis=1)
    assert frames.sum() >= 10
    summary = export_bag(tmp_path / "sweep", nero, path,
                         targets=np.repeat(targets[:1], len(path), axis=0))
    assert "elbow circle" in summary.markers
    bag = read_bag(summary.folder)
    stamps = sorted(bag.markers)
    assert len(stamps) == frames.sum()
    elbows, wrists = [], []
    for stamp, q in zip(stamps, path[frames]):
        markers = bag.markers[stamp]
        assert set(markers) == {"target", "elbow_circle", "shoulder_elbow_wrist", "srs_points",
                                "psi_label"}
        s, e, w = markers["srs_points"]
        np.testing.assert_allclose(e, nero.joint_placements(q)[3][:3, 3], atol=1e-12)
        np.testing.assert_allclose(markers["target"][0], targets[0][:3, 3], atol=1e-12)
        circle = markers["elbow_circle"]  # every point as far from S and W as the elbow
        np.testing.assert_allclose(np.linalg.norm(circle - s, axis=1), np.linalg.norm(e - s),
                                   atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(circle - w, axis=1), np.linalg.norm(e - w),
                                   atol=1e-9)
        elbows.append(e)
        wrists.append(w)
    assert np.ptp(np.array(wrists), axis=0).max() < 1e-9  # the wrist centre stays put
    assert np.ptp(np.array(elbows), axis=0).max() > 0.05  # the elbow visibly moves


def test_a_robot_that_is_not_srs_gets_target_markers_and_the_reason(tmp_path):
    robot = load_robot(DATA / "gen3_like.urdf")
    summary = export_bag(tmp_path / "g", robot, robot.random_q(np.random.default_rng(1), 3))
    assert "no arm angle" in summary.markers and "not S-R-S" in summary.markers
    bag = read_bag(summary.folder)
    assert all(set(m) == {"target"} for m in bag.markers.values())


def test_cli_exports_a_self_motion_sweep(tmp_path, capsys):
    out = tmp_path / "sweep.mcap"
    assert main(["export-bag", "--self-motion", "--robot", "iiwa14", "--seed", "1",
                 str(out)]) == 0
    printed = capsys.readouterr().out
    assert "/tf" in printed and "/robot_description" in printed
    bag = read_bag(tmp_path / "sweep")
    assert (tmp_path / "sweep" / "sweep.mcap").is_file() and len(bag.stamps) > 10
    assert np.all(np.diff(bag.stamps) % 20_000_000 == 0)  # the default period, 0.02 s


def test_run_track_has_the_targets_the_viewer_replays():
    run = REPO / "results" / "self_motion"
    if not (run / "trials.parquet").exists():
        pytest.skip("results/self_motion/trials.parquet is not in this checkout")
    robot, path, targets, what = run_track(run, "arm_angle")
    assert targets is not None, what
    finite = np.isfinite(path).all(axis=1)
    for q, target in zip(path[finite], targets[finite]):
        assert np.abs(robot.fk(q)[:3, 3] - target[:3, 3]).max() < 1e-6


def test_bad_arguments_are_one_line_errors(tmp_path):
    from testbed.errors import TestbedError

    nero = load_robot("nero")
    path = nero.random_q(np.random.default_rng(0), 2)
    with pytest.raises(TestbedError, match="period"):
        export_bag(tmp_path / "a", nero, path, period=float("nan"))
    with pytest.raises(TestbedError, match="path: expected shape"):
        export_bag(tmp_path / "b", nero, path[:, :3])
    with pytest.raises(TestbedError, match="targets: expected shape"):
        export_bag(tmp_path / "c", nero, path, targets=np.eye(4))
    (tmp_path / "d").mkdir()
    with pytest.raises(TestbedError, match="exists"):
        export_bag(tmp_path / "d.mcap", nero, path)


def test_the_documented_foxglove_layout_is_the_one_the_screenshot_uses():
    import json

    from testbed.foxglove_shot import layout_for

    documented = json.loads((REPO / "docs" / "foxglove_layout.json").read_text())
    assert documented == layout_for("base_link")
    panel = documented["configById"][documented["layout"]]
    assert panel["topics"]["/robot_description"]["visible"]
    assert panel["topics"]["/arm_angle_markers"]["visible"]
