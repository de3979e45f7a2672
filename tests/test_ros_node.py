"""The ROS 2 node over real DDS in one process (skipped without the 'ros' extra). Every wait
is on a condition with a generous deadline and every assertion is on a state (what was
received, the node's counts), never on a latency, so a loaded machine only makes it slower."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

os.environ["ROS_DOMAIN_ID"] = "73"  # this test's own domain
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
rclpy = pytest.importorskip("rclpy", reason="extra 'ros' (rclpy from PyPI) not installed")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray, String  # noqa: E402

from testbed import random_reachable_targets  # noqa: E402
from testbed.errors import TestbedError  # noqa: E402
from testbed.poses import rotation_to_quat  # noqa: E402
from testbed.robots import load_robot  # noqa: E402
from testbed.ros_bench import good_probe_targets  # noqa: E402
from testbed.ros_node import IKNode  # noqa: E402

DEADLINE = 60.0
"""s; a generous bound for any wait (conditions, not latencies, are asserted)."""


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    node = IKNode("nero", "arm_angle", parameters={"time_budget": 10.0})
    client = rclpy.create_node("ik_test_client")
    received, feasible = [], []
    client.create_subscription(JointState, "joint_states", received.append, 10)
    client.create_subscription(Float64MultiArray, "feasible_arm_angles", feasible.append, 10)
    pose_pub = client.create_publisher(PoseStamped, "target_pose", 10)
    psi_pub = client.create_publisher(Float64, "arm_angle", 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node.node)
    executor.add_node(client)
    # wait for discovery of both directions
    deadline = time.time() + DEADLINE
    while (pose_pub.get_subscription_count() == 0 or node.joint_pub.get_subscription_count() == 0) \
            and time.time() < deadline:
        executor.spin_once(timeout_sec=0.05)
    yield node, executor, pose_pub, psi_pub, received, feasible
    executor.shutdown()
    node.close()
    client.destroy_node()
    rclpy.shutdown()


def _pose_msg(target, base="base_link"):
    msg = PoseStamped()
    msg.header.frame_id = base
    w, x, y, z = rotation_to_quat(target[:3, :3])
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, target[:3, 3])
    msg.pose.orientation.w, msg.pose.orientation.x = float(w), float(x)
    msg.pose.orientation.y, msg.pose.orientation.z = float(y), float(z)
    return msg


def _wait(executor, received, count, timeout=DEADLINE):
    deadline = time.time() + timeout
    while len(received) < count and time.time() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return len(received) >= count


def test_target_gives_joint_state_whose_fk_is_the_target(ros):
    node, executor, pose_pub, _, received, feasible = ros
    targets, _ = random_reachable_targets(node.robot, 1, seed=3)
    pose_pub.publish(_pose_msg(targets[0]))
    assert _spin_until(executor, lambda: node.accepted == 1 and _answered(node, received,
                                                                          targets[0]))
    msg = received[-1]
    assert list(msg.name) == list(node.robot.joint_names)
    assert _wait(executor, feasible, 1) and len(feasible[-1].data) % 2 == 0


def test_arm_angle_moves_joints_in_the_null_space(ros):
    node, executor, _, psi_pub, received, feasible = ros
    assert node.target is not None
    intervals = np.reshape(feasible[-1].data, (-1, 2))
    lo, hi = max(intervals, key=lambda iv: iv[1] - iv[0])
    before = node.q.copy()
    accepted = node.accepted
    psi_pub.publish(Float64(data=float(lo + 0.4 * (hi - lo))))
    assert _spin_until(executor, lambda: node.accepted == accepted + 1)
    assert _spin_until(executor, lambda: received and np.array_equal(received[-1].position,
                                                                      node.q))
    after = np.array(received[-1].position)
    assert np.abs(after - before).max() > 1e-3
    assert np.abs(node.robot.fk(after) - node.target).max() < 1e-9


def test_malformed_messages_do_not_kill_the_node(ros):
    node, executor, pose_pub, psi_pub, received, _ = ros
    targets, _ = random_reachable_targets(node.robot, 1, seed=4)
    bad_nan = _pose_msg(targets[0])
    bad_nan.pose.position.x = math.nan
    bad_quat = _pose_msg(targets[0])
    bad_quat.pose.orientation.w = 2.0
    bad_frame = _pose_msg(targets[0], base="world")
    accepted, skipped, q = node.accepted, node.skipped, node.q.copy()
    for msg in (bad_nan, bad_quat, bad_frame):
        pose_pub.publish(msg)
    psi_pub.publish(Float64(data=math.nan))
    assert _spin_until(executor, lambda: node.skipped == skipped + 4)
    assert node.accepted == accepted and np.array_equal(node.q, q)  # all skipped, state kept
    pose_pub.publish(_pose_msg(targets[0]))
    assert _spin_until(executor, lambda: node.accepted == accepted + 1
                       and _answered(node, received, targets[0]))


def _spin_until(executor, condition, timeout=DEADLINE) -> bool:
    deadline = time.time() + timeout
    while not condition() and time.time() < deadline:
        executor.spin_once(timeout_sec=0.02)
    return bool(condition())


def _answered(node, received, target) -> bool:
    """Whether the last joint state received has ``target`` as its FK (the node also
    publishes its state at a fixed rate, so the answer is recognised by its pose)."""
    return bool(received) and np.abs(node.robot.fk(np.array(received[-1].position))
                                     - target).max() < 1e-6  # quaternion round trip


def test_description_is_latched_and_parses_with_the_loader(ros, tmp_path):
    """A subscriber that joins late still gets robot_description (transient-local)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile

    node, executor = ros[0], ros[1]
    late = rclpy.create_node("ik_test_late")
    got: list[String] = []
    late.create_subscription(String, "robot_description", got.append,
                             QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    executor.add_node(late)
    try:
        assert _spin_until(executor, lambda: bool(got))
    finally:
        executor.remove_node(late)
        late.destroy_node()
    urdf = tmp_path / "description.urdf"
    urdf.write_text(got[0].data)
    again = load_robot(urdf)
    assert again.joint_names == node.robot.joint_names and again.tip == node.robot.tip


def test_joint_states_are_published_at_a_fixed_rate_without_targets(ros):
    node, executor, *_, received, _ = ros
    start = len(received)
    assert _spin_until(executor, lambda: len(received) >= start + 3)
    assert all(np.array_equal(m.position, node.q) for m in received[start:start + 3])


def test_markers_follow_each_answer(ros):
    from visualization_msgs.msg import MarkerArray

    node, executor, pose_pub = ros[0], ros[1], ros[2]
    client = rclpy.create_node("ik_test_markers")
    markers: list[MarkerArray] = []
    client.create_subscription(MarkerArray, "arm_angle_markers", markers.append, 10)
    executor.add_node(client)
    try:
        assert _spin_until(executor, lambda: node.marker_pub.get_subscription_count() > 0)
        target = good_probe_targets(node.robot, 1, seed=5)[0]
        pose_pub.publish(_pose_msg(target))
        assert _spin_until(executor, lambda: bool(markers))
    finally:
        executor.remove_node(client)
        client.destroy_node()
    spaces = {m.ns: m for m in markers[-1].markers}
    assert {"target", "elbow_circle", "srs_points"} <= set(spaces)
    origin = spaces["target"].points[0]
    assert np.allclose([origin.x, origin.y, origin.z], target[:3, 3], atol=1e-9)


def test_only_the_newest_pending_target_is_solved(ros):
    """Targets that arrive while a solve runs replace each other (worker=False: the test
    plays the solver thread)."""
    node = IKNode("nero", "arm_angle", name="ik_stale", namespace=f"/stale_{os.getpid()}",
                  worker=False)
    try:
        probes = good_probe_targets(node.robot, 4)
        for target in probes:
            node.on_target(_pose_msg(target))
        assert node.solve_pending() and not node.solve_pending()
        assert (node.accepted, node.stale, node.skipped) == (1, 3, 0)
        assert np.abs(node.robot.fk(node.q) - probes[-1]).max() < 1e-9
        node.on_target(_pose_msg(np.diag([1.0, 1.0, 1.0, 1.0]) + np.eye(4, k=3) * 1e3))
        assert node.skipped == 1 and not node.solve_pending()  # beyond reach: never pending
    finally:
        node.close()


def test_every_solve_gets_the_time_budget(ros):
    node = IKNode("nero", "pinocchio_dls", name="ik_budget", namespace=f"/budget_{os.getpid()}",
                  parameters={"target_rate": 20.0}, worker=False)
    try:
        assert node.time_budget == pytest.approx(0.5 / 20.0)
        target = good_probe_targets(node.robot, 1)[0]
        result = node.solve_one(target, node.q)
        assert "elapsed_s" in result.info and "deadline_hit" in result.info  # a deadline ran
    finally:
        node.close()
    with pytest.raises(TestbedError, match="time_budget"):
        IKNode("nero", "arm_angle", name="ik_bad", parameters={"time_budget": math.inf})
