"""The viewer's 3-D scene (viser): arms as capsules, S/E/W points, the elbow circle with the
feasible ψ arcs, the draggable target, ghost arms of other solvers and a replay trace.

Links are drawn between consecutive joint origins (``Robot.joint_placements``), from the base
origin to the tip origin, as cylinders with a sphere at each joint (the robots' URDFs are kept
kinematics-only, without meshes). Everything is in the robot's base frame (z up), metres.
"""

from __future__ import annotations

import itertools

import numpy as np
import viser
from numpy.typing import NDArray

from solvers.arm_angle.solver import BRANCH_LABELS, BranchLabel
from testbed.poses import rotation_to_quat
from testbed.robots import Robot
from testbed.simulate import stick_points
from testbed.viewer.elbow import ELBOW_JOINT, ElbowCircle, arc_segments
from testbed.viewer.session import ArmView

RGB = tuple[int, int, int]

BRANCH_COLORS: dict[BranchLabel, RGB] = dict(zip(BRANCH_LABELS, [
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
    (148, 103, 189), (140, 86, 75), (227, 119, 194), (23, 190, 207)]))
"""Colour of each branch's arcs (and of its bar in the panel)."""

GHOST_COLORS: tuple[RGB, ...] = ((230, 90, 60), (60, 170, 90), (170, 80, 200), (200, 160, 30),
                                 (40, 160, 200), (120, 120, 120), (220, 60, 150))
ARM_COLOR: RGB = (70, 110, 200)
STALE_COLOR: RGB = (200, 70, 70)
"""The arm is drawn in this colour when the target has no answer (last configuration kept)."""


def _unit_cylinder(segments: int = 16) -> tuple[NDArray, NDArray]:
    """Cylinder of radius 1 along z from −0.5 to 0.5: (vertices, faces)."""
    angles = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    vertices = np.vstack([np.c_[ring, np.full(segments, -0.5)], np.c_[ring, np.full(segments, 0.5)],
                          [[0, 0, -0.5], [0, 0, 0.5]]])
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        faces += [[i, j, segments + j], [i, segments + j, segments + i],
                  [2 * segments, j, i], [2 * segments + 1, segments + i, segments + j]]
    return vertices.astype(np.float32), np.array(faces, dtype=np.uint32)


def _unit_sphere(rings: int = 8, sectors: int = 12) -> tuple[NDArray, NDArray]:
    """UV sphere of radius 1: (vertices, faces)."""
    theta = np.linspace(0.0, np.pi, rings + 1)
    phi = np.linspace(0.0, 2 * np.pi, sectors, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    vertices = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)
    faces = []
    for r in range(rings):
        for s in range(sectors):
            a, b = r * sectors + s, r * sectors + (s + 1) % sectors
            faces += [[a, a + sectors, b], [b, a + sectors, b + sectors]]
    return vertices.reshape(-1, 3).astype(np.float32), np.array(faces, dtype=np.uint32)


def _z_to(direction: NDArray) -> NDArray:
    """Quaternion (w, x, y, z) rotating +z onto the unit vector ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    s, c = np.linalg.norm(axis), float(z @ direction)
    if s < 1e-12:
        return np.array([1.0, 0, 0, 0]) if c > 0 else np.array([0.0, 1.0, 0, 0])
    half = np.arctan2(s, c) / 2
    return np.r_[np.cos(half), np.sin(half) * axis / s]


def link_transforms(points: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Cylinder placement of each polyline segment: (positions, wxyzs, lengths)."""
    positions, wxyzs, lengths = [], [], []
    for a, b in itertools.pairwise(points):
        length = float(np.linalg.norm(b - a))
        positions.append((a + b) / 2)
        wxyzs.append(_z_to((b - a) / length) if length > 1e-9 else np.array([1.0, 0, 0, 0]))
        lengths.append(length)
    return np.array(positions), np.array(wxyzs), np.array(lengths)


class ArmDrawing:
    """One arm: a cylinder per link and a sphere per joint, as two batched meshes."""

    def __init__(self, scene: viser.SceneApi, name: str, robot: Robot, color: RGB,
                 opacity: float | None = None, radius: float = 0.025) -> None:
        self.robot, self.radius = robot, radius
        points = stick_points(robot, robot.neutral)
        positions, wxyzs, _ = link_transforms(points)
        cylinder, sphere = _unit_cylinder(), _unit_sphere()
        self.links = scene.add_batched_meshes_simple(
            f"{name}/links", *cylinder, batched_wxyzs=wxyzs, batched_positions=positions,
            batched_scales=np.ones((len(positions), 3)), batched_colors=color, lod="off",
            opacity=opacity)
        self.joints = scene.add_batched_meshes_simple(
            f"{name}/joints", *sphere, batched_wxyzs=np.tile([1.0, 0, 0, 0], (len(points), 1)),
            batched_positions=points, batched_scales=np.full(len(points), radius * 1.25),
            batched_colors=color, lod="off", opacity=opacity)
        self.color = color

    def show(self, q: NDArray[np.float64] | None, color: RGB | None = None) -> None:
        """Draw configuration ``q`` (hidden when None), optionally in another colour."""
        if q is None or not np.all(np.isfinite(q)):
            self.links.visible = self.joints.visible = False
            return
        points = stick_points(self.robot, q)
        positions, wxyzs, lengths = link_transforms(points)
        scales = np.c_[np.full(len(lengths), self.radius), np.full(len(lengths), self.radius),
                       lengths]
        scales[lengths < 1e-9] = 0.0
        self.links.batched_positions = positions
        self.links.batched_wxyzs = wxyzs
        self.links.batched_scales = scales
        self.joints.batched_positions = points
        if color is not None and color != self.color:
            self.links.batched_colors = np.tile(color, (len(positions), 1)).astype(np.uint8)
            self.joints.batched_colors = np.tile(color, (len(points), 1)).astype(np.uint8)
            self.color = color
        self.links.visible = self.joints.visible = True


def _segments(polylines: list[NDArray], colors: list[RGB]) -> tuple[NDArray, NDArray]:
    """Line-segment arrays (N, 2, 3) of polylines and their colours; one invisible segment
    when there are none (viser needs at least one)."""
    points, rgb = [], []
    for line, color in zip(polylines, colors):
        pairs = np.stack([line[:-1], line[1:]], axis=1)
        points.append(pairs)
        rgb.append(np.tile(np.array(color, dtype=np.uint8), (len(pairs), 2, 1)))
    if not points:
        return np.zeros((1, 2, 3), np.float32), np.zeros((1, 2, 3), np.uint8)
    return np.concatenate(points).astype(np.float32), np.concatenate(rgb).astype(np.uint8)


class SceneView:
    """Everything drawn in the 3-D view; :meth:`show` redraws it for an :class:`ArmView`."""

    def __init__(self, server: viser.ViserServer, robot: Robot, shoulder: NDArray) -> None:
        scene = server.scene
        self.scene, self.robot = scene, robot
        scene.set_up_direction("+z")
        scene.add_grid("/grid", width=1.6, height=1.6, cell_size=0.1, plane="xy",
                       position=(0.0, 0.0, 0.0))
        self.arm = ArmDrawing(scene, "/arm", robot, ARM_COLOR)
        self.tip = scene.add_frame("/tip", axes_length=0.08, axes_radius=0.005)
        self.target = scene.add_transform_controls("/target", scale=0.2, depth_test=False,
                                                   line_width=3.0)
        self.target_frame = scene.add_frame("/target/axes", axes_length=0.05,
                                            axes_radius=0.003)
        sphere = _unit_sphere()
        self.centres = scene.add_batched_meshes_simple(
            "/srs_points", *sphere, batched_wxyzs=np.tile([1.0, 0, 0, 0], (3, 1)),
            batched_positions=np.tile(shoulder, (3, 1)), batched_scales=np.full(3, 0.035),
            batched_colors=np.array([[250, 200, 0], [240, 60, 60], [40, 180, 90]], np.uint8),
            lod="off")
        self.labels = [scene.add_label(f"/labels/{name}", name, position=tuple(shoulder))
                       for name in ("S", "E", "W")]
        empty = _segments([], [])
        self.circle = scene.add_line_segments("/elbow/circle", *empty, thickness=0.003)
        self.arcs = scene.add_line_segments("/elbow/arcs", *empty, thickness=0.008)
        self.trace = scene.add_line_segments("/replay/trace", *empty, thickness=0.004,
                                             visible=False)
        self.trace_marks = scene.add_point_cloud("/replay/marks", np.zeros((1, 3), np.float32),
                                                 np.zeros((1, 3), np.uint8), point_size=0.02,
                                                 visible=False)
        self.ghosts: dict[str, ArmDrawing] = {}

    def show(self, view: ArmView, circles: dict[BranchLabel, ElbowCircle],
             shoulder: NDArray, wrist: NDArray, move_target: bool = True) -> None:
        """Redraw the arm, its S/E/W points, the elbow circle and arcs, and the target."""
        stale = view.q is None
        self.arm.show(view.shown_q, STALE_COLOR if stale else ARM_COLOR)
        tip = self.robot.fk(view.shown_q)
        self.tip.position, self.tip.wxyz = tip[:3, 3], rotation_to_quat(tip[:3, :3])
        if move_target:
            self.target.position = view.target[:3, 3]
            self.target.wxyz = rotation_to_quat(view.target[:3, :3])
        elbow = self.robot.joint_placements(view.shown_q)[ELBOW_JOINT][:3, 3]
        centres = np.array([shoulder, elbow, wrist])
        self.centres.batched_positions = centres
        for label, point in zip(self.labels, centres):
            label.position = point + np.array([0.0, 0.0, 0.05])
        circle = circles.get(view.branch) if view.branch else None
        if circle is None and circles:
            circle = next(iter(circles.values()))
        if circle is not None:
            ring = circle.points(np.linspace(-np.pi, np.pi, 121))
            self.circle.points, self.circle.colors = _segments([ring], [(150, 150, 150)])
            self.circle.visible = True
        else:
            self.circle.visible = False
        arcs = arc_segments(circles, view.intervals)
        self.arcs.points, self.arcs.colors = _segments([a for _, a in arcs],
                                                       [BRANCH_COLORS[b] for b, _ in arcs])
        self.arcs.visible = bool(arcs)

    def show_ghosts(self, answers: dict[str, NDArray | None]) -> None:
        """Ghost arms of other solvers (hidden for those without an answer or not picked)."""
        for name, q in answers.items():
            if name not in self.ghosts:
                color = GHOST_COLORS[len(self.ghosts) % len(GHOST_COLORS)]
                self.ghosts[name] = ArmDrawing(self.scene, f"/ghosts/{name}", self.robot, color,
                                               opacity=0.4, radius=0.034)
            self.ghosts[name].show(q)
        for name, ghost in self.ghosts.items():
            if name not in answers:
                ghost.show(None)

    def ghost_color(self, name: str) -> RGB | None:
        ghost = self.ghosts.get(name)
        return None if ghost is None else ghost.color

    def show_trace(self, positions: NDArray | None, marks: NDArray | None = None,
                   mark_colors: NDArray | None = None) -> None:
        """The replayed targets' path, with coloured points at failures and jumps."""
        if positions is None:
            self.trace.visible = self.trace_marks.visible = False
            return
        self.trace.points, self.trace.colors = _segments([positions], [(90, 90, 90)])
        self.trace.visible = True
        if marks is not None and len(marks):
            self.trace_marks.points = marks.astype(np.float32)
            self.trace_marks.colors = mark_colors.astype(np.uint8)
            self.trace_marks.visible = True
        else:
            self.trace_marks.visible = False
