"""``pinocchio_dls``: damped least squares on the SE(3) log error (Pinocchio's documented IK
example, applied to the tip frame), joint limits enforced by clamping, optional random restarts
within the limits (TRAC-IK style). Continuous joints are wrapped into their
range instead of clamped (``Robot.into_limits``), so an iteration may cross ±π.

Every solve stops at ``max_iterations`` per attempt and ``restarts + 1`` attempts (both bounded,
``DLSOptions``), or earlier at the deadline of the solve's ``time_budget`` (the interface's,
:meth:`solvers.base.Solver.solve`, and/or the option ``time_budget``: the earlier deadline
wins), checked before every iteration and restart. With neither budget (the option's default
is None) only the iteration caps stop a solve, and it is deterministic (the restart generator
is reset at every solve). A solve stopped by the deadline is ``not_converged`` with
``info["deadline_hit"]``. A seed outside the limits is clipped into them.

Iteration (Pinocchio docs, "Inverse kinematics (clik)"): with ``M`` the tip pose and ``M*`` the
target, ``e = log(M⁻¹M*)``, ``J = −Jlog6(M*⁻¹M) · J_tip^local``,
``v = −Jᵀ (J Jᵀ + λ I)⁻¹ e``, ``q ← clip(q ⊕ step·v)``, until ``‖e‖ < eps``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option


@dataclass(frozen=True)
class DLSOptions:
    """Options of :class:`PinocchioDLS`."""

    eps: float = option(1e-6, "convergence threshold on ‖log(M⁻¹M*)‖ (m and rad mixed)",
                        bounds=(1e-15, 1.0))
    max_iterations: int = option(200, "iterations per attempt", bounds=(1, 100_000))
    step: float = option(1.0, "integration step on the DLS velocity (the example's DT)",
                         bounds=(1e-6, 10.0))
    damping: float = option(1e-6, "damping λ of J Jᵀ + λ I", bounds=(0.0, 1e6))
    restarts: int = option(0, "extra attempts from random configurations within the limits",
                           bounds=(0, 1_000_000))
    time_budget: float | None = option(None, "total time (s) for one solve including restarts "
                                       "(None: none; the interface time_budget also applies, "
                                       "the earlier deadline wins)", bounds=(1e-6, 60.0))
    random_seed: int = option(0, "seed of the restart generator (reset at every solve)",
                              bounds=(0, 2**63 - 1))


class PinocchioDLS(Solver):
    """Damped least-squares IK on the SE(3) log error with Pinocchio."""

    name = "pinocchio_dls"
    description = "Pinocchio damped least squares on the SE(3) log error, clamped, random restarts"
    Options = DLSOptions
    honours_deadline = True

    def option_time_budget(self) -> float | None:
        return self.options.time_budget

    def _attempt(self, target: pin.SE3, q: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], bool, int]:
        model, data, fid, opt = self.robot.model, self.robot.data, self.robot.tip_frame_id, \
            self.options
        into_limits = self.robot.into_limits
        eye6 = np.eye(6)
        for it in range(1, opt.max_iterations + 1):
            pin.framesForwardKinematics(model, data, q)
            current_to_target = data.oMf[fid].actInv(target)
            err = pin.log6(current_to_target).vector
            if np.linalg.norm(err) < opt.eps:
                return q, True, it
            if self._past_deadline():
                return q, False, it
            jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            jac = -pin.Jlog6(current_to_target.inverse()) @ jac
            v = -jac.T @ np.linalg.solve(jac @ jac.T + opt.damping * eye6, err)
            stepped = into_limits(pin.integrate(model, q, v * opt.step))
            if not np.isfinite(stepped).all():  # the error overflowed (a target far away)
                return q, False, it
            q = stepped
        pin.framesForwardKinematics(model, data, q)
        err = pin.log6(data.oMf[fid].actInv(target)).vector
        return q, bool(np.linalg.norm(err) < opt.eps), opt.max_iterations

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        opt = self.options
        goal = pin.SE3(target)
        rng = np.random.default_rng(opt.random_seed)
        start = self.robot.into_limits(seed)
        total = 0
        for attempt in range(opt.restarts + 1):
            q, converged, iterations = self._attempt(goal, start)
            total += iterations
            if converged:
                return IKResult(q, Status.SOLVED, total, "converged",
                                {"restarts_used": attempt})
            if attempt < opt.restarts and self._past_deadline():
                break
            start = self.robot.random_q(rng)
        reason = "time budget reached" if self._deadline_hit else "iteration caps reached"
        return IKResult(q, Status.NOT_CONVERGED, total,
                        f"no convergence after {attempt + 1} attempt(s): {reason}",
                        {"restarts_used": attempt})
