"""``trac_ik``: TRAC-IK (Beeson & Ames, "TRAC-IK: An open-source library for improved solving of
generic inverse kinematics", IEEE-RAS Humanoids 2015) through the pytracik bindings, on the
robot's chain URDF (base → tip).

TRAC-IK runs KDL's Newton solver and an SQP solver concurrently until ``timeout`` and accepts a
configuration when every component of the twist between the reached and the target pose (KDL's
``diff``: the position difference and the rotation vector, in the base frame) is within ``eps``.
Settings: the solve type ``Speed`` (return the first solution; TRAC-IK's default and the one its
paper benchmarks) and its default ``timeout`` of 5 ms. ``eps`` is chosen so that TRAC-IK's own
acceptance implies the testbed's default tolerance profile: a twist with every component
≤ ε has ‖Δp‖ ≤ √3·ε and rotation angle ≤ √3·ε, so ε = 5e-6 gives ≤ 8.7e-6 m ≤ 1e-5 m and
≤ 8.7e-6 rad ≤ 1e-4 rad (TRAC-IK's default 1e-5 allowed up to 1.7e-5 m, which failed the
profile). Its claims are therefore held to the ``default`` profile.

Joint limits: TRAC-IK stores them in single precision, and a float32 limit can lie up to
~5e-8 rad outside the float64 one, so an answer at a limit could leave the robot's range. The
limits given to TRAC-IK are therefore the float32 values nearest *inside* the robot's limits
(at most ~2e-7 rad of range lost); its answers then respect the robot's limits as returned,
with no clipping.
A continuous joint is a revolute joint limited to ``±continuous_range`` in the chain URDF,
so KDL keeps it in that range (it does not cross ±π); its seed is wrapped into that range.

Time budget: TRAC-IK's own ``timeout`` is its clock. With an interface ``time_budget``
(:meth:`solvers.base.Solver.solve`) the timeout of the solve is the smaller of the two; pytracik
fixes the timeout when its solver is built, so one TRAC-IK solver per timeout value is built on
first use (before the solve's clock starts, :meth:`prepare_time_budget`) and kept (a small
cache). A failure when the budget was the smaller is reported with
``info["deadline_hit"]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, missing_package, option, optional_import
from testbed.errors import SolverError
from testbed.robots import Robot

pytracik, _IMPORT_ERROR = optional_import("pytracik")  # optional extra "peers"

SOLVE_TYPES = ("Speed", "Distance", "Manip1", "Manip2")


@dataclass(frozen=True)
class TracIKOptions:
    """Options of :class:`TracIKSolver`."""

    timeout: float = option(0.005, "time budget of one solve (s); TRAC-IK's default",
                            bounds=(1e-6, 60.0))
    eps: float = option(5e-6, "acceptance on each twist component (m, rad); 5e-6 implies the "
                              "default tolerance profile", bounds=(1e-15, 1.0))
    solve_type: str = option("Speed", "TRAC-IK solve type", choices=SOLVE_TYPES)


def limits_inside_float32(lower: NDArray, upper: NDArray) -> tuple[NDArray, NDArray]:
    """The float32 values nearest to ``lower``/``upper`` that lie inside ``[lower, upper]``."""
    lo = lower.astype(np.float32)
    hi = upper.astype(np.float32)
    lo = np.where(lo.astype(np.float64) < lower, np.nextafter(lo, np.float32(np.inf)), lo)
    hi = np.where(hi.astype(np.float64) > upper, np.nextafter(hi, np.float32(-np.inf)), hi)
    return lo.astype(np.float64), hi.astype(np.float64)


class TracIKSolver(Solver):
    """TRAC-IK through pytracik."""

    name = "trac_ik"
    description = "TRAC-IK (KDL Newton + SQP, pytracik) on the chain URDF (extra: peers)"
    Options = TracIKOptions
    deterministic = False  # random restarts until a wall-clock timeout
    honours_deadline = True
    captures_stdout = True  # NLopt prints "NaNs from NLOpt!!" on stdout: kept in info["stdout"]

    @classmethod
    def skip(cls) -> str | None:
        return missing_package("pytracik", _IMPORT_ERROR)

    def __init__(self, robot: Robot, options: TracIKOptions | None = None) -> None:
        super().__init__(robot, options)
        opt = self.options
        if not (opt.timeout > 0 and opt.eps > 0):
            raise SolverError(f"trac_ik: options timeout and eps must be > 0, got "
                              f"{opt.timeout} and {opt.eps}")
        self._limits32 = limits_inside_float32(robot.lower, robot.upper)
        self._solvers: dict[float, object] = {}
        self._solver = self._solver_for(opt.timeout)
        self._lo32 = np.asarray(pytracik.get_joint_lower_bounds(self._solver))
        self._hi32 = np.asarray(pytracik.get_joint_upper_bounds(self._solver))
        self._wrap = bool(np.any(getattr(robot, "continuous", False)))

    def prepare_time_budget(self, time_budget: float) -> None:
        if time_budget < self.options.timeout:
            self._solver_for(time_budget)

    def _solver_for(self, timeout: float) -> object:
        """The pytracik solver with ``timeout`` (s), built on first use (at most 64 kept)."""
        solver = self._solvers.get(timeout)
        if solver is None:
            if len(self._solvers) >= 64:
                self._solvers = {self.options.timeout: self._solver}
            robot, opt = self.robot, self.options
            solver = pytracik.TRAC_IK(robot.base, robot.tip, robot.chain.urdf, timeout,
                                      opt.eps, getattr(pytracik.SolveType, opt.solve_type))
            pytracik.set_joint_limits(solver, *(v.tolist() for v in self._limits32))
            self._solvers[timeout] = solver
        return solver

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        x, y, z, w = _quaternion_xyzw(target)
        if self._wrap:  # a continuous joint's seed is wrapped into its range, not clipped
            seed = self.robot.into_limits(seed)
        start = np.clip(seed, self._lo32, self._hi32)
        solver, by_budget = self._solver, False
        budget = self.time_budget
        if budget is not None and budget < self.options.timeout:
            solver, by_budget = self._solver_for(budget), True
        out = pytracik.ik(solver, start, target[0, 3], target[1, 3], target[2, 3],
                          x, y, z, w)
        if out[0] < 0:
            if by_budget:
                return IKResult(None, Status.NOT_CONVERGED, 0, f"TRAC-IK returned "
                                f"{int(out[0])}: time budget reached", {"deadline_hit": True})
            return IKResult(None, Status.NOT_CONVERGED, 0, f"TRAC-IK returned {int(out[0])}")
        q = np.asarray(out[1:], dtype=np.float64)
        robot = self.robot
        if np.any(q < robot.lower) or np.any(q > robot.upper):
            # TRAC-IK's SQP path can end a hair beyond a bound (9.5e-8 rad seen on NERO, seed
            # far outside the limits); up to 1e-6 rad it is clipped and the pose re-checked
            # (the claim must hold for the returned q), else the answer is not claimed
            violation = robot.limit_violation(q)
            if violation > 1e-6:
                return IKResult(q, Status.JOINT_LIMITS, 0, f"TRAC-IK converged {violation:.3g} "
                                "rad beyond a joint limit")
            q = np.clip(q, robot.lower, robot.upper)
            from testbed.verify import verify

            if not verify(robot, target, q, self.tolerance).success:
                return IKResult(q, Status.NOT_CONVERGED, 0, "TRAC-IK converged beyond a joint "
                                "limit; clipped, the pose misses the tolerance")
            return IKResult(q, Status.SOLVED, 0, "TRAC-IK converged (clipped "
                            f"{violation:.2g} rad into the limits)", {"clipped": violation})
        return IKResult(q, Status.SOLVED, 0, "TRAC-IK converged")


def _quaternion_xyzw(target: NDArray[np.float64]) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` of the target's rotation (pytracik's order), by
    Shepperd's method with plain floats (a few hundred ns, no array allocation)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = target[:3, :3].tolist()
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        return (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s
    if m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        return 0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s
    if m11 >= m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        return (m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s
    s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
    return (m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s
