"""ROS 2 node (rclpy from PyPI, extra ``ros``): IK from topics, null-space motion on command.

Topics (names relative to the node's namespace):

* ``target_pose`` (``geometry_msgs/PoseStamped``, subscribed): tip pose in the robot's base
  frame (``header.frame_id`` empty or equal to the base link), metres, unit quaternion. Each
  valid message is solved from the last joint state; a verified answer is published.
* ``arm_angle`` (``std_msgs/Float64``, subscribed; arm-angle solvers only): move in the null
  space to this ψ (rad) with the end effector held at the last target, on the current branch.
* ``joint_states`` (``sensor_msgs/JointState``, published): the robot's joint names, positions
  in radians, after every accepted solve or arm-angle move.
* ``feasible_arm_angles`` (``std_msgs/Float64MultiArray``, published with each accepted target,
  arm-angle solvers only): the feasible ψ intervals of the current branch as
  ``[lo1, hi1, lo2, hi2, ...]`` (rad), layout dimension ``interval``.

A malformed message (NaN, infinite or non-unit quaternion, wrong frame), an unreachable target,
a solver failure (``Status.ERROR``: a peer library's exception, with its message) or an
infeasible ψ is logged and skipped: the node keeps its last good state and never dies; an
unexpected exception in a callback is logged as an internal error and skipped too. The counts
are kept in ``IKNode.accepted`` and ``IKNode.skipped``. A quaternion within 1e-6 of unit norm
is normalised before use, so the target meets the rigid-transform contract of
:mod:`testbed.poses` to round-off.
Discovery is limited to this host by default (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

import solvers
from testbed.errors import InvalidPoseError, TestbedError
from testbed.poses import make_pose, quat_to_rotation
from testbed.robots import load_robot
from testbed.verify import verify

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _ros():
    try:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
    except ImportError as exc:
        raise TestbedError(f"the ROS 2 node needs rclpy and its messages (pip install "
                           f"'ik-testbed[ros]'): {exc}") from None
    return rclpy, PoseStamped, JointState, Float64, Float64MultiArray, MultiArrayDimension


def pose_from_msg(msg: Any, base: str) -> np.ndarray:
    """4×4 target of a PoseStamped; :class:`InvalidPoseError` with the reason if it is
    malformed (frame, non-finite value, quaternion not of unit norm within 1e-6)."""
    frame = msg.header.frame_id
    if frame not in ("", base):
        raise InvalidPoseError(f"frame_id {frame[:60]!r} is not the robot's base {base!r}")
    p, o = msg.pose.position, msg.pose.orientation
    values = [p.x, p.y, p.z, o.w, o.x, o.y, o.z]
    if not all(math.isfinite(v) for v in values):
        raise InvalidPoseError("pose contains NaN or infinite values")
    norm = math.sqrt(o.w**2 + o.x**2 + o.y**2 + o.z**2)
    if not abs(norm - 1.0) <= 1e-6:
        raise InvalidPoseError(f"quaternion is not unit (norm {norm:.6g})")
    quat = np.array([o.w, o.x, o.y, o.z]) / norm
    return make_pose(quat_to_rotation(quat), [p.x, p.y, p.z])


class IKNode:
    """The node's logic around an rclpy ``Node`` (``self.node``)."""

    def __init__(self, robot: str = "nero", solver: str = "arm_angle",
                 options: dict[str, Any] | None = None, name: str = "ik_testbed",
                 namespace: str | None = None) -> None:
        rclpy, PoseStamped, JointState, Float64, Float64MultiArray, _ = _ros()
        self._JointState, self._Array = JointState, Float64MultiArray
        self.accepted = 0
        self.skipped = 0
        self.node = rclpy.create_node(name, namespace=namespace)
        params = {"robot": robot, "solver": solver, "solver_options": json.dumps(options or {})}
        for key, value in params.items():
            self.node.declare_parameter(key, value)
        get = self.node.get_parameter
        self.robot = load_robot(get("robot").value)
        self.solver = solvers.make(get("solver").value, self.robot,
                                   **json.loads(get("solver_options").value))
        self.solver.warmup()
        self.q = self.robot.neutral.copy()
        self.target: np.ndarray | None = None
        self.branch = None
        self.joint_pub = self.node.create_publisher(JointState, "joint_states", 10)
        self.feasible_pub = self.node.create_publisher(Float64MultiArray, "feasible_arm_angles",
                                                       10)
        self.node.create_subscription(PoseStamped, "target_pose", self.on_target, 10)
        self.node.create_subscription(Float64, "arm_angle", self.on_arm_angle, 10)
        self.log = self.node.get_logger()

    def publish_joints(self) -> None:
        msg = self._JointState()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.robot.base
        msg.name = list(self.robot.joint_names)
        msg.position = [float(v) for v in self.q]
        self.joint_pub.publish(msg)

    def _skip(self, topic: str, reason: str) -> None:
        self.skipped += 1
        self.log.warning(f"{topic} skipped: {reason}")

    def on_target(self, msg: Any) -> None:
        """Solve a target from the last state; publish if the answer verifies."""
        try:
            self._on_target(msg)
        except Exception as exc:  # never let a callback kill the node
            self._skip("target_pose", f"internal error {type(exc).__name__}: {exc}")

    def _on_target(self, msg: Any) -> None:
        try:
            target = pose_from_msg(msg, self.robot.base)
            result = self.solver.solve(target, self.q)
        except TestbedError as exc:
            self._skip("target_pose", str(exc))
            return
        if not verify(self.robot, target, result.q).success:
            self._skip("target_pose", f"{result.status.value} ({result.message})")
            return
        self.q, self.target = result.q, target
        self.branch = result.info.get("branch")
        self.accepted += 1
        self.publish_joints()
        if hasattr(self.solver, "feasible_intervals") and self.branch is not None:
            array = self._Array()
            intervals = self.solver.feasible_intervals(target).get(tuple(self.branch), [])
            array.data = [float(v) for pair in intervals for v in pair]
            _, _, _, _, _, dimension = _ros()
            array.layout.dim = [dimension(label="interval", size=len(intervals), stride=2)]
            self.feasible_pub.publish(array)

    def on_arm_angle(self, msg: Any) -> None:
        """Move in the null space to ψ = msg.data with the end effector held."""
        try:
            self._on_arm_angle(msg)
        except Exception as exc:  # never let a callback kill the node
            self._skip("arm_angle", f"internal error {type(exc).__name__}: {exc}")

    def _on_arm_angle(self, msg: Any) -> None:
        psi = float(msg.data)
        if self.target is None or not hasattr(self.solver, "branches") or self.branch is None:
            self._skip("arm_angle", "no target yet or not an arm-angle solver")
            return
        if not math.isfinite(psi):
            self._skip("arm_angle", "not finite")
            return
        psi = math.remainder(psi, 2 * math.pi)
        q = dict(self.solver.branches(self.target, psi, labels=True)).get(tuple(self.branch))
        if q is None or not verify(self.robot, self.target, q).success:
            self._skip("arm_angle", f"ψ = {psi:.4f} is infeasible on {self.branch}")
            return
        self.q = q
        self.accepted += 1
        self.publish_joints()


def run_node(robot: str, solver: str, options: dict[str, Any]) -> None:
    """``ik-testbed ros-node``: spin until interrupted."""
    rclpy = _ros()[0]
    rclpy.init()
    from rclpy.executors import ExternalShutdownException

    node = None
    try:
        node = IKNode(robot, solver, options)
        node.log.info(f"ready: {node.robot.name} with {node.solver.name}; topics target_pose, "
                      "arm_angle → joint_states, feasible_arm_angles")
        rclpy.spin(node.node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
