"""S-R-S structure of a robot, derived from its model (no DH table typed in).

From Pinocchio at q = 0 we read each joint's unit axis ω_i and a point p_i on it (the world
twist of the joint: ``p = ω × v``), and the tip pose M0; then

* S = the point where axes 1-3 meet, W0 = where axes 5-7 meet (least squares, checked to a
  tolerance), consecutive axes of each triple perpendicular;
* W in the tip frame = M0⁻¹ W0 (fixed, since wrist rotations keep W);
* the elbow law |SW|² = K − 2|s⊥||w⊥| cos(q4 + β) (rotation of W0 about axis 4 seen from S),
  its straight-elbow value q4_straight = π − β;
* the middle-joint offsets φ of each triple (``cos(q_mid + φ) = ωaᵀ R ωc``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from solvers.arm_angle import kernels as K
from testbed.errors import SolverError
from testbed.poses import wrap_angle
from testbed.robots import Robot


@dataclass(frozen=True)
class SRSGeometry:
    """The constants of the closed form, in the base frame at q = 0.

    Attributes:
        axes: (7, 3) unit joint axes ω_i.
        points: (7, 3) a point on each axis.
        shoulder: S (m). wrist0: W at q = 0 (m). wrist_in_tip: W in the tip frame (m).
        home: tip pose M0 at q = 0.
        phi: middle-joint offsets (shoulder, wrist): the triple's outer axes align at
            ``q_mid = −φ`` (mod π).
        q4_straight: q4 of the straight elbow.
        reference_side: ±1, which q3 = 0 elbow defines ψ = 0 (see ``reference_rotation``).
        geo: packed float64 array passed to the kernels (with the joint limits; a solver
            copies it and adds its options).
    """

    axes: NDArray[np.float64]
    points: NDArray[np.float64]
    shoulder: NDArray[np.float64]
    wrist0: NDArray[np.float64]
    wrist_in_tip: NDArray[np.float64]
    home: NDArray[np.float64]
    phi: tuple[float, float]
    q4_straight: float
    reference_side: float
    geo: NDArray[np.float64]


def _meeting_point(axes: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares point nearest to the lines, and each line's distance to it."""
    lhs = np.zeros((3, 3))
    rhs = np.zeros(3)
    for w, p in zip(axes, points):
        proj = np.eye(3) - np.outer(w, w)
        lhs += proj
        rhs += proj @ p
    x = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    dist = np.array([np.linalg.norm((np.eye(3) - np.outer(w, w)) @ (x - p))
                     for w, p in zip(axes, points)])
    return x, dist


def axes_at_zero(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(axes (n,3), points (n,3), home pose) of the robot at q = 0, from Pinocchio."""
    q0 = np.zeros(robot.nq)
    jac = pin.computeFrameJacobian(robot.model, robot.data, q0, robot.tip_frame_id, pin.WORLD)
    lin, ang = jac[:3].T, jac[3:].T  # world twist of each joint: (v, ω), v = p × ω
    axes = ang / np.linalg.norm(ang, axis=1, keepdims=True)
    points = np.cross(axes, lin)
    return axes, points, robot.fk(q0)


def srs_geometry(robot: Robot, tol: float = 1e-9, reference_side: float = 1.0) -> SRSGeometry:
    """Decide whether ``robot`` is S-R-S and derive the closed-form constants.

    Raises :class:`SolverError` naming the joints whose axes miss (and by how much), or the
    joints whose consecutive axes are not perpendicular.
    """
    if robot.nq != 7:
        raise SolverError(f"arm_angle needs a 7-joint arm; {robot.name} has {robot.nq} joints")
    axes, points, home = axes_at_zero(robot)
    names = robot.joint_names
    centres = []
    for label, idx in (("shoulder", (0, 1, 2)), ("wrist", (4, 5, 6))):
        centre, dist = _meeting_point(axes[list(idx)], points[list(idx)])
        if dist.max() > tol:
            misses = ", ".join(f"{names[i]} misses by {d:.3g} m" for i, d in zip(idx, dist))
            raise SolverError(
                f"{robot.name} is not S-R-S: the {label} axes {[names[i] for i in idx]} do not "
                f"meet in one point within {tol:g} m ({misses})"
            )
        for a, b in ((idx[0], idx[1]), (idx[1], idx[2])):
            cos = abs(float(axes[a] @ axes[b]))
            if cos > 1e-9:
                raise SolverError(
                    f"{robot.name}: {label} axes {names[a]} and {names[b]} are not perpendicular "
                    f"(|cos| = {cos:.3g}); the closed form needs a spherical joint of "
                    "perpendicular consecutive axes"
                )
        centres.append(centre)
    shoulder, wrist0 = centres
    w4, p4 = axes[3], points[3]
    rs, rw = shoulder - p4, wrist0 - p4
    s_par, w_par = w4 @ rs, w4 @ rw
    s_perp, w_perp = rs - s_par * w4, rw - w_par * w4
    ns, nw = np.linalg.norm(s_perp), np.linalg.norm(w_perp)
    if min(ns, nw) < 1e-6:
        raise SolverError(
            f"{robot.name}: axis of {names[3]} passes through the "
            f"{'shoulder' if ns < 1e-6 else 'wrist'} centre, so it is not an elbow"
        )
    beta = math.atan2(float(w4 @ np.cross(s_perp, w_perp)), float(s_perp @ w_perp))
    k_const = (w_par - s_par) ** 2 + ns**2 + nw**2
    phis = []
    for j in (0, 4):
        wa, wb, wc = axes[j], axes[j + 1], axes[j + 2]
        phis.append(math.atan2(float(wc @ np.cross(wb, wa)), float(wc @ wa)))
    wrist_in_tip = home[:3, :3].T @ (wrist0 - home[:3, 3])
    geo = np.zeros(K.GEO_SIZE)
    geo[K.G_AX:K.G_AX + 21] = axes.ravel()
    geo[K.G_PT:K.G_PT + 21] = points.ravel()
    geo[K.G_S:K.G_S + 3] = shoulder
    geo[K.G_W0:K.G_W0 + 3] = wrist0
    geo[K.G_WT:K.G_WT + 3] = wrist_in_tip
    geo[K.G_RM:K.G_RM + 9] = home[:3, :3].ravel()
    geo[K.G_PM:K.G_PM + 3] = home[:3, 3]
    geo[K.G_PHI_S], geo[K.G_PHI_W] = phis
    geo[K.G_K], geo[K.G_RSW] = k_const, 2.0 * ns * nw
    geo[K.G_Q4S] = math.pi - beta
    geo[K.G_REF] = reference_side
    geo[K.G_LO:K.G_LO + 7] = robot.lower
    geo[K.G_CONT:K.G_CONT + 7] = np.asarray(getattr(robot, "continuous", np.zeros(7, bool)),
                                            dtype=np.float64)
    geo[K.G_HI:K.G_HI + 7] = robot.upper
    for j in range(7):
        ends = [float(robot.lower[j]), float(robot.upper[j])]
        trig = []
        for end in ends:
            if j in (1, 5):  # the middle joint's x is cos(q + φ): store the shifted limit
                end = float(wrap_angle(end + phis[j // 4]))
                blocked = end == 0.0 or abs(end) >= math.pi  # cannot bound either branch
                trig += [math.cos(end), 0.0 if blocked else math.sin(end)]
            else:
                trig += [math.cos(end), math.sin(end)]
        geo[K.G_TRIG + 4 * j:K.G_TRIG + 4 * j + 4] = trig
    geo[K.G_Q4CS:K.G_Q4CS + 2] = math.cos(geo[K.G_Q4S]), math.sin(geo[K.G_Q4S])
    rot_home = home[:3, :3]
    geo[K.G_WV:K.G_WV + 9] = np.concatenate([rot_home.T @ axes[6], rot_home.T @ axes[5],
                                             rot_home.T @ np.cross(axes[5], axes[6])])
    return SRSGeometry(axes, points, shoulder, wrist0, wrist_in_tip, home, tuple(phis),
                       float(geo[K.G_Q4S]), reference_side, geo)
