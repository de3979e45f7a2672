"""S-R-S structure of a robot, derived from its model (no DH table typed in).

From Pinocchio at q = 0 we read each joint's unit axis ω_i and a point p_i on it (the world
twist of the joint: ``p = ω × v``), and the tip pose M0; then

* S = the point where axes 1-3 meet, W0 = where axes 5-7 meet (least squares, checked to a
  tolerance), consecutive axes of each triple perpendicular;
* W in the tip frame = M0⁻¹ W0 (fixed, since wrist rotations keep W);
* the elbow law |SW|² = K − 2|s⊥||w⊥| cos(q4 + β) (rotation of W0 about axis 4 seen from S),
  its straight-elbow value q4_straight = π − β;
* the middle-joint offsets φ of each triple (``cos(q_mid + φ) = ωaᵀ R ωc``).

Near-S-R-S arms (axes that miss, or consecutive axes that are not perpendicular, by more than
:data:`EXACT_TOLERANCE` but at most the solver's ``axis_tolerance``; e.g. a vendor URDF with
π/2 rounded to 1.5707963) are solved on the nearest exactly S-R-S geometry: the shoulder and
wrist axes moved through their least-squares meeting points and the outer axes of each triple
made exactly perpendicular to the middle one. Every answer is then refined on the model's own
axes (:mod:`solvers.arm_angle.refine`); feasible ψ intervals are those of the idealised
geometry.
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
        exact: whether the model is S-R-S within :data:`EXACT_TOLERANCE` (then ``axes`` and
            ``points`` are the model's own); otherwise they are the idealised geometry's.
        deviation: how far the model is from S-R-S (:class:`SRSDeviation`).
        tolerance: the tolerance the model was accepted within.
        true_axes, true_points: the model's own axes and points (equal to ``axes`` and
            ``points`` when ``exact``).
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
    exact: bool
    deviation: SRSDeviation
    tolerance: float
    true_axes: NDArray[np.float64]
    true_points: NDArray[np.float64]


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


EXACT_TOLERANCE = 1e-9
"""Largest deviation (m for axis misses, rad for perpendicularity) of a model that counts as
exactly S-R-S: the closed form then runs on the model's own axes (its error, of the order of
this deviation times the reach, is far below the verification tolerance), with no refinement."""

DEFAULT_AXIS_TOLERANCE = 1e-6
"""Default ``axis_tolerance`` of the arm-angle solver: a micrometre / microradian accepts the
vendor's NERO URDF (rounded π/2: axes miss by 9e-9 m, perpendicular to 2.7e-8 rad) and
refuses any arm with a real offset unless the user asks for a larger tolerance."""

ELBOW_MIN_DISTANCE = 1e-6  # m: axis 4 closer than this to S or W is not an elbow


@dataclass(frozen=True)
class SRSDeviation:
    """How far a model is from an exact S-R-S arm (all ≥ 0).

    Attributes:
        shoulder_miss, wrist_miss: largest distance (m) of axes 1-3 / 5-7 from their
            least-squares meeting point.
        shoulder_skew, wrist_skew: largest |cos| (≈ the angle from 90°, rad) of consecutive
            axes (1-2, 2-3 / 5-6, 6-7).
        elbow_distance: smaller distance (m) of axis 4 from S and from W.
    """

    shoulder_miss: float
    wrist_miss: float
    shoulder_skew: float
    wrist_skew: float
    elbow_distance: float

    @property
    def largest(self) -> float:
        """The largest miss or skew: the least ``axis_tolerance`` that accepts the model."""
        return max(self.shoulder_miss, self.wrist_miss, self.shoulder_skew, self.wrist_skew)


def _idealised_triple(axes: np.ndarray, centre: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The nearest exactly spherical triple: every axis through ``centre`` (the least-squares
    meeting point), the middle direction kept and the outer ones made perpendicular to it
    (their parts orthogonal to it, renormalised: the smallest rotation of each)."""
    mid = axes[1]
    out = axes.copy()
    for i in (0, 2):
        v = axes[i] - (axes[i] @ mid) * mid
        out[i] = v / np.linalg.norm(v)
    return out, np.tile(centre, (3, 1))


def srs_deviation(robot: Robot) -> tuple[SRSDeviation, np.ndarray, np.ndarray]:
    """(deviations, shoulder centre S, wrist centre W0) of a 7-joint ``robot`` at q = 0."""
    axes, points, _ = axes_at_zero(robot)
    centres, misses, skews = [], [], []
    for idx in ((0, 1, 2), (4, 5, 6)):
        centre, dist = _meeting_point(axes[list(idx)], points[list(idx)])
        centres.append(centre)
        misses.append(float(dist.max()))
        skews.append(max(abs(float(axes[a] @ axes[a + 1])) for a in idx[:2]))
    w4, p4 = axes[3], points[3]
    elbow = min(float(np.linalg.norm(np.cross(w4, c - p4))) for c in centres)
    return SRSDeviation(misses[0], misses[1], skews[0], skews[1], elbow), *centres


def srs_problems(robot: Robot, tol: float) -> list[str]:
    """Every failing S-R-S test of ``robot`` at tolerance ``tol`` (empty: S-R-S within it)."""
    if robot.nq != 7:
        return [f"arm_angle needs a 7-joint arm; {robot.name} has {robot.nq} joints"]
    axes, points, _ = axes_at_zero(robot)
    names = robot.joint_names
    problems = []
    for label, idx in (("shoulder", (0, 1, 2)), ("wrist", (4, 5, 6))):
        _, dist = _meeting_point(axes[list(idx)], points[list(idx)])
        if dist.max() > tol:
            misses = ", ".join(f"{names[i]} misses by {d:.3g} m" for i, d in zip(idx, dist))
            problems.append(f"the {label} axes {[names[i] for i in idx]} do not meet in one "
                            f"point within {tol:g} m ({misses})")
        for a, b in ((idx[0], idx[1]), (idx[1], idx[2])):
            cos = abs(float(axes[a] @ axes[b]))
            if cos > tol:
                problems.append(f"{label} axes {names[a]} and {names[b]} are not perpendicular "
                                f"within {tol:g} rad (|cos| = {cos:.3g})")
    deviation, shoulder, _ = srs_deviation(robot)
    if deviation.elbow_distance < ELBOW_MIN_DISTANCE:
        w4, p4 = axes[3], points[3]
        near = "shoulder" if np.linalg.norm(np.cross(w4, shoulder - p4)) < ELBOW_MIN_DISTANCE \
            else "wrist"
        problems.append(f"axis of {names[3]} passes through the {near} centre, so it is not an "
                        "elbow")
    return problems


def srs_summary(robot: Robot, tol: float = DEFAULT_AXIS_TOLERANCE) -> str:
    """One paragraph: whether ``robot`` is S-R-S exactly, within ``tol`` (the arm-angle
    solver's ``axis_tolerance``), or not, with the deviations and the tolerance it needs."""
    head = f"{robot.name}: {robot.nq} joints, {robot.base} → {robot.tip}"
    if robot.nq != 7:
        return f"{head}; not S-R-S (arm_angle needs 7 joints)"
    dev, _, _ = srs_deviation(robot)
    figures = (f"axes miss by {max(dev.shoulder_miss, dev.wrist_miss):.2g} m (shoulder "
               f"{dev.shoulder_miss:.2g}, wrist {dev.wrist_miss:.2g}), perpendicular to "
               f"{max(dev.shoulder_skew, dev.wrist_skew):.2g} rad")
    problems = srs_problems(robot, tol)
    if problems:
        return (f"{head}; not S-R-S within axis_tolerance = {tol:g}: " + "; ".join(problems)
                + f". ({figures}; the smallest axis_tolerance accepting the axes is "
                f"{dev.largest:.3g})")
    if dev.largest <= EXACT_TOLERANCE:
        return f"{head}; S-R-S exactly (within {EXACT_TOLERANCE:g}: {figures})"
    return (f"{head}; near-S-R-S, accepted within axis_tolerance = {tol:g} ({figures}): "
            "arm_angle solves the idealised S-R-S geometry and refines every answer on this "
            "model")


def srs_geometry(robot: Robot, tol: float = EXACT_TOLERANCE,
                 reference_side: float = 1.0) -> SRSGeometry:
    """Decide whether ``robot`` is S-R-S within ``tol`` and derive the closed-form constants.

    Within :data:`EXACT_TOLERANCE` the constants are the model's own (``exact``). Beyond it
    (a near-S-R-S arm, up to ``tol``) they are those of the nearest exactly S-R-S geometry
    (:func:`_idealised_triple` for the shoulder and the wrist; the elbow axis, the tip pose
    M0 and the limits unchanged), and the model's own axes and points are kept in
    ``true_axes``/``true_points`` and in ``geo`` for the refinement on the true model
    (:mod:`solvers.arm_angle.refine`).

    Raises :class:`SolverError` listing every failing test (:func:`srs_problems`): axes that
    miss (and by how much), consecutive axes that are not perpendicular, an elbow axis through
    S or W.
    """
    problems = srs_problems(robot, tol)
    if problems:
        if robot.nq != 7:
            raise SolverError(problems[0])
        listed = problems if len(problems) == 1 else [
            f"({k}) {p}" for k, p in enumerate(problems, 1)]
        raise SolverError(f"{robot.name} is not S-R-S: " + "; ".join(listed))
    axes, points, home = axes_at_zero(robot)
    true_axes, true_points = axes.copy(), points.copy()
    deviation, *centres = srs_deviation(robot)
    exact = deviation.largest <= EXACT_TOLERANCE
    if not exact:
        axes[0:3], points[0:3] = _idealised_triple(axes[0:3], centres[0])
        axes[4:7], points[4:7] = _idealised_triple(axes[4:7], centres[1])
    shoulder, wrist0 = centres
    w4, p4 = axes[3], points[3]
    rs, rw = shoulder - p4, wrist0 - p4
    s_par, w_par = w4 @ rs, w4 @ rw
    s_perp, w_perp = rs - s_par * w4, rw - w_par * w4
    ns, nw = np.linalg.norm(s_perp), np.linalg.norm(w_perp)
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
    geo[K.G_TAX:K.G_TAX + 21] = true_axes.ravel()
    geo[K.G_TPT:K.G_TPT + 21] = true_points.ravel()
    geo[K.G_REFINE] = 0.0 if exact else 1.0
    # |SW|² = K + 2|s⊥||w⊥| cos θ4': a reach error Δ moves cos θ4' by 2 |SW| Δ / (2|s⊥||w⊥|).
    # The true reach is measured from where axes 2 and 3 meet, which turns about axis 1 and
    # lies up to about twice the deviation from S: Δ up to a few deviations (5, to be safe)
    reach = math.sqrt(k_const + 2.0 * ns * nw)
    geo[K.G_REACH] = K.REACH_EPS if exact else max(
        K.REACH_EPS, 10.0 * reach * deviation.largest / (2.0 * ns * nw))
    return SRSGeometry(axes, points, shoulder, wrist0, wrist_in_tip, home, tuple(phis),
                       float(geo[K.G_Q4S]), reference_side, geo, exact, deviation, float(tol),
                       true_axes, true_points)
