"""``my_dls``: an example out-of-tree solver for ik-testbed (registered by the entry point
``my_dls = "my_ik_solver:MyDLS"`` in group ``ik_testbed.solvers``, see ``pyproject.toml``).

Method: damped least squares on the SE(3) error ``e = log6(T(q)⁻¹ T*)`` in the tip frame, with
Pinocchio's FK and LOCAL frame Jacobian: ``Δq = Jᵀ (J Jᵀ + λ I)⁻¹ e`` (Jlog6 neglected, so it
is the plain Newton-like DLS step), ``q ← into_limits(q + Δq)``, until ‖e‖ < ``eps`` or
``max_iterations``. No restarts, deterministic.

Conventions (those of ik-testbed, ``testbed.poses``): ``target`` is ``transform_tip_to_base``
(4×4, metres) of ``robot.tip`` in ``robot.base``; ``seed`` and the returned ``q`` are joint
angles in radians ordered as ``robot.joint_names``; the answer always lies within the joint
limits (continuous joints wrapped into their range). The harness re-verifies every answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option


@dataclass(frozen=True)
class MyDLSOptions:
    """Options of :class:`MyDLS`."""

    eps: float = option(1e-7, "stop when ‖log6(T⁻¹T*)‖ < eps (m and rad mixed)",
                        bounds=(1e-15, 1.0))
    max_iterations: int = option(300, "iterations of one solve", bounds=(1, 100_000))
    damping: float = option(1e-8, "damping λ of J Jᵀ + λ I", bounds=(0.0, 1e3))


class MyDLS(Solver):
    """Damped least squares on the tip-frame SE(3) log error, clamped into the limits."""

    name = "my_dls"
    description = "example plugin: damped least squares on the SE(3) log error (Pinocchio)"
    Options = MyDLSOptions

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        robot, opt = self.robot, self.options
        model, data, frame = robot.model, robot.data, robot.tip_frame_id
        goal = pin.SE3(target)
        q = robot.into_limits(seed)
        eye6 = np.eye(6)
        for it in range(1, opt.max_iterations + 1):
            pin.framesForwardKinematics(model, data, q)
            err = pin.log6(data.oMf[frame].actInv(goal)).vector  # in the tip frame
            if np.linalg.norm(err) < opt.eps:
                return IKResult(q, Status.SOLVED, it, "converged")
            jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL)
            step = jac.T @ np.linalg.solve(jac @ jac.T + opt.damping * eye6, err)
            stepped = robot.into_limits(q + step)
            if not np.all(np.isfinite(stepped)):  # a target far away overflows the error
                break
            q = stepped
        return IKResult(q, Status.NOT_CONVERGED, opt.max_iterations,
                        f"no convergence in {opt.max_iterations} iterations")
