"""``eaik``: EAIK (Ostermeier et al., "Automatic geometric decomposition for analytical inverse
kinematics", IEEE RA-L 2025; analytical IK by subproblem decomposition) on a 7-DoF arm with one
joint locked; see :mod:`solvers.locked_joint` for the conventions and the lock policy.

Settings from EAIK's documentation (``eaik.IK_HP.HPRobot`` and the C++ ``EAIK.Robot`` it wraps):
the whole 7R arm is given as ``H`` (7, 3) and ``P`` (8, 3) with the tip's zero-configuration
rotation ``R6T`` and EAIK's own joint locking (``fixed_axes = [(j, value)]``), in double
precision. EAIK remodels the reference points itself and flags least-squares solutions
(``is_LS``): only the others are candidates, and EAIK's arrays (``Q``, ``is_LS``) go to the
compiled candidate pick as they are (:func:`solvers.locked_joint.pick`). One EAIK robot is built
per locked value and cached; its ``H``, ``P`` and ``R6T`` do not depend on the locked value and
are converted once per solver, so a new locked value costs only EAIK's own constructor (about
as long as one of its solves; measured in ``docs/performance.md``).

Hot path: with ``lock = "seed"`` and no ``time_budget`` (a solve is one closed form, nothing
to cut short), :meth:`EAIKSolver.solve` calls the locked-joint solve directly once the input
passes the interface's own fast checks, instead of through the interface's layers (deadline
bookkeeping, numpy error state, result re-check), which cost as long as EAIK's own solve; any
other call, and any solve that raises or returns joints that are not finite, goes through
:meth:`solvers.base.Solver.solve`, so answers and errors are those of the interface, bit for
bit (``tests/test_eaik_fast_path.py``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.arm_angle.geometry import axes_at_zero
from solvers.base import IKResult, Solver, missing_package, optional_import
from solvers.locked_joint import LockedJointSolver, LockedOptions, full_offsets
from testbed.robots import Robot

_eaik, _IMPORT_ERROR = optional_import("eaik.pybindings.EAIK")  # optional extra "peers"
_NDARRAY, _F64, _POSE_SHAPE = np.ndarray, np.dtype(np.float64), (4, 4)
_contract_ok: Any = None
""":func:`solvers.fast_contract.contract_ok`, imported on the first solve."""


def eaik_arrays(axes: NDArray, points: NDArray, home: NDArray
                ) -> tuple[NDArray, NDArray, NDArray]:
    """EAIK's ``H`` (3, n), ``P`` (3, n + 1) and ``R6T`` (3, 3) of the whole arm from its axes
    and points at q = 0 (n, 3) and tip pose (4, 4); independent of any locked value."""
    return (np.ascontiguousarray(axes.T), np.ascontiguousarray(full_offsets(points, home).T),
            np.ascontiguousarray(home[:3, :3]))


def _eaik_robot(arrays: tuple[NDArray, NDArray, NDArray], locked: int, value: float) -> Any:
    """EAIK's robot for the arm of :func:`eaik_arrays` with joint ``locked`` (0-based) fixed at
    ``value`` (rad)."""
    return _eaik.Robot(*arrays, [(locked, value)], True)


class EAIKSolver(LockedJointSolver):
    """EAIK on the arm with one joint locked by EAIK's ``fixed_axes``."""

    name = "eaik"
    description = "EAIK subproblem-decomposition IK, one joint locked natively (extra: peers)"

    @classmethod
    def skip(cls) -> str | None:
        return missing_package("EAIK", _IMPORT_ERROR)

    @classmethod
    def decomposition_problem(cls, robot: Robot, locked: int) -> str | None:
        arrays = eaik_arrays(*axes_at_zero(robot))
        lower, upper = robot.lower[locked], robot.upper[locked]
        for value in (0.5 * (lower + upper), lower + 0.3 * (upper - lower)):
            library = _eaik_robot(arrays, locked, float(value))
            if not library.has_known_decomposition():
                return (f"EAIK knows no geometric decomposition of the remaining 6R arm "
                        f"(kinematic family {library.get_kinematic_family()!r}); it would "
                        f"raise at solve time")
        return None

    def __init__(self, robot: Robot, options: LockedOptions | None = None) -> None:
        super().__init__(robot, options)
        self._arrays = eaik_arrays(self._axes, self._points, self._home)
        self._neutral = robot.neutral
        self._seed_shape = (robot.nq,)

    def _build(self, value: float) -> Any:
        return _eaik_robot(self._arrays, self._locked, value)

    def solve(self, target: ArrayLike, seed: ArrayLike | None = None, *,
              time_budget: float | None = None) -> IKResult:
        """:meth:`solvers.base.Solver.solve` (same contract, answers and errors), with the
        hot path of the module docstring: a float64 C-contiguous (4, 4) target and (7,) seed
        that pass the compiled input check (:func:`solvers.fast_contract.contract_ok`, the
        interface's own fast check), ``lock = "seed"`` and no ``time_budget`` are solved by
        the locked-joint solve directly. That solve calls no numpy ufunc (Python floats, the
        library, the compiled pick), so the interface's numpy error state changes nothing
        there; a solve that raises, or whose joints are not a finite float64 (7,) vector, is
        solved again by the interface, which contains and reports it."""
        global _contract_ok
        seed_q = self._neutral if seed is None else seed
        if time_budget is not None or self._scan or type(target) is not _NDARRAY or \
                target.dtype is not _F64 or target.shape != _POSE_SHAPE or \
                type(seed_q) is not _NDARRAY or seed_q.dtype is not _F64 or \
                seed_q.shape != self._seed_shape or not target.flags.carray or \
                not seed_q.flags.carray:
            return Solver.solve(self, target, seed, time_budget=time_budget)
        if _contract_ok is None:
            from solvers.fast_contract import contract_ok

            _contract_ok = contract_ok
        if not _contract_ok(target, seed_q):
            return Solver.solve(self, target, seed, time_budget=time_budget)
        try:
            result = self._solve(target, seed_q)
        except Exception:  # contained and reported by the interface
            return Solver.solve(self, target, seed)
        q = result.q if type(result) is IKResult else 0
        if q is None or (type(q) is _NDARRAY and q.dtype is _F64 and q.shape == self._seed_shape
                         and math.isfinite(sum(q.tolist()))):
            return result
        return Solver.solve(self, target, seed)

    def _candidates(self, library: Any, target: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        solution = library.calculate_IK(target)
        return solution.Q, solution.is_LS
