"""Streaming IK: a :class:`Tracker` takes targets one at a time, as a control loop sends them,
and solves each from its own previous answer.

``tracker = solver.tracker(seed, jump_threshold=0.1)`` works for every solver (the base class
builds this generic tracker: each target is solved by ``solver.solve`` warm-started from the
previous answer, the answer :meth:`Solver.solve_trajectory` gives for the same targets); the
arm-angle solver returns its compiled tracker (:mod:`solvers.arm_angle.tracker`) with the same
interface.

Conventions: targets are ``transform_tip_to_base`` (4×4, m), configurations in rad ordered as
``robot.joint_names``. A step is the L∞ joint distance from the tracker's previous
configuration (the seed before the first target) to the new answer, by the harness's rule
(:func:`testbed.metrics.pair_steps`: a joint's raw difference; a continuous joint's wrapped,
a joint with a range of 2π or more to its reachable representative nearest the previous
value).

Reporting rule (the same for every tracker): each answer's ``info`` has ``step`` and
``discontinuity`` (``step > jump_threshold``); a step that large is never silent.

State: the tracker's configuration :attr:`Tracker.q` is the last answer that has joints (as
``solve_trajectory`` continues from the last returned ``q``); :meth:`Tracker.reset` sets it,
e.g. to the configuration a controller actually reached.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.deadlines import check_time_budget
from solvers.result import BATCH_CODES, IKResult
from testbed.errors import InvalidInputError
from testbed.poses import check_joints

if TYPE_CHECKING:  # the solver is only driven here (solvers.base imports this module)
    from solvers.base import Solver

DEFAULT_JUMP_THRESHOLD = 0.1
"""rad: the default ``jump_threshold`` of a tracker (a step above it is flagged)."""


def check_jump_threshold(value: Any) -> float:
    """``jump_threshold`` as a float, or :class:`InvalidInputError` naming it (a finite number
    of rad, > 0)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"jump_threshold must be a number of rad, got {value!r}")
    threshold = float(value)
    if not (np.isfinite(threshold) and threshold > 0.0):
        raise InvalidInputError(f"jump_threshold must be finite and > 0 rad, got {value!r}")
    return threshold


def output_joints(q_out: Any, nq: int) -> NDArray[np.float64]:
    """``q_out`` of :meth:`Tracker.step_into`: a writable C-contiguous float64 array of ``nq``
    joints, else :class:`InvalidInputError` naming ``q_out``."""
    if not (type(q_out) is np.ndarray and q_out.dtype == np.float64 and q_out.shape == (nq,)
            and q_out.flags.c_contiguous and q_out.flags.writeable):
        raise InvalidInputError(f"q_out: expected a writable C-contiguous float64 array of "
                                f"shape ({nq},), got {type(q_out).__name__} "
                                f"{getattr(q_out, 'dtype', '')} {getattr(q_out, 'shape', '')}")
    return q_out


class Tracker:
    """Generic streaming tracker of any solver (module docstring): each target is solved by
    ``solver.solve`` from the previous answer.

    Args:
        solver: the solver that answers each target.
        seed: the configuration before the first target (default: the mid-range one).
        jump_threshold: rad; a step above it is flagged in ``info['discontinuity']``.
        time_budget: s per target, as in :meth:`Solver.solve` (None: none).
    """

    def __init__(self, solver: Solver, seed: ArrayLike | None = None, *,
                 jump_threshold: float = DEFAULT_JUMP_THRESHOLD,
                 time_budget: float | None = None) -> None:
        from testbed.metrics import pair_steps

        self.solver = solver
        self.robot = solver.robot
        self.jump_threshold = check_jump_threshold(jump_threshold)
        self.time_budget = check_time_budget(time_budget)
        self._pair_steps = pair_steps
        self.q: NDArray[np.float64] = np.empty(0)
        self.reset(seed)

    def reset(self, seed: ArrayLike | None = None) -> None:
        """Continue from ``seed`` (default: the mid-range configuration), forgetting the
        recent motion."""
        start = self.robot.neutral if seed is None else seed
        self.q = np.array(check_joints(start, self.robot.nq, "seed"))

    def step(self, target: ArrayLike) -> IKResult:
        """The answer to ``target`` from the previous configuration, with ``info['step']``
        and ``info['discontinuity']``; a target that breaks the input contract raises (as in
        :meth:`Solver.solve`), an unreachable one is a normal result."""
        result = self.solver.solve(target, self.q, time_budget=self.time_budget)
        if result.q is None:
            return result
        step = float(self._pair_steps(self.robot, self.q[None], result.q[None])[0])
        self.q = np.array(result.q)
        return IKResult(result.q, result.status, result.iterations, result.message,
                        {**result.info, "step": step,
                         "discontinuity": bool(step > self.jump_threshold)})

    def step_into(self, target: ArrayLike, q_out: NDArray[np.float64]) -> int:
        """:meth:`step` writing the answer into ``q_out`` (NaN where there is none); returns
        its status code (:data:`solvers.base.BATCH_STATUSES`: 0 solved, 1 unreachable, 2 joint
        limits, 5 not converged, 6 error). The generic tracker builds the answer as
        :meth:`step` does; the arm-angle tracker's ``step_into`` allocates nothing."""
        out = output_joints(q_out, self.robot.nq)
        result = self.step(target)
        out[:] = np.nan if result.q is None else result.q
        return BATCH_CODES[result.status]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.solver!r})"
