"""``trac_ik``: TRAC-IK (pytracik bindings) on the robot's chain URDF (base → tip).

TRAC-IK runs KDL's Newton solver and an SQP solver concurrently until ``timeout`` and accepts
an answer when every twist component is within ``eps``. Its joint limits are stored in single
precision, so an answer may lie up to ~5e-8 rad beyond a float64 limit: this wrapper clips
the returned q to the robot's limits (a change far below the pose tolerances), and the harness
then verifies the clipped q with its usual ±1e-9 rad. A continuous joint is a revolute joint
limited to ``±continuous_range`` in the chain URDF, so KDL keeps it in that range (it does not
cross ±π); the few float32 ulps beyond are wrapped (``Robot.into_limits``), the same angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, missing_package, option, optional_import
from testbed.poses import rotation_to_quat
from testbed.robots import Robot

pytracik, _IMPORT_ERROR = optional_import("pytracik")  # optional extra "peers"

SOLVE_TYPES = ("Speed", "Distance", "Manip1", "Manip2")


@dataclass(frozen=True)
class TracIKOptions:
    """Options of :class:`TracIKSolver`."""

    timeout: float = option(0.005, "time budget of one solve (s)")
    eps: float = option(1e-5, "acceptance on each twist component")
    solve_type: str = option("Speed", "TRAC-IK solve type", choices=SOLVE_TYPES)


class TracIKSolver(Solver):
    """TRAC-IK through pytracik."""

    name = "trac_ik"
    description = "TRAC-IK (KDL Newton + SQP, pytracik) on the chain URDF (extra: peers)"
    Options = TracIKOptions
    deterministic = False  # random restarts until a wall-clock timeout
    tolerance = "trac_ik"  # it accepts each twist component ≤ eps, not ‖p − p*‖ ≤ 1e-5 m

    @classmethod
    def skip(cls) -> str | None:
        return missing_package("pytracik", _IMPORT_ERROR)

    def __init__(self, robot: Robot, options: TracIKOptions | None = None) -> None:
        super().__init__(robot, options)
        opt = self.options
        self._solver = pytracik.TRAC_IK(robot.base, robot.tip, robot.chain.urdf, opt.timeout,
                                        opt.eps, getattr(pytracik.SolveType, opt.solve_type))
        self._lo32 = np.asarray(pytracik.get_joint_lower_bounds(self._solver))
        self._hi32 = np.asarray(pytracik.get_joint_upper_bounds(self._solver))

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        w, x, y, z = rotation_to_quat(target[:3, :3])
        start = np.clip(self.robot.into_limits(seed), self._lo32, self._hi32)
        out = pytracik.ik(self._solver, start, target[0, 3], target[1, 3], target[2, 3],
                          x, y, z, w)  # pytracik takes the quaternion as (x, y, z, w)
        if out[0] < 0:
            return IKResult(None, Status.NOT_CONVERGED, 0, f"TRAC-IK returned {int(out[0])}")
        q = self.robot.into_limits(out[1:])  # a continuous joint is wrapped, not clipped
        return IKResult(q, Status.SOLVED, 0, "TRAC-IK converged")
