"""The ROS 2 node survives a burst of hostile messages with every solver (real DDS, one process;
skipped without the 'ros' extra). Each node runs in its own namespace, so concurrent test runs on
the same host do not cross-talk.

Load-proof: every wait is on a condition with a generous deadline, assertions are on states
(counts, the published joints), the node's time budget is generous, and the good targets are
ones every solver reaches from the node's state without a budget (``good_probe_targets``:
near the mid-range pose, at the fixed-ψ baseline's arm angle). How the node fares under a
sustained hostile stream is measured, not tested: ``python -m testbed.ros_bench``."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

os.environ.setdefault("ROS_DOMAIN_ID", "73")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
rclpy = pytest.importorskip("rclpy", reason="extra 'ros' (rclpy from PyPI) not installed")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

import solvers  # noqa: E402
from testbed import load_robot  # noqa: E402
from testbed.poses import make_pose, rotation_to_quat  # noqa: E402
from testbed.ros_bench import good_probe_targets  # noqa: E402
from testbed.ros_node import IKNode  # noqa: E402
from testbed.verify import verify  # noqa: E402

SOLVERS = solvers.available()
GENEROUS = {"time_budget": 30.0}
"""The node's time budget per solve in these tests (s): far beyond any good target's need."""
DEADLINE = 120.0
"""s; a generous bound for any wait on a condition."""


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    yield
    rclpy.shutdown()


def _pose_msg(position, quat_wxyz, frame="base_link") -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
    w, x, y, z = map(float, quat_wxyz)
    msg.pose.orientation.w, msg.pose.orientation.x = w, x
    msg.pose.orientation.y, msg.pose.orientation.z = y, z
    return msg


def _hostile_poses(target) -> list[PoseStamped]:
    p, q = target[:3, 3], rotation_to_quat(target[:3, :3])
    nan, inf = math.nan, math.inf
    out = [_pose_msg([nan, 0, 0], q), _pose_msg([inf, 0, 0], q), _pose_msg([0, -inf, 0], q),
           _pose_msg(p, [nan, 0, 0, 0]), _pose_msg(p, [0, 0, 0, 0]), _pose_msg(p, [2, 0, 0, 0]),
           _pose_msg(p, [1, 1e-3, 0, 0]), _pose_msg(p, [inf, 0, 0, 0]),
           _pose_msg(p, q, frame="world"), _pose_msg(p, q, frame="x" * 10_000),
           _pose_msg([1.7e308, -1.7e308, 1.7e308], q)]
    for distance in (1e3, 1e100, 1e300, 2.0):  # rigid but out of reach: results, not errors
        out.append(_pose_msg([distance, 0.0, 0.3], q))
    return out


def _hostile_angles() -> list[Float64]:
    return [Float64(data=v) for v in (math.nan, math.inf, -math.inf, 1.7e308, -1.7e308, 1e15,
                                      123.0, -4.0)]


def _spin_until(executor, condition, timeout=DEADLINE) -> bool:
    deadline = time.time() + timeout
    while not condition() and time.time() < deadline:
        executor.spin_once(timeout_sec=0.02)
    return condition()


@pytest.mark.parametrize("name", SOLVERS)
def test_node_survives_a_burst_of_hostile_messages(ros, name):
    namespace = f"/hostile_{os.getpid()}_{name}"
    node = IKNode("nero", name, name=f"ik_{name}", namespace=namespace, parameters=GENEROUS)
    client = rclpy.create_node(f"client_{name}", namespace=namespace)
    received: list[JointState] = []
    client.create_subscription(JointState, "joint_states", received.append, 50)
    pose_pub = client.create_publisher(PoseStamped, "target_pose", 50)
    psi_pub = client.create_publisher(Float64, "arm_angle", 50)
    executor = SingleThreadedExecutor()
    executor.add_node(node.node)
    executor.add_node(client)
    try:
        assert _spin_until(executor, lambda: pose_pub.get_subscription_count() > 0
                           and node.joint_pub.get_subscription_count() > 0)
        robot = load_robot("nero")
        targets = good_probe_targets(robot, 2)
        good = _pose_msg(targets[0][:3, 3], rotation_to_quat(targets[0][:3, :3]))
        handled = 0

        def done() -> int:  # every message ends refused, solved (or not) or superseded
            return node.accepted + node.skipped + node.stale + (node._pending is not None)

        def burst(messages, publisher):
            nonlocal handled
            for chunk in range(0, len(messages), 10):  # within the subscription's queue depth
                for msg in messages[chunk:chunk + 10]:
                    publisher.publish(msg)
                handled += len(messages[chunk:chunk + 10])
                expected = handled
                assert _spin_until(executor, lambda n=expected: done() >= n
                                   and node._pending is None), \
                    f"{name}: the node stopped answering"

        burst(_hostile_poses(targets[0]), pose_pub)
        burst(_hostile_angles(), psi_pub)  # before any target: skipped
        start_q = node.q.copy()
        # nothing accepted: the fixed-rate joint states all show the start state
        assert node.accepted == 0 and np.array_equal(start_q, node.robot.neutral)
        assert all(np.array_equal(m.position, start_q) for m in received)
        for _ in range(1 if node.solver.deterministic else 5):  # random restarts may miss
            burst([good], pose_pub)
            if node.accepted:
                break
        assert node.accepted == 1, f"{name}: the good target was not answered"
        assert _spin_until(executor, lambda: any(_is(robot, m, targets[0]) for m in received))
        assert not np.array_equal(node.q, start_q)
        burst([*_hostile_poses(targets[0]), good], pose_pub)
        burst(_hostile_angles(), psi_pub)  # after a target: still skipped (or a valid move)
        second = _pose_msg(targets[1][:3, 3], rotation_to_quat(targets[1][:3, :3]))
        accepted = node.accepted
        for _ in range(1 if node.solver.deterministic else 5):
            burst([second], pose_pub)
            if node.accepted > accepted:
                break
        assert node.accepted > accepted, f"{name}: the second good target was not answered"
        assert _spin_until(executor, lambda: any(_is(robot, m, targets[1]) for m in received))
        assert np.all(np.isfinite(node.q)) and robot.within_limits(node.q, 1e-9)
        assert node.skipped >= len(_hostile_poses(targets[0])) * 2
    finally:
        executor.shutdown()
        node.close()
        client.destroy_node()


def _is(robot, msg: JointState, target) -> bool:
    """Whether a published joint state reaches ``target`` (the harness's verdict)."""
    return verify(robot, target, np.array(msg.position)).success


def test_far_rigid_target_is_skipped_not_fatal_for_mink(ros):
    """The issue's case: a mink node died on one target 1 km away."""
    if "mink" not in SOLVERS:
        pytest.skip("mink unavailable")
    node = IKNode("nero", "mink", name="ik_mink_far", namespace=f"/far_{os.getpid()}",
                  parameters=GENEROUS, worker=False)
    try:
        for distance in (1e3, 1e100):
            node.on_target(_pose_msg([distance, 0, 0], [1, 0, 0, 0]))
        assert node.skipped == 2 and node.accepted == 0 and not node.solve_pending()
        node.on_target(_pose_msg(*_as_msg_args(make_pose(translation=[0.3, 0.0, 0.4]))))
        assert node.solve_pending() and node.accepted + node.skipped == 3
    finally:
        node.close()


def _as_msg_args(pose):
    return pose[:3, 3], rotation_to_quat(pose[:3, :3])
