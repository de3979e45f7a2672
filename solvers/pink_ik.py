"""``pink``: Pink (Caron et al., "Pink: Python inverse kinematics based on Pinocchio",
https://github.com/stephane-caron/pink, 2024) differential IK, iterated to convergence.

Each iteration solves Pink's QP (``pink.solve_ik``) for a velocity with one ``FrameTask`` on the
tip frame (position and orientation cost 1, Pink's examples) and Pink's ``ConfigurationLimit``
(its default gain 0.5), integrates it over ``dt`` and clamps to the limits (the limit is a
constraint on the step, so q can still overshoot by ~1e-9 rad). Settings from Pink's
documentation: the QP backend via qpsolvers, ``daqp`` when installed (the one Pink's examples
pick first), else ``osqp``; Pink's default Levenberg-Marquardt damping 1e-12. The model is the
robot's own Pinocchio model (Pink is built on Pinocchio), with its own ``Data``. Stops when the
task error is below ``position_eps``/``rotation_eps`` or after ``max_iterations`` (an iteration
cap, no clock: deterministic), or earlier at the deadline of the interface ``time_budget``
(:meth:`solvers.base.Solver.solve`), checked before every QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option
from solvers.peer_support import check_tip_name_unique, import_peer, missing_module
from testbed.robots import Robot

PACKAGE, MODULE = "pin-pink", "pink"  # optional extra "peers"
try:
    import qpsolvers

    _QP_SOLVERS = tuple(s for s in ("daqp", "osqp", "proxqp", "quadprog")
                        if s in qpsolvers.available_solvers)
except ImportError:  # pragma: no cover - qpsolvers is a dependency of the testbed
    _QP_SOLVERS = ()


@dataclass(frozen=True)
class PinkOptions:
    """Options of :class:`PinkSolver`."""

    qp_solver: str = option(_QP_SOLVERS[0] if _QP_SOLVERS else "daqp",
                            "qpsolvers backend (default: daqp when installed)",
                            choices=_QP_SOLVERS)
    dt: float = option(1.0, "integration time step of each QP velocity (s)",
                       bounds=(1e-6, 10.0))
    damping: float = option(1e-12, "Levenberg-Marquardt damping of the QP (Pink's default)",
                            bounds=(0.0, 1e6))
    limit_gain: float = option(0.5, "ConfigurationLimit gain (Pink's default)",
                               bounds=(1e-6, 1.0))
    position_eps: float = option(1e-6, "convergence threshold on the position error (m)",
                                 bounds=(1e-15, 1.0))
    rotation_eps: float = option(1e-6, "convergence threshold on the rotation error (rad)",
                                 bounds=(1e-15, 1.0))
    max_iterations: int = option(200, "QP iterations per solve", bounds=(1, 100_000))


class PinkSolver(Solver):
    """Pink differential-IK QP, iterated to convergence."""

    name = "pink"
    description = "Pink differential-IK QP (FrameTask + ConfigurationLimit) iterated, " \
                  "Pinocchio (extra: peers)"
    Options = PinkOptions
    honours_deadline = True

    @classmethod
    def skip(cls) -> str | None:
        missing = missing_module(PACKAGE, MODULE)
        if missing:
            return missing
        if not _QP_SOLVERS:
            return "no supported qpsolvers backend installed (daqp, osqp, proxqp, quadprog)"
        return None

    @classmethod
    def check_robot(cls, robot: Robot) -> None:
        """Pink's ``FrameTask`` names its frame, and Pink refuses a name several frames share
        ("Several frames match the filter"), which would fail every solve."""
        check_tip_name_unique(cls.name, robot)

    def __init__(self, robot: Robot, options: PinkOptions | None = None) -> None:
        super().__init__(robot, options)
        opt = self.options
        self._pink = import_peer(PACKAGE, MODULE)
        from pink.exceptions import NoSolutionFound
        from pink.limits import ConfigurationLimit
        from pink.tasks import FrameTask

        self._no_solution = NoSolutionFound
        self._data = robot.model.createData()
        self._task = FrameTask(robot.tip, position_cost=1.0, orientation_cost=1.0)
        self._limits = [ConfigurationLimit(robot.model, config_limit_gain=opt.limit_gain)]

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        opt, task, robot, pink = self.options, self._task, self.robot, self._pink
        configuration = pink.Configuration(robot.model, self._data,
                                           np.clip(seed, robot.lower, robot.upper),
                                           copy_data=False)
        task.set_target(pin.SE3(target))
        for it in range(opt.max_iterations + 1):
            err = task.compute_error(configuration)
            if np.linalg.norm(err[:3]) < opt.position_eps and \
                    np.linalg.norm(err[3:]) < opt.rotation_eps:
                return IKResult(configuration.q.copy(), Status.SOLVED, it, "converged")
            if it == opt.max_iterations or self._past_deadline():
                break
            try:
                velocity = pink.solve_ik(configuration, [task], opt.dt, solver=opt.qp_solver,
                                         damping=opt.damping, limits=self._limits,
                                         safety_break=False)
            except self._no_solution:
                return IKResult(configuration.q.copy(), Status.NOT_CONVERGED, it,
                                "the QP found no velocity (infeasible limits)")
            configuration.update(np.clip(configuration.integrate(velocity, opt.dt),
                                         robot.lower, robot.upper))
        return IKResult(configuration.q.copy(), Status.NOT_CONVERGED, it,
                        "time budget reached" if self._deadline_hit else "iteration cap reached")
