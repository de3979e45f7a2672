"""What a ROS 2 visualiser needs to show a robot, computed without ROS: the frame tree of the
chain (for ``/tf`` and ``/tf_static``), a URDF with visual primitives (for
``/robot_description``) and the arm-angle markers (for ``visualization_msgs``). The bag writer
(:mod:`testbed.bag`) and the node (:mod:`testbed.ros_node`) turn these into messages.

Conventions: every transform is ``transform_child_to_parent`` (4×4, metres): the pose of a
link's frame in its parent link's frame, which is what a ``geometry_msgs/TransformStamped``
with ``header.frame_id = parent`` and ``child_frame_id = child`` carries. Frame names are the
URDF's link names. Marker points are in the robot's base frame, metres; ψ in radians.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from testbed.errors import TestbedError
from testbed.robots import Robot


@dataclass(frozen=True)
class FrameEdge:
    """One URDF joint of the chain as an edge of the frame tree.

    Attributes:
        joint: the URDF joint name. parent, child: link (frame) names.
        fixed: whether the joint is fixed (its transform never changes: ``/tf_static``).
    """

    joint: str
    parent: str
    child: str
    fixed: bool


class FrameTree:
    """The chain's links as a tree of frames, posed by the harness's Pinocchio model.

    ``transforms(q)`` gives every moving edge's ``transform_child_to_parent`` at ``q``;
    ``static_transforms()`` the fixed edges'. Composing the edges from the base to the tip
    gives ``robot.fk(q)`` to round-off (the tests check ≤ 1e-9 m).
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.edges: tuple[FrameEdge, ...] = tuple(_edges(robot.chain.urdf))
        model = robot.model
        self._data = model.createData()
        self._frame = {}
        for edge in self.edges:
            for link in (edge.parent, edge.child):
                if link not in self._frame:
                    self._frame[link] = model.getFrameId(link, pin.BODY)
        self.moving = tuple(e for e in self.edges if not e.fixed)
        self.fixed = tuple(e for e in self.edges if e.fixed)

    def _placements(self, q: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        pin.framesForwardKinematics(self.robot.model, self._data, self.robot.check_q(q))
        return {link: self._data.oMf[i].homogeneous for link, i in self._frame.items()}

    def _relative(self, edges: tuple[FrameEdge, ...], q: NDArray[np.float64]
                  ) -> list[tuple[FrameEdge, NDArray[np.float64]]]:
        world = self._placements(q)
        return [(e, np.linalg.solve(world[e.parent], world[e.child])) for e in edges]

    def transforms(self, q: NDArray[np.float64]) -> list[tuple[FrameEdge, NDArray[np.float64]]]:
        """``(edge, transform_child_to_parent)`` of every moving (revolute) edge at ``q``."""
        return self._relative(self.moving, q)

    def static_transforms(self) -> list[tuple[FrameEdge, NDArray[np.float64]]]:
        """``(edge, transform_child_to_parent)`` of every fixed edge."""
        return self._relative(self.fixed, self.robot.neutral)


def _edges(urdf: str) -> list[FrameEdge]:
    root = ET.fromstring(urdf)
    return [FrameEdge(j.get("name", ""), j.find("parent").get("link", ""),
                      j.find("child").get("link", ""), j.get("type") == "fixed")
            for j in root.iter("joint")]


def compose(edges: list[tuple[str, str, NDArray[np.float64]]], base: str, tip: str
            ) -> NDArray[np.float64]:
    """``transform_tip_to_base`` from ``(parent, child, transform_child_to_parent)`` edges
    (as read back from ``/tf`` and ``/tf_static``), walking from ``tip`` up to ``base``.
    Raises :class:`TestbedError` naming the frame whose parent is missing."""
    parent_of = {child: (parent, t) for parent, child, t in edges}
    pose, frame = np.eye(4), tip
    for _ in range(len(parent_of) + 1):
        if frame == base:
            return pose
        if frame not in parent_of:
            raise TestbedError(f"frame {frame!r} has no parent in the transforms")
        parent, t = parent_of[frame]
        pose, frame = t @ pose, parent
    raise TestbedError(f"the transforms form a cycle above {tip!r}")


def reach_bound(robot: Robot) -> float:
    """An upper bound (m) on the tip's distance from the base origin over every q: the sum of
    the lengths of the chain's joint offsets (each joint's origin translation in its parent
    link; |Σ Rᵢ tᵢ| ≤ Σ |tᵢ| by the triangle inequality), plus 1e-6 m. A target farther away
    is unreachable whatever the joints."""
    root = ET.fromstring(robot.chain.urdf)
    return sum(float(np.linalg.norm(_xyz(j.find("origin")))) for j in root.iter("joint")) + 1e-6


# --------------------------------------------------------------------- robot_description
LINK_RGBA = (0.62, 0.66, 0.72, 1.0)
JOINT_RGBA = (0.95, 0.55, 0.15, 1.0)
TIP_RGBA = (0.20, 0.45, 0.90, 1.0)


def description_urdf(robot: Robot) -> str:
    """The chain's URDF (kinematics as the harness reads it, link and joint names of the
    file) with visual primitives a viewer can draw without mesh files: a cylinder along every
    link from its frame to the next joint's origin, a sphere at every joint and a cube at the
    tip. Radii scale with the arm's length. ``load_robot`` of this text gives the same chain.
    """
    root = ET.fromstring(robot.chain.urdf)
    joints = list(root.iter("joint"))
    offsets = {j.find("parent").get("link"): _xyz(j.find("origin")) for j in joints}
    reach = sum(float(np.linalg.norm(v)) for v in offsets.values())
    radius = min(0.08, max(0.005, 0.035 * reach))
    for name, rgba in (("ik_link", LINK_RGBA), ("ik_joint", JOINT_RGBA), ("ik_tip", TIP_RGBA)):
        material = ET.Element("material", name=name)
        ET.SubElement(material, "color", rgba=" ".join(f"{c:g}" for c in rgba))
        root.insert(0, material)
    children = {j.find("child").get("link") for j in joints if j.get("type") != "fixed"}
    for link in root.iter("link"):
        name = link.get("name")
        offset = offsets.get(name)
        if offset is not None and np.linalg.norm(offset) > 1e-6:
            length = float(np.linalg.norm(offset))
            _visual(link, "ik_link", offset / 2, _rpy_z_along(offset / length),
                    "cylinder", radius=f"{radius:.4g}", length=f"{length:.6g}")
        if name in children:
            _visual(link, "ik_joint", np.zeros(3), (0.0, 0.0, 0.0), "sphere",
                    radius=f"{1.25 * radius:.4g}")
        if name == robot.tip:
            side = f"{1.6 * radius:.4g}"
            _visual(link, "ik_tip", np.zeros(3), (0.0, 0.0, 0.0), "box",
                    size=f"{side} {side} {side}")
    return ET.tostring(root, encoding="unicode")


def _xyz(origin: ET.Element | None) -> NDArray[np.float64]:
    if origin is None:
        return np.zeros(3)
    return np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])


def _visual(link: ET.Element, material: str, xyz: NDArray, rpy: tuple[float, float, float],
            shape: str, **size: str) -> None:
    visual = ET.SubElement(link, "visual")
    ET.SubElement(visual, "origin", xyz=" ".join(f"{v:.9g}" for v in xyz),
                  rpy=" ".join(f"{v:.9g}" for v in rpy))
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, shape, **size)
    ET.SubElement(visual, "material", name=material)


def _rpy_z_along(direction: NDArray[np.float64]) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(y) Ry(p) Rx(r)) of a rotation taking +z to ``direction``
    (unit): pitch and yaw of the spherical angles, roll 0."""
    x, y, z = direction
    yaw = math.atan2(y, x)
    pitch = math.atan2(math.hypot(x, y), z)
    return 0.0, pitch, yaw


# ------------------------------------------------------------------------ markers
@dataclass(frozen=True)
class MarkerSpec:
    """One ``visualization_msgs/Marker`` in library-neutral form (base frame, metres).

    Attributes:
        ns, id: the marker's namespace and id (a later marker with the same pair replaces it).
        kind: the Marker type constant's name (``LINE_STRIP``, ``SPHERE_LIST``, ``LINE_LIST``,
            ``TEXT_VIEW_FACING``). points: (n, 3). colors: (n, 4) per-point RGBA or None.
        rgba: the marker's colour. scale: Marker.scale (line width, sphere size, text height).
        position: the marker's pose position (the text's anchor); orientation is identity.
        text: for TEXT_VIEW_FACING.
    """

    ns: str
    id: int
    kind: str
    points: NDArray[np.float64]
    rgba: tuple[float, float, float, float]
    scale: tuple[float, float, float]
    colors: NDArray[np.float64] | None = None
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    text: str = ""


@dataclass(frozen=True)
class ArmAngleScene:
    """The arm angle of one configuration, drawn in the base frame (m, rad).

    Attributes:
        shoulder, elbow, wrist: S, E, W of the configuration (E: joint 4's origin; W: the
            wrist centre of the configuration's tip pose).
        circle: (m, 3) the elbow circle about S→W (:mod:`testbed.viewer.elbow`), closed.
        psi: the configuration's arm angle.
    """

    shoulder: NDArray[np.float64]
    elbow: NDArray[np.float64]
    wrist: NDArray[np.float64]
    circle: NDArray[np.float64]
    psi: float


def arm_angle_solver(robot: Robot) -> tuple[Any, str]:
    """``(solver, "")``: an :class:`~solvers.arm_angle.solver.ArmAngleSolver` of ``robot`` for
    the markers; ``(None, reason)`` when the robot is not (near-)S-R-S."""
    import solvers

    try:
        return solvers.make("arm_angle", robot), ""
    except TestbedError as exc:
        return None, str(exc)


def arm_angle_scene(solver: Any, q: NDArray[np.float64], points: int = 97) -> ArmAngleScene:
    """S, E, W, the elbow circle and ψ of configuration ``q`` (``solver``: an arm-angle
    solver of the robot)."""
    from testbed.viewer.elbow import ELBOW_JOINT, elbow_circle, wrist_centre

    robot = solver.robot
    shoulder = np.asarray(solver.geometry.shoulder, dtype=float)
    wrist = wrist_centre(solver, robot.fk(q))
    elbow = robot.joint_placements(q)[ELBOW_JOINT][:3, 3]
    psi = solver.arm_angle(q)
    circle = elbow_circle(shoulder, wrist, elbow, psi)
    ring = circle.points(psi + np.linspace(-math.pi, math.pi, points))
    return ArmAngleScene(shoulder, elbow, wrist, ring, psi)


def scene_markers(target: NDArray[np.float64] | None, scene: ArmAngleScene | None,
                  size: float = 0.02) -> list[MarkerSpec]:
    """Markers of one frame: the target's axes (x red, y green, z blue), and when ``scene``
    is given the elbow circle, the S-E-W triangle, the S, E, W points (red, green, blue) and
    a ψ label. ``size`` (m) sets widths and lengths."""
    out = []
    if target is not None:
        origin, axes = target[:3, 3], target[:3, :3].T * (4 * size)
        points = np.array([p for axis in axes for p in (origin, origin + axis)])
        colors = np.repeat(np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1]], float), 2, 0)
        out.append(MarkerSpec("target", 0, "LINE_LIST", points, (1, 1, 1, 1),
                              (size / 4, 0, 0), colors))
    if scene is not None:
        out.append(MarkerSpec("elbow_circle", 0, "LINE_STRIP", scene.circle,
                              (0.1, 0.8, 0.9, 1.0), (size / 5, 0, 0)))
        sew = np.array([scene.shoulder, scene.elbow, scene.wrist])
        out.append(MarkerSpec("shoulder_elbow_wrist", 0, "LINE_STRIP", sew,
                              (1.0, 0.85, 0.1, 1.0), (size / 4, 0, 0)))
        out.append(MarkerSpec("srs_points", 0, "SPHERE_LIST", sew, (1, 1, 1, 1),
                              (size * 3,) * 3,
                              np.array([[0.9, 0.1, 0.1, 1], [0.1, 0.8, 0.2, 1],
                                        [0.1, 0.3, 0.95, 1]])))
        anchor = scene.elbow + np.array([0.0, 0.0, 3 * size])
        out.append(MarkerSpec("psi_label", 0, "TEXT_VIEW_FACING", np.zeros((0, 3)),
                              (1, 1, 1, 1), (0, 0, 2 * size), position=tuple(anchor),
                              text=f"ψ = {scene.psi:+.3f} rad"))
    return out
