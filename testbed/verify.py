"""Independent verification of IK answers: Pinocchio FK of the robot model and its limits only.

A solver's own claim of success is never trusted; :func:`verify` recomputes the verdict.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from testbed.poses import position_error, rotation_error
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


def verify(robot: Robot, target: ArrayLike, q: ArrayLike | None,
           tol: Tolerance | str = "default") -> Verdict:
    """Check ``q`` against ``target`` with the robot's own Pinocchio FK and limits.

    ``q = None`` (no answer) and non-finite ``q`` are failures with infinite errors. A continuous
    joint (``robot.continuous``) is never beyond its limits: any finite angle is a valid angle
    of it, whether or not it lies in ``±robot.continuous_range`` (``Robot.limit_violation``).
    """
    tol = TOLERANCES[tol] if isinstance(tol, str) else tol
    if q is None:
        return Verdict(False, np.inf, np.inf, 0.0, "no solution returned")
    qv = np.asarray(q, dtype=np.float64).reshape(-1)
    if qv.shape != (robot.nq,) or not np.all(np.isfinite(qv)):
        return Verdict(False, np.inf, np.inf, np.inf, "q is malformed or not finite")
    pose = robot.fk(qv)
    target = np.asarray(target, dtype=np.float64)
    perr, rerr = position_error(pose, target), rotation_error(pose, target)
    violation = robot.limit_violation(qv)
    if tol.twist is not None:
        twist = pin.log6(pin.SE3(target).inverse() * pin.SE3(pose)).vector
        pose_ok = bool(np.max(np.abs(twist)) <= tol.twist)
    else:
        pose_ok = perr <= tol.position and rerr <= tol.rotation
    limits_ok = violation <= tol.limits
    if pose_ok and limits_ok:
        reason = "ok"
    elif not pose_ok:
        reason = f"pose error {perr:.3g} m / {rerr:.3g} rad beyond tolerance {tol.name!r}"
    else:
        reason = f"joint limit exceeded by {violation:.3g} rad"
    return Verdict(pose_ok and limits_ok, perr, rerr, violation, reason)
