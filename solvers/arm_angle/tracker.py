"""The arm-angle solver's streaming tracker: ``solver.tracker(seed, ...)``.

The algorithm and what it guarantees are in :mod:`solvers.arm_angle.online`; this class keeps
its state in one float64 buffer (the solver's geometry, a solve state and the tracker state)
and calls the compiled step once per target: :meth:`ArmAngleTracker.step_into` allocates
nothing (the target contract is checked inside the compiled step; the Python check only runs
to name the rule a refused target breaks), :meth:`ArmAngleTracker.step` builds an
:class:`~solvers.base.IKResult`. ``solve_trajectory(continuity="greedy")`` runs the same
compiled step over a whole path (:func:`online.online_path`), so a tracker fed the same
targets gives the same answers.

Conventions as in :mod:`solvers.tracker`: targets ``transform_tip_to_base`` (4×4, m), joints in
rad; ``info['step']`` the L∞ step from the previous answer, ``info['discontinuity']`` =
``step > jump_threshold``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.arm_angle import kernels as K
from solvers.arm_angle import online as ON
from solvers.base import BATCH_CODES, IKResult, Status
from solvers.tracker import check_jump_threshold, output_joints
from testbed.errors import InvalidInputError, InvalidPoseError
from testbed.poses import check_joints, check_pose

_NDARRAY, _F64 = np.ndarray, np.dtype(np.float64)
_step = ON.online_entry
_BAD, _UNREACHABLE = K.ST_BAD_INPUT, K.ST_UNREACHABLE
_CODES = (BATCH_CODES[Status.SOLVED], BATCH_CODES[Status.UNREACHABLE],
          BATCH_CODES[Status.JOINT_LIMITS], BATCH_CODES[Status.SOLVED],
          BATCH_CODES[Status.INVALID_INPUT], BATCH_CODES[Status.NOT_CONVERGED])
"""Batch status code of each kernel code (an exact singular answer is a solved one)."""
_STATUS = (Status.SOLVED, Status.UNREACHABLE, Status.JOINT_LIMITS, Status.SOLVED,
           Status.INVALID_INPUT, Status.NOT_CONVERGED)
MESSAGES = {K.ST_SOLVED: "closed form, greedy tracking",
            K.ST_SINGULAR: "closed form, greedy tracking, at a singular configuration",
            K.ST_UNREACHABLE: "wrist centre out of reach",
            K.ST_JOINT_LIMITS: "no branch has a feasible arm angle",
            K.ST_NOT_CONVERGED: "closed form of the idealised S-R-S geometry; its refinement "
            "on the true model did not reach the tolerance"}


def tracker_options(options: Any, tie_relative: float | None, tie_tolerance: float | None,
                    jump_threshold: float | None) -> tuple[float, float, float]:
    """(ε, δ factor, jump threshold) of a tracker: the given values, else the solver's
    options; :class:`InvalidInputError` naming a bad one."""
    eps = options.tie_relative if tie_relative is None else tie_relative
    drel = options.tie_tolerance if tie_tolerance is None else tie_tolerance
    for name, value in (("tie_relative", eps), ("tie_tolerance", drel)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or \
                not (np.isfinite(value) and 0.0 <= value <= 100.0):
            raise InvalidInputError(f"{name} must be a number in [0, 100], got {value!r}")
    jump = check_jump_threshold(options.jump_threshold if jump_threshold is None
                                else jump_threshold)
    return float(eps), float(drel), jump


def new_buffer(solver: Any) -> NDArray[np.float64]:
    """A tracker buffer for ``solver``: its geometry and options, a fresh solve state and an
    unconfigured tracker part."""
    buffer = np.full(ON.BUFFER_SIZE, np.nan)
    buffer[:K.GEO_SIZE] = solver._geo
    return buffer


def step_info(out: list[float], code: int, geometry: str | None) -> dict[str, Any]:
    """``info`` of one step from the step's ``out`` record (:data:`online.OUT_SIZE` values)."""
    info: dict[str, Any] = {
        "continuity": "greedy", "psi": out[ON.O_PSI],
        "branch": (int(out[ON.O_S2]), int(out[ON.O_S4]), int(out[ON.O_S6]))}
    if code in (K.ST_SOLVED, K.ST_SINGULAR, K.ST_NOT_CONVERGED):
        info["step"] = out[ON.O_STEP]
        info["discontinuity"] = out[ON.O_DISCONTINUITY] != 0.0
        info["singular"] = code == K.ST_SINGULAR
        info["hu_answer"] = out[ON.O_HU_KEPT] != 0.0
        info["tie_delta"] = out[ON.O_DELTA]
        if out[ON.O_MIN_LO] >= 0.0:
            info["min_step_lower_bound"] = out[ON.O_MIN_LO]
            if out[ON.O_SEARCHED]:
                info["min_step"] = out[ON.O_MIN_HI]
        if out[ON.O_JUNCTION]:
            info["junction"] = True
    if geometry is not None:
        info["geometry"] = geometry
        info["refine_steps"] = int(out[ON.O_REFINE_STEPS])
    return info


def step_message(code: int, info: dict[str, Any]) -> str:
    """The message of one step's answer: what it is, and a flagged jump with its size."""
    message = MESSAGES[code]
    if info.get("discontinuity"):
        message += f"; jump: step {info['step']:.3g} rad"
        if info.get("min_step") is not None:
            message += f" (the smallest possible is {info['min_step']:.3g} rad)"
    return message


class ArmAngleTracker:
    """Compiled streaming tracker of an :class:`~solvers.arm_angle.ArmAngleSolver` (module
    docstring).

    Args:
        solver: the arm-angle solver (its geometry and options are copied).
        seed: the configuration before the first target (default: mid-range).
        tie_relative: ε (default: the solver's option).
        tie_tolerance: δ as a fraction of the recent step size (default: the option).
        jump_threshold: rad; a step above it is flagged (default: the option).
    """

    def __init__(self, solver: Any, seed: ArrayLike | None = None, *,
                 tie_relative: float | None = None, tie_tolerance: float | None = None,
                 jump_threshold: float | None = None) -> None:
        self.solver = solver
        self.robot = solver.robot
        self.tie_relative, self.tie_tolerance, self.jump_threshold = tracker_options(
            solver.options, tie_relative, tie_tolerance, jump_threshold)
        self._buffer = new_buffer(solver)
        self._prev = self._buffer[K.GEO_SIZE + K.STATE_SIZE + ON.K_PREV:][:7]
        self._out = self._buffer[K.GEO_SIZE + K.STATE_SIZE + ON.K_OUT:][:ON.OUT_SIZE]
        self._geometry = solver._geometry_text if solver.near_srs else None
        self._checked_out: NDArray[np.float64] | None = None
        self.reset(seed)

    @property
    def q(self) -> NDArray[np.float64]:
        """The configuration the next step starts from (a copy)."""
        return self._prev.copy()

    def reset(self, seed: ArrayLike | None = None) -> None:
        """Continue from ``seed`` (default: mid-range), forgetting the recent motion."""
        start = self.robot.neutral if seed is None else seed
        ON.configure(self._buffer, np.ascontiguousarray(check_joints(start, 7, "seed")),
                     self.tie_relative, self.tie_tolerance, self.jump_threshold)

    def step_into(self, target: ArrayLike, q_out: NDArray[np.float64]) -> int:
        """Track ``target``: the answer in ``q_out`` (a writable C-contiguous float64 (7,)
        array; on a failure it holds what the step left there), the status code returned
        (:data:`solvers.base.BATCH_STATUSES`: 0 solved, 1 unreachable, 2 joint limits,
        5 not converged). Allocates nothing for a float64 4×4 target and a ``q_out`` used
        before (its checks are remembered; the target's shape and values are checked inside
        the compiled step); a target that breaks the input contract raises
        :class:`~testbed.errors.InvalidPoseError`."""
        if q_out is not self._checked_out:
            self._checked_out = output_joints(q_out, 7)
        if not (type(target) is _NDARRAY and target.dtype is _F64 and target.ndim == 2):
            target = check_pose(target, "target")
        code = _step(self._buffer, target, q_out)
        if code == _BAD:
            check_pose(target, "target")
            raise InvalidPoseError("target: refused by the compiled input check although the "
                                   "Python check accepts it (please report this input)")
        return _CODES[code]

    def step(self, target: ArrayLike) -> IKResult:
        """Track ``target``: an :class:`~solvers.base.IKResult` whose ``info`` has ``step``,
        ``discontinuity``, ``singular`` (an exact singular configuration, claimed as solved),
        ``psi``, ``branch``, ``hu_answer`` (Hu's answer from the previous configuration was
        kept), ``min_step`` / ``min_step_lower_bound`` where the smallest step was bounded,
        and ``junction`` where the recent motion could reach a junction of branches."""
        q = np.empty(7)
        if not (type(target) is _NDARRAY and target.dtype is _F64 and target.ndim == 2):
            target = check_pose(target, "target")
        code = _step(self._buffer, target, q)
        if code == _BAD:
            self.step_into(target, q)  # raises the contract's error
        info = step_info(self._out.tolist(), code, self._geometry)
        if code == _UNREACHABLE:
            return IKResult(None, Status.UNREACHABLE, 0, MESSAGES[code], info)
        iterations = info.get("refine_steps", 0)
        return IKResult(q, _STATUS[code], iterations, step_message(code, info), info)

    def __repr__(self) -> str:
        return f"ArmAngleTracker({self.solver!r})"
