"""Shared machinery of the 6R analytical peers (EAIK, ik-geo) on 7-DoF arms: one joint locked.

The arm is described in the product-of-exponentials convention those libraries use: unit axes
``H`` (7, 3) and reference points on the axes at q = 0, in the base frame, read from the robot
model (Pinocchio at q = 0, :func:`solvers.arm_angle.geometry.axes_at_zero`), never from the
libraries' URDF loaders (which assume a DH-aligned tip frame). The tip's rotation at q = 0 is
``R_home``; every library is given it (or the target is right-multiplied by ``R_homeᵀ``).

Lock policy (option ``lock``): ``seed`` tries the seed's value of the locked joint only;
``scan`` tries the seed's value first, then a fixed grid ``lower + k·step`` within the joint's
limits, nearest to the seed first. A seed is only required to be finite and within ±1e6 rad
(the input contract), so its value of the locked joint can lie outside the joint's limits; it
is then represented in the limits first (:func:`lock_value_in_limits`: the same angle shifted
by whole turns if that lands within the limits, else the limit angularly nearest to it), and
the answer says so (``info["seed_lock_value"]`` and the message). Every value tried is thus
within the limits (the grid is clipped into them too): a locked joint is never part of an
answer outside its limits. At the first value with an in-limits exact solution, the one nearest
the seed (Euclidean in joint space) is returned.

Library robots: one per locked value, built by the subclass's :meth:`_build` from arrays
prepared once per solver (nothing of the robot model is re-derived per value), and cached: the
scan grid's robots all (the grid does not move with the seed), the seeds' own values the last
:data:`SEED_CACHE_SIZE` (a fixed seed, or a trajectory whose locked joint stays put, builds
once). A new seed value per call therefore costs one library construction per solve, about as
long as one library solve (EAIK and ik-geo alike); the answer is the library's own at the seed's
exact value, so the cache policy changes no answer (``ik-testbed bench --overhead`` measures
both seed policies; ``docs/performance.md``).

Candidates are chosen in one compiled call over all of one library call's solutions
(:func:`pick`; about 1 µs with the call itself and the claim check, where numpy per candidate
took ~5 µs, as long as the library's own solve): the library's least-squares solutions are
dropped, the others are shifted by 2π into the joint range where needed (:func:`wrap_above`) and
filtered by the joint limits (the locked joint itself is not judged by the library's echo of it:
it is set to the locked value, which lies within its limits), and the in-limits one nearest the
seed (Euclidean in joint space, as :func:`nearest_inside`) is claimed only if its forward
kinematics meets the solver's verification tolerance (``TOLERANCES[tolerance]``, position ‖p −
p*‖ and the angle of R*ᵀR, the measures of :func:`testbed.verify`); one that does not is passed
over for the next nearest. The forward kinematics is the product of exponentials of the axes and
points at q = 0 that the libraries are given (equal to Pinocchio's to ~1e-15 m; tested), so it
catches a library's inexact "exact" solution, not a model mismatch; the harness still verifies
every answer (:func:`testbed.verify`). Statuses: an in-limits solution meeting the tolerance:
``solved``; solutions meeting the tolerance, none within the limits: ``joint_limits``; none
meeting it: ``unreachable`` (the message says when the library flagged solutions exact that
missed the tolerance, ``info["inexact_solutions"]``).

Time budget: with ``lock = scan`` the deadline of the interface ``time_budget``
(:meth:`solvers.base.Solver.solve`) is checked before every locked value after the first; a
scan stopped there ends as ``not_converged`` ("time budget reached", ``info["deadline_hit"]``).
With ``lock = seed`` a solve is one closed form (microseconds) and the budget is ignored.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from solvers.arm_angle.geometry import axes_at_zero
from solvers.arm_angle.jit import one_signature, plain_kernel
from solvers.base import IKResult, Solver, Status, option
from testbed.errors import SolverError
from testbed.robots import Robot
from testbed.verify import TOLERANCES

TWO_PI = 2.0 * np.pi
SEED_CACHE_SIZE = 64
"""Library robots kept per solver for locked values off the scan grid (a seed's own value);
emptied when full. The scan grid's robots are kept apart, all of them."""


@dataclass(frozen=True)
class LockedOptions:
    """Options of a locked-joint 6R peer."""

    locked_joint: int = option(3, "joint (1-based) held fixed; 3 suits an S-R-S arm",
                               bounds=(1, 7))
    lock: str = option("seed", "locked value: the seed's only, or a scan", choices=("seed", "scan"))
    step: float = option(0.05, "spacing of the scan grid of the locked joint (rad)",
                         bounds=(1e-3, 1.0))


class LockedJointSolver(Solver):
    """Base of solvers that lock one joint of a 7-DoF arm and solve the remaining 6R exactly.

    Subclasses implement :meth:`_build` (the library object for one locked value) and
    :meth:`_candidates` (one library call's solutions, rows of 7 joints, or of the 6 unlocked
    ones when ``solutions_include_locked`` is False, and their least-squares flags).
    """

    Options = LockedOptions
    honours_deadline = True  # with lock = scan (see clock_limited)
    solutions_include_locked: bool = True

    def __init__(self, robot: Robot, options: LockedOptions | None = None) -> None:
        super().__init__(robot, options)
        opt = self.options
        self._locked = opt.locked_joint - 1
        if not 0 <= self._locked < robot.nq:
            raise SolverError(f"{self.name}: option locked_joint must be in 1..{robot.nq}, got "
                              f"{opt.locked_joint}")
        if not opt.step > 0:
            raise SolverError(f"{self.name}: option step must be > 0 rad, got {opt.step}")
        self._axes, self._points, self._home = axes_at_zero(robot)
        self._keep = np.array([i for i in range(robot.nq) if i != self._locked])
        self._cache: dict[float, Any] = {}  # seeds' locked values (SEED_CACHE_SIZE at most)
        self._grid_cache: dict[float, Any] = {}  # the scan grid's values
        self._nq = robot.nq
        self._scan = opt.lock == "scan"
        self._columns_locked = -1 if self.solutions_include_locked else self._locked
        j = self._locked
        self._lock_range = (float(robot.lower[j]), float(robot.upper[j]))
        # lower + k·step may round past upper by an ulp: the grid is clipped into the limits
        self._grid = np.unique(np.clip(np.arange(robot.lower[j], robot.upper[j] + 1e-12,
                                                 opt.step), robot.lower[j], robot.upper[j]))
        # EAIK and ik-geo answer in [−π, π]: a 2π shift is needed only where a range leaves it
        self._wrap = bool(np.any(robot.lower < -np.pi) or np.any(robot.upper > np.pi))
        tol = TOLERANCES[self.tolerance]
        self._consts = pick_constants(robot.lower, robot.upper, self._axes, self._points,
                                      self._home, self._wrap, self._columns_locked, j,
                                      tol.position, tol.rotation)
        if opt.locked_joint != LockedOptions().locked_joint:  # the default: check_robot
            reason = self.decomposition_problem(robot, self._locked)
            if reason is not None:
                raise SolverError(f"{self.name} cannot solve {robot.name} with joint "
                                  f"{opt.locked_joint} locked: {reason}")

    def clock_limited(self, time_budget: float | None = None) -> bool:
        """Only a scan stops at the deadline; ``lock = seed`` is one closed form."""
        return time_budget is not None and self.options.lock == "scan"

    @classmethod
    def check_robot(cls, robot: Robot) -> None:
        if robot.nq != 7:
            raise SolverError(f"{cls.name} locks one joint of a 7-DoF arm; {robot.name} has "
                              f"{robot.nq} joints")
        default = LockedOptions().locked_joint
        reason = cls.decomposition_problem(robot, default - 1)
        if reason is not None:
            raise SolverError(f"{cls.name} cannot solve {robot.name} with joint {default} locked "
                              f"(the default): {reason}")

    @classmethod
    def decomposition_problem(cls, robot: Robot, locked: int) -> str | None:
        """Why the library cannot solve the 6R arm left with joint ``locked`` (0-based) fixed,
        or None (default: no check)."""
        return None

    # ------------------------------------------------------------------ geometry
    def locked_chain(self, value: float, points: NDArray | None = None
                     ) -> tuple[NDArray, NDArray, NDArray]:
        """(H (6, 3), P (7, 3), tool rotation at q = 0 (3, 3)) of the 6R arm with the locked
        joint at ``value``, for libraries without native locking; ``points`` (7, 3) overrides
        the reference point on each axis (:func:`locked_chain_into`, one compiled call)."""
        axes, offsets, home_rotation = np.empty((6, 3)), np.empty((7, 3)), np.empty((3, 3))
        locked_chain_into(value, self._axes, self._points if points is None else points,
                          self._home, self._locked, axes, offsets, home_rotation)
        return axes, offsets, home_rotation

    # ------------------------------------------------------------------ library hooks
    @abstractmethod
    def _build(self, value: float) -> Any:
        """The library object solving the arm with the locked joint at ``value``."""

    @abstractmethod
    def _candidates(self, library: Any, target: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """One library call's solutions for ``target`` and their least-squares flags:
        ``(qs (k, 7) or (k, 6) without the locked joint when solutions_include_locked is False,
        ls (k,) bool)``; ``ls`` may be shorter than ``k`` (rows beyond it are not least-squares,
        e.g. an empty array when the least-squares ones were already dropped)."""

    def library_for(self, value: float) -> Any:
        """The library object for a seed's locked value (built on first use; the last
        :data:`SEED_CACHE_SIZE` values are kept)."""
        library = self._cache.get(value)
        if library is None:
            if len(self._cache) >= SEED_CACHE_SIZE:
                self._cache.clear()
            library = self._cache[value] = self._build(value)
        return library

    def grid_library(self, value: float) -> Any:
        """The library object for a value of the scan grid (built on first use, kept)."""
        library = self._grid_cache.get(value)
        if library is None:
            library = self._grid_cache[value] = self._build(value)
        return library

    # ------------------------------------------------------------------ solving
    def _scan_order(self, start: float) -> list[float]:
        """The scan grid, nearest to ``start`` first (ties in grid order)."""
        grid = self._grid
        return grid[np.argsort(np.abs(grid - start), kind="stable")].tolist()

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        j = self._locked
        lock_lower, lock_upper = self._lock_range
        seed_value = start = seed.item(j)
        note = ""
        if not lock_lower <= seed_value <= lock_upper:  # a valid seed may leave the limits
            start, how = lock_value_in_limits(seed_value, lock_lower, lock_upper)
            note = (f"; the seed's q{j + 1} = {seed_value:.9g} rad is outside its limits: "
                    f"locked at {start:.9g} rad ({how})")
        q = np.empty(self._nq)
        consts = self._consts
        library = self._cache.get(start)
        if library is None:
            library = self.library_for(start)
        values: list[float] | None = None  # the scan's order, built only if the seed's fails
        value = start
        attempt = in_tolerance = inexact = 0
        while True:
            attempt += 1
            qs, ls = self._candidates(library, target)
            code = pick(qs, ls, seed, value, target, consts, q) if len(qs) else \
                NO_CANDIDATE
            if code >= 0:
                info = {"locked_value": value, "lock_attempts": attempt}
                if note:
                    info["seed_lock_value"] = seed_value
                return IKResult(q, Status.SOLVED, attempt, "closed form" + note, info)
            if code == OUTSIDE_LIMITS:
                in_tolerance += 1
            elif code == INEXACT:
                inexact += 1
            if not self._scan:
                break
            if values is None:
                values = self._scan_order(start)
            if attempt > len(values):
                break
            if self._past_deadline():
                return IKResult(None, Status.NOT_CONVERGED, attempt,
                                f"time budget reached after {attempt} locked value(s)" + note,
                                {"lock_attempts": attempt})
            value = values[attempt - 1]
            library = self.grid_library(value)
        if in_tolerance:
            return IKResult(None, Status.JOINT_LIMITS, attempt,
                            "exact solutions exist but none within limits" + note)
        if inexact:
            return IKResult(None, Status.UNREACHABLE, attempt,
                            "no exact solution for any locked value tried (the library flagged "
                            f"solutions exact for {inexact} locked value(s), but they miss the "
                            "pose tolerance)" + note, {"inexact_solutions": inexact})
        return IKResult(None, Status.UNREACHABLE, attempt,
                        "no exact solution for any locked value tried" + note)


def lock_value_in_limits(value: float, lower: float, upper: float) -> tuple[float, str]:
    """``value`` (rad) represented in ``[lower, upper]``, and how: itself (``"within"``) if
    within; else the same angle shifted by whole turns, ``lower + (value − lower) mod 2π``, if
    that is ≤ ``upper`` (``"the same angle"``); else the limit nearest to that angle on the
    circle (``"the nearest limit"``: ``upper`` when the shifted value is nearer to it than to
    ``lower + 2π``). The value returned always lies within the limits."""
    if lower <= value <= upper:
        return value, "within"
    shifted = lower + (value - lower) % TWO_PI
    if shifted <= upper:
        return shifted, "the same angle"
    return (upper if shifted - upper <= lower + TWO_PI - shifted else lower), "the nearest limit"


def full_offsets(points: NDArray, home: NDArray) -> NDArray:
    """P (n+1, 3) of the whole arm from its axis points (n, 3) and tip pose at q = 0: base →
    point 1, point i → point i+1, point n → tip."""
    return np.vstack([points[0], np.diff(points, axis=0), home[:3, 3] - points[-1]])


@njit(cache=True)
def locked_chain_into(value: float, axes: NDArray, points: NDArray, home: NDArray, locked: int,
                      chain_axes: NDArray, chain_offsets: NDArray, home_rotation: NDArray
                      ) -> None:  # pragma: no cover - compiled
    """The 6R arm left when joint ``locked`` (0-based) of the n = 7 arm ``axes``, ``points``
    (n, 3; unit axes and a point on each at q = 0, base frame, m) and ``home`` (4, 4; tip pose
    at q = 0) is held at ``value`` (rad), written into ``chain_axes`` (6, 3), ``chain_offsets``
    (7, 3: base → first point, point to point, last point → tip, the P of the product of
    exponentials) and ``home_rotation`` (3, 3: the tip's rotation at q = 0 of the 6R arm).
    Every axis, point and the tip after the locked joint are rotated about the locked axis
    through its point by ``value`` (Rodrigues: R = I + sin θ [k]× + (1 − cos θ) [k]×²)."""
    kx, ky, kz = axes[locked, 0], axes[locked, 1], axes[locked, 2]
    s, v = math.sin(value), 1.0 - math.cos(value)
    # R = I + s K + v K² with K = [k]×, K² = k kᵀ − I (k a unit vector)
    r = ((1.0 + v * (kx * kx - 1.0), -s * kz + v * kx * ky, s * ky + v * kx * kz),
         (s * kz + v * kx * ky, 1.0 + v * (ky * ky - 1.0), -s * kx + v * ky * kz),
         (-s * ky + v * kx * kz, s * kx + v * ky * kz, 1.0 + v * (kz * kz - 1.0)))
    cx, cy, cz = points[locked, 0], points[locked, 1], points[locked, 2]
    n = axes.shape[0]
    row = 0
    prev0 = prev1 = prev2 = 0.0
    for j in range(n + 1):  # the joints, then the tip
        if j == locked:
            continue
        if j < n:
            a0, a1, a2 = axes[j, 0], axes[j, 1], axes[j, 2]
            p0, p1, p2 = points[j, 0], points[j, 1], points[j, 2]
        else:
            a0 = a1 = a2 = 0.0
            p0, p1, p2 = home[0, 3], home[1, 3], home[2, 3]
        if j > locked:  # rotated about the locked axis through its point
            a0, a1, a2 = (r[0][0] * a0 + r[0][1] * a1 + r[0][2] * a2,
                          r[1][0] * a0 + r[1][1] * a1 + r[1][2] * a2,
                          r[2][0] * a0 + r[2][1] * a1 + r[2][2] * a2)
            d0, d1, d2 = p0 - cx, p1 - cy, p2 - cz
            p0 = r[0][0] * d0 + r[0][1] * d1 + r[0][2] * d2 + cx
            p1 = r[1][0] * d0 + r[1][1] * d1 + r[1][2] * d2 + cy
            p2 = r[2][0] * d0 + r[2][1] * d1 + r[2][2] * d2 + cz
        if j < n:
            chain_axes[row, 0], chain_axes[row, 1], chain_axes[row, 2] = a0, a1, a2
        chain_offsets[row, 0], chain_offsets[row, 1], chain_offsets[row, 2] = \
            p0 - prev0, p1 - prev1, p2 - prev2
        prev0, prev1, prev2 = p0, p1, p2
        row += 1
    for a in range(3):  # the tip's rotation: R R_home (the locked joint precedes the tip)
        for b in range(3):
            home_rotation[a, b] = r[a][0] * home[0, b] + r[a][1] * home[1, b] + \
                r[a][2] * home[2, b]


@njit(cache=True)
def nearest_inside(qs: NDArray, lower: NDArray, upper: NDArray, seed: NDArray,
                   wrap: bool, locked: int) -> int:
    """Index of the row of ``qs`` within ``[lower, upper]`` nearest to ``seed`` (Euclidean),
    or −1 if none. Rows are full joint vectors (k, n) when ``locked < 0``, else (k, n − 1)
    without the locked joint ``locked`` (whose value is the same for every row and so does not
    change the ranking). With ``wrap``, each value is judged by its 2π representative above
    its lower limit (:func:`wrap_above`); ``qs`` is only read."""
    best, best_d = -1, np.inf
    for i in range(qs.shape[0]):
        d = 0.0
        inside = True
        for c in range(qs.shape[1]):
            j = c if locked < 0 or c < locked else c + 1
            v = qs[i, c]
            if wrap:
                v = lower[j] + (v - lower[j]) % TWO_PI
            if v < lower[j] or v > upper[j]:
                inside = False
                break
            d += (v - seed[j]) ** 2
        if inside and d < best_d:
            best, best_d = i, d
    return best


NO_CANDIDATE = -3
""":func:`pick`: no solution the library flags exact (all least-squares, or none at all)."""
INEXACT = -2
""":func:`pick`: solutions flagged exact, none meeting the pose tolerance."""
OUTSIDE_LIMITS = -1
""":func:`pick`: solutions meeting the pose tolerance, none within the joint limits."""


@plain_kernel
def _fill(qs: NDArray, i: int, value: float, consts: NDArray, out: NDArray) -> None:
    """``out`` = row ``i`` of ``qs`` as a full joint vector: the locked joint at ``value``,
    every other value (with wrap) at its 2π representative above its lower limit
    (``consts`` as in :func:`pick`)."""
    n = out.shape[0]
    wrap, column, locked = consts[n + 3, 0] != 0.0, int(consts[n + 3, 1]), int(consts[n + 3, 2])
    for c in range(qs.shape[1]):
        j = c if column < 0 or c < column else c + 1
        if j == locked:
            continue
        v = qs[i, c]
        if wrap:
            lo = consts[j, 0]
            v = lo + (v - lo) % TWO_PI
        out[j] = v
    out[locked] = value


@plain_kernel
def _meets_tolerance(q: NDArray, target: NDArray, consts: NDArray) -> bool:
    """Whether the tip pose of ``q`` (n) is within the position tolerance (m, ‖p − p*‖) and
    the rotation tolerance (rad, the angle of R*ᵀR by atan2 of its sine and cosine, as
    :func:`testbed.poses.rotation_angle`) of ``target``; NaN fails. The pose is the product
    of exponentials of the unit axes ``consts[:n, 2:5]`` through the points ``consts[:n,
    5:8]`` at q = 0, times the tip at q = 0 ``consts[n:n + 3, :4]`` (``consts`` as in
    :func:`pick`)."""
    n = q.shape[0]
    # accumulated rotation r and translation t of exp(ξ1 q1) … exp(ξn qn)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    t0 = t1 = t2 = 0.0
    for j in range(n):
        ax, ay, az = consts[j, 2], consts[j, 3], consts[j, 4]
        px, py, pz = consts[j, 5], consts[j, 6], consts[j, 7]
        s, c = math.sin(q[j]), math.cos(q[j])
        v = 1.0 - c
        # Rodrigues: e = c I + s [a]x + (1 − c) a aᵀ; exp(ξ q) = (e, (I − e) p)
        e00, e01, e02 = c + v * ax * ax, v * ax * ay - s * az, v * ax * az + s * ay
        e10, e11, e12 = v * ax * ay + s * az, c + v * ay * ay, v * ay * az - s * ax
        e20, e21, e22 = v * ax * az - s * ay, v * ay * az + s * ax, c + v * az * az
        d0 = px - (e00 * px + e01 * py + e02 * pz)
        d1 = py - (e10 * px + e11 * py + e12 * pz)
        d2 = pz - (e20 * px + e21 * py + e22 * pz)
        t0, t1, t2 = (t0 + r00 * d0 + r01 * d1 + r02 * d2, t1 + r10 * d0 + r11 * d1 + r12 * d2,
                      t2 + r20 * d0 + r21 * d1 + r22 * d2)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * e00 + r01 * e10 + r02 * e20, r00 * e01 + r01 * e11 + r02 * e21,
            r00 * e02 + r01 * e12 + r02 * e22, r10 * e00 + r11 * e10 + r12 * e20,
            r10 * e01 + r11 * e11 + r12 * e21, r10 * e02 + r11 * e12 + r12 * e22,
            r20 * e00 + r21 * e10 + r22 * e20, r20 * e01 + r21 * e11 + r22 * e21,
            r20 * e02 + r21 * e12 + r22 * e22)
    h = n  # the tip at q = 0: rows h, h + 1, h + 2 hold [R_home | p_home]
    ex = r00 * consts[h, 3] + r01 * consts[h + 1, 3] + r02 * consts[h + 2, 3] + t0 - target[0, 3]
    ey = r10 * consts[h, 3] + r11 * consts[h + 1, 3] + r12 * consts[h + 2, 3] + t1 - target[1, 3]
    ez = r20 * consts[h, 3] + r21 * consts[h + 1, 3] + r22 * consts[h + 2, 3] + t2 - target[2, 3]
    if not math.sqrt(ex * ex + ey * ey + ez * ez) <= consts[n + 3, 3]:
        return False
    # m = R*ᵀ R_tip, R_tip = r R_home: its trace and skew part give the angle
    trace = 0.0
    m01 = m02 = m10 = m12 = m20 = m21 = 0.0
    for b in range(3):
        tip0 = r00 * consts[h, b] + r01 * consts[h + 1, b] + r02 * consts[h + 2, b]
        tip1 = r10 * consts[h, b] + r11 * consts[h + 1, b] + r12 * consts[h + 2, b]
        tip2 = r20 * consts[h, b] + r21 * consts[h + 1, b] + r22 * consts[h + 2, b]
        for a in range(3):
            mab = target[0, a] * tip0 + target[1, a] * tip1 + target[2, a] * tip2
            if a == b:
                trace += mab
            elif a == 0:
                if b == 1:
                    m01 = mab
                else:
                    m02 = mab
            elif a == 1:
                if b == 0:
                    m10 = mab
                else:
                    m12 = mab
            elif b == 0:
                m20 = mab
            else:
                m21 = mab
    cos = 0.5 * (trace - 1.0)
    sx, sy, sz = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
    return math.atan2(math.sqrt(sx * sx + sy * sy + sz * sz), cos) <= consts[n + 3, 4]


def pick_constants(lower: NDArray, upper: NDArray, axes: NDArray, points: NDArray,
                   home: NDArray, wrap: bool, column: int, locked: int, tol_position: float,
                   tol_rotation: float) -> NDArray[np.float64]:
    """The constants of :func:`pick` as one ``(n + 4, 8)`` array (one argument to the compiled
    call instead of five): rows ``0..n−1`` per joint ``[lower, upper, axis (3), point (3)]``
    (rad; unit axis and a point on it at q = 0, base frame, m); rows ``n..n+2`` columns 0-3 the
    tip pose at q = 0 ``[R | p]``; row ``n+3`` ``[wrap, column of the locked joint in a
    solution row or −1, locked joint (0-based), position tolerance (m), rotation tolerance
    (rad)]``."""
    n = len(lower)
    consts = np.zeros((n + 4, 8))
    consts[:n] = np.column_stack([lower, upper, axes, points])
    consts[n:n + 3, :4] = home[:3, :4]
    consts[n + 3, :5] = [float(wrap), float(column), float(locked), tol_position, tol_rotation]
    return consts


def _array(dtype, ndim: int, readonly: bool = True) -> types.Array:
    """numba's type of an array of any layout (``'A'``), read-only unless ``readonly`` is
    False."""
    return types.Array(dtype, ndim, "A", readonly=readonly)


PICK_SIGNATURE = (_array(types.float64, 2), _array(types.boolean, 1), _array(types.float64, 1),
                  types.float64, _array(types.float64, 2), _array(types.float64, 2),
                  _array(types.float64, 1, readonly=False))
"""The one signature :func:`pick` is compiled for: EAIK's solutions are a read-only
Fortran-ordered array and its flags read-only, ik-geo's a C-ordered array, and every array of
any layout converts to these types (``jit.OneSignatureDispatcher``), so both share one
compiled pick."""


@one_signature(PICK_SIGNATURE)
def pick(qs: NDArray, ls: NDArray, seed: NDArray, value: float, target: NDArray,
         consts: NDArray, out: NDArray) -> int:
    """Choose among one library call's solutions (all in one compiled pass).

    ``qs`` (k, m): the solutions, full joint vectors (m = n) or without the locked joint
    (m = n − 1); ``ls`` (≤ k) bool: least-squares flags (rows beyond its length are not
    least-squares); ``seed`` (n); ``value``: the locked value (rad, within its limits);
    ``target`` (4, 4); ``consts``: :func:`pick_constants`; ``out`` (n): the answer.

    Among the non-least-squares rows, each as a full joint vector (:func:`_fill`: 2π
    representatives above the lower limits with wrap, the locked joint at ``value``) within
    ``[lower, upper]``, the nearest to ``seed`` (Euclidean; the first on ties, as
    :func:`nearest_inside`) whose forward kinematics meets the tolerances
    (:func:`_meets_tolerance`) is written to ``out`` and its index returned; one that misses
    them is passed over for the next nearest. Otherwise :data:`OUTSIDE_LIMITS` (a row meets the
    tolerances, none is within the limits), :data:`INEXACT` (rows flagged exact exist, none
    meets them) or :data:`NO_CANDIDATE`; ``out`` is then scratch. ``qs`` is only read."""
    k, n = qs.shape[0], out.shape[0]
    locked = int(consts[n + 3, 2])
    # per row: its squared distance (≥ 0) if within the limits and not yet rejected, else
    # −1 least-squares, −2 outside the limits, −3 flagged exact but missing the tolerances
    dist = np.empty(k)
    flagged = False
    for i in range(k):
        if i < ls.shape[0] and ls[i]:
            dist[i] = -1.0
            continue
        flagged = True
        _fill(qs, i, value, consts, out)
        d = 0.0
        for j in range(n):
            v = out[j]
            if j != locked and not (consts[j, 0] <= v <= consts[j, 1]):
                d = -2.0
                break
            d += (v - seed[j]) ** 2
        dist[i] = d
    while True:
        best, best_d = -1, np.inf
        for i in range(k):
            if 0.0 <= dist[i] < best_d:
                best, best_d = i, dist[i]
        if best < 0:
            break
        _fill(qs, best, value, consts, out)
        if _meets_tolerance(out, target, consts):
            return best
        dist[best] = -3.0
    for i in range(k):
        if dist[i] == -2.0:
            _fill(qs, i, value, consts, out)
            if _meets_tolerance(out, target, consts):
                return OUTSIDE_LIMITS
    return INEXACT if flagged else NO_CANDIDATE


def wrap_above(q: NDArray, lower: NDArray) -> NDArray:
    """The 2π representative of ``q`` at or above ``lower``: ``lower + (q − lower) mod 2π``."""
    return lower + np.mod(q - lower, TWO_PI)
