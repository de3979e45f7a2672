"""Shared machinery of the 6R analytical peers (EAIK, ik-geo) on 7-DoF arms: one joint locked.

The locked arm is described in the product-of-exponentials convention those libraries use:
unit axes ``H`` (6, 3) and offsets ``P`` (7, 3) between consecutive reference points on the
axes at q = 0, in the base frame, with the tool frame's zero-configuration rotation assumed
to be the identity. Locking joint j at value v rotates every later axis, point and the tool
about axis j; the tool rotation is then removed from the target
(``R_target · R_tool(v)ᵀ``). Geometry comes from the robot model (Pinocchio at q = 0), never
from the libraries' URDF loaders (which assume a DH-aligned tip frame).

Lock policy (option ``lock``): ``seed`` tries the seed's value of the locked joint only;
``scan`` tries it first, then values ``seed ± k·step`` within the joint's limits, nearest first.
At the first value with an in-limits solution, the one nearest the seed is returned.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from solvers.arm_angle.geometry import axes_at_zero, srs_geometry
from solvers.base import IKResult, Solver, Status, option
from testbed.errors import SolverError
from testbed.robots import Robot

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class LockedOptions:
    """Options of a locked-joint 6R peer."""

    locked_joint: int = option(3, "joint (1-based) held fixed; 3 suits an S-R-S arm")
    lock: str = option("seed", "locked value: the seed's only, or a scan", choices=("seed", "scan"))
    step: float = option(0.05, "scan step of the locked joint (rad)", bounds=(1e-3, 1.0))
    pose_tolerance: float = option(1e-9, "max FK error (m, rotation-matrix entries) kept",
                                   bounds=(1e-15, 1e-3))


class LockedJointSolver(Solver):
    """Base of solvers that lock one joint of a 7-DoF arm and solve the remaining 6R exactly."""

    Options = LockedOptions

    def __init__(self, robot: Robot, options: LockedOptions | None = None) -> None:
        super().__init__(robot, options)
        self._locked = self.options.locked_joint - 1
        if not 0 <= self._locked < robot.nq:
            raise SolverError(f"{self.name}: locked_joint must be in 1..{robot.nq}")
        self._axes, self._points, self._home = axes_at_zero(robot)
        self._keep = [i for i in range(robot.nq) if i != self._locked]

    @classmethod
    def check_robot(cls, robot: Robot) -> None:
        if robot.nq != 7:
            raise SolverError(f"{cls.name} locks one joint of a 7-DoF arm; {robot.name} has "
                              f"{robot.nq} joints")

    def locked_chain(self, value: float, points: NDArray | None = None
                     ) -> tuple[NDArray, NDArray, NDArray]:
        """(H (6, 3), P (7, 3), tool pose at q = 0) of the arm with the locked joint at ``value``;
        ``points`` (7, 3) overrides the reference point on each axis."""
        j = self._locked
        rot = pin.exp3(self._axes[j] * value)
        centre = self._points[j]
        axes = self._axes.copy()
        pts = (self._points if points is None else points).copy()
        for i in range(j + 1, 7):
            axes[i] = rot @ axes[i]
            pts[i] = rot @ (pts[i] - centre) + centre
        home = self._home.copy()
        home[:3, :3] = rot @ self._home[:3, :3]
        home[:3, 3] = rot @ (self._home[:3, 3] - centre) + centre
        kept = pts[self._keep]
        offsets = np.vstack([kept[0], np.diff(kept, axis=0), home[:3, 3] - kept[-1]])
        return axes[self._keep], offsets, home

    @abstractmethod
    def _candidates(self, value: float, target: NDArray[np.float64]) -> list[NDArray]:
        """Exact 6R solutions (6,) for the locked value (least-squares ones excluded)."""

    def _lock_values(self, seed: NDArray[np.float64]) -> list[float]:
        j = self._locked
        lo, hi, start = self.robot.lower[j], self.robot.upper[j], float(seed[j])
        if self.options.lock == "seed":
            return [start]
        values = [start]
        count = int(np.ceil((hi - lo) / self.options.step))
        for k in range(1, count + 1):
            for v in (start + k * self.options.step, start - k * self.options.step):
                if lo <= v <= hi:
                    values.append(v)
        return values

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        robot = self.robot
        lower, upper = robot.lower, robot.upper
        any_exact = False
        for attempt, value in enumerate(self._lock_values(seed)):
            best, best_d = None, np.inf
            for cand in self._candidates(value, target):
                q = np.insert(np.asarray(cand, dtype=np.float64), self._locked, value)
                q = lower + np.mod(q - lower, TWO_PI)  # the 2π representative above lower
                pose = robot.fk(q)
                if np.abs(pose - target).max() > self.options.pose_tolerance:
                    continue
                any_exact = True
                if np.any(q > upper):
                    continue
                d = float(np.linalg.norm(q - seed))
                if d < best_d:
                    best, best_d = q, d
            if best is not None:
                return IKResult(best, Status.SOLVED, attempt + 1, "closed form",
                                {"locked_value": value, "lock_attempts": attempt + 1})
        if any_exact:
            return IKResult(None, Status.JOINT_LIMITS, attempt + 1,
                            "exact solutions exist but none within limits")
        return IKResult(None, Status.UNREACHABLE, attempt + 1,
                        "no exact solution for any locked value tried")


def intersection_points(robot: Robot, axes: NDArray, points: NDArray) -> NDArray | None:
    """Reference points at the axis intersections of an S-R-S arm (S for joints 1-3, the point
    of axis 4 nearest S, W for joints 5-7), as subproblem decompositions need; None if the
    robot is not S-R-S."""
    try:
        geometry = srs_geometry(robot)
    except SolverError:
        return None
    out = points.copy()
    out[0:3] = geometry.shoulder
    out[4:7] = geometry.wrist0
    out[3] = points[3] + axes[3] * ((geometry.shoulder - points[3]) @ axes[3])
    return out
