"""``arm_angle``: exact closed-form IK of S-R-S 7-DoF arms by the arm angle ψ (Hu et al. 2020 on
Shimizu et al. 2008), with analytically computed feasible ψ intervals and the optimal ψ.

Conventions
-----------
* ψ ∈ (−π, π] is the right-hand rotation about the unit vector from the shoulder centre S to
  the wrist centre W, measured from the reference plane through S, W and the elbow of the
  q3 = 0 solution. Of the two q3 = 0 solutions (q1, q2) and (≈ q1 + π, ≈ −q2), the reference
  is the one where the S→W vector, with the q1 rotation undone, has a positive component along
  ω2 × ω1 (zero-configuration axes), the direction into which a positive q2 tilts the upper
  arm. For ``hu2020`` (and ``iiwa14``) this is q1 pointing the arm plane at W, the elbow on W's
  side of the base axis: the convention that reproduces Hu 2020's Table 2 (the non-optimised
  column is ``branches(T1, 1.0)`` on branch (1, 1, −1) to 0.005°).
* A branch label is ``(s2, s4, s6)``, each ±1: ``s2 = sign sin(q2 + φ_s)`` (shoulder middle
  joint relative to its singular value, where axes 1 and 3 align), ``s4 = sign(q4 −
  q4_straight)`` wrapped to (−π, π] (elbow), ``s6 = sign sin(q6 + φ_w)`` (wrist). At an exact
  singularity the sign is +1.
* Singularities: a straight elbow gives both elbow branches the same q4 (ψ still rotates the
  shoulder); where a middle joint is singular (outer axes aligned) the documented choice is
  ``q_first = 0`` with the last joint solving the rotation exactly, moved along the singular
  family by the least amount that puts both outer joints within their limits when ``q_first =
  0`` does not (``closed_form.family_within_limits``); such answers have status ``singular``.
  A stretched arm (S, E, W on axis 1) or a straight elbow with a singular wrist is singular at
  every ψ: its feasible arm angles are those where some split of the coupled joints is within
  the limits (``intervals.family_arcs``). Answers are never NaN (except the refined tools of
  a near-S-R-S arm, below, where a refinement fails).
* Near-S-R-S arms (deviation from S-R-S above ``geometry.EXACT_TOLERANCE`` = 1e-9, at most
  the ``axis_tolerance`` option, default 1e-6; ``near_srs``): the closed form runs on the
  nearest exactly S-R-S geometry (``geometry.py``) and every answer is refined on the true
  model (``refine.py``): ``solve``, ``solve_batch``, ``solve_trajectory``, ``branches``,
  ``sweep`` and ``self_motion``. A success is claimed only when the refined answer is within
  half the default verification tolerance; otherwise ``not_converged``. ψ, branch labels and
  ``feasible_intervals`` are those of the idealised geometry (``info['geometry']`` says so).
  Exactly S-R-S arms run the same code as before, with no refinement.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from itertools import product
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.arm_angle import kernels as K
from solvers.arm_angle import planning
from solvers.arm_angle import trajectory as tracking
from solvers.arm_angle.geometry import (
    DEFAULT_AXIS_TOLERANCE,
    EXACT_TOLERANCE,
    SRSGeometry,
    srs_geometry,
)
from solvers.arm_angle.lookahead import LookaheadTracker, lookahead_results
from solvers.arm_angle.tracker import ArmAngleTracker
from solvers.arm_angle.trajectory import MODES as TRACKING_MODES
from solvers.base import (
    BATCH_CODES,
    IKResult,
    Solver,
    Status,
    check_target,
    check_time_budget,
    deferred_result,
    option,
)
from solvers.tracker import output_joints
from testbed.errors import InvalidInputError, InvalidPoseError, SolverError
from testbed.poses import check_joints, check_pose, joint_rows, pose_batch, wrap_angle
from testbed.robots import Robot

BranchLabel = tuple[int, int, int]
"""(s2, s4, s6): signs of the shoulder, elbow and wrist middle joints (see module docstring)."""

BRANCH_LABELS: tuple[BranchLabel, ...] = tuple(
    (s2, s4, s6) for s4, s2, s6 in product((1, -1), repeat=3)
)

# names bound once for the per-solve path (each saves an attribute lookup)
_F64, _NDARRAY, _empty, _SHAPE7 = np.dtype(np.float64), np.ndarray, np.empty, (7,)
_ST_BAD_INPUT, _ST_UNREACHABLE, _ST_SINGULAR = K.ST_BAD_INPUT, K.ST_UNREACHABLE, K.ST_SINGULAR
_STATUS = {K.ST_SOLVED: Status.SOLVED, K.ST_UNREACHABLE: Status.UNREACHABLE,
           K.ST_JOINT_LIMITS: Status.JOINT_LIMITS, K.ST_SINGULAR: Status.SOLVED,
           K.ST_NOT_CONVERGED: Status.NOT_CONVERGED}
"""Claimed status of each kernel code: an exact singular answer is a solution (its joints are
checked like any other), claimed as solved with ``info['singular']``."""
_MESSAGES = {K.ST_SOLVED: "closed form", K.ST_UNREACHABLE: "wrist centre out of reach",
             K.ST_JOINT_LIMITS: "no branch has a feasible arm angle",
             K.ST_SINGULAR: "closed form at a singular configuration",
             K.ST_NOT_CONVERGED: "closed form of the idealised S-R-S geometry; its refinement "
             "on the true model did not reach the tolerance"}
_CODES = (K.ST_SOLVED, K.ST_UNREACHABLE, K.ST_JOINT_LIMITS, K.ST_SINGULAR, K.ST_BAD_INPUT,
          K.ST_NOT_CONVERGED)
assert _CODES == tuple(range(6))  # the tables below are indexed by the kernel code
_CLAIM = tuple(_STATUS.get(code) for code in _CODES)
_MESSAGE = tuple(_MESSAGES.get(code, "") for code in _CODES)
_REFINED_MESSAGE = tuple(m + "; refined on the true model" if c is Status.SOLVED else m
                         for m, c in zip(_MESSAGE, _CLAIM))
"""Message of a near-S-R-S arm's answer per kernel code (a claimed answer was refined)."""
_BATCH_CODE = tuple(BATCH_CODES[Status.INVALID_INPUT] if c is None else BATCH_CODES[c]
                    for c in _CLAIM)
""":data:`solvers.base.BATCH_CODES` of each kernel code (singular is claimed as solved)."""


def _solve_info(record: tuple) -> dict[str, Any]:
    """``info`` of an answer from the record :func:`kernels.entry` returned for it."""
    code, psi, s2, s4, s6, switched, feasible, mask = record
    details = {"psi": psi, "branch": (s2, s4, s6), "branch_switched": switched == 1,
               "dangerous_joints": mask, "singular": code == _ST_SINGULAR}
    if switched:
        details["feasible_branches"] = feasible
    return details


def _refined_info(record: tuple) -> dict[str, Any]:
    """``info`` of a near-S-R-S arm's answer from (the kernel's record, refinement steps,
    position and rotation errors, the geometry text)."""
    entry, steps, perr, rerr, geometry = record
    info = _solve_info(entry)
    info["refine_steps"] = steps
    info["true_position_error"] = perr
    info["true_rotation_error"] = rerr
    info["geometry"] = geometry
    return info


def _bound(name: str, dispatcher: Any) -> Any:
    """A stand-in for the kernel ``dispatcher`` under the module name ``name``, which on its
    first call puts in its place the kernel's compiled overload for C-contiguous, aligned,
    writable float64 arrays (:meth:`numba.core.dispatcher.Dispatcher.get_overload`: numba's
    wrapper that unboxes the arrays and runs the machine code, without resolving the argument
    types again on every call: about 0.7 µs of a 4-array call on this project's host). The
    first call goes through the dispatcher, which compiles the kernel or loads it from numba's
    cache (for arguments of another layout, the overload is compiled explicitly, so no other
    specialisation is ever made).

    The overload reads any ndarray's data as its compiled type's (it checks only the item
    size): callers must pass float64 arrays with the kernel's numbers of dimensions (the solve
    paths check dtype and ``ndim`` in Python; ``kernels.entry_into`` refuses any layout but
    C-contiguous before reading an entry; ``q_out`` is checked in full; read-only input is
    only read). Where no such overload can be bound (not a numba dispatcher), the dispatcher
    itself takes its place."""

    def first_call(*args: Any) -> Any:
        try:
            from numba import typeof

            signature = tuple(typeof(np.empty((1,) * np.ndim(a))) for a in args)
            if all(a.flags.carray for a in args):
                result = dispatcher(*args)
                overload = dispatcher.get_overload(signature)
            else:
                dispatcher.compile(signature)
                overload = dispatcher.get_overload(signature)
                result = overload(*args)
        except AttributeError:  # not a numba dispatcher: call it as it is
            globals()[name] = dispatcher
            return dispatcher(*args)
        globals()[name] = overload
        return result

    return first_call


_entry = _bound("_entry", K.entry)
_entry_into = _bound("_entry_into", K.entry_into)
_entry_near = _bound("_entry_near", K.entry_near)
_entry_into_near = _bound("_entry_into_near", K.entry_into_near)
"""The compiled entry points: exactly S-R-S arms (``entry``, ``entry_into``) and near-S-R-S arms
(``entry_near``, ``entry_into_near``: with the refinement on the true model), each compiled on
its first call, so an exactly S-R-S arm never compiles the refinement."""


def _resolve(entry: Any, buffer: NDArray[np.float64], target: NDArray[np.float64],
             seed: NDArray[np.float64], q_out: NDArray[np.float64]) -> Any:
    """What ``entry`` returns for an input the compiled call refused (``kernels.entry_into``
    refuses a target or seed that breaks the contract, and one that is not C-contiguous): the
    Python checks raise the contract's error naming the rule broken (they use the kernel's
    rules and arithmetic); input they accept comes back from them as C-contiguous copies,
    solved again."""
    target, seed = check_pose(target, "target"), check_joints(seed, 7, "seed")
    result = entry(buffer, target, seed, q_out)
    if (result if type(result) is int else result[0]) == _ST_BAD_INPUT:
        raise InvalidPoseError("target or seed: refused by the compiled input check although "
                               "the Python check accepts it (please report this input)")
    return result


def arm_angles(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """Arm angles (rad, any real values; used modulo 2π) as a C-contiguous float64 vector, or
    :class:`InvalidInputError` naming ``name``."""
    try:
        arr = np.ascontiguousarray(np.asarray(values, dtype=np.float64).reshape(-1))
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name}: expected real arm angles in rad ({exc})") from None
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name}: contains NaN or infinite values")
    return arr


def branch_label(branch: object) -> BranchLabel:
    """``branch`` as a label (s2, s4, s6) of ±1 entries, or :class:`InvalidInputError`."""
    try:
        label = tuple(int(v) for v in branch)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        label = ()
    if len(label) != 3 or any(v not in (-1, 1) for v in label):
        raise InvalidInputError(f"branch: expected three signs (s2, s4, s6) of ±1, got "
                                f"{branch!r}")
    return label  # type: ignore[return-value]


@dataclass(frozen=True)
class ArmAngleOptions:
    """Options of :class:`ArmAngleSolver` (defaults: Hu 2020 Sec. 3)."""

    weight_a: float = option(2.38, "a of the limit weight w(x), Hu 2020 eq. 20/27",
                             bounds=(1e-6, 1e3))
    weight_b: float = option(2.28, "b of the limit weight w(x), Hu 2020 eq. 20/27",
                             bounds=(0.0, 1e6))
    delta_psi: float = option(1e-3, "finite-difference step Δψ of the linearisation, eq. 28",
                              bounds=(1e-9, 0.5))
    danger_threshold: float = option(
        0.8, "|x| above which a joint is 'dangerous' (eq. 31-32), reported as a bit mask in "
        "info['dangerous_joints'] (bit j for joint j + 1). The optimum is always moved into "
        "the full feasible set, which implies the paper's rule for the dangerous joints",
        bounds=(0.0, 1.0))
    axis_tolerance: float = option(
        DEFAULT_AXIS_TOLERANCE, "S-R-S test: distance (m) within which the shoulder (wrist) "
        "axes must meet and angle (rad) within which consecutive ones must be perpendicular. "
        f"Beyond {EXACT_TOLERANCE:g} the arm is near-S-R-S: solved on the idealised geometry, "
        "every answer refined on the true model")
    continuity: str = option(
        "greedy", "solve_trajectory: 'greedy' (the online tracker's algorithm: each step at "
        "most (1 + tie_relative) × the smallest possible + δ over all branches and ψ, the "
        "continuation of the recent motion at junctions), 'global' (the whole path's largest "
        "step minimised, with a certified lower bound), 'none' (each sample solved from the "
        "previous answer, Hu 2020's rule)", choices=TRACKING_MODES)
    tie_relative: float = option(
        1.0, "ε of the tie bound (1 + ε) m + δ on each online step, m the smallest possible "
        "step: Hu's answer is kept within it, else the continuation of the recent motion",
        bounds=(0.0, 100.0))
    tie_tolerance: float = option(
        0.25, "δ of the tie bound as a fraction of the path's recent step size (an "
        "exponential average of the steps taken; at least 1e-9 rad)", bounds=(0.0, 100.0))
    jump_threshold: float = option(
        0.1, "rad: a step above this is flagged (info['discontinuity'], the message), in "
        "every continuity mode but 'none'", bounds=(1e-6, 7.0))
    lookahead: int = option(
        0, "samples of foresight of continuity 'greedy' (solve_trajectory, lookahead_tracker): "
        "each answer is given out once the target this many samples after it is tracked, and "
        "a large step ahead is repaired on the pending window first (solvers.arm_angle."
        "lookahead); 0: the online tracker as it is", bounds=(0, 100_000))


class ArmAngleSolver(Solver):
    """Closed-form arm-angle IK for S-R-S arms (exact, no iteration); a near-S-R-S arm is
    solved on its idealised geometry and every answer refined on the true model (module
    docstring)."""

    name = "arm_angle"
    description = "closed-form arm-angle IK for S-R-S arms, analytic feasible ψ, optimal ψ"
    Options = ArmAngleOptions

    def __init__(self, robot: Robot, options: ArmAngleOptions | None = None) -> None:
        options = self.Options() if options is None else options
        # The S-R-S test depends on an option (axis_tolerance), so the base class's check of
        # the robot runs with these options rather than the defaults.
        self.check_robot = partial(type(self).check_robot, options=options)
        super().__init__(robot, options)
        self.geometry: SRSGeometry = srs_geometry(robot, self.options.axis_tolerance)
        opt = self.options
        # geometry and options | outputs, seed cache and scratch of solve(): one buffer, so a
        # solve passes few arguments to the compiled entry point
        self._buffer = np.full(K.GEO_SIZE + K.STATE_SIZE, np.nan)
        self._geo = self._buffer[:K.GEO_SIZE]
        self._geo[:] = self.geometry.geo
        self._geo[K.G_OPT:K.G_OPT + 4] = (opt.weight_a, opt.weight_b, opt.delta_psi,
                                         opt.danger_threshold)
        self._geo[K.G_MODE:K.G_MODE + 2] = self._mode, 0.0
        self._iv_scratch = (np.empty(K.BUF_SIZE), np.empty(K.ROOTS_SIZE))
        self._neutral = np.array(robot.neutral)
        self._scratch_q = np.empty(7)  # solve_into's answer for a q_out of another layout
        self.compile_seconds: float | None = None
        self.near_srs = not self.geometry.exact
        """Whether the robot is near-S-R-S (solved on the idealised geometry, refined on the
        true model; see :meth:`_solve_near_srs`)."""
        if self.near_srs:
            self.solve = self._solve_near_srs  # type: ignore[method-assign]
            self.solve_into = self._solve_into_near  # type: ignore[method-assign]
            self.solve_trajectory = self._trajectory_near_srs  # type: ignore[method-assign]
            self._refine_work = np.empty(K.REFINE_WORK_SIZE)
            self._refine_slot = slice(K.GEO_SIZE + K.S_REF, K.GEO_SIZE + K.S_REF + 3)
            deviation = self.geometry.deviation.largest
            self._geometry_text = (
                f"idealised S-R-S (the model deviates by {deviation:.2g}, axis_tolerance "
                f"{self.geometry.tolerance:g}): ψ, branch and feasible arm angles are those of "
                "the idealised geometry; q is refined on the true model")

    @classmethod
    def check_robot(cls, robot: Robot, options: ArmAngleOptions | None = None) -> None:
        """Raise :class:`SolverError` listing every failing S-R-S test of ``robot`` within
        ``options.axis_tolerance`` (default options when None)."""
        tol = (cls.Options() if options is None else options).axis_tolerance
        if not (math.isfinite(tol) and tol > 0.0):
            raise SolverError(f"solver {cls.name!r}: axis_tolerance must be a positive number "
                              f"of metres (radians for perpendicularity), got {tol!r}")
        srs_geometry(robot, tol)

    def warmup(self) -> None:
        """Compile (or load from the numba cache) the kernels of :meth:`solve`, the one method
        every command calls; the time is recorded in ``compile_seconds`` and kept out of the
        per-solve figures. Every other method compiles (or loads) its own kernels on its first
        call, so a command pays only for what it uses: ``solve_batch`` its parallel batch
        kernel, ``solve_trajectory`` and :meth:`tracker` the tracking kernels, the closed-form
        tools (``branches``, ``sweep``, ``feasible_intervals``, ``self_motion``) theirs, small
        beside the solve's. A timed caller of those makes one untimed call first, as the
        harness's tasks do."""
        start = time.perf_counter()
        self.solve(self.robot.fk(self.robot.neutral), self.robot.neutral)
        self.compile_seconds = time.perf_counter() - start

    # ------------------------------------------------------------------ solving
    def solve(self, target: ArrayLike, seed: ArrayLike | None = None, *,
              time_budget: float | None = None) -> IKResult:
        """Solve for ``target`` from ``seed`` (its branch and arm angle act as the previous
        configuration, Hu 2020 Sec. 3); see :meth:`Solver.solve` for the input contract.
        ``time_budget`` is checked (:func:`solvers.base.check_time_budget`) and otherwise
        ignored: the closed form (and the compiled grid scan of ``arm_angle_grid``, bounded by
        its step) ends in microseconds with no iteration to cut short.

        A float64 array of the right number of dimensions goes straight to the compiled
        kernel, which applies the whole contract itself (``kernels.bad_input``, the same rules
        and arithmetic as ``testbed.poses``) and refuses a layout that is not C-contiguous;
        anything else (and a refused input) is checked and copied once by
        :func:`testbed.poses.check_pose` / :func:`~testbed.poses.check_joints`, so every memory
        layout runs the same compiled code and refused input raises the Python check's
        error.

        The whole solve is one compiled call (``kernels.entry``: input check, solve, answer
        written into the new ``q``, its record returned as plain values); ``info`` (``psi``,
        ``branch``, ``branch_switched``, ``dangerous_joints``, ``singular``, and
        ``feasible_branches`` where the branch switched) is built from that record when it is
        first read (:func:`solvers.base.deferred_result`). :meth:`solve_into` is the same call
        without the result object."""
        if time_budget is not None:
            check_time_budget(time_budget)
        if type(target) is not _NDARRAY or target.dtype is not _F64 or target.ndim != 2:
            target = check_pose(target, "target")
        if seed is None:
            seed = self._neutral
        elif type(seed) is not _NDARRAY or seed.dtype is not _F64 or seed.ndim != 1:
            seed = check_joints(seed, 7, "seed")
        q = _empty(7)
        record = _entry(self._buffer, target, seed, q)
        code = record[0]
        if code == _ST_BAD_INPUT:
            record = _resolve(_entry, self._buffer, target, seed, q)
            code = record[0]
        if code == _ST_UNREACHABLE:
            return IKResult(None, Status.UNREACHABLE, 0, _MESSAGE[code])
        return deferred_result(q, _CLAIM[code], 0, _MESSAGE[code], _solve_info, record)

    def solve_into(self, target: ArrayLike, seed: ArrayLike | None,
                   q_out: NDArray[np.float64], *, time_budget: float | None = None) -> int:
        """Solve ``target`` (tip pose in the base frame, 4×4, m) from ``seed`` (rad; None:
        mid-range) into ``q_out`` (rad) and return the status code: the answer of
        :meth:`solve` for the same input, bit for bit, without building a result.

        ``q_out`` is a writable C-contiguous float64 array of shape (7,) (else
        :class:`~testbed.errors.InvalidInputError` naming ``q_out``); it may be ``seed``
        itself (the seed is read before the answer is written). Codes are those of
        :data:`solvers.base.BATCH_STATUSES`, as in :meth:`solve_batch`: 0 solved (an exact
        singular answer included), 1 unreachable (``q_out`` NaN), 2 joint limits and 5 not
        converged (``q_out`` holds the joints that :meth:`solve` returns with that status).
        Input that breaks the contract raises as in :meth:`solve` (``q_out`` untouched).
        ``time_budget`` is checked and ignored, as in :meth:`solve`.

        One compiled call (``kernels.entry_into``: input check, solve, answer written into
        ``q_out``); for float64 C-contiguous ``target`` and ``seed`` it allocates nothing."""
        if time_budget is not None:
            check_time_budget(time_budget)
        if type(target) is not _NDARRAY or target.dtype is not _F64 or target.ndim != 2:
            target = check_pose(target, "target")
        if seed is None:
            seed = self._neutral
        elif type(seed) is not _NDARRAY or seed.dtype is not _F64 or seed.ndim != 1:
            seed = check_joints(seed, 7, "seed")
        if type(q_out) is _NDARRAY and q_out.dtype is _F64 and q_out.shape == _SHAPE7 \
                and q_out.flags.carray:
            code = _entry_into(self._buffer, target, seed, q_out)
            if code == _ST_BAD_INPUT:
                code = _resolve(_entry_into, self._buffer, target, seed, q_out)
        else:  # any other writable float64 layout: through a scratch vector
            output_joints(q_out, 7)
            scratch = self._scratch_q
            code = _entry_into(self._buffer, target, seed, scratch)
            if code == _ST_BAD_INPUT:
                code = _resolve(_entry_into, self._buffer, target, seed, scratch)
            q_out[:] = scratch
        return _BATCH_CODE[code]

    _solve = solve  # validated input takes the same path
    _mode = K.MODE_OPTIMAL  # what the compiled entry point computes (see kernels.entry)

    def solve_batch(self, targets: ArrayLike, seeds: ArrayLike | None = None, *,
                    time_budget: float | None = None
                    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Solve N targets ``(N, 4, 4)`` from N seeds ``(N, 7)`` (or one ``(7,)`` seed for
        all; default the mid-range configuration) in one compiled, parallel call, each row
        exactly as :meth:`solve` (in this solver's mode: optimal, fixed or grid ψ).

        Returns ``(q (N, 7), status (N,))`` with the codes of :data:`solvers.base.
        BATCH_STATUSES`: 0 solved, 1 unreachable, 2 joint limits, 3 singular, 4 invalid input
        (the row's target or seed breaks the input contract; the other rows are unaffected).
        Rows of unreachable targets and invalid input are NaN. Only a batch of the wrong shape
        or type as a whole raises. ``time_budget`` is checked and ignored (as in
        :meth:`solve`)."""
        check_time_budget(time_budget)
        targets = pose_batch(targets, "targets")
        count = targets.shape[0]
        if seeds is None:
            seeds = np.ascontiguousarray(np.broadcast_to(self._neutral, (count, 7)))
        else:
            seeds = joint_rows(seeds, 7, count, "seeds")
        q = np.full((count, 7), np.nan)
        status = np.empty(count, dtype=np.int64)
        batch = K.solve_many_near if self.near_srs else K.solve_many
        batch(self._geo, targets, seeds, q, status)
        q[(status == K.ST_UNREACHABLE) | (status == K.ST_BAD_INPUT)] = np.nan
        status[status == K.ST_SINGULAR] = K.ST_SOLVED  # claimed, as in solve
        return q, status

    # ------------------------------------------------------------------ near-S-R-S arms
    def _solve_near_srs(self, target: ArrayLike, seed: ArrayLike | None = None, *,
                        time_budget: float | None = None) -> IKResult:
        """:meth:`solve` of a near-S-R-S arm (``near_srs``; it replaces ``solve`` on such an
        instance, so an exact S-R-S arm runs exactly the code above).

        The compiled solve is the closed form on the idealised geometry followed by the
        refinement of its answer on the true model (:mod:`solvers.arm_angle.refine`, within
        the limits); the answer is claimed (``solved``/``singular``) only when the refined
        configuration meets the refinement's thresholds, else its status is
        ``not_converged``. ``iterations`` is the number of Gauss-Newton steps; ``info`` adds
        ``refine_steps``, ``true_position_error`` (m) and ``true_rotation_error`` (rad) as the
        kernel computed them (infinite when no refined attempt was kept; the harness verifies
        independently) and ``geometry``: ψ,
        the branch and the feasible arm angles are those of the idealised geometry. (Kept
        lean: one compiled call, ``kernels.entry_near``, as :meth:`solve`'s; ``info`` built when
        read.)"""
        if time_budget is not None:
            check_time_budget(time_budget)
        if type(target) is not _NDARRAY or target.dtype is not _F64 or target.ndim != 2:
            target = check_pose(target, "target")
        if seed is None:
            seed = self._neutral
        elif type(seed) is not _NDARRAY or seed.dtype is not _F64 or seed.ndim != 1:
            seed = check_joints(seed, 7, "seed")
        q = _empty(7)
        record = _entry_near(self._buffer, target, seed, q)
        code = record[0]
        if code == _ST_BAD_INPUT:
            record = _resolve(_entry_near, self._buffer, target, seed, q)
            code = record[0]
        if code == _ST_UNREACHABLE:
            return IKResult(None, Status.UNREACHABLE, 0, _MESSAGE[code])
        steps, perr, rerr = self._buffer[self._refine_slot].tolist()
        steps = int(steps)
        return deferred_result(q, _CLAIM[code], steps, _REFINED_MESSAGE[code], _refined_info,
                               (record, steps, perr, rerr, self._geometry_text))

    def _solve_into_near(self, target: ArrayLike, seed: ArrayLike | None,
                         q_out: NDArray[np.float64], *, time_budget: float | None = None) -> int:
        """:meth:`solve_into` of a near-S-R-S arm (it replaces it on such an instance): the same
        contract, one call of the refined entry point (``kernels.entry_into_near``); the
        answer and code are those of :meth:`_solve_near_srs` for the same input."""
        if time_budget is not None:
            check_time_budget(time_budget)
        if type(target) is not _NDARRAY or target.dtype is not _F64 or target.ndim != 2:
            target = check_pose(target, "target")
        if seed is None:
            seed = self._neutral
        elif type(seed) is not _NDARRAY or seed.dtype is not _F64 or seed.ndim != 1:
            seed = check_joints(seed, 7, "seed")
        direct = type(q_out) is _NDARRAY and q_out.dtype is _F64 and q_out.shape == _SHAPE7 \
            and q_out.flags.carray
        if not direct:  # any other writable float64 layout: through a scratch vector
            output_joints(q_out, 7)
        out = q_out if direct else self._scratch_q
        code = _entry_into_near(self._buffer, target, seed, out)
        if code == _ST_BAD_INPUT:
            code = _resolve(_entry_into_near, self._buffer, target, seed, out)
        if not direct:
            q_out[:] = out
        return _BATCH_CODE[code]

    def _trajectory_near_srs(self, targets: Sequence[ArrayLike] | NDArray[np.float64],
                             seed: ArrayLike | None = None, continuity: str | None = None,
                             *, time_budget: float | None = None) -> list[IKResult]:
        """:meth:`solve_trajectory` of a near-S-R-S arm (it replaces it on such an instance):
        the tracking runs on the idealised geometry, then every configuration it returns is
        refined on the true model within the limits (:mod:`solvers.arm_angle.refine`); a
        claimed success whose refinement fails becomes ``not_converged``. ``info['step']`` is
        recomputed from the refined configurations; ``refine_steps`` and ``geometry`` are
        added. (The continuity guarantees hold for the idealised configurations; refinement
        moves each by about the model's deviation from S-R-S.)"""
        results = type(self).solve_trajectory(self, targets, seed, continuity,
                                              time_budget=time_budget)
        arr = np.asarray([np.asarray(t, dtype=np.float64) for t in targets])
        previous = self._neutral if seed is None else self.robot.check_q(seed, "seed")
        continuous = np.asarray(self.robot.continuous)
        out = []
        for target, result in zip(arr, results):
            if result.q is None or "refine_steps" in result.info:  # none, or refined by solve
                out.append(result)
                if result.q is not None:
                    previous = result.q
                continue
            q = result.q.copy()[None]
            ok = np.zeros(1, dtype=np.bool_)
            steps = np.zeros(1, dtype=np.int64)
            K.refine_rows(self._geo, np.ascontiguousarray(target), q, True, ok, steps,
                          self._refine_work)
            info = dict(result.info)
            info.update(refine_steps=int(steps[0]), geometry=self._geometry_text)
            status, message = result.status, result.message
            if status is Status.SOLVED:
                if ok[0]:
                    message += "; refined on the true model"
                else:
                    status = Status.NOT_CONVERGED
                    message = _MESSAGES[K.ST_NOT_CONVERGED]
            if "step" in info:
                delta = q[0] - previous
                delta[continuous] = wrap_angle(delta[continuous])
                info["step"] = float(np.abs(delta).max())
            out.append(IKResult(q[0], status, int(steps[0]), message, info))
            previous = q[0]
        return out

    def _refined_rows(self, target: NDArray[np.float64], rows: NDArray[np.float64],
                      limited: bool) -> NDArray[np.bool_]:
        """Refine ``rows`` (n, 7) in place on the true model of a near-S-R-S arm (within the
        limits if ``limited``); rows whose refinement fails become NaN. Returns which
        rows were refined."""
        ok = np.zeros(rows.shape[0], dtype=np.bool_)
        K.refine_rows(self._geo, target, rows, limited, ok, np.zeros(rows.shape[0], np.int64),
                      self._refine_work)
        rows[~ok] = np.nan
        return ok

    def solve_trajectory(self, targets: Sequence[ArrayLike] | NDArray[np.float64],
                         seed: ArrayLike | None = None, continuity: str | None = None, *,
                         time_budget: float | None = None) -> list[IKResult]:
        """Solve ``targets`` in order from ``seed`` (the configuration before the first
        target; default mid-range) with the continuity mode ``continuity`` (default: the
        ``continuity`` option): ``"greedy"``, ``"global"`` or ``"none"``; see
        :mod:`solvers.arm_angle.trajectory` for what each guarantees. Steps are L∞ joint
        distances (rad); ``info`` reports each step, and ``discontinuity`` where a jump larger
        than ``jump_threshold`` could not be avoided. ``time_budget`` is checked and ignored
        (as in :meth:`solve`)."""
        check_time_budget(time_budget)
        mode = self.options.continuity if continuity is None else continuity
        if mode not in TRACKING_MODES:
            raise SolverError(f"continuity: expected one of {TRACKING_MODES}, got {mode!r}")
        if mode == "none" or self._mode != K.MODE_OPTIMAL:
            return super().solve_trajectory(targets, seed, time_budget=time_budget)
        arr = tracking.as_targets(targets)
        start = self._neutral if seed is None else check_joints(seed, self.robot.nq, "seed")
        opt = self.options
        options = (opt.tie_relative, opt.tie_tolerance, opt.jump_threshold)
        if mode == "greedy" and opt.lookahead > 0:
            return lookahead_results(self, arr, start, opt.lookahead, options)
        online = tracking.online_arrays(self, arr, start, *options)
        if mode == "greedy":
            return tracking.results_from_arrays(self, *online)
        return planning.global_results(self, arr, start, online, options)

    def tracker(self, seed: ArrayLike | None = None, *, tie_relative: float | None = None,
                tie_tolerance: float | None = None, jump_threshold: float | None = None
                ) -> ArmAngleTracker:
        """The compiled streaming tracker from ``seed`` (:mod:`solvers.arm_angle.tracker`:
        ``step(target) -> IKResult``, allocation-free ``step_into(target, q_out) -> code``),
        the algorithm of ``continuity="greedy"`` (:mod:`solvers.arm_angle.online`); options
        default to the solver's. Its answers equal ``solve_trajectory``'s for the same
        targets."""
        if self._mode != K.MODE_OPTIMAL:
            return super().tracker(seed, jump_threshold=self.options.jump_threshold
                                   if jump_threshold is None else jump_threshold)
        return ArmAngleTracker(self, seed, tie_relative=tie_relative,
                               tie_tolerance=tie_tolerance, jump_threshold=jump_threshold)

    def lookahead_tracker(self, seed: ArrayLike | None = None, *, lookahead: int | None = None,
                          tie_relative: float | None = None, tie_tolerance: float | None = None,
                          jump_threshold: float | None = None) -> LookaheadTracker:
        """A streaming tracker with ``lookahead`` samples of foresight (default: the
        ``lookahead`` option): ``push(target)`` returns the answer of the target ``lookahead``
        pushes earlier (None before), ``flush()`` the rest (:mod:`solvers.arm_angle.
        lookahead`). Its answers equal ``solve_trajectory``'s with the same ``lookahead``."""
        if self._mode != K.MODE_OPTIMAL:
            raise SolverError(f"{self.name}: lookahead_tracker needs the arm-angle solver's "
                              "optimal mode (this variant picks ψ by another rule)")
        return LookaheadTracker(self, seed, lookahead=lookahead, tie_relative=tie_relative,
                                tie_tolerance=tie_tolerance, jump_threshold=jump_threshold)

    # ------------------------------------------------------------------ closed-form tools
    def _table(self, target: NDArray[np.float64], s4: int) -> NDArray[np.float64] | None:
        """The ψ-table of elbow branch ``s4`` (see ``closed_form``), None if unreachable."""
        table = np.empty(K.TAB_SIZE)
        code = K.branch_tables(self._geo, target, float(s4), table)
        return table if code == K.ST_SOLVED else None

    def _each_branch(self, target: NDArray[np.float64]):
        """(label, ψ-table) for every branch in :data:`BRANCH_LABELS` order; nothing when the
        wrist centre is out of reach."""
        tables = [self._table(target, s4) for s4 in (1, -1)]
        if tables[0] is None:
            return
        for s2, s4, s6 in BRANCH_LABELS:
            yield (s2, s4, s6), tables[0 if s4 == 1 else 1]

    def branches(self, target: ArrayLike, psi: float, labels: bool = False
                 ) -> list[NDArray[np.float64]] | list[tuple[BranchLabel, NDArray[np.float64]]]:
        """Every closed-form solution at arm angle ``psi``, ignoring joint limits.

        Up to 8 solutions, one per branch label (see :data:`BRANCH_LABELS`), in that order;
        none when the wrist centre is out of reach. Each joint is represented within its limits
        when some 2π shift allows it. With ``labels=True`` returns ``(label, q)`` pairs. Where
        a triple is exactly singular (only the sum or difference of its outer joints is
        defined) the split is the documented one, moved along that family into the limits
        when possible (``closed_form.family_within_limits``), so a ψ inside
        :meth:`feasible_intervals` gives joints within the limits.

        On a near-S-R-S arm (``near_srs``) ψ is the idealised geometry's and each solution is
        refined on the true model (limits ignored, as here); one whose refinement fails is NaN.
        """
        out = []
        target = check_target(target)
        psi = float(arm_angles(psi, "psi")[0])
        for label, table in self._each_branch(target):
            q = np.empty(7)
            K.joints_at(table, self._geo, float(label[0]), float(label[2]), psi, q)
            out.append((label, q))
        if self.near_srs and out:
            rows = np.array([q for _, q in out])
            self._refined_rows(target, rows, False)
            out = [(label, row) for (label, _), row in zip(out, rows)]
        return out if labels else [q for _, q in out]

    def sweep(self, target: ArrayLike, psis: ArrayLike, branch: BranchLabel
              ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Closed-form joints of ``branch`` at every ψ of ``psis``, ignoring limits, and whether
        each row is within limits: ``(q (n, 7), within (n,))``. Empty arrays if unreachable.
        On a near-S-R-S arm each row is refined on the true model as in :meth:`branches`
        (NaN and not within where that fails) and ``within`` is decided after refinement."""
        target = check_target(target)
        psis = arm_angles(psis, "psis")
        s2, s4, s6 = branch_label(branch)
        table = self._table(target, s4)
        if table is None:
            return np.empty((0, 7)), np.empty(0, dtype=np.bool_)
        q = np.empty((psis.size, 7))
        within = np.empty(psis.size, dtype=np.bool_)
        K.sweep(table, self._geo, float(s2), float(s6), psis, q, within)
        if self.near_srs and psis.size:
            refined = self._refined_rows(target, q, False)
            within = refined & self._within_limits(q)
        return q, within

    def _within_limits(self, rows: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Per row: every joint within its limits (to the kernels' round-off allowance), or
        continuous."""
        lo, hi = self.robot.lower - K.LIMIT_EPS, self.robot.upper + K.LIMIT_EPS
        inside = ((rows >= lo) & (rows <= hi)) | np.asarray(self.robot.continuous)
        return np.all(inside, axis=1)

    def arm_angle(self, q: ArrayLike) -> float:
        """Arm angle ψ ∈ (−π, π] of configuration ``q`` (the inverse map of :meth:`branches`)."""
        return float(K.configuration_arm_angle(self._geo, self.robot.check_q(q))[0])

    def branch_of(self, q: ArrayLike) -> BranchLabel:
        """Branch label ``(s2, s4, s6)`` of configuration ``q``."""
        _, s2, s4, s6 = K.configuration_arm_angle(self._geo, self.robot.check_q(q))
        return int(s2), int(s4), int(s6)

    def feasible_intervals(self, target: ArrayLike
                           ) -> dict[BranchLabel, list[tuple[float, float]]]:
        """For every branch, the exact set of ψ ∈ (−π, π] where all joints are within limits,
        as sorted disjoint closed intervals (empty list: infeasible; empty dict: unreachable).
        A set that is a single arm angle (joints exactly on limits whose arcs only touch) is a
        zero-width interval ``(ψ, ψ)``. Where a triple is singular at every ψ (the stretched
        arm; a straight elbow with a singular wrist) a ψ counts as feasible when some split of
        its coupled outer joints is within their limits (the split :meth:`branches` returns).

        Computed analytically (see :func:`intervals.joint_intervals`), no sampling. On a
        near-S-R-S arm (``near_srs``) these are the intervals of the idealised geometry: the
        refined answers on the true model differ from the idealised ones by about the model's
        deviation from S-R-S, so near a boundary of these intervals the true model's feasible
        set can differ by as much.
        """
        buffer = np.empty((K.MAX_IV, 2))
        result: dict[BranchLabel, list[tuple[float, float]]] = {}
        for label, table in self._each_branch(check_target(target)):
            n = K.branch_intervals(table, self._geo, float(label[0]), float(label[2]), buffer,
                                   *self._iv_scratch)
            result[label] = [(float(a), float(b)) for a, b in buffer[:n]]
        return result

    def self_motion(self, target: ArrayLike, psis: ArrayLike,
                    branch: BranchLabel | None = None) -> NDArray[np.float64]:
        """Null-space sweep: joints at each ψ of ``psis`` for ``branch`` with the end effector
        fixed at ``target``; rows where ψ is infeasible are NaN.

        ``branch`` defaults to the branch with the widest feasible set. Within each feasible
        interval the rows are computed in order of ψ, an exactly singular triple's split
        chosen nearest the previous row (``closed_form.sweep_nearest``), and unwrapped (no 2π
        jumps); a joint that unwrapping would take beyond its limits keeps its represented
        value instead, and a row whose closed-form joints are not within the limits (round-off
        at a boundary) is NaN, so every row returned is within the limits. On a near-S-R-S arm
        every row is refined on the true model within the limits (NaN where that fails).
        """
        target = check_target(target)
        psis = arm_angles(psis, "psis")
        if branch is not None:
            branch = branch_label(branch)
        intervals = self.feasible_intervals(target)
        out = np.full((psis.size, 7), np.nan)
        if not intervals:
            return out
        if branch is None:
            # widest feasible set; a set of isolated points beats an empty one
            branch = max(intervals, key=lambda b: (sum(h - lo for lo, h in intervals[b]),
                                                   len(intervals[b])))
        s2, s4, s6 = branch
        table = self._table(target, s4)
        wrapped = wrap_angle(psis)
        work = np.empty(K.GEO_SIZE)
        for lo, hi in intervals[branch]:
            inside = np.flatnonzero((wrapped >= lo) & (wrapped <= hi))
            rows = inside[np.argsort(wrapped[inside], kind="stable")]
            if not rows.size:
                continue
            segment = np.empty((rows.size, 7))
            ok = np.empty(rows.size, dtype=np.bool_)
            K.sweep_nearest(table, self._geo, float(s2), float(s6), wrapped[rows], segment, ok,
                            work)
            if self.near_srs:
                ok &= self._refined_rows(target, segment, True)
            rows, segment = rows[ok], segment[ok]
            if rows.size:
                out[rows] = self._unwrapped_within_limits(segment)
        return out

    def _unwrapped_within_limits(self, segment: NDArray[np.float64]) -> NDArray[np.float64]:
        """``segment`` (rows within limits, in path order) unwrapped along the path, except
        where unwrapping would take a joint beyond its limits (it keeps its value there)."""
        unwrapped = np.unwrap(segment, axis=0)
        lo, hi = self.robot.lower - K.LIMIT_EPS, self.robot.upper + K.LIMIT_EPS
        keep = ((unwrapped >= lo) & (unwrapped <= hi)) | np.asarray(self.robot.continuous)
        return np.where(keep, unwrapped, segment)
