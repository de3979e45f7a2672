"""Reachability of task targets, known before any solver runs, never guessed from failures.

Every target of a task is classified as

* ``reachable``: some configuration within the joint limits reaches it exactly — the target
  is the forward kinematics of an in-limit configuration (random poses, self-motion sweeps,
  the samples of a joint-space path that stay within the limits), or, on an exactly S-R-S arm,
  the analytic feasible arm-angle set of :meth:`solvers.arm_angle.ArmAngleSolver.
  feasible_intervals` is not empty on some branch; on a near-S-R-S arm (solved on its
  idealised geometry) only when, in addition, the arm-angle solver's answer passes the
  harness's verification on the true model (a witness);
* ``unreachable``: on an exactly S-R-S arm, no branch has a feasible arm angle: the target is
  out of reach (``|SW|`` outside what the elbow can make, no closed-form solution) or every
  solution is beyond a joint limit. The classification is of the exact pose; a solver's answer
  within the verification tolerance (1e-5 m, 1e-4 rad) of a target just beyond the boundary
  can still verify, and the report counts such answers (``verified_unreachable``);
* ``unknown``: anything else (a pose path on a robot that is not S-R-S, a near-S-R-S target
  without a witness, a joint-space sample beyond the limits on such robots).

The arm-angle solver used is built with the robot's ``axis_tolerance`` (config) or the solver's
default, exactly as a run builds it.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.errors import TestbedError
from testbed.robots import Robot

REACHABLE, UNREACHABLE, UNKNOWN = "reachable", "unreachable", "unknown"
CLASSES = (REACHABLE, UNREACHABLE, UNKNOWN)


@functools.lru_cache(maxsize=16)
def srs_solver(robot: Robot) -> Any:
    """The arm-angle solver of ``robot`` (its ``axis_tolerance`` if the config gives one), or
    None if the robot is not S-R-S within that tolerance."""
    import solvers

    options = {} if robot.axis_tolerance is None else {"axis_tolerance": robot.axis_tolerance}
    try:
        return solvers.make("arm_angle", robot, **options)
    except TestbedError:
        return None


def all_reachable(n: int) -> NDArray[np.str_]:
    """``n`` targets made as the FK of in-limit configurations."""
    return np.full(n, REACHABLE, dtype=object)


def pose_reachability(robot: Robot, target: NDArray[np.float64]) -> tuple[str, str]:
    """(class, reason) of one pose (module docstring): the reason names what decided it."""
    solver = srs_solver(robot)
    if solver is None:
        return UNKNOWN, "not an S-R-S robot"
    feasible = solver.feasible_intervals(target)
    if not feasible:
        verdict = (UNREACHABLE, "out of reach")
    elif not any(feasible.values()):
        verdict = (UNREACHABLE, "beyond the joint limits on every branch")
    else:
        verdict = (REACHABLE, "a feasible arm angle")
    if not solver.near_srs:
        return verdict
    if verdict[0] == REACHABLE and _witnessed(robot, solver, target):
        return REACHABLE, "a verified configuration (near-S-R-S arm)"
    return UNKNOWN, "near-S-R-S arm: the idealised geometry is not exact here"


def _witnessed(robot: Robot, solver: Any, target: NDArray[np.float64]) -> bool:
    """Whether the arm-angle solver's answer to ``target`` passes the harness's check."""
    from testbed.verify import verify

    result = solver.solve(target, robot.neutral)
    return result.q is not None and verify(robot, target, result.q).success


def classify_poses(robot: Robot, targets: NDArray[np.float64]) -> NDArray[np.str_]:
    """The class of every target (n, 4, 4) (module docstring)."""
    if srs_solver(robot) is None:
        return np.full(len(targets), UNKNOWN, dtype=object)
    return np.array([pose_reachability(robot, t)[0] for t in targets], dtype=object)


def classify_generated(robot: Robot, configurations: NDArray[np.float64],
                       targets: NDArray[np.float64]) -> NDArray[np.str_]:
    """Targets made as the FK of ``configurations`` (n, nq): reachable where the
    configuration is within the limits, else classified as a pose (:func:`classify_poses`)."""
    inside = np.array([robot.within_limits(q) for q in configurations], dtype=bool)
    out = np.full(len(targets), REACHABLE, dtype=object)
    if not inside.all():
        out[~inside] = classify_poses(robot, targets[~inside])
    return out


def counts(classes: NDArray[Any]) -> dict[str, int]:
    """How many targets of each class (None entries: not classified)."""
    values = [str(c) for c in classes if c is not None and c == c]
    return {c: values.count(c) for c in CLASSES}


def first_unreachable(robot: Robot, targets: NDArray[np.float64], classes: NDArray[Any]
                      ) -> tuple[int, str] | None:
    """(index, reason) of the first unreachable target, or None."""
    where = np.flatnonzero(classes == UNREACHABLE)
    if not where.size:
        return None
    i = int(where[0])
    return i, pose_reachability(robot, targets[i])[1]
