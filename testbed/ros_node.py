"""ROS 2 node (rclpy from PyPI, extra ``ros``): IK from topics, null-space motion on command,
and what RViz needs to show the arm. Full description and commands: ``docs/ros.md``.

Topics (names relative to the node's namespace, except ``/tf`` and ``/tf_static``):

* ``target_pose`` (``geometry_msgs/PoseStamped``, subscribed): tip pose in the robot's base
  frame (``header.frame_id`` empty or equal to the base link), metres, unit quaternion.
* ``arm_angle`` (``std_msgs/Float64``, subscribed; arm-angle solvers only): move in the null
  space to this ψ (rad) with the end effector held at the last target, on the current branch.
* ``joint_states`` (``sensor_msgs/JointState``, published): joint names and positions (rad)
  after every answer or arm-angle move, and at ``publish_rate`` Hz in between.
* ``robot_description`` (``std_msgs/String``, published once, transient-local (latched)): the
  URDF of :func:`testbed.ros_scene.description_urdf`, for RViz's RobotModel and
  robot_state_publisher.
* ``feasible_arm_angles`` (``std_msgs/Float64MultiArray``, arm-angle solvers only): the current
  branch's feasible ψ intervals ``[lo1, hi1, lo2, hi2, ...]`` (rad), layout dim ``interval``.
* ``arm_angle_markers`` (``visualization_msgs/MarkerArray``, when the package is installed):
  the target's axes and, for an S-R-S arm, the elbow circle, S-E-W and a ψ label.
* ``/tf`` and ``/tf_static`` (``tf2_msgs/TFMessage``): only when ``tf2_msgs`` can be imported
  (a ROS installation; it is not on PyPI); otherwise run a robot_state_publisher beside it.

Targets: each message is checked in the subscription callback (frame, finite values, unit
quaternion within 1e-6, then normalised) and refused at once if its position lies beyond the
chain's reach bound (:func:`testbed.ros_scene.reach_bound`: provably unreachable, no solver
call). A target that passes is *pending*; a separate solver thread solves the newest pending
target from the last state with the solver's streaming tracker (``IKNode.solve_one``: one step
per target, continuing the recent motion) and a time budget (parameter ``time_budget`` in
seconds, default
``budget_fraction / target_rate``: a fraction of the expected message period), so targets
that arrive while a solve runs replace each other and only the newest is solved (the others
are counted in ``IKNode.stale``; arm-angle moves, handled in the callback, take turns with it on
the solver). An answer is published only if the harness verifies it
(Pinocchio FK and limits). Malformed, unreachable or failed targets (``Status.ERROR``: a peer
library's exception) and infeasible ψ are logged and counted in ``IKNode.skipped``; the node
keeps its last good state and never dies (an unexpected exception in a callback is logged as
an internal error). Discovery is limited to this host by default
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
"""

from __future__ import annotations

import inspect
import json
import math
import os
import threading
import time
from typing import Any

import numpy as np

import solvers
from testbed.errors import InvalidPoseError, TestbedError
from testbed.poses import make_pose, quat_to_rotation, rotation_to_quat
from testbed.robots import load_robot
from testbed.ros_scene import (
    FrameTree,
    arm_angle_scene,
    arm_angle_solver,
    description_urdf,
    reach_bound,
    scene_markers,
)
from testbed.verify import verify

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

DEFAULTS = {"target_rate": 2.0, "budget_fraction": 0.5, "time_budget": 0.0,
            "publish_rate": 10.0}
"""Node parameters with their defaults: ``target_rate`` (Hz, the expected rate of
``target_pose``), ``budget_fraction`` (of its period), ``time_budget`` (s; 0 = the fraction of
the period), ``publish_rate`` (Hz of ``joint_states`` between answers; 0 = on answers only)."""


TARGET_QUEUE = 100
"""Depth of the ``target_pose`` subscription: deep, so that a burst cannot push a good target
out of the middleware's queue before the (cheap) callback has checked it; stale targets are
dropped by the node itself, after the check."""
LOG_INTERVAL = 1.0
"""s; skipped messages of one topic are logged at most once per interval (with a count)."""


def _ros():
    try:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, String
    except ImportError as exc:
        raise TestbedError(f"the ROS 2 node needs rclpy and its messages (pip install "
                           f"'ik-testbed[ros]'): {exc}") from None
    return rclpy, PoseStamped, JointState, Float64, Float64MultiArray, MultiArrayDimension, \
        String


def _optional(module: str, name: str) -> Any:
    """A message class of an optional package (visualization_msgs, tf2_msgs), or None."""
    try:
        return getattr(__import__(module, fromlist=[name]), name)
    except ImportError:
        return None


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


def _parameter(name: str, value: Any) -> float:
    """A node parameter as a finite float ≥ 0, else a one-line :class:`TestbedError`."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and number >= 0):
        raise TestbedError(f"parameter {name}: expected a finite number ≥ 0, got {value!r}")
    return number


class IKNode:
    """The node's logic around an rclpy ``Node`` (``self.node``); :meth:`close` ends it.

    ``worker=False`` solves nothing by itself: pending targets are then solved by calling
    :meth:`solve_pending` (tests drive the node step by step this way)."""

    def __init__(self, robot: str = "nero", solver: str = "arm_angle",
                 options: dict[str, Any] | None = None, name: str = "ik_testbed",
                 namespace: str | None = None, parameters: dict[str, float] | None = None,
                 worker: bool = True) -> None:
        rclpy, _, JointState, _, Float64MultiArray, dimension, _ = _ros()
        self._JointState, self._Array, self._dimension = JointState, Float64MultiArray, dimension
        self._worker: threading.Thread | None = None
        self.time_budget = 0.0
        self.accepted = 0
        self.skipped = 0
        self.stale = 0
        self.node = rclpy.create_node(name, namespace=namespace)
        try:
            self._setup(robot, solver, options, parameters, name, worker)
        except BaseException:
            self.node.destroy_node()
            raise

    def _setup(self, robot: str, solver: str, options: dict[str, Any] | None,
               parameters: dict[str, float] | None, name: str, worker: bool) -> None:
        _, PoseStamped, JointState, Float64, Float64MultiArray, _, String = _ros()
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        unknown = set(parameters or {}) - set(DEFAULTS)
        if unknown:
            raise TestbedError(f"unknown node parameters {sorted(unknown)}; known: "
                               f"{', '.join(DEFAULTS)}")
        params = {"robot": robot, "solver": solver, "solver_options": json.dumps(options or {}),
                  **{k: float(v) for k, v in {**DEFAULTS, **(parameters or {})}.items()}}
        for key, value in params.items():
            self.node.declare_parameter(key, value)
        get = self.node.get_parameter
        rates = {k: _parameter(k, get(k).value) for k in DEFAULTS}
        if rates["target_rate"] <= 0 and rates["time_budget"] <= 0:
            raise TestbedError("parameter target_rate: expected > 0 (or give time_budget)")
        self.time_budget = rates["time_budget"] or rates["budget_fraction"] / rates["target_rate"]
        if not 0 < self.time_budget <= 3600:
            raise TestbedError(f"time budget {self.time_budget!r} s: expected 0 < budget ≤ 3600 "
                               "(parameters time_budget, budget_fraction, target_rate)")
        self.robot = load_robot(get("robot").value)
        self.solver = solvers.make(get("solver").value, self.robot,
                                   **json.loads(get("solver_options").value))
        self.solver.warmup()
        neutral = self.robot.neutral
        self._new_tracker(neutral).step(self.robot.fk(neutral))  # compiles the stream's kernels
        self.reach = reach_bound(self.robot)
        self.tree = FrameTree(self.robot)
        self._scene_solver = arm_angle_solver(self.robot)[0]  # markers, whatever the solver
        self.q = self.robot.neutral.copy()
        self.target: np.ndarray | None = None
        self.branch = None
        self._lock = threading.Lock()  # q, target, branch, counts, pending
        self._solver_lock = threading.Lock()  # the solvers' scratch buffers: one call at a time
        self._pending: np.ndarray | None = None
        self._tracker: Any = None  # the stream's tracker (solve_one)
        self._wake = threading.Event()
        self._stop = False
        self._logged: dict[tuple[str, str], tuple[float, int]] = {}

        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.joint_pub = self.node.create_publisher(JointState, "joint_states", 10)
        self.feasible_pub = self.node.create_publisher(Float64MultiArray, "feasible_arm_angles",
                                                       10)
        self.description_pub = self.node.create_publisher(String, "robot_description", latched)
        self.description_pub.publish(String(data=description_urdf(self.robot)))
        marker_array = _optional("visualization_msgs.msg", "MarkerArray")
        self._markers = _Markers(marker_array, self.robot.base) if marker_array else None
        self.marker_pub = self.node.create_publisher(marker_array, "arm_angle_markers", 10) \
            if marker_array else None
        tf_message = _optional("tf2_msgs.msg", "TFMessage")
        self._tf = _TF(tf_message) if tf_message else None
        self.tf_pub = self.node.create_publisher(tf_message, "/tf", 100) if tf_message else None
        if tf_message and self.tree.fixed:
            static = self.node.create_publisher(tf_message, "/tf_static", latched)
            static.publish(self._tf.message(self.tree.static_transforms(), self._now()))
        self.node.create_subscription(PoseStamped, "target_pose", self.on_target, TARGET_QUEUE)
        self.node.create_subscription(Float64, "arm_angle", self.on_arm_angle, 10)
        self.log = self.node.get_logger()
        if rates["publish_rate"] > 0:
            self.node.create_timer(1.0 / rates["publish_rate"], self.publish_joints)
        self._worker = threading.Thread(target=self._work, name=f"{name}_solver", daemon=True) \
            if worker else None
        if self._worker is not None:
            self._worker.start()

    # ------------------------------------------------------------------ publishing
    def _now(self):
        return self.node.get_clock().now().to_msg()

    def publish_joints(self) -> None:
        """Publish the current joint state (and ``/tf`` where tf2_msgs is installed)."""
        with self._lock:
            q = self.q.copy()
        msg = self._JointState()
        msg.header.stamp = self._now()
        msg.header.frame_id = self.robot.base
        msg.name = list(self.robot.joint_names)
        msg.position = [float(v) for v in q]
        self.joint_pub.publish(msg)
        if self._tf is not None:
            self.tf_pub.publish(self._tf.message(self.tree.transforms(q), msg.header.stamp))

    def _publish_answer(self, q: np.ndarray, target: np.ndarray) -> None:
        self.publish_joints()
        if self._markers is not None:
            scene = arm_angle_scene(self._scene_solver, q) if self._scene_solver else None
            self.marker_pub.publish(self._markers.message(scene_markers(target, scene),
                                                          self._now()))

    def _skip(self, topic: str, reason: str) -> None:
        """Count a skipped message and log it; at most one line per second per topic and kind
        of reason (its first words), which says how many of that kind were skipped without a
        line of their own since the last one."""
        now = time.monotonic()
        key = (topic, reason.split(":")[0].split("(")[0][:40])
        with self._lock:
            self.skipped += 1
            last, quiet = self._logged.get(key, (-math.inf, 0))
            if now - last < LOG_INTERVAL:
                self._logged[key] = (last, quiet + 1)
                return
            self._logged[key] = (now, 0)
        more = f" (and {quiet} more skipped without a line in the last " \
               f"{now - last:.1f} s)" if quiet else ""
        self.log.warning(f"{topic} skipped: {reason}{more}")

    # --------------------------------------------------------------------- targets
    def on_target(self, msg: Any) -> None:
        """Check a target (cheap) and make it the pending one; the solver thread solves it."""
        try:
            target = pose_from_msg(msg, self.robot.base)
            distance = math.hypot(*target[:3, 3])  # no overflow warning at 1e300
            if not distance <= self.reach:
                raise InvalidPoseError(f"out of reach: {distance:.3g} m from the base, the "
                                       f"chain reaches at most {self.reach:.3f} m")
        except TestbedError as exc:
            self._skip("target_pose", str(exc))
            return
        except Exception as exc:  # never let a callback kill the node
            self._skip("target_pose", f"internal error {type(exc).__name__}: {exc}")
            return
        with self._lock:
            if self._pending is not None:
                self.stale += 1
            self._pending = target
        self._wake.set()

    def solve_one(self, target: np.ndarray, seed: np.ndarray):
        """The one call that solves a target from the current state: one step of the node's
        streaming tracker (``solver.tracker``: for ``arm_angle`` the compiled online tracker,
        which continues the recent motion and flags every jump; for any other solver a
        warm-started solve within the time budget). The tracker is reset to ``seed`` whenever
        the node's state is not where the tracker left off (the first target, a rejected
        answer, an arm-angle move)."""
        tracker = self._tracker
        if tracker is None:
            tracker = self._tracker = self._new_tracker(seed)
        elif not np.array_equal(tracker.q, seed):
            tracker.reset(seed)
        return tracker.step(target)

    def _new_tracker(self, seed: np.ndarray) -> Any:
        """The solver's streaming tracker from ``seed``, with the node's time budget where the
        tracker takes one (the closed-form arm-angle tracker needs none)."""
        parameters = inspect.signature(self.solver.tracker).parameters.values()
        if any(p.name == "time_budget" or p.kind is p.VAR_KEYWORD for p in parameters):
            return self.solver.tracker(seed, time_budget=self.time_budget)
        return self.solver.tracker(seed)

    def solve_pending(self) -> bool:
        """Solve the newest pending target, if any, and publish a verified answer; returns
        whether there was one."""
        with self._lock:
            target, self._pending = self._pending, None
            seed = self.q.copy()
        if target is None:
            return False
        try:
            with self._solver_lock:
                self._answer(target, seed)
        except Exception as exc:  # never let a solve kill the node
            self._skip("target_pose", f"internal error {type(exc).__name__}: {exc}")
        return True

    def _answer(self, target: np.ndarray, seed: np.ndarray) -> None:
        try:
            result = self.solve_one(target, seed)
        except TestbedError as exc:
            self._skip("target_pose", str(exc))
            return
        if not verify(self.robot, target, result.q).success:
            self._skip("target_pose", f"{result.status.value} ({result.message})")
            return
        with self._lock:
            self.q, self.target = result.q, target
            self.branch = result.info.get("branch")
            self.accepted += 1
        self._publish_answer(result.q, target)
        if hasattr(self.solver, "feasible_intervals") and self.branch is not None:
            array = self._Array()
            intervals = self.solver.feasible_intervals(target).get(tuple(self.branch), [])
            array.data = [float(v) for pair in intervals for v in pair]
            array.layout.dim = [self._dimension(label="interval", size=len(intervals),
                                                stride=2)]
            self.feasible_pub.publish(array)

    def _work(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            if self._stop:
                return
            while self.solve_pending():
                pass

    # ------------------------------------------------------------------- arm angle
    def on_arm_angle(self, msg: Any) -> None:
        """Move in the null space to ψ = msg.data with the end effector held."""
        try:
            with self._solver_lock:
                self._on_arm_angle(msg)
        except Exception as exc:  # never let a callback kill the node
            self._skip("arm_angle", f"internal error {type(exc).__name__}: {exc}")

    def _on_arm_angle(self, msg: Any) -> None:
        psi = float(msg.data)
        with self._lock:
            target, branch = self.target, self.branch
        if target is None or not hasattr(self.solver, "branches") or branch is None:
            self._skip("arm_angle", "no target yet or not an arm-angle solver")
            return
        if not math.isfinite(psi):
            self._skip("arm_angle", "not finite")
            return
        psi = math.remainder(psi, 2 * math.pi)
        q = dict(self.solver.branches(target, psi, labels=True)).get(tuple(branch))
        if q is None or not verify(self.robot, target, q).success:
            self._skip("arm_angle", f"ψ = {psi:.4f} is infeasible on {branch}")
            return
        with self._lock:
            if self.target is not target:  # a new answer arrived meanwhile: it wins
                return
            self.q = q
            self.accepted += 1
        self._publish_answer(q, target)

    # ------------------------------------------------------------------------ end
    def close(self) -> None:
        """Stop the solver thread (after its current solve) and destroy the node."""
        self._stop = True
        self._wake.set()
        if self._worker is not None:
            self._worker.join(timeout=max(10.0, 2 * self.time_budget))
        self.node.destroy_node()


class _Markers:
    """MarkerSpec → visualization_msgs/MarkerArray (rclpy classes)."""

    def __init__(self, marker_array: Any, frame: str) -> None:
        from geometry_msgs.msg import Point
        from std_msgs.msg import ColorRGBA
        from visualization_msgs.msg import Marker

        self._array, self._marker, self._point, self._rgba = marker_array, Marker, Point, \
            ColorRGBA
        self.frame = frame

    def message(self, specs, stamp) -> Any:
        out = self._array()
        for spec in specs:
            m = self._marker()
            m.header.stamp, m.header.frame_id = stamp, self.frame
            m.ns, m.id, m.type, m.action = spec.ns, spec.id, getattr(self._marker, spec.kind), \
                self._marker.ADD
            m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, spec.position)
            m.pose.orientation.w = 1.0
            m.scale.x, m.scale.y, m.scale.z = map(float, spec.scale)
            m.color = self._rgba(**dict(zip("rgba", map(float, spec.rgba))))
            m.points = [self._point(x=float(x), y=float(y), z=float(z)) for x, y, z in spec.points]
            if spec.colors is not None:
                m.colors = [self._rgba(**dict(zip("rgba", map(float, c)))) for c in spec.colors]
            m.text = spec.text
            out.markers.append(m)
        return out


class _TF:
    """FrameTree edges → tf2_msgs/TFMessage (rclpy classes; a ROS installation only)."""

    def __init__(self, tf_message: Any) -> None:
        from geometry_msgs.msg import TransformStamped

        self._message, self._stamped = tf_message, TransformStamped

    def message(self, edges, stamp) -> Any:
        out = self._message()
        for edge, matrix in edges:
            t = self._stamped()
            t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, edge.parent, edge.child
            t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = \
                map(float, matrix[:3, 3])
            w, x, y, z = map(float, rotation_to_quat(matrix[:3, :3]))
            r = t.transform.rotation
            r.w, r.x, r.y, r.z = w, x, y, z
            out.transforms.append(t)
        return out


def run_node(robot: str, solver: str, options: dict[str, Any],
             parameters: dict[str, float] | None = None) -> None:
    """``ik-testbed ros-node``: spin until interrupted."""
    rclpy = _ros()[0]
    rclpy.init()
    from rclpy.executors import ExternalShutdownException

    node = None
    try:
        node = IKNode(robot, solver, options, parameters=parameters)
        extras = ", arm_angle_markers" if node.marker_pub else ""
        tf = "/tf" if node.tf_pub else "no /tf (tf2_msgs is not installed: run a " \
            "robot_state_publisher on robot_description + joint_states)"
        node.log.info(f"ready: {node.robot.name} with {node.solver.name}, time budget "
                      f"{node.time_budget * 1e3:.3g} ms per target; topics target_pose, "
                      f"arm_angle → joint_states, robot_description, feasible_arm_angles"
                      f"{extras}; {tf}")
        rclpy.spin(node.node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # SIGTERM shut the context down: spin then ends with an RCLError, a clean stop
    finally:
        if node is not None:
            node.close()
        if rclpy.ok():
            rclpy.shutdown()
