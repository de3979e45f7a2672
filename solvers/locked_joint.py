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
answer outside its limits. The grid does not move with the seed, so the library robot built
for each locked value is reused across solves (a bounded cache; EAIK and ik-geo build a robot
in a few µs, about as long as they take to solve). At the first value with an in-limits
exact solution, the one nearest the seed (Euclidean in joint space) is returned.

Candidates are chosen without any forward kinematics: a library's exact (non-least-squares)
solutions are taken as exact, shifted by 2π into the joint range where needed, and filtered by
the joint limits in one compiled pass (:func:`nearest_inside`; about 0.3 µs, where the same in
numpy took ~5 µs, more than the library's own solve); the harness verifies every answer
afterwards (:func:`testbed.verify`), so an inexact "exact" solution shows as a false success.

Time budget: with ``lock = scan`` the deadline of the interface ``time_budget``
(:meth:`solvers.base.Solver.solve`) is checked before every locked value after the first; a
scan stopped there ends as ``not_converged`` ("time budget reached", ``info["deadline_hit"]``).
With ``lock = seed`` a solve is one closed form (microseconds) and the budget is ignored.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from solvers.arm_angle.geometry import axes_at_zero
from solvers.base import IKResult, Solver, Status, option
from testbed.errors import SolverError
from testbed.robots import Robot

TWO_PI = 2.0 * np.pi
CACHE_SIZE = 4096
"""Library robots kept per solver (one per locked value); the cache is emptied when full."""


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
    :meth:`_exact_solutions` (its exact solutions, rows of 7 joints, or of the 6 unlocked ones
    when ``solutions_include_locked`` is False).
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
        self._cache: dict[float, Any] = {}
        self._columns_locked = -1 if self.solutions_include_locked else self._locked
        j = self._locked
        self._lock_range = (float(robot.lower[j]), float(robot.upper[j]))
        # lower + k·step may round past upper by an ulp: the grid is clipped into the limits
        self._grid = np.unique(np.clip(np.arange(robot.lower[j], robot.upper[j] + 1e-12,
                                                 opt.step), robot.lower[j], robot.upper[j]))
        # EAIK and ik-geo answer in [−π, π]: a 2π shift is needed only where a range leaves it
        self._wrap = bool(np.any(robot.lower < -np.pi) or np.any(robot.upper > np.pi))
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
        """(H (6, 3), P (7, 3), tool pose at q = 0) of the 6R arm with the locked joint at
        ``value``, for libraries without native locking; ``points`` (7, 3) overrides the
        reference point on each axis. Every later axis, point and the tool are rotated about
        the locked axis (Rodrigues)."""
        j = self._locked
        axis = self._axes[j]
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + np.sin(value) * k + (1 - np.cos(value)) * (k @ k)
        centre = self._points[j]
        axes = self._axes.copy()
        pts = (self._points if points is None else points).copy()
        axes[j + 1:] = axes[j + 1:] @ rot.T
        pts[j + 1:] = (pts[j + 1:] - centre) @ rot.T + centre
        home = self._home.copy()
        home[:3, :3] = rot @ self._home[:3, :3]
        home[:3, 3] = rot @ (self._home[:3, 3] - centre) + centre
        kept = pts[self._keep]
        offsets = np.vstack([kept[0], np.diff(kept, axis=0), home[:3, 3] - kept[-1]])
        return axes[self._keep], offsets, home

    # ------------------------------------------------------------------ library hooks
    @abstractmethod
    def _build(self, value: float) -> Any:
        """The library object solving the arm with the locked joint at ``value``."""

    @abstractmethod
    def _exact_solutions(self, library: Any, value: float,
                         target: NDArray[np.float64]) -> NDArray[np.float64]:
        """Exact solutions (least-squares ones dropped): ``(k, 7)``, or ``(k, 6)`` without the
        locked joint when ``solutions_include_locked`` is False."""

    def library_for(self, value: float) -> Any:
        """The cached library object for a locked value (built on first use)."""
        library = self._cache.get(value)
        if library is None:
            if len(self._cache) >= CACHE_SIZE:
                self._cache.clear()
            library = self._cache[value] = self._build(value)
        return library

    # ------------------------------------------------------------------ solving
    def _lock_values(self, start: float) -> list[float]:
        """Locked values to try, in order: ``start`` (within the limits), then for ``scan`` the
        grid, nearest to ``start`` first."""
        if self.options.lock == "seed":
            return [start]
        grid = self._grid
        return [start, *grid[np.argsort(np.abs(grid - start), kind="stable")].tolist()]

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        lower, upper = self.robot.lower, self.robot.upper
        j = self._locked
        lock_lower, lock_upper = self._lock_range
        seed_value = start = float(seed[j])
        note = ""
        if not lock_lower <= seed_value <= lock_upper:  # a valid seed may leave the limits
            start, how = lock_value_in_limits(seed_value, lock_lower, lock_upper)
            note = (f"; the seed's q{j + 1} = {seed_value:.9g} rad is outside its limits: "
                    f"locked at {start:.9g} rad ({how})")
        any_exact = False
        attempt = 0
        for attempt, value in enumerate(self._lock_values(start), start=1):
            if attempt > 1 and self._past_deadline():
                return IKResult(None, Status.NOT_CONVERGED, attempt - 1,
                                f"time budget reached after {attempt - 1} locked value(s)" + note,
                                {"lock_attempts": attempt - 1})
            qs = self._exact_solutions(self.library_for(value), value, target)
            if not len(qs):
                continue
            any_exact = True
            best = nearest_inside(qs, lower, upper, seed, self._wrap, self._columns_locked)
            if best < 0:
                continue
            if self._columns_locked < 0:
                q = qs[best].copy()
            else:
                q = np.empty(self.robot.nq)
                q[self._keep] = qs[best]
            if self._wrap:  # the representatives nearest_inside judged within the limits
                q = wrap_above(q, lower)
            q[j] = value  # exactly the value the library solved for (within the limits)
            info = {"locked_value": value, "lock_attempts": attempt}
            if note:
                info["seed_lock_value"] = seed_value
            return IKResult(q, Status.SOLVED, attempt, "closed form" + note, info)
        if any_exact:
            return IKResult(None, Status.JOINT_LIMITS, attempt,
                            "exact solutions exist but none within limits" + note)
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


def wrap_above(q: NDArray, lower: NDArray) -> NDArray:
    """The 2π representative of ``q`` at or above ``lower``: ``lower + (q − lower) mod 2π``."""
    return lower + np.mod(q - lower, TWO_PI)
