"""The state of the viewer's arm: target, branch, arm angle ψ and the closed-form answer shown.

Pure logic, no web server: every change the page asks for goes through
:class:`ArmAngleSession`, which returns the new :class:`ArmView` and says why when a request is
refused. The joints it shows are always the arm-angle solver's own answers:
``solver.solve(target, seed)`` after a target move, ``solver.branches(target, ψ)[branch]`` after
a ψ or branch change.

Conventions: a target is ``transform_tip_to_base`` (4×4, metres, :mod:`testbed.poses`); ψ is in
(−π, π] rad and branch labels are ``(s2, s4, s6)`` as in :mod:`solvers.arm_angle.solver`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.arm_angle.solver import BRANCH_LABELS, ArmAngleSolver, BranchLabel
from solvers.base import check_target
from testbed.errors import InvalidInputError
from testbed.metrics import limit_margin
from testbed.poses import wrap_angle
from testbed.verify import Verdict, verify

Intervals = dict[BranchLabel, list[tuple[float, float]]]

SOLVED_STATUSES = ("solved", "singular")
"""Statuses whose joints reach the target within the limits (the verdict still decides)."""


@dataclass(frozen=True)
class ArmView:
    """What the page shows of the arm after one change.

    Attributes:
        target: the target pose ``transform_tip_to_base`` (4×4).
        q: the arm-angle answer for ``target`` (rad), None when there is none.
        shown_q: the configuration drawn: ``q``, or the last answer when there is none.
        psi: arm angle ψ of ``q`` (rad), None without an answer.
        branch: branch label of ``q``, None without an answer.
        intervals: feasible ψ intervals of every branch for ``target`` (empty: unreachable).
        status: ``solved``, ``singular``, ``unreachable``, ``joint_limits``, ``refused``
            (a ψ or branch request that was not carried out as asked) or ``recorded``
            (a configuration replayed from a results directory).
        message: what happened, in words (the reason of a refusal, of a missing answer).
        solve_ns: duration of the solver call that produced ``q`` (ns, one call, not a
            benchmark).
        verdict: the harness's verdict on ``q`` (Pinocchio FK and joint limits), None without q.
        margin: joint-limit margin of ``q`` (rad, min over joints), NaN without q.
        seq: number of the change (increases by one each time the view changes).
    """

    target: NDArray[np.float64]
    q: NDArray[np.float64] | None
    shown_q: NDArray[np.float64]
    psi: float | None
    branch: BranchLabel | None
    intervals: Intervals
    status: str
    message: str
    solve_ns: int = 0
    verdict: Verdict | None = None
    margin: float = math.nan
    seq: int = 0
    extra: dict = field(default_factory=dict)


def wrapped(psi: float) -> float:
    """ψ in (−π, π]; a value already there is returned unchanged (no round-off)."""
    psi = float(psi)
    return psi if -math.pi < psi <= math.pi else float(wrap_angle(psi))


def contains(intervals: list[tuple[float, float]], psi: float, tol: float = 1e-12) -> bool:
    """Whether ψ lies in one of the closed intervals (ψ wrapped to (−π, π])."""
    psi = wrapped(psi)
    return any(lo - tol <= psi <= hi + tol for lo, hi in intervals)


def nearest_feasible(intervals: list[tuple[float, float]], psi: float) -> float | None:
    """The ψ of the closed intervals nearest to ``psi`` on the circle (None if there are none)."""
    psi = wrapped(psi)
    best, best_distance = None, math.inf
    for lo, hi in intervals:
        for candidate in (lo, hi, min(max(psi, lo), hi)):
            distance = abs(float(wrap_angle(candidate - psi)))
            if distance < best_distance:
                best, best_distance = candidate, distance
    return best


def format_branch(branch: BranchLabel | None) -> str:
    """``(+1, +1, −1)``-style text of a branch label."""
    if branch is None:
        return "none"
    return "(" + ", ".join(f"{s:+d}" for s in branch) + ")"


class ArmAngleSession:
    """The arm shown by the viewer, changed only through the arm-angle solver's public methods.

    ``solver`` is an :class:`ArmAngleSolver` (``solvers.make("arm_angle", robot)``); its
    ``solve``, ``branches``, ``sweep``, ``feasible_intervals``, ``self_motion``, ``arm_angle``
    and ``branch_of`` produce everything shown.
    """

    def __init__(self, solver: ArmAngleSolver, target: ArrayLike,
                 seed: ArrayLike | None = None) -> None:
        self.solver = solver
        self.robot = solver.robot
        self._seq = 0
        start = self.robot.neutral if seed is None else self.robot.check_q(seed, "seed")
        self.view = self._fresh_view(check_target(target), start)
        self.view = self.move_target(target)

    # ----------------------------------------------------------------- building views
    def _fresh_view(self, target: NDArray[np.float64], shown: NDArray[np.float64]) -> ArmView:
        return ArmView(target, None, np.array(shown), None, None, {}, "unreachable", "")

    def _publish(self, view: ArmView) -> ArmView:
        self._seq += 1
        self.view = replace(view, seq=self._seq)
        return self.view

    def _answer(self, target: NDArray[np.float64], q: NDArray[np.float64], psi: float,
                branch: BranchLabel, intervals: Intervals, status: str, message: str,
                solve_ns: int, **extra) -> ArmView:
        verdict = verify(self.robot, target, q)
        margin = limit_margin(self.robot, q)[0]
        return ArmView(target, np.array(q), np.array(q), float(psi), tuple(branch), intervals,
                       status, message, solve_ns, verdict, margin, extra=extra)

    # ----------------------------------------------------------------- requests
    def move_target(self, target: ArrayLike) -> ArmView:
        """Solve the new target from the configuration shown (its branch and ψ act as the
        previous configuration, Hu 2020 Sec. 3). An unreachable or infeasible target keeps the
        last configuration on screen, marked as no answer."""
        target = check_target(target)
        seed = self.view.shown_q
        start = time.perf_counter_ns()
        result = self.solver.solve(target, seed)
        elapsed = time.perf_counter_ns() - start
        intervals = self.solver.feasible_intervals(target)
        if result.q is None or result.status.value not in SOLVED_STATUSES:
            view = replace(self._fresh_view(target, seed), intervals=intervals,
                           status=result.status.value, solve_ns=elapsed,
                           message=f"no arm-angle answer: {result.message}")
            return self._publish(view)
        info = result.info
        message = "arm_angle.solve from the previous configuration"
        if info.get("branch_switched"):
            message += "; its branch had no feasible ψ, so the branch switched"
        return self._publish(self._answer(target, result.q, info["psi"], info["branch"],
                                          intervals, result.status.value, message, elapsed))

    def set_psi(self, psi: float) -> ArmView:
        """Null-space move to arm angle ``psi`` on the current branch, end effector held.

        An infeasible ψ is refused: the arm goes to the nearest feasible ψ of the branch and
        the message names the joints that would leave their limits at the requested ψ.
        """
        view = self.view
        if view.q is None or view.branch is None:
            return self._publish(replace(view, status="refused",
                                         message="ψ refused: the target has no answer"))
        wanted = wrapped(psi)
        feasible = view.intervals.get(view.branch, [])
        if contains(feasible, wanted):
            return self._at_psi(wanted, view.branch, "solved",
                                f"ψ = {wanted:+.4f} rad on branch {format_branch(view.branch)}")
        reason = self._limit_reason(view.branch, wanted)
        nearest = nearest_feasible(feasible, wanted)
        if nearest is None:  # cannot happen while q exists, kept for safety
            return self._publish(replace(view, status="refused", message=reason))
        return self._at_psi(nearest, view.branch, "refused",
                            f"ψ = {wanted:+.4f} rad refused: {reason}; held at the nearest "
                            f"feasible ψ = {nearest:+.4f} rad", requested_psi=wanted)

    def set_branch(self, branch: BranchLabel) -> ArmView:
        """Switch to ``branch`` at the current ψ, or at its feasible ψ nearest to it; a branch
        with no feasible ψ for this target is refused (the arm stays)."""
        view = self.view
        branch = tuple(int(s) for s in branch)
        if branch not in BRANCH_LABELS:
            raise InvalidInputError(f"branch: expected one of {BRANCH_LABELS}, got {branch}")
        feasible = view.intervals.get(branch, [])
        if view.q is None or not feasible:
            why = "the target has no answer" if view.q is None else \
                "no feasible ψ for this target (every ψ puts a joint beyond its limits)"
            return self._publish(replace(view, status="refused",
                                         message=f"branch {format_branch(branch)} refused: "
                                                 f"{why}"))
        psi = view.psi if view.psi is not None and contains(feasible, view.psi) else \
            nearest_feasible(feasible, view.psi or 0.0)
        return self._at_psi(psi, branch, "solved",
                            f"branch {format_branch(branch)} at ψ = {psi:+.4f} rad")

    def show_recorded(self, target: ArrayLike, q: ArrayLike | None, message: str) -> ArmView:
        """Show a recorded configuration (replay of a results directory) for ``target``; its
        ψ and branch are read back with ``arm_angle`` and ``branch_of``. ``q = None``: a
        recorded failure (the last configuration stays on screen)."""
        target = check_target(target)
        intervals = self.solver.feasible_intervals(target)
        if q is None:
            view = replace(self._fresh_view(target, self.view.shown_q), intervals=intervals,
                           status="recorded", message=message)
            return self._publish(view)
        q = self.robot.check_q(q)
        return self._publish(self._answer(target, q, self.solver.arm_angle(q),
                                          self.solver.branch_of(q), intervals, "recorded",
                                          message, 0))

    # ----------------------------------------------------------------- helpers
    def _at_psi(self, psi: float, branch: BranchLabel, status: str, message: str,
                **extra) -> ArmView:
        target = self.view.target
        start = time.perf_counter_ns()
        q = dict(self.solver.branches(target, psi, labels=True))[branch]
        elapsed = time.perf_counter_ns() - start
        return self._publish(self._answer(target, q, psi, branch, self.view.intervals, status,
                                          message, elapsed, **extra))

    def _limit_reason(self, branch: BranchLabel, psi: float) -> str:
        """Which joints leave their limits at ``psi`` on ``branch`` (from ``sweep``)."""
        q, _ = self.solver.sweep(self.view.target, [psi], branch)
        if len(q) == 0:
            return "the target is out of reach"
        lower, upper = self.robot.lower, self.robot.upper
        names = self.robot.joint_names
        beyond = [f"{names[j]} = {q[0, j]:+.3f} beyond [{lower[j]:+.3f}, {upper[j]:+.3f}]"
                  for j in range(self.robot.nq) if not lower[j] <= q[0, j] <= upper[j]]
        return "infeasible on branch " + format_branch(branch) + (
            ": " + ", ".join(beyond) if beyond else "")

    def self_motion_path(self, samples: int = 361) -> tuple[NDArray[np.float64],
                                                           NDArray[np.float64]]:
        """ψ values and joints of one turn of self-motion on the current branch, starting at
        the current ψ, infeasible ψ left out: ``(psi (n,), q (n, nq))`` (from ``self_motion``)."""
        view = self.view
        if view.q is None or view.branch is None:
            return np.empty(0), np.empty((0, self.robot.nq))
        psis = wrap_angle(view.psi + np.linspace(0.0, 2 * np.pi, samples))
        path = self.solver.self_motion(view.target, psis, view.branch)
        keep = np.all(np.isfinite(path), axis=1)
        return psis[keep], path[keep]
