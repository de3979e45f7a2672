"""The common solver interface: :class:`Solver`, :class:`IKResult`, :class:`Status`.

A new solver is one subclass in its own module: set ``name``, ``description``, an ``Options``
dataclass (every field has a default and a docstring-like ``metadata["help"]``), implement
``_solve(target, seed)`` and register the class in :mod:`solvers.registry`.

Conventions: ``target`` is ``transform_tip_to_base`` (4×4, metres), ``seed`` and ``q`` are joint
vectors in radians ordered as ``robot.joint_names``.

The contract around ``_solve`` (kept by this base class, so a subclass needs none of it):

* Input: :meth:`Solver.solve`, :meth:`Solver.solve_batch` and :meth:`Solver.solve_trajectory`
  check every target with :func:`testbed.poses.check_pose` (real, finite, bottom row exactly
  ``[0, 0, 0, 1]``, orthonormal to 1e-9, det +1) and every seed with
  :func:`testbed.poses.check_joints` (``nq`` finite entries, ``|q_i| ≤ 1e6`` rad) before any
  solver code runs; violations raise :class:`~testbed.errors.InvalidPoseError` /
  :class:`~testbed.errors.InvalidJointsError` in ``solve``, and give the row status
  ``invalid_input`` in a batch. ``_solve`` receives C-contiguous float64 arrays only.
* No foreign exception: anything ``_solve`` raises (a peer library's ``RuntimeError``, a QP
  solver's ``NoSolutionFound``, ...) is returned as ``IKResult(None, Status.ERROR, message=
  "<exception type>: <its message>")``; a failure while *building* a solver (``__init__``) is
  raised as :class:`~testbed.errors.SolverError` with the library's message.
* Output noise: a solver whose library prints on the process's stdout sets
  ``captures_stdout = True``; the text is then captured at the file-descriptor level
  (:class:`CapturedOutput`) and put into ``result.info["stdout"]`` instead of the terminal.
* Options: :func:`option` takes ``bounds=(lo, hi)`` (inclusive, None for open); every float
  option must also be finite. :meth:`Solver.parse_options` enforces both.
* Time budget: ``solve``, ``solve_batch`` (per row) and ``solve_trajectory`` (per target) take
  a keyword ``time_budget`` (seconds of wall-clock time, ``0 < time_budget ≤ 3600`` and finite,
  else :class:`~testbed.errors.InvalidInputError` naming ``time_budget``; None: no budget). The
  base class turns it into an absolute deadline on the :func:`time.perf_counter` clock just
  before ``_solve`` runs: ``_solve`` reads it as ``self.deadline`` (None: no deadline; the
  budget itself is ``self.time_budget``) or through :meth:`Solver._time_left` and
  :meth:`Solver._past_deadline`, so no subclass's ``_solve`` signature changes. A solver's own
  clock option (``option_time_budget``, e.g. ``time_budget`` of ``pinocchio_dls``) starts at the
  same moment; the effective deadline is the earlier of the two. Solvers that iterate or restart
  (``honours_deadline = True``) stop at the deadline between iterations, restarts or library
  calls and return their best configuration so far with ``Status.NOT_CONVERGED``, a message
  naming the time budget and ``info["deadline_hit"] = True``; a closed form may ignore it (it
  ends in microseconds). Whenever a deadline was in force the answer's ``info`` also carries
  ``elapsed_s`` (seconds from just before ``_solve`` until it returned, on the same clock) and
  ``deadline_hit``. A solve that stops on a clock is not reproducible:
  :meth:`Solver.is_deterministic` says whether a given budget makes it so.
"""

from __future__ import annotations

import functools
import importlib
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from types import ModuleType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.capture import CapturedOutput, captured_summary
from solvers.deadlines import MAX_TIME_BUDGET, check_time_budget
from solvers.options import NoOptions, check_options, option, parse_options
from solvers.result import BATCH_CODES, BATCH_STATUSES, IKResult, Status, deferred_result
from testbed.errors import SolverError, TestbedError
from testbed.poses import check_joints, check_pose, check_poses, valid_joint_rows, valid_pose_rows
from testbed.robots import Robot

__all__ = [
    "BATCH_CODES",
    "BATCH_STATUSES",
    "MAX_TIME_BUDGET",
    "CapturedOutput",
    "IKResult",
    "NoOptions",
    "Solver",
    "Status",
    "check_target",
    "check_time_budget",
    "deferred_result",
    "missing_package",
    "option",
    "optional_import",
]
"""The public names: :class:`Solver` and ``optional_import``/``missing_package``/
``check_target`` are defined here; the others by the modules that hold one job each
(:mod:`solvers.result`, :mod:`solvers.options`, :mod:`solvers.deadlines`,
:mod:`solvers.capture`), re-exported so that ``solvers.base`` keeps its face."""


def optional_import(module: str) -> tuple[ModuleType | None, str | None]:
    """Import an optional dependency: ``(module, None)``, or ``(None, the ImportError text)``
    so that the solver can report itself unavailable instead of failing at import."""
    try:
        return importlib.import_module(module), None
    except ImportError as exc:
        return None, str(exc)


def missing_package(pip_name: str, error: str | None) -> str | None:
    """``skip()`` reason for an optional package of the ``peers`` extra (None if importable)."""
    if error is None:
        return None
    return f"package {pip_name} not installed (pip install 'ik-testbed[peers]'): {error}"


_clock = time.perf_counter
"""The clock of every deadline (:func:`time.perf_counter`, seconds); tests may replace it."""
_NDARRAY, _F64, _POSE_SHAPE = np.ndarray, np.dtype(np.float64), (4, 4)
_contract_ok: Any = None
""":func:`solvers.fast_contract.contract_ok` once loaded (:func:`_load_contract_ok`)."""


def _load_contract_ok() -> Any:
    """Import the compiled input check on the first solve (importing :mod:`solvers` does not
    import numba)."""
    global _contract_ok
    from solvers.fast_contract import contract_ok

    _contract_ok = contract_ok
    return contract_ok


try:  # numpy ≥ 2: the error state is a context variable; ignoring all is one set/reset
    from numpy._core._ufunc_config import _extobj_contextvar
    with np.errstate(all="ignore"):
        _IGNORE_ALL = _extobj_contextvar.get()
except (ImportError, AttributeError):  # pragma: no cover - numpy 1.x: np.errstate each time
    _extobj_contextvar = _IGNORE_ALL = None


def check_target(target: ArrayLike) -> NDArray[np.float64]:
    """The target contract (:func:`testbed.poses.check_pose`) under the name ``target``."""
    return check_pose(target, "target")


class Solver(ABC):
    """Base class of every IK solver.

    Subclasses set ``name``, ``description`` and ``Options``, and implement :meth:`_solve`.
    They may override :meth:`check_robot` (refuse robots they cannot handle, with a reason),
    :meth:`skip` (why the solver is unavailable here, e.g. a missing package) and
    :meth:`warmup` (one-time compilation, kept out of timings).
    """

    name: ClassVar[str]
    description: ClassVar[str]
    Options: ClassVar[type] = NoOptions
    deterministic: ClassVar[bool] = True
    """Whether equal (target, seed, options) give the same answer when no clock limits the
    solve (False for searches that always run on a clock, such as TRAC-IK, or draw from a
    generator outside the solver's control). Whether a given solve is reproducible is
    :meth:`is_deterministic`, which also counts the time budget."""
    honours_deadline: ClassVar[bool] = False
    """Whether ``_solve`` stops at the deadline of a ``time_budget`` (iterative solvers and
    searches with restarts); a closed form leaves it False and ignores the budget."""
    deadline: float | None = None
    """Absolute deadline (:func:`time.perf_counter` seconds) of the solve in progress, set by
    the base class around ``_solve``; None when no budget applies."""
    time_budget: float | None = None
    """The interface ``time_budget`` (s) of the solve in progress (None: none given)."""
    _deadline_hit: bool = False
    tolerance: ClassVar[str] = "default"
    """The verification profile (:data:`testbed.TOLERANCES`) the solver's own acceptance test
    matches; the conformance suite holds its claims to it."""
    captures_stdout: ClassVar[bool] = False
    """Whether what the solver's library prints during ``_solve`` is captured (at the
    file-descriptor level) into ``result.info["stdout"]`` instead of reaching the terminal."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Guard a subclass's own ``__init__`` (see :func:`_refusing_foreign`)."""
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is not None and not getattr(init, "_refuses_foreign", False):
            cls.__init__ = _refusing_foreign(init, cls)  # type: ignore[method-assign]

    def __init__(self, robot: Robot, options: Any | None = None) -> None:
        self.check_robot(robot)
        self.robot = robot
        self.options = options if options is not None else self.Options()
        check_options(self.name, self.options)  # bounds hold however Options was built

    # -------------------------------------------------------------- class-level hooks
    @classmethod
    def skip(cls) -> str | None:
        """Reason the solver cannot run here (missing dependency), or None."""
        return None

    @classmethod
    def check_robot(cls, robot: Robot) -> None:
        """Raise :class:`SolverError` if the solver cannot handle ``robot``."""

    @classmethod
    def parse_options(cls, **options: Any) -> Any:
        """Validate keyword options against ``Options`` and build it.

        Unknown names, wrong types, values outside an option's ``bounds`` and non-finite floats
        raise :class:`SolverError` naming the option and what it expects.
        """
        return parse_options(cls.name, cls.Options, options)

    # -------------------------------------------------------------- time budget
    def option_time_budget(self) -> float | None:
        """The solver's own clock option (s) for one solve, None if it has none or it is unset
        (default: none). It starts with the interface budget; the earlier deadline wins."""
        return None

    def prepare_time_budget(self, time_budget: float) -> None:
        """Called before the clock of a solve with an interface ``time_budget`` (s) starts:
        build what such a solve needs (e.g. a library solver with that timeout) out of the
        timed span (default: nothing)."""

    def clock_limited(self, time_budget: float | None = None) -> bool:
        """Whether a solve given ``time_budget`` (s, or None) may stop on a clock: the
        interface budget of a solver that honours it, or the solver's own clock option."""
        return (time_budget is not None and self.honours_deadline) or \
            self.option_time_budget() is not None

    def is_deterministic(self, time_budget: float | None = None) -> bool:
        """Whether equal (target, seed) give equal answers from this solver, as configured,
        when solved with ``time_budget`` (s, or None): :attr:`deterministic` and no clock
        (:meth:`clock_limited`). With no budget at all, iterative solvers stop on their
        iteration caps only, so they are deterministic."""
        return self.deterministic and not self.clock_limited(time_budget)

    def _time_left(self) -> float:
        """Seconds left before the current solve's deadline (may be negative; ``inf`` with no
        deadline)."""
        deadline = self.deadline
        return math.inf if deadline is None else deadline - _clock()

    def _past_deadline(self) -> bool:
        """Whether the current solve's deadline has passed (False with no deadline); a True
        answer is recorded, and the result's ``info["deadline_hit"]`` is then True."""
        deadline = self.deadline
        if deadline is None or _clock() <= deadline:
            return False
        self._deadline_hit = True
        return True

    # -------------------------------------------------------------- solving
    def solve(self, target: ArrayLike, seed: ArrayLike | None = None, *,
              time_budget: float | None = None) -> IKResult:
        """Solve IK for ``target`` (tip pose in the base frame) starting from ``seed``.

        ``seed`` defaults to the mid-range configuration. A target or seed that breaks the input
        contract (module docstring) raises :class:`~testbed.errors.InvalidPoseError` or
        :class:`~testbed.errors.InvalidJointsError`; an unreachable target is a normal result,
        and so is a failure inside the solver (``Status.ERROR`` with the exception's message).
        ``time_budget`` (s, or None) sets the solve's deadline (module docstring); a bad value
        raises :class:`~testbed.errors.InvalidInputError`.
        """
        budget = check_time_budget(time_budget)
        seed_q = self.robot.neutral if seed is None else seed
        if type(target) is _NDARRAY and target.dtype is _F64 and target.shape == _POSE_SHAPE \
                and type(seed_q) is _NDARRAY and seed_q.dtype is _F64 \
                and seed_q.shape == (self.robot.nq,) and target.flags.carray \
                and seed_q.flags.carray and (_contract_ok or _load_contract_ok())(target, seed_q):
            return self._run(target, seed_q, budget)  # what check_pose/check_joints return
        target = check_pose(target, "target")
        seed_q = check_joints(seed_q, self.robot.nq, "seed")
        return self._run(target, seed_q, budget)

    def solve_into(self, target: ArrayLike, seed: ArrayLike | None,
                   q_out: NDArray[np.float64], *, time_budget: float | None = None) -> int:
        """Solve ``target`` (tip pose in the base frame, 4×4, m) from ``seed`` (rad; None:
        mid-range) into ``q_out`` (rad) and return the status code, for callers that reuse one
        output vector (a control loop) instead of taking a result object.

        ``q_out``: a writable C-contiguous float64 array of shape ``(nq,)``, else
        :class:`~testbed.errors.InvalidInputError` naming ``q_out``; it may be ``seed`` itself.
        The code is that of :meth:`solve`'s status in :data:`BATCH_STATUSES` (0 solved,
        1 unreachable, 2 joint limits, 3 singular, 5 not converged, 6 error), as
        :meth:`solve_batch` reports a row; ``q_out`` holds :meth:`solve`'s ``q``, NaN where it
        has none. Input that breaks the contract raises as in :meth:`solve` (``q_out``
        untouched); ``time_budget`` as in :meth:`solve`.

        This default calls :meth:`solve` and copies its ``q``, so it allocates what ``solve``
        does; a solver with a compiled path overrides it with a call that allocates nothing
        (the arm-angle solver: one compiled call, answers bit for bit those of ``solve``)."""
        from solvers.tracker import output_joints

        output_joints(q_out, self.robot.nq)
        result = self.solve(target, seed, time_budget=time_budget)
        if result.q is None:
            q_out[:] = np.nan
        else:
            q_out[:] = result.q
        return BATCH_CODES[result.status]

    def _run(self, target: NDArray[np.float64], seed: NDArray[np.float64],
             time_budget: float | None = None) -> IKResult:
        """``_solve`` on validated input (and a checked ``time_budget``), with foreign
        exceptions and stdout noise contained and the answer's form checked
        (:func:`_checked_result`). numpy's floating-point warnings (overflow on a target 1e300 m
        away) are not printed: the answer is verified by the harness either way."""
        own = self.option_time_budget()
        if time_budget is None and own is None:
            return self._run_unlimited(target, seed)
        if time_budget is not None:
            try:
                self.prepare_time_budget(time_budget)
            except Exception as exc:  # the solver's failure, as in _run_unlimited
                return IKResult(None, Status.ERROR, 0, f"{type(exc).__name__}: {exc}",
                                {"exception": type(exc).__name__})
        self.time_budget = time_budget
        self._deadline_hit = False
        start = _clock()
        budget = own if time_budget is None else time_budget if own is None else \
            min(own, time_budget)
        self.deadline = start + budget
        try:
            result = self._run_unlimited(target, seed)
        finally:
            elapsed = _clock() - start
            self.deadline = self.time_budget = None
        hit = bool(result.info.get("deadline_hit", False)) or self._deadline_hit
        self._deadline_hit = False
        return IKResult(result.q, result.status, result.iterations, result.message,
                        {**result.info, "elapsed_s": elapsed, "deadline_hit": hit})

    def _run_unlimited(self, target: NDArray[np.float64], seed: NDArray[np.float64]
                       ) -> IKResult:
        """:meth:`_run` without the deadline bookkeeping (``self.deadline`` as it is)."""
        capture = None
        # np.errstate(all="ignore") as one context-variable set/reset of a prepared state
        # (building the state anew took ~1.5 µs of every solve); np.errstate on numpy 1.x
        errors = np.errstate(all="ignore") if _extobj_contextvar is None else None
        try:
            token = _extobj_contextvar.set(_IGNORE_ALL) if errors is None else \
                errors.__enter__()
            try:
                if self.captures_stdout:
                    capture = self.__dict__.get("_capture")
                    if capture is None:
                        capture = self.__dict__["_capture"] = CapturedOutput()
                    with capture:
                        result = self._solve(target, seed)
                else:
                    result = self._solve(target, seed)
            finally:
                if errors is None:
                    _extobj_contextvar.reset(token)
                else:  # pragma: no cover - numpy 1.x
                    errors.__exit__(None, None, None)
        except Exception as exc:  # the solver's failure, not the caller's: a result
            info = {"exception": type(exc).__name__}
            if capture is not None and capture.text:
                info["stdout"] = captured_summary(capture.text)
            return IKResult(None, Status.ERROR, 0, f"{type(exc).__name__}: {exc}", info)
        result = _checked_result(result, self.robot.nq)
        if capture is not None and capture.text:
            result = IKResult(result.q, result.status, result.iterations, result.message,
                              {**result.info, "stdout": captured_summary(capture.text)})
        return result

    @abstractmethod
    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        """Solve one validated target from one validated seed."""

    def solve_batch(self, targets: ArrayLike, seeds: ArrayLike | None = None, *,
                    time_budget: float | None = None
                    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Solve N targets ``(N, 4, 4)`` from N seeds ``(N, nq)`` (or one ``(nq,)`` seed for
        all; default the mid-range configuration), row by row exactly as :meth:`solve` would.

        Returns ``(q (N, nq), status (N,))``: the status codes of :data:`BATCH_STATUSES`
        (0 solved, 1 unreachable, 2 joint limits, 3 singular, 4 invalid input, 5 not converged,
        6 error); a row is NaN where ``solve`` returns no configuration. A row whose target or
        seed breaks the input contract gets code 4 and leaves the other rows untouched; only a
        batch of the wrong shape or type as a whole raises :class:`~testbed.errors.
        InvalidPoseError` / :class:`~testbed.errors.InvalidJointsError`. ``time_budget`` (s, or
        None) applies to each row separately, as in :meth:`solve`.
        """
        budget = check_time_budget(time_budget)
        rows, seed_rows, ok = self._batch_input(targets, seeds)
        q = np.full((len(rows), self.robot.nq), np.nan)
        status = np.full(len(rows), BATCH_CODES[Status.INVALID_INPUT], dtype=np.int64)
        for i in np.flatnonzero(ok):
            result = self._run(rows[i], seed_rows[i], budget)
            status[i] = BATCH_CODES[result.status]
            if result.q is not None:
                q[i] = result.q
        return q, status

    def _batch_input(self, targets: ArrayLike, seeds: ArrayLike | None
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """(targets (N, 4, 4), seeds (N, nq), rows that meet the input contract), C-contiguous
        float64."""
        rows, ok = valid_pose_rows(targets, "targets")
        if seeds is None:
            seed_rows = np.ascontiguousarray(np.broadcast_to(self.robot.neutral,
                                                             (len(rows), self.robot.nq)))
        else:
            seed_rows, seeds_ok = valid_joint_rows(seeds, self.robot.nq, len(rows), "seeds")
            ok = ok & seeds_ok
        return rows, seed_rows, ok

    def solve_trajectory(
        self, targets: Sequence[ArrayLike] | NDArray[np.float64], seed: ArrayLike | None = None,
        *, time_budget: float | None = None
    ) -> list[IKResult]:
        """Solve targets in order, warm-starting each from the previous answer.

        Every target is checked before the first is solved (:func:`testbed.poses.check_poses`:
        a bad one raises :class:`~testbed.errors.InvalidPoseError` naming its index). When an
        answer has no ``q``, the next target starts from the last returned ``q``.
        ``time_budget`` (s, or None) applies to each target separately, as in :meth:`solve`.
        """
        budget = check_time_budget(time_budget)
        poses = check_poses(targets, "targets")
        current = self.robot.neutral if seed is None else check_joints(seed, self.robot.nq,
                                                                       "seed")
        results = []
        for target in poses:
            result = self._run(target, current, budget)
            results.append(result)
            if result.q is not None:
                current = result.q
        return results

    def tracker(self, seed: ArrayLike | None = None, **options: Any) -> Any:
        """A streaming tracker from ``seed`` (:mod:`solvers.tracker`: targets one at a time,
        each solved from the previous answer; ``options``: ``jump_threshold``, ``time_budget``).
        The arm-angle solver returns its compiled tracker with the same interface."""
        from solvers.tracker import Tracker

        return Tracker(self, seed, **options)

    def warmup(self) -> None:
        """One-time preparation kept out of the timings (default: one solve at the neutral pose)."""
        self.solve(self.robot.fk(self.robot.neutral), self.robot.neutral)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.robot.name!r}, {self.options})"


def _checked_result(result: Any, nq: int) -> IKResult:
    """The output contract of ``_solve``: an :class:`IKResult` whose ``q`` is None or a finite
    float64 vector of ``nq`` joints. Joints that are not are dropped (``q = None``, with the
    reason appended to the message); a success claimed with them becomes ``Status.ERROR``."""
    if type(result) is not IKResult and not isinstance(result, IKResult):
        return IKResult(None, Status.ERROR, 0, f"solver returned {type(result).__name__}, not "
                        "an IKResult")
    q = result.q
    if q is None:
        return result
    # fast path: a float64 (nq,) array whose sum is finite has only finite entries (a NaN or
    # an infinity makes the sum NaN or infinite); a finite q whose sum overflows takes the
    # full check below
    if type(q) is _NDARRAY and q.dtype is _F64 and q.shape == (nq,) and \
            math.isfinite(sum(q.tolist())):
        return result
    try:
        q = np.asarray(result.q, dtype=np.float64)
    except (TypeError, ValueError):
        q = np.full(1, np.nan)
    if q.shape == (nq,) and np.isfinite(q).all():
        return result
    status = Status.ERROR if result.status is Status.SOLVED else result.status
    return IKResult(None, status, result.iterations,
                    f"{result.message}; joints dropped: not {nq} finite values",
                    result.info)


def _refusing_foreign(init: Any, owner: type) -> Any:
    """``init`` wrapped so that a foreign exception while building a solver (a peer library
    refusing the robot's model) is raised as :class:`SolverError` with the library's message:
    the solver refuses the robot instead of crashing its caller."""

    @functools.wraps(init)
    def guarded_init(self: Solver, robot: Robot, *args: Any, **kwargs: Any) -> None:
        try:
            init(self, robot, *args, **kwargs)
        except TestbedError:
            raise
        except Exception as exc:
            name = getattr(type(self), "name", owner.__name__)
            raise SolverError(f"solver {name!r} cannot be built for robot "
                              f"{getattr(robot, 'name', robot)!r}: {type(exc).__name__}: {exc}"
                              ) from exc

    guarded_init._refuses_foreign = True  # type: ignore[attr-defined]
    return guarded_init


Solver.__init__ = _refusing_foreign(Solver.__init__, Solver)  # type: ignore[method-assign]
