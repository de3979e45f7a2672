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

Joint limits are bounds on SNOPT's variables, which SNOPT holds only to its "Minor feasibility
tolerance" (SNOPT 7 user's guide, default 1e-6): with that default, on 600 NERO targets with
joints at their limits, 42 of the 400 answers SNOPT called feasible were beyond a limit, 40 of
them by more than the harness's 1e-9 rad (up to 4.2e-7 rad; 8 false successes in the fuzz
run). It is set to 1e-9 as well: then 1 of 400 was beyond a limit, by 1e-13 rad, with the same
400 successes in the same time. Before a success is claimed the answer is checked against the
robot's limits: an excess up to the minor tolerance (SNOPT's stated accuracy on bounds, 1e-9
rad per joint by default) is clipped into the limits and reported in ``info["clipped"]``; a
larger one is ``Status.JOINT_LIMITS``. The iteration limits are SNOPT 7's defaults ("Major
iterations limit" 1000, "Iterations limit" 10 000; identical answers to leaving them unset on
200 targets), set explicitly so that they are bounded options. No time limit is set by
default.

Time budget: the interface ``time_budget`` (:meth:`solvers.base.Solver.solve`) is honoured
through a callback on the program (``AddVisualizationCallback``, which SNOPT's user function
calls at every evaluation of the constraints) that raises once the deadline has passed; Drake
turns that into SNOPT's termination and a ``RuntimeError`` after it, and the solve ends as
``not_converged`` at the last evaluated q with ``info["deadline_hit"]``. (SNOPT's own "Time
limit" option had no effect with the SNOPT pydrake ships: on 20 far targets a 0.1 ms limit left
the times unchanged, up to 17 ms; with the callback a 1 ms budget ended every solve within
1.9 ms.) Without a budget no callback is added.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option
from solvers.peer_support import (
    base_named_world,
    check_library_limits,
    check_library_model,
    import_peer,
    missing_module,
)
from testbed.errors import SolverError, SolverUnavailableError
from testbed.robots import Robot

PACKAGE, MODULE = "drake", "pydrake"  # optional extra "peers"


@dataclass(frozen=True)
class DrakeOptions:
    """Options of :class:`DrakeSolver`."""

    feasibility_tolerance: float = option(1e-9, "SNOPT Major feasibility tolerance "
                                                "(nonlinear constraints)", bounds=(1e-12, 1e-2))
    minor_feasibility_tolerance: float = option(1e-9, "SNOPT Minor feasibility tolerance "
                                                      "(joint-limit bounds)",
                                                bounds=(1e-12, 1e-2))
    major_iterations: int = option(1000, "SNOPT Major iterations limit (SNOPT's default)",
                                   bounds=(1, 100_000))
    minor_iterations: int = option(10_000, "SNOPT Iterations limit, minor iterations in all "
                                           "(SNOPT's default)", bounds=(1, 1_000_000))
    seed_cost: float = option(0.0, "weight of the quadratic cost ‖q − seed‖² (0: none)",
                              bounds=(0.0, 1e6))


class DrakeSolver(Solver):
    """Drake ``InverseKinematics`` (position + orientation constraints, joint limits), SNOPT."""

    name = "drake"
    description = "Drake InverseKinematics NLP (position, orientation, limits), SNOPT " \
                  "(extra: peers)"
    Options = DrakeOptions
    honours_deadline = True

    @classmethod
    def skip(cls) -> str | None:
        return missing_module(PACKAGE, MODULE)

    @classmethod
    def check_robot(cls, robot: Robot) -> None:
        """Drake's parser takes a link named ``world`` for its own world body, so a chain based
        there cannot be welded to the world (Drake: "would connect body world to itself")."""
        if base_named_world(robot):
            raise SolverError(f"drake reserves the link name 'world' for its world body, and "
                              f"the chain of {robot.name} starts at a link named 'world'; give "
                              "the robot the next link as its base (e.g. base = "
                              "\"base_link\")")

    def __init__(self, robot: Robot, options: DrakeOptions | None = None) -> None:
        super().__init__(robot, options)
        opt = self.options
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
        for key, value in (("Major feasibility tolerance", opt.feasibility_tolerance),
                           ("Minor feasibility tolerance", opt.minor_feasibility_tolerance),
                           ("Major iterations limit", opt.major_iterations),
                           ("Iterations limit", opt.minor_iterations)):
            self._solver_options.SetOption(self._snopt.solver_id(), key, value)
        self._identity = d.RotationMatrix()
        self._zero = np.zeros(3)
        check_library_model(self.name, robot, self._fk)
        check_library_limits(self.name, robot, plant.GetPositionLowerLimits(),
                             plant.GetPositionUpperLimits())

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
        if self.deadline is not None:
            if self._past_deadline():
                return IKResult(seed.copy(), Status.NOT_CONVERGED, 0, "time budget reached "
                                "before SNOPT started")
            last = [seed]

            def stop_at_deadline(x: NDArray[np.float64]) -> None:
                last[0] = x
                if self._past_deadline():
                    raise _DeadlineReached("time budget reached")

            prog.AddVisualizationCallback(stop_at_deadline, q)
            try:
                result = self._snopt.Solve(prog, seed, self._solver_options)
            except RuntimeError:
                if not self._deadline_hit:
                    raise
                return IKResult(np.array(last[0], dtype=np.float64), Status.NOT_CONVERGED, 0,
                                "SNOPT stopped: time budget reached")
        else:
            result = self._snopt.Solve(prog, seed, self._solver_options)
        answer = result.GetSolution(q)
        status = result.get_solution_result()
        if not result.is_success():
            return IKResult(answer, Status.NOT_CONVERGED, 0, f"SNOPT: {status.name}")
        excess = self.robot.limit_violation(answer)
        if excess == 0.0:
            return IKResult(answer, Status.SOLVED, 0, "SNOPT: feasible")
        if excess <= self.options.minor_feasibility_tolerance:  # SNOPT's accuracy on bounds
            return IKResult(self.robot.into_limits(answer), Status.SOLVED, 0,
                            f"SNOPT: feasible; clipped {excess:.2g} rad into the limits",
                            {"clipped": excess})
        return IKResult(answer, Status.JOINT_LIMITS, 0, f"SNOPT called it feasible, but it is "
                        f"{excess:.3g} rad beyond a joint limit")


class _DeadlineReached(Exception):
    """Raised in SNOPT's user function to stop a solve at its deadline."""
