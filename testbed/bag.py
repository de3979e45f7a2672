"""ROS 2 bags (rosbag2 folder, MCAP storage) that a visualiser shows by themselves: the robot,
its frames, its joints and the arm angle, written with ``rosbags`` (extra ``ros``; no ROS
installation needed). Foxglove opens ``OUT/OUT.mcap``; ``ros2 bag play OUT`` replays it to RViz.

Topics of ``export_bag(out, robot, path, ...)`` (message layouts of ROS 2 Humble, identical in
Jazzy and Kilted):

* ``/robot_description`` (``std_msgs/String``): :func:`testbed.ros_scene.description_urdf`,
  once at the first stamp, offered as transient-local (latched) in the bag's QoS metadata.
* ``/tf_static`` (``tf2_msgs/TFMessage``): every fixed joint's transform, once, transient-local
  (only when the chain has fixed joints).
* ``/tf`` (``tf2_msgs/TFMessage``): every moving link's ``transform_child_to_parent`` at every
  frame, from the harness's Pinocchio FK (:class:`testbed.ros_scene.FrameTree`); frame names
  are the URDF's link names.
* ``/joint_states`` (``sensor_msgs/JointState``): positions in radians, URDF joint names.
* ``/arm_angle_markers`` (``visualization_msgs/MarkerArray``): the target's axes, and for an
  (near-)S-R-S arm the elbow circle, the S-E-W triangle, the S/E/W points and a ψ label
  (:func:`testbed.ros_scene.scene_markers`), in the base frame.

Frame ``k`` of the path is stamped ``start + k · period`` seconds (message header stamps and bag
receive times alike); frames with a non-finite joint are skipped and counted. Stamps are not 0
(tf2 reads a zero stamp as "latest"), so a bag replayed to RViz needs ``--clock`` and
``use_sim_time``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from testbed.errors import TestbedError
from testbed.poses import quat_to_rotation, rotation_to_quat
from testbed.robots import Robot
from testbed.ros_scene import (
    FrameTree,
    MarkerSpec,
    arm_angle_scene,
    arm_angle_solver,
    description_urdf,
    scene_markers,
)

TOPIC = "/joint_states"
TOPICS = {"description": "/robot_description", "tf_static": "/tf_static", "tf": "/tf",
          "joints": TOPIC, "markers": "/arm_angle_markers"}
MSG_TYPES = {"/robot_description": "std_msgs/msg/String",
             "/tf_static": "tf2_msgs/msg/TFMessage", "/tf": "tf2_msgs/msg/TFMessage",
             TOPIC: "sensor_msgs/msg/JointState",
             "/arm_angle_markers": "visualization_msgs/msg/MarkerArray"}
LATCHED = ("/robot_description", "/tf_static")


@dataclass(frozen=True)
class BagSummary:
    """What :func:`export_bag` wrote.

    Attributes:
        folder: the rosbag2 folder. frames: frames written. skipped: frames with a non-finite
        joint (not written). topics: the topics written. markers: which markers and why not
        the arm-angle ones, in words.
    """

    folder: Path
    frames: int
    skipped: int
    topics: tuple[str, ...]
    markers: str

    def describe(self) -> str:
        """One line for the CLI."""
        skipped = f", {self.skipped} frames without joints skipped" if self.skipped else ""
        return (f"{self.frames} frames{skipped}; topics {', '.join(self.topics)}; "
                f"markers: {self.markers}")


def _typestore():
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # optional extra "ros"
        raise TestbedError(f"export-bag needs the 'rosbags' package (pip install "
                           f"'ik-testbed[ros]'): {exc}") from None
    return get_typestore(Stores.ROS2_HUMBLE)


def export_bag(out: str | Path, robot: Robot, path: NDArray[np.float64], period: float = 0.02,
               targets: NDArray[np.float64] | None = None, start: float = 1.0,
               arm_angle_markers: bool = True) -> BagSummary:
    """Write ``path`` (n, nq) of ``robot`` as a bag a visualiser shows by itself (module
    docstring); returns what was written.

    ``out``: ``OUT.mcap`` or ``OUT``; the folder ``OUT`` must not exist. ``targets``: (n, 4, 4)
    the target of each frame (``transform_tip_to_base``), default the FK of the frame's joints.
    ``arm_angle_markers``: draw the arm angle when the robot is (near-)S-R-S. Bad arguments
    and a folder that cannot be written raise :class:`TestbedError`."""
    store = _typestore()
    from rosbags.rosbag2 import WriterError

    out = Path(out)
    folder = out.with_suffix("") if out.suffix == ".mcap" else out
    if folder.exists():
        raise TestbedError(f"{folder} exists; rosbag2 writes a new folder")
    for name, value in (("period", period), ("start", start)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise TestbedError(f"{name}: expected a finite number of seconds > 0, got "
                               f"{value!r}")
    rows = np.asarray(path, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != robot.nq:
        raise TestbedError(f"path: expected shape (n, {robot.nq}), got {rows.shape}")
    if targets is not None:
        targets = np.asarray(targets, dtype=np.float64)
        if targets.shape != (len(rows), 4, 4):
            raise TestbedError(f"targets: expected shape ({len(rows)}, 4, 4), got "
                               f"{targets.shape}")
    solver, why_not = arm_angle_solver(robot) if arm_angle_markers else (None, "not asked")
    markers = "target axes" + (", elbow circle, S-E-W, ψ label" if solver else
                               f" only (no arm angle: {why_not})")
    try:
        frames, topics = _write(folder, robot, rows, targets, period, start, solver, store)
    except (OSError, WriterError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise TestbedError(f"{folder}: cannot write the bag ({reason})") from None
    return BagSummary(folder, frames, len(rows) - frames, topics, markers)


def run_track(run_dir: str | Path, variant: str | None = None, task: str | None = None,
              robot_of: Callable[[str], Robot] | None = None
              ) -> tuple[Robot, NDArray[np.float64], NDArray[np.float64] | None, str]:
    """(robot, joints (n, nq), targets (n, 4, 4) or None, description) of a run's trajectory
    or self-motion block (:func:`testbed.simulate.trajectory_path` chooses it): the track the
    viewer's replay shows, NaN rows where the solver gave no joints. The targets are those the
    run stored (or, for tables without them, the replay's rebuilt from the run's config and
    checked against the answers: :func:`testbed.viewer.replay.load_tracks`); None, and said in
    the description, when they cannot be had (the markers then show the FK of each frame).
    ``robot_of(robot_id)`` gives the run's robot (the CLI rebuilds it from the URDF copy the
    run stored); by default the id is loaded as a built-in name or path."""
    from testbed.robots import load_robot
    from testbed.simulate import trajectory_path
    from testbed.viewer.replay import load_tracks

    robot_name, variant_name, task_name, path = trajectory_path(run_dir, variant, task)
    robot = (robot_of or load_robot)(robot_name)
    what = f"{robot_name} {task_name} {variant_name}"
    for track in load_tracks(run_dir, robot, robot_name):
        answered = np.isfinite(track.q).all(axis=1)
        if not (track.label.startswith(f"{task_name} · {variant_name}")
                and np.array_equal(track.q[answered], path)):
            continue
        if track.target_note.startswith(("targets stored", "targets rebuilt")):
            return robot, track.q, track.targets, what
        return robot, track.q, None, f"{what}; target markers at the FK of each frame: " \
                                     f"{track.target_note}"
    return robot, path, None, f"{what}; target markers at the FK of each frame"


class _Messages:
    """Builders of the bag's messages from a rosbags typestore (every field given)."""

    def __init__(self, store) -> None:
        self.store = store
        self.t = store.types

    def serialize(self, message, topic: str) -> bytes:
        return self.store.serialize_cdr(message, MSG_TYPES[topic])

    def header(self, stamp_ns: int, frame: str):
        time = self.t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                     nanosec=stamp_ns % 10**9)
        return self.t["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def transform(self, parent: str, child: str, matrix: NDArray, stamp_ns: int):
        w, x, y, z = rotation_to_quat(matrix[:3, :3])
        g = "geometry_msgs/msg/"
        transform = self.t[g + "Transform"](
            translation=self.t[g + "Vector3"](*map(float, matrix[:3, 3])),
            rotation=self.t[g + "Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w)))
        return self.t[g + "TransformStamped"](header=self.header(stamp_ns, parent),
                                              child_frame_id=child, transform=transform)

    def tf(self, edges, stamp_ns: int):
        return self.t["tf2_msgs/msg/TFMessage"](
            transforms=[self.transform(e.parent, e.child, m, stamp_ns) for e, m in edges])

    def joints(self, robot: Robot, q: NDArray, stamp_ns: int):
        return self.t["sensor_msgs/msg/JointState"](
            header=self.header(stamp_ns, robot.base), name=list(robot.joint_names),
            position=q.copy(), velocity=np.zeros(0), effort=np.zeros(0))

    def marker(self, spec: MarkerSpec, frame: str, stamp_ns: int):
        g, t = "geometry_msgs/msg/", self.t
        marker_t = t["visualization_msgs/msg/Marker"]
        rgba = t["std_msgs/msg/ColorRGBA"]
        pose = t[g + "Pose"](position=t[g + "Point"](*map(float, spec.position)),
                             orientation=t[g + "Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        empty = np.zeros(0, dtype=np.uint8)
        return marker_t(
            header=self.header(stamp_ns, frame), ns=spec.ns, id=spec.id,
            type=getattr(marker_t, spec.kind), action=marker_t.ADD, pose=pose,
            scale=t[g + "Vector3"](*map(float, spec.scale)), color=rgba(*map(float, spec.rgba)),
            lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
            points=[t[g + "Point"](*map(float, p)) for p in spec.points],
            colors=[] if spec.colors is None else [rgba(*map(float, c)) for c in spec.colors],
            texture_resource="",
            texture=t["sensor_msgs/msg/CompressedImage"](header=self.header(0, ""), format="",
                                                         data=empty),
            uv_coordinates=[], text=spec.text, mesh_resource="",
            mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=empty),
            mesh_use_embedded_materials=False)

    def markers(self, specs: list[MarkerSpec], frame: str, stamp_ns: int):
        return self.t["visualization_msgs/msg/MarkerArray"](
            markers=[self.marker(s, frame, stamp_ns) for s in specs])


def _latched_qos():
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    infinite = QosTime(sec=9223372036, nsec=854775807)  # rmw's "infinite" duration
    return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                infinite, infinite, QosLiveliness.AUTOMATIC, infinite, False)]


def _write(folder: Path, robot: Robot, rows: NDArray, targets: NDArray | None, period: float,
           start: float, solver, store) -> tuple[int, tuple[str, ...]]:
    """Write the bag (see :func:`export_bag`); (frames written, topics)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    build = _Messages(store)
    tree = FrameTree(robot)
    static = tree.static_transforms()
    topics = [t for t in MSG_TYPES if t != "/tf_static" or static]
    start_ns = round(start * 1e9)
    frames = 0
    with Writer(folder, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = {t: writer.add_connection(t, MSG_TYPES[t], typestore=store,
                                         offered_qos_profiles=_latched_qos() if t in LATCHED
                                         else ())
                for t in topics}

        def put(topic: str, message, stamp_ns: int) -> None:
            writer.write(conn[topic], stamp_ns, build.serialize(message, topic))

        put("/robot_description", store.types["std_msgs/msg/String"](
            data=description_urdf(robot)), start_ns)
        if static:
            put("/tf_static", build.tf(static, start_ns), start_ns)
        for k, q in enumerate(rows):
            if not np.all(np.isfinite(q)):
                continue
            stamp_ns = start_ns + round(k * period * 1e9)
            put(TOPIC, build.joints(robot, q, stamp_ns), stamp_ns)
            put("/tf", build.tf(tree.transforms(q), stamp_ns), stamp_ns)
            target = robot.fk(q) if targets is None else targets[k]
            scene = arm_angle_scene(solver, q) if solver is not None else None
            put("/arm_angle_markers",
                build.markers(scene_markers(target, scene), robot.base, stamp_ns), stamp_ns)
            frames += 1
    return frames, tuple(topics)


@dataclass
class BagContents:
    """A bag read back by :func:`read_bag` (stamps in ns, transforms ``child_to_parent``).

    Attributes:
        description: the ``/robot_description`` text ("" if absent).
        durability: per topic, the durability names of its offered QoS profiles.
        static: ``(parent, child, 4×4)`` of ``/tf_static``.
        tf: per ``/tf`` message stamp, its ``(parent, child, 4×4)`` edges.
        names, positions, stamps: ``/joint_states`` names, (n, nq) positions, (n,) stamps.
        markers: per ``/arm_angle_markers`` stamp, ``{namespace: (n, 3) points}``.
        msgtypes: per topic, its message type.
    """

    description: str = ""
    durability: dict[str, list[str]] = field(default_factory=dict)
    static: list[tuple[str, str, NDArray]] = field(default_factory=list)
    tf: dict[int, list[tuple[str, str, NDArray]]] = field(default_factory=dict)
    names: list[str] = field(default_factory=list)
    positions: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    stamps: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    markers: dict[int, dict[str, NDArray]] = field(default_factory=dict)
    msgtypes: dict[str, str] = field(default_factory=dict)


def _matrix(transform) -> NDArray[np.float64]:
    r, p = transform.rotation, transform.translation
    out = np.eye(4)
    out[:3, :3] = quat_to_rotation([r.w, r.x, r.y, r.z])
    out[:3, 3] = p.x, p.y, p.z
    return out


def _edges(message) -> list[tuple[str, str, NDArray]]:
    return [(t.header.frame_id, t.child_frame_id, _matrix(t.transform))
            for t in message.transforms]


def read_bag(folder: str | Path) -> BagContents:
    """Every topic of a bag written by :func:`export_bag` (message stamps from the headers)."""
    from rosbags.highlevel import AnyReader

    store = _typestore()
    out = BagContents()
    positions, stamps = [], []
    with AnyReader([Path(folder)], default_typestore=store) as reader:
        for connection in reader.connections:
            out.msgtypes[connection.topic] = connection.msgtype
            qos = getattr(connection.ext, "offered_qos_profiles", ()) or ()
            out.durability[connection.topic] = [p.durability.name for p in qos]
        for connection, timestamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            topic = connection.topic
            if topic == "/robot_description":
                out.description = message.data
            elif topic == "/tf_static":
                out.static.extend(_edges(message))
            elif topic == "/tf":
                stamp = message.transforms[0].header.stamp
                out.tf[stamp.sec * 10**9 + stamp.nanosec] = _edges(message)
            elif topic == TOPIC:
                out.names = list(message.name)
                positions.append(np.asarray(message.position, dtype=float))
                stamps.append(message.header.stamp.sec * 10**9 + message.header.stamp.nanosec)
            elif topic == "/arm_angle_markers":
                out.markers[timestamp] = {m.ns: np.array([[p.x, p.y, p.z] for p in m.points])
                                          for m in message.markers}
    out.positions = np.array(positions).reshape(len(positions), -1)
    out.stamps = np.array(stamps, dtype=np.int64)
    return out
