"""``mink``: differential IK as a QP with mink (MuJoCo kinematics), iterated to convergence.

Each iteration solves mink's QP for a velocity with one ``FrameTask`` on the tip body (position
and orientation cost 1) and a ``ConfigurationLimit``, then integrates it over ``dt`` and clamps
to the limits (the QP's limit constraint alone lets q overshoot by up to ~1e-6 rad). The MuJoCo
model is compiled from the robot's own chain URDF (see :mod:`testbed.robots.mujoco_model`);
continuous joints are unlimited there and wrapped into their range after each step
(``Robot.into_limits``), so they may cross ±π.

A solve stops at ``max_iterations`` (bounded, ``MinkOptions``), or earlier at the deadline of
its time budget (the interface ``time_budget`` of :meth:`solvers.base.Solver.solve` and/or the
option ``time_budget``; the earlier deadline wins), checked before every QP. With neither (the
option's default is None) only the iteration cap stops a solve and it is deterministic. When the
QP backend finds no solution (mink's ``NoSolutionFound``, e.g. for a target kilometres away)
the solve ends as ``not_converged`` with the configuration reached so far and the backend's
message; any other exception becomes ``Status.ERROR`` in :class:`~solvers.base.Solver`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option

try:  # optional at import time: the registry reports the reason
    import mink
    import qpsolvers

    _QP_SOLVERS = tuple(s for s in ("daqp", "osqp", "proxqp", "quadprog")
                        if s in qpsolvers.available_solvers)
    _IMPORT_ERROR = None
except ImportError as exc:  # pragma: no cover - mink is a hard dependency
    _QP_SOLVERS = ()
    _IMPORT_ERROR = str(exc)


@dataclass(frozen=True)
class MinkOptions:
    """Options of :class:`MinkSolver`."""

    qp_solver: str = option(_QP_SOLVERS[0] if _QP_SOLVERS else "daqp",
                            "qpsolvers backend (default: the fastest installed, daqp)",
                            choices=_QP_SOLVERS)
    dt: float = option(1.0, "integration time step of each QP velocity (s)", bounds=(1e-6, 10.0))
    damping: float = option(1e-6, "Levenberg-Marquardt damping of the QP", bounds=(0.0, 1e6))
    position_eps: float = option(1e-6, "convergence threshold on the position error (m)",
                                 bounds=(1e-15, 1.0))
    rotation_eps: float = option(1e-6, "convergence threshold on the rotation error (rad)",
                                 bounds=(1e-15, 1.0))
    max_iterations: int = option(200, "QP iterations per solve", bounds=(1, 100_000))
    time_budget: float | None = option(None, "time budget for one solve (s) (None: none; the "
                                             "interface time_budget also applies, the earlier "
                                             "deadline wins)", bounds=(1e-6, 60.0))


class MinkSolver(Solver):
    """mink QP differential IK, iterated to convergence."""

    name = "mink"
    description = "mink differential-IK QP (FrameTask + ConfigurationLimit) iterated, MuJoCo FK"
    Options = MinkOptions
    honours_deadline = True

    def option_time_budget(self) -> float | None:
        return self.options.time_budget

    @classmethod
    def skip(cls) -> str | None:
        if _IMPORT_ERROR:
            return f"mink or qpsolvers not importable: {_IMPORT_ERROR}"
        if not _QP_SOLVERS:
            return "no supported qpsolvers backend installed (daqp, osqp, proxqp, quadprog)"
        return None

    def __init__(self, robot, options=None) -> None:
        super().__init__(robot, options)
        from testbed.robots.mujoco_model import mujoco_model

        self._model = mujoco_model(robot)
        self._configuration = mink.Configuration(self._model)
        self._task = mink.FrameTask(robot.tip, "body", position_cost=1.0, orientation_cost=1.0)
        self._limits = [mink.ConfigurationLimit(self._model)]

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        opt = self.options
        conf, task = self._configuration, self._task
        task.set_target(mink.SE3.from_matrix(target))
        q = self.robot.into_limits(seed)
        conf.update(q)
        for it in range(opt.max_iterations + 1):
            err = task.compute_error(conf)
            if np.linalg.norm(err[:3]) < opt.position_eps and \
                    np.linalg.norm(err[3:]) < opt.rotation_eps:
                return IKResult(conf.q.copy(), Status.SOLVED, it, "converged")
            if it == opt.max_iterations or self._past_deadline():
                break
            try:
                velocity = mink.solve_ik(conf, [task], opt.dt, opt.qp_solver, opt.damping,
                                         limits=self._limits)
            except mink.NoSolutionFound as exc:  # the QP has no answer: this solve has none
                return IKResult(conf.q.copy(), Status.NOT_CONVERGED, it,
                                f"QP found no solution at iteration {it}: {exc}")
            # mink's ConfigurationLimit lets q overshoot a limit by ~1e-7 rad: clamp like DLS
            conf.update(self.robot.into_limits(conf.integrate(velocity, opt.dt)))
        return IKResult(conf.q.copy(), Status.NOT_CONVERGED, it,
                        "time budget reached" if self._deadline_hit else "iteration cap reached")
