"""Independent verification of IK answers: Pinocchio FK of the robot model and its limits only.

A solver's own claim of success is never trusted; :func:`verify` recomputes the verdict.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from testbed.errors import InvalidPoseError
from testbed.poses import check_pose, position_error, rotation_error
from testbed.robots import Robot


@dataclass(frozen=True)
class Tolerance:
    """Acceptance thresholds of a verified solution.

    Attributes:
        name: profile name.
        position: max position error ‖p − p*‖ (m), used when ``twist`` is None.
        rotation: max rotation error, the angle of R*ᵀR (rad), used when ``twist`` is None.
        limits: allowed excursion beyond a joint limit (rad).
        twist: if set, max absolute value of each component of the twist ``log(T*⁻¹ T)``
            (TRAC-IK's acceptance rule), replacing ``position`` and ``rotation``.
    """

    name: str
    position: float
    rotation: float
    limits: float = 1e-9
    twist: float | None = None


TOLERANCES: dict[str, Tolerance] = {
    t.name: t
    for t in (
        Tolerance("default", position=1e-5, rotation=1e-4),
        Tolerance("trac_ik", position=np.inf, rotation=np.inf, twist=1e-5),
        Tolerance("loose", position=5e-3, rotation=0.05),
    )
}


@dataclass(frozen=True)
class Verdict:
    """The harness's verdict on one answer ``q`` for one target."""

    success: bool
    position_error: float
    rotation_error: float
    limit_violation: float
    reason: str

    __bool__ = lambda self: self.success  # noqa: E731


def _target_defect(target: ArrayLike) -> tuple[NDArray[np.float64] | None, str | None]:
    """(target as a float64 4×4 or None, why it breaks the target contract or None)."""
    try:
        return check_pose(target, "target"), None
    except InvalidPoseError as exc:
        try:
            arr = np.asarray(target)
        except (TypeError, ValueError):
            return None, str(exc)
        if arr.shape != (4, 4) or arr.dtype.kind not in "fiu":
            return None, str(exc)
        return arr.astype(np.float64), str(exc)


def verify(robot: Robot, target: ArrayLike, q: ArrayLike | None,
           tol: Tolerance | str = "default") -> Verdict:
    """Check ``q`` against ``target`` with the robot's own Pinocchio FK and limits.

    The target itself must meet the target contract of :mod:`testbed.poses` (real, finite,
    bottom row exactly [0, 0, 0, 1], RᵀR = I to 1e-9, det R = +1): no configuration reaches a
    scaled, sheared or reflected "pose", so a non-rigid target is never verified (its errors
    are still reported when it is a finite 4×4). ``q = None`` (no answer) and non-finite ``q``
    are failures with infinite errors. A continuous joint (``robot.continuous``) is never
    beyond its limits: any finite angle is a valid angle of it, whether or not it lies in
    ``±robot.continuous_range`` (``Robot.limit_violation``).
    """
    tol = TOLERANCES[tol] if isinstance(tol, str) else tol
    target, defect = _target_defect(target)
    if q is None:
        return Verdict(False, np.inf, np.inf, 0.0, defect or "no solution returned")
    qv = np.asarray(q, dtype=np.float64).reshape(-1)
    if qv.shape != (robot.nq,) or not np.all(np.isfinite(qv)):
        return Verdict(False, np.inf, np.inf, np.inf, defect or "q is malformed or not finite")
    if target is None or not np.all(np.isfinite(target)):
        return Verdict(False, np.inf, np.inf, robot.limit_violation(qv), str(defect))
    pose = robot.fk(qv)
    with np.errstate(over="ignore", invalid="ignore"):  # a non-rigid target may overflow
        perr, rerr = position_error(pose, target), rotation_error(pose, target)
    violation = robot.limit_violation(qv)
    if tol.twist is not None:
        twist = pin.log6(pin.SE3(target).inverse() * pin.SE3(pose)).vector
        pose_ok = bool(np.max(np.abs(twist)) <= tol.twist)
    else:
        pose_ok = perr <= tol.position and rerr <= tol.rotation
    limits_ok = violation <= tol.limits
    if defect is not None:
        pose_ok, reason = False, defect
    elif pose_ok and limits_ok:
        reason = "ok"
    elif not pose_ok:
        reason = f"pose error {perr:.3g} m / {rerr:.3g} rad beyond tolerance {tol.name!r}"
    else:
        reason = f"joint limit exceeded by {violation:.3g} rad"
    return Verdict(pose_ok and limits_ok, perr, rerr, violation, reason)
