"""The elbow circle of a target and the feasible ψ intervals drawn on it as 3-D arcs.

For an S-R-S arm with the wrist centre W fixed by the target, changing ψ rotates the whole arm
rigidly about the line from the shoulder centre S to W (the arm angle is that rotation, right-
hand about the unit vector n = (W − S)/|W − S|, :mod:`solvers.arm_angle.solver`). The elbow
point E (the origin of joint 4, ``Robot.joint_placements``) therefore moves on a circle about
that line: with C = S + ((E − S)·n) n,

    E(ψ) = C + Rot(n, ψ − ψ₀) (E(ψ₀) − C).

Of the eight branches, the elbow depends on s4 only (s2 and s6 change the shoulder and wrist
joints, not the elbow), so each branch's arcs are drawn on its own elbow's circle, on rings
slightly apart so that branches sharing an elbow stay visible. Base frame, metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solvers.arm_angle.solver import BRANCH_LABELS, ArmAngleSolver, BranchLabel

ELBOW_JOINT = 3
"""0-based index of the joint whose origin is the elbow point (joint 4)."""


@dataclass(frozen=True)
class ElbowCircle:
    """The circle of one elbow about the S→W line: ``point(ψ)`` is the elbow at arm angle ψ.

    Attributes:
        centre: C (m). normal: unit n from S to W. radius: |E − C| (m).
        start: unit vector from C to the elbow at ψ = ``psi0``. psi0: its arm angle (rad).
    """

    centre: NDArray[np.float64]
    normal: NDArray[np.float64]
    radius: float
    start: NDArray[np.float64]
    psi0: float

    def points(self, psis: NDArray[np.float64], grow: float = 0.0) -> NDArray[np.float64]:
        """Elbow points at the arm angles ``psis`` (n, 3), on a ring ``grow`` m wider."""
        angle = np.asarray(psis, dtype=float) - self.psi0
        side = np.cross(self.normal, self.start)
        ring = (self.radius + grow) * (np.cos(angle)[:, None] * self.start
                                       + np.sin(angle)[:, None] * side)
        return self.centre + ring


def elbow_circle(shoulder: NDArray, wrist: NDArray, elbow: NDArray, psi: float) -> ElbowCircle:
    """The circle through ``elbow`` (at arm angle ``psi``) about the line shoulder → wrist."""
    normal = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
    centre = shoulder + normal * float((elbow - shoulder) @ normal)
    offset = elbow - centre
    radius = float(np.linalg.norm(offset))
    start = offset / radius if radius > 1e-12 else _any_perpendicular(normal)
    return ElbowCircle(centre, normal, radius, start, float(psi))


def _any_perpendicular(normal: NDArray) -> NDArray:
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    v = np.cross(normal, helper)
    return v / np.linalg.norm(v)


def wrist_centre(solver: ArmAngleSolver, target: NDArray[np.float64]) -> NDArray[np.float64]:
    """W of ``target``: the fixed wrist centre in the tip frame mapped to the base."""
    return target[:3, :3] @ solver.geometry.wrist_in_tip + target[:3, 3]


def branch_circles(solver: ArmAngleSolver, target: NDArray[np.float64]
                   ) -> dict[BranchLabel, ElbowCircle]:
    """The elbow circle of every branch (from ``branches(target, 0)``; empty if unreachable)."""
    shoulder, wrist = solver.geometry.shoulder, wrist_centre(solver, target)
    robot = solver.robot
    return {label: elbow_circle(shoulder, wrist,
                                robot.joint_placements(q)[ELBOW_JOINT][:3, 3], 0.0)
            for label, q in solver.branches(target, 0.0, labels=True)}


def arc_segments(circles: dict[BranchLabel, ElbowCircle],
                 intervals: dict[BranchLabel, list[tuple[float, float]]],
                 ring_step: float = 0.006, step: float = 0.05
                 ) -> list[tuple[BranchLabel, NDArray[np.float64]]]:
    """The feasible ψ intervals as arcs: ``(branch, polyline (m, 3))``, one per interval, the
    branch at index k of :data:`BRANCH_LABELS` on a ring ``k · ring_step`` m wider; a
    zero-width interval is a short tick. Polylines have a point every ``step`` rad at most."""
    arcs = []
    for k, label in enumerate(BRANCH_LABELS):
        circle = circles.get(label)
        if circle is None:
            continue
        for lo, hi in intervals.get(label, []):
            if hi - lo < 1e-3:
                lo, hi = lo - 0.01, hi + 0.01
            n = max(2, int(np.ceil((hi - lo) / step)) + 1)
            arcs.append((label, circle.points(np.linspace(lo, hi, n), k * ring_step)))
    return arcs
