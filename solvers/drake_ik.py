"""``drake``: Drake's ``InverseKinematics`` (Tedrake et al., "Drake: Model-based design and
verification for robotics", https://drake.mit.edu) as a nonlinear program, solved by SNOPT as
shipped in the pydrake wheels.

The plant is a ``MultibodyPlant`` parsed by Drake from the robot's chain URDF, the base link
welded to the world; one FK comparison at set-up checks it against the robot. Each solve builds
the program the way Drake's documentation and tutorials do (``InverseKinematics(plant,
context, with_joint_limits=True)``): a ``PositionConstraint`` holding the tip origin at the
target position and an ``OrientationConstraint`` with angle bound 0 (both exact; the solver's
feasibility tolerance decides how exact), the seed as the initial guess, no cost (a
feasibility problem). SNOPT's "Major feasibility tolerance" (SNOPT 7 user's guide, default
1e-6) is set to 1e-9: with the default, 9 of 60 NERO answers that SNOPT called feasible missed
the default profile; with 1e-9 none did, and the success rate rose. A quadratic cost towards
the seed (also in Drake's examples) was tried and lowered the success rate, so it is off.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option
from solvers.peer_support import check_library_model, import_peer, missing_module
from testbed.errors import SolverError, SolverUnavailableError
from testbed.robots import Robot

PACKAGE, MODULE = "drake", "pydrake"  # optional extra "peers"


@dataclass(frozen=True)
class DrakeOptions:
    """Options of :class:`DrakeSolver`."""

    feasibility_tolerance: float = option(1e-9, "SNOPT Major feasibility tolerance")
    seed_cost: float = option(0.0, "weight of the quadratic cost ‖q − seed‖² (0: none)")


class DrakeSolver(Solver):
    """Drake ``InverseKinematics`` (position + orientation constraints, joint limits), SNOPT."""

    name = "drake"
    description = "Drake InverseKinematics NLP (position, orientation, limits), SNOPT " \
                  "(extra: peers)"
    Options = DrakeOptions

    @classmethod
    def skip(cls) -> str | None:
        return missing_module(PACKAGE, MODULE)

    def __init__(self, robot: Robot, options: DrakeOptions | None = None) -> None:
        super().__init__(robot, options)
        opt = self.options
        if not opt.feasibility_tolerance > 0 or opt.seed_cost < 0:
            raise SolverError(f"drake: option feasibility_tolerance must be > 0 and seed_cost "
                              f"≥ 0, got {opt.feasibility_tolerance} and {opt.seed_cost}")
        self._d = d = import_peer(PACKAGE, "pydrake.all")
        if not d.SnoptSolver().available():
            raise SolverUnavailableError("drake: this pydrake build has no SNOPT")
        plant = d.MultibodyPlant(0.0)
        d.Parser(plant).AddModelsFromString(robot.chain.urdf, "urdf")
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(robot.base))
        plant.Finalize()
        if plant.num_positions() != robot.nq:
            raise SolverError(f"drake read {plant.num_positions()} joints for {robot.name}, "
                              f"which has {robot.nq}")
        self._plant, self._context = plant, plant.CreateDefaultContext()
        self._tip, self._world = plant.GetFrameByName(robot.tip), plant.world_frame()
        self._snopt = d.SnoptSolver()
        self._solver_options = d.SolverOptions()
        self._solver_options.SetOption(self._snopt.solver_id(), "Major feasibility tolerance",
                                       opt.feasibility_tolerance)
        self._identity = d.RotationMatrix()
        self._zero = np.zeros(3)
        check_library_model(self.name, robot, self._fk)

    def _fk(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        self._plant.SetPositions(self._context, q)
        return self._plant.CalcRelativeTransform(self._context, self._world,
                                                 self._tip).GetAsMatrix4()

    def program(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> tuple[Any, Any]:
        """Drake's IK program for ``target`` (and the seed cost if enabled), and its q."""
        d = self._d
        ik = d.InverseKinematics(self._plant, self._context, with_joint_limits=True)
        position = target[:3, 3]
        ik.AddPositionConstraint(self._tip, self._zero, self._world, position, position)
        ik.AddOrientationConstraint(self._world, d.RotationMatrix(target[:3, :3]), self._tip,
                                    self._identity, 0.0)
        prog, q = ik.get_mutable_prog(), ik.q()
        if self.options.seed_cost > 0:
            prog.AddQuadraticErrorCost(self.options.seed_cost * np.eye(len(seed)), seed, q)
        return prog, q

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        prog, q = self.program(target, seed)
        result = self._snopt.Solve(prog, seed, self._solver_options)
        answer = result.GetSolution(q)
        status = result.get_solution_result()
        if result.is_success():
            return IKResult(answer, Status.SOLVED, 0, "SNOPT: feasible")
        return IKResult(answer, Status.NOT_CONVERGED, 0, f"SNOPT: {status.name}")
