"""Online tracking with a short lookahead: the online tracker's answers, held back ``L``
samples so that a dead end ahead can be avoided before the answers that lead into it are
given out.

A causal tracker (:mod:`solvers.arm_angle.online`) cannot see a feasible arc that closes
ahead of it. When the next ``L`` targets are known — a planner's short horizon, a stream
buffered by ``L`` samples — the tracker can: each target is tracked by the online step as it
arrives, but its answer is *committed* (returned, never changed afterwards) only once the
target ``L`` samples after it has been tracked. While answers are pending, a large step into
the newest target triggers a repair of the shortest tail of the pending window that can be
repaired (:data:`FIRST_WINDOW` samples, ×4 up to every pending answer after the last failed
one): the reachable sets of :func:`tracking.reach_forward` from the answer before the tail
over its targets (exact box sets, as in the ``global`` mode's repair,
:func:`planning.repair_window_at`) find the path whose largest step is smallest (to the
repair's bisection), and it replaces the tail when its largest step is smaller than the
tail's. The shortest tail stays nearest the online path (repairing the whole window at once
steered iiwa14's ``random_sweep_3`` into a later dead end at ``L = 256``).

Trigger (the ``global`` mode's rule, per sample): a step above :data:`planning.BAD_FACTOR` ×
the median of the recent steps (the last :data:`RECENT` steps), above twice the certified
lower bound of any path's step between the two targets (:func:`planning.path_lower_bound`),
above :data:`TRIGGER_FRACTION` × ``jump_threshold`` (a path the online tracker follows
within half the flagging threshold is left as it is: a repair of a small step can steer into
a dead end further ahead, as measured on the iiwa14 stream without this floor), and above 4 ×
the bisection resolution (the median is recomputed every :data:`MEDIAN_EVERY`
pushes).

Guarantees: with ``L = 0`` (or where no repair is triggered) the answers are the online
tracker's, bit for bit; a committed answer never changes; every step of a repaired window is
checked exactly (reachable sets read back step by step); a repair is kept only if it lowers
the window's largest step. Every answer's ``info`` has ``step`` (from the previous
committed answer, the seed before the first), ``discontinuity`` (``step > jump_threshold``),
``lookahead`` (``L``) and ``repaired`` (its pending window was replaced). Not guaranteed: that
a dead end whose cause lies more than ``L`` samples before it is avoided (the ``global``
mode plans the whole path). Cost: one online step per target, plus the repairs (each a few
reachable-set sweeps over at most ``L + 1`` samples) where they are triggered.

Conventions: targets ``transform_tip_to_base`` (4×4, m), joints in rad, steps L∞ (rad,
:func:`tracking.joint_step`).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.arm_angle import kernels as K
from solvers.arm_angle import online as ON
from solvers.arm_angle import planning as PL
from solvers.arm_angle import tracking as TR
from solvers.arm_angle.tracker import (
    _STATUS,
    MESSAGES,
    new_buffer,
    step_info,
    step_message,
    tracker_options,
)
from solvers.base import IKResult, Status
from testbed.errors import InvalidInputError, InvalidPoseError
from testbed.poses import check_joints, check_pose

RECENT = 256  # steps in the recent median of the trigger
MEDIAN_EVERY = 32  # pushes between two computations of that median
FIRST_WINDOW = 64  # samples: the shortest pending tail a repair tries (then ×4 up to all)
TRIGGER_FRACTION = 0.5  # a step is repaired only above this × jump_threshold
MAX_LOOKAHEAD = 100_000  # samples: the largest lookahead accepted
_OK = (K.ST_SOLVED, K.ST_SINGULAR)


def check_lookahead(value: Any) -> int:
    """``value`` as a lookahead in samples (an int in [0, :data:`MAX_LOOKAHEAD`]), else
    :class:`InvalidInputError` saying what was expected."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or \
            not 0 <= int(value) <= MAX_LOOKAHEAD:
        raise InvalidInputError(f"lookahead must be a whole number of samples in "
                                f"[0, {MAX_LOOKAHEAD}], got {value!r}")
    return int(value)


class _Pending:
    """One tracked, not yet committed sample."""

    __slots__ = ("code", "out", "q", "repaired", "target")

    def __init__(self, target: NDArray, q: NDArray, code: int, out: NDArray) -> None:
        self.target, self.q, self.code, self.out = target, q, code, out
        self.repaired = False


class LookaheadTracker:
    """Online tracking of a stream with ``lookahead`` samples of foresight (module docstring).

    ``push(target)`` tracks a target and returns the answer it commits — the one for the
    target ``lookahead`` pushes earlier — or None while fewer targets have arrived;
    ``flush()`` commits the pending answers (the end of the stream). With ``lookahead = 0``
    every push commits its own answer: the online tracker's.

    Args:
        solver: an :class:`~solvers.arm_angle.ArmAngleSolver` (its geometry and options).
        seed: the configuration before the first target (default: mid-range).
        lookahead: samples an answer is held back (default: the solver's ``lookahead``).
        tie_relative: ε of the online step (default: the solver's option).
        tie_tolerance: δ of the online step as a fraction of the recent step size (default:
            the solver's option).
        jump_threshold: rad; a committed step above it is flagged (default: the option).
    """

    def __init__(self, solver: Any, seed: ArrayLike | None = None, *,
                 lookahead: int | None = None, tie_relative: float | None = None,
                 tie_tolerance: float | None = None, jump_threshold: float | None = None
                 ) -> None:
        self.solver = solver
        self.lookahead = check_lookahead(solver.options.lookahead if lookahead is None
                                         else lookahead)
        self._options = tracker_options(solver.options, tie_relative, tie_tolerance,
                                        jump_threshold)
        self._geo = solver._geo
        self._geometry = solver._geometry_text if solver.near_srs else None
        self._sim = new_buffer(solver)
        self._tk = self._sim[K.GEO_SIZE + K.STATE_SIZE:]
        self._scratch = PL._Scratch()
        self._pending: deque[_Pending] = deque()
        self._recent: deque[float] = deque(maxlen=RECENT)
        self._median, self._median_at, self._median_age = 0.0, -1, 0
        self.repairs = 0  # pending windows replaced so far
        self.reset(seed)

    @property
    def pending(self) -> int:
        """Targets tracked whose answers are not committed yet."""
        return len(self._pending)

    @property
    def q(self) -> NDArray[np.float64]:
        """The last committed configuration (the seed before the first; a copy)."""
        return self._committed.copy()

    def reset(self, seed: ArrayLike | None = None) -> None:
        """Continue from ``seed`` (default: mid-range); pending answers are dropped."""
        start = self.solver.robot.neutral if seed is None else seed
        self._committed = np.array(check_joints(start, 7, "seed"), dtype=np.float64)
        self._pending.clear()
        self._recent.clear()
        ON.configure(self._sim, self._committed, *self._options)

    def push(self, target: ArrayLike) -> IKResult | None:
        """Track ``target``; the answer it commits (module docstring), or None."""
        if type(target) is np.ndarray and target.dtype == np.float64 and target.ndim == 2:
            target = target.copy()  # kept while pending; checked inside the compiled step
        else:
            target = check_pose(target, "target").copy()
        q = np.empty(7)
        code = int(ON.online_entry(self._sim, target, q))
        if code == K.ST_BAD_INPUT:
            check_pose(target, "target")  # raises the contract's error
            raise InvalidPoseError("target: refused by the compiled input check although the "
                                   "Python check accepts it (please report this input)")
        sample = _Pending(target, q, code, self._tk[ON.K_OUT:ON.K_OUT + ON.OUT_SIZE].copy())
        self._pending.append(sample)
        if code in _OK:
            step = float(sample.out[ON.O_STEP])
            if self.lookahead > 0 and len(self._pending) > 1 and \
                    step > max(PL.BAD_FACTOR * self._typical(), 4 * TR.STEP_RESOLUTION,
                               TRIGGER_FRACTION * self._options[2]) and \
                    step > 2.0 * self._pair_bound(self._pending[-2].target, target):
                self._repair()
            self._recent.append(float(self._pending[-1].out[ON.O_STEP]))
        if len(self._pending) > self.lookahead:
            return self._commit()
        return None

    def _typical(self) -> float:
        """The median of the recent steps (recomputed every :data:`MEDIAN_EVERY` steps)."""
        if self._median_at != len(self._recent) or self._median_age >= MEDIAN_EVERY:
            self._median = float(np.median(self._recent)) if self._recent else 0.0
            self._median_at, self._median_age = len(self._recent), 0
        self._median_age += 1
        return self._median

    def _pair_bound(self, a: NDArray, b: NDArray) -> float:
        """Certified lower bound of any path's step between targets ``a`` and ``b``."""
        return float(PL.path_lower_bound(self._geo, np.stack([a, b]), self._committed,
                                         0.0)[1])

    def flush(self) -> list[IKResult]:
        """Commit every pending answer (the stream has ended)."""
        return [self._commit() for _ in range(len(self._pending))]

    def _repair(self) -> None:
        """Repair the pending window after the last failed sample (module docstring): the
        shortest tail of it, of :data:`FIRST_WINDOW` samples ×4 up to the whole, whose
        reachable-set path lowers its largest step replaces it."""
        pending = list(self._pending)
        lo = max((i + 1 for i, p in enumerate(pending) if p.code not in _OK), default=0)
        length = FIRST_WINDOW
        while True:
            first = max(lo, len(pending) - length)
            if len(pending) - first >= 2 and self._repair_tail(pending, first):
                return
            if first == lo:
                return
            length *= 4

    def _repair_tail(self, pending: list[_Pending], lo: int) -> bool:
        """Replace ``pending[lo:]`` by the reachable-set path of smallest largest step from the
        answer before it, if that lowers their largest step; whether it did."""
        window = pending[lo:]
        start = self._committed if lo == 0 else pending[lo - 1].q
        targets = np.ascontiguousarray([p.target for p in window])
        tabs = np.empty((len(window), 2 * K.TAB_SIZE))
        usable = np.zeros(len(window), dtype=np.bool_)
        TR.path_tables(self._geo, targets, tabs, usable, self._scratch.buf, self._scratch.roots)
        if not usable.all():  # solved by the online step, so not expected
            return False
        path = np.ascontiguousarray([p.q for p in window])
        info = PL._info_rows(np.asarray([p.out for p in window]),
                             np.asarray([p.code for p in window]))
        worst = float(PL._steps(self._geo, start, path).max())
        bound = PL.path_lower_bound(self._geo, targets, start, 0.0)
        d = max(2.0 * self._typical(), 1.01 * float(bound.max()), 4 * TR.STEP_RESOLUTION)
        radius, _ = PL.repair_window_at(self._geo, tabs, path, info, start, 0, len(window), d,
                                        worst, PL.REPAIR_BUDGET * len(window), self._scratch)
        if not np.isfinite(radius):
            return False
        if self.solver.near_srs and not self._refine(window, path):
            return False
        steps = PL._steps(self._geo, start, path)
        if float(steps.max()) >= worst:
            return False
        for p, row, (psi, branch, singular), step in zip(window, path, info, steps):
            p.q = row.copy()
            p.code = K.ST_SINGULAR if singular else K.ST_SOLVED
            s2, s4, s6 = PL._label(int(branch))
            p.out[ON.O_PSI], p.out[ON.O_S2], p.out[ON.O_S4], p.out[ON.O_S6] = psi, s2, s4, s6
            p.out[ON.O_STEP], p.out[ON.O_HU_KEPT], p.out[ON.O_MIN_LO] = step, 0.0, -1.0
            p.out[ON.O_SEARCHED] = 0.0
            p.repaired = True
        self.repairs += 1
        prev2 = window[-2].q if len(window) > 1 else start
        ON.configure(self._sim, window[-1].q, *self._options)
        ON.resume(self._sim, prev2, window[-1].q)
        return True

    def _refine(self, window: list[_Pending], path: NDArray) -> bool:
        """Refine the repaired idealised configurations ``path`` on the true model of a
        near-S-R-S arm (within the limits), in place; False if one fails."""
        for p, row in zip(window, path):
            rows = row[None].copy()
            if not self.solver._refined_rows(p.target, rows, True)[0]:
                return False
            row[:] = rows[0]
        return True

    def _commit(self) -> IKResult:
        """The oldest pending answer, its step taken from the last committed one."""
        p = self._pending.popleft()
        info = step_info(p.out.tolist(), p.code, self._geometry)
        info["continuity"] = "greedy"
        info["lookahead"] = self.lookahead
        info["repaired"] = p.repaired
        if p.code == K.ST_UNREACHABLE:
            return IKResult(None, Status.UNREACHABLE, 0, MESSAGES[p.code], info)
        if p.code in _OK or p.code == K.ST_NOT_CONVERGED:
            step = TR.joint_step(self._geo, p.q, self._committed)
            info["step"] = step
            info["discontinuity"] = step > self._options[2]
            self._committed = p.q.copy()
        q = p.q.copy()
        q.setflags(write=False)
        message = step_message(p.code, info)
        if p.repaired:
            message += f"; lookahead repair ({self.lookahead} samples)"
        return IKResult(q, _STATUS[p.code], info.get("refine_steps", 0), message, info)

    def __repr__(self) -> str:
        return f"LookaheadTracker({self.solver!r}, lookahead={self.lookahead})"


def lookahead_results(solver: Any, targets: NDArray, seed: NDArray, lookahead: int,
                      options: tuple[float, float, float]) -> list[IKResult]:
    """``solve_trajectory(continuity="greedy")`` with a lookahead: a
    :class:`LookaheadTracker` fed the whole path, then flushed."""
    tracker = LookaheadTracker(solver, seed, lookahead=lookahead, tie_relative=options[0],
                               tie_tolerance=options[1], jump_threshold=options[2])
    results = [r for r in (tracker.push(t) for t in targets) if r is not None]
    return results + tracker.flush()
