"""``ikpy``: IKPy (Manceron, "IKPy", https://github.com/Phylliade/ikpy; an optimisation-based IK
library in pure Python on SciPy) on the robot's chain URDF.

The chain comes from IKPy's own URDF reader (``Chain.from_urdf_file`` from the base link, the
revolute joints active, the fixed ones inactive); one FK comparison at set-up checks it against
the robot. Settings: IKPy's documented defaults for a full-pose target,
``inverse_kinematics_frame(target, initial_position, orientation_mode="all")`` with its default
optimiser ``least_squares`` (SciPy's bounded trust-region reflective least squares on the
position error stacked on the rotation-matrix entries' error, the joint limits as bounds) and
its default tolerances and budget (SciPy's: at most 100·n function evaluations, n = 7;
option ``optimizer_budget`` sets IKPy's portable budget instead). IKPy clips a seed outside
the bounds into them, and SciPy keeps its iterates within the bounds; the bounds IKPy read are
checked at set-up to be no wider than the robot's. IKPy returns a configuration but no success
flag, so the claim is decided here: IKPy's own forward kinematics within the default tolerance
profile (1e-5 m, 1e-4 rad) and the answer within the robot's limits (one FK and one limit test
of the one answer), which the harness then verifies independently.

Time budget: SciPy's ``least_squares`` has no time limit. With an interface ``time_budget``
(:meth:`solvers.base.Solver.solve`) the chain's ``forward_kinematics``, which IKPy's objective
calls once per function evaluation, is wrapped for that solve to raise once the deadline has
passed; the solve then ends as ``not_converged`` at the last evaluated configuration (clipped
into the limits) with ``info["deadline_hit"]``. ``iterations`` is the number of objective
evaluations in that case (0 otherwise: IKPy does not report them).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option
from solvers.peer_support import (
    chain_urdf_file,
    check_library_limits,
    check_library_model,
    import_peer,
    missing_module,
)
from testbed.errors import SolverError
from testbed.poses import position_error, rotation_error
from testbed.robots import Robot

PACKAGE, MODULE = "ikpy", "ikpy"  # optional extra "peers"


@dataclass(frozen=True)
class IKPyOptions:
    """Options of :class:`IKPySolver`."""

    position_tolerance: float = option(1e-5, "claimed solved below this position error (m)",
                                       bounds=(1e-15, 1.0))
    rotation_tolerance: float = option(1e-4, "claimed solved below this rotation error (rad)",
                                       bounds=(1e-15, 1.0))
    optimizer_budget: int = option(0, "IKPy's optimizer_budget (function evaluations); 0: "
                                      "IKPy's default (SciPy's 100·n)", bounds=(0, 100_000))


class IKPySolver(Solver):
    """IKPy's ``inverse_kinematics_frame`` (SciPy least squares within the joint bounds)."""

    name = "ikpy"
    description = "IKPy optimisation IK (SciPy least_squares, bounded) on the chain URDF " \
                  "(extra: peers)"
    Options = IKPyOptions
    honours_deadline = True

    @classmethod
    def skip(cls) -> str | None:
        return missing_module(PACKAGE, MODULE)

    def __init__(self, robot: Robot, options: IKPyOptions | None = None) -> None:
        super().__init__(robot, options)
        ikpy_chain = import_peer(PACKAGE, "ikpy.chain")
        with chain_urdf_file(robot) as path:
            with warnings.catch_warnings():  # the probe (all links active) warns on fixed ones
                warnings.simplefilter("ignore", UserWarning)
                probe = ikpy_chain.Chain.from_urdf_file(str(path), base_elements=[robot.base])
            mask = [link.joint_type == "revolute" for link in probe.links]
            self.chain = ikpy_chain.Chain.from_urdf_file(
                str(path), base_elements=[robot.base], active_links_mask=mask)
        self._active = np.flatnonzero(mask)
        if len(self._active) != robot.nq:
            raise SolverError(f"ikpy read {len(self._active)} revolute joints for {robot.name}, "
                              f"which has {robot.nq}")
        self._full = np.zeros(len(mask))
        check_library_model(self.name, robot, self._fk)
        bounds = np.array([self.chain.links[i].bounds for i in self._active], dtype=np.float64)
        check_library_limits(self.name, robot, bounds[:, 0], bounds[:, 1])
        budget = self.options.optimizer_budget
        self._budget = {"optimizer_budget": budget} if budget else {}

    def _solve_until_deadline(self, target: NDArray[np.float64], start: NDArray[np.float64]
                              ) -> IKResult | None:
        """IKPy's solve with the deadline checked at every objective evaluation: the answer's
        full joint vector in ``self._last_full`` (None returned), or the result of a solve
        stopped by the deadline."""
        chain = self.chain
        fk = type(chain).forward_kinematics
        evaluations = [0]

        def checked_fk(joints: NDArray[np.float64], *args: object, **kwargs: object) -> object:
            evaluations[0] += 1
            if self._past_deadline():
                raise _DeadlineReached
            self._last_full = joints
            return fk(chain, joints, *args, **kwargs)

        self._last_full = start
        chain.forward_kinematics = checked_fk  # type: ignore[method-assign]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                self._last_full = chain.inverse_kinematics_frame(
                    target, initial_position=start, orientation_mode="all", **self._budget)
        except _DeadlineReached:
            q = np.clip(np.asarray(self._last_full, dtype=np.float64)[self._active],
                        self.robot.lower, self.robot.upper)
            return IKResult(q, Status.NOT_CONVERGED, evaluations[0],
                            "time budget reached during IKPy's optimisation")
        finally:
            del chain.forward_kinematics
        return None

    def _fk(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        full = self._full.copy()
        full[self._active] = q
        return self.chain.forward_kinematics(full)

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        start = self._full.copy()
        start[self._active] = seed
        if self.deadline is not None:
            stopped = self._solve_until_deadline(target, start)
            if stopped is not None:
                return stopped
            full = self._last_full
        else:
            with warnings.catch_warnings():  # a seed on a bound is nudged inside with a warning
                warnings.simplefilter("ignore", UserWarning)
                full = self.chain.inverse_kinematics_frame(target, initial_position=start,
                                                           orientation_mode="all", **self._budget)
        q = np.asarray(full, dtype=np.float64)[self._active]
        pose = self.chain.forward_kinematics(full)
        opt = self.options
        if not (position_error(pose, target) <= opt.position_tolerance
                and rotation_error(pose, target) <= opt.rotation_tolerance):
            return IKResult(q, Status.NOT_CONVERGED, 0, "optimiser stopped away from the target")
        excess = self.robot.limit_violation(q)
        if excess > 0.0:
            return IKResult(q, Status.JOINT_LIMITS, 0, f"on the target (IKPy forward kinematics) "
                            f"but {excess:.3g} rad beyond a joint limit")
        return IKResult(q, Status.SOLVED, 0, "converged (IKPy forward kinematics)")


class _DeadlineReached(Exception):
    """Raised from IKPy's objective to stop a solve at its deadline."""
