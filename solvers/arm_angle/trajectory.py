"""Trajectory tracking with the arm-angle closed form: greedy (sample by sample) and global
(whole path) continuity, with every unavoidable jump reported.

Step metric: the L∞ joint distance ``max_j |Δq_j|`` in rad (a continuous joint's difference
wrapped to (−π, π]); see :mod:`solvers.arm_angle.tracking`.

Modes (``continuity``):

* ``"greedy"`` (default): at every sample, Hu 2020's answer from the previous configuration
  (its branch and the optimal ψ of eq. 30-33), unless its step exceeds ``tie_tolerance``; then
  the smallest step over all 8 branches and every feasible ψ is computed exactly (box sets,
  bisection to 1e-6 rad) and the configuration is chosen among those within
  ``tie_tolerance`` of it, by Hu's weighted objective (eq. 19). Hence every step is at most
  the smallest step any branch and ψ allows at that sample plus ``tie_tolerance``, and a
  branch-label flip at a shoulder or wrist singularity (the configuration moving through it
  continuously) is taken like any other continuation.
* ``"global"``: the whole path is planned for the smallest largest step (then small steps).
  Two searches over the exact box sets of radius d, each run at the smallest d for which it
  reaches the last sample (exponential search up from twice the median step of the
  anchor below, then bisection to 2 % of d):

  - *reachable sets*: per sample and branch, the ψ intervals reachable from the seed; an
    interval's interior is carried over by continuity from the box sets of its two ends
    (and of its least singular point near a singularity, where branch labels flip), then
    the path is read back from the last sample through exact box sets (a hull that
    over-approximated shows as a failed read-back, so that d counts as infeasible);
  - *beam*: at most ``beam_width`` configurations per branch per sample (the two ends of
    the reachable ψ set, the best so far and evenly spaced others), each child exactly
    within d of its parent.

  Both also follow an anchor path (exact smallest-step greedy tracking), which carries them
  through near-singular crossings that their own probes may straddle. The better result is
  then smoothed: each sample moved to the configuration minimising the larger of its two
  steps (exact), which never raises the largest step. What is optimal: the largest step
  among the paths these searches represent, to 2 %; not proven globally optimal (measured
  against the generating paths of ``experiments/harsh_paths.toml``: see the README). Every
  step is checked exactly, and the result is never worse than greedy's (greedy's path is
  returned otherwise). The first step, from the seed, is the smallest possible and is not
  part of the minimax.
* ``"none"``: every sample solved by :meth:`ArmAngleSolver.solve` from the previous answer
  (Hu 2020's rule as published: the previous branch, else the nearest feasible one).

Every result's ``info`` has ``step`` (rad, from the previous configuration), ``discontinuity``
(True when the jump could not be avoided: greedy, the smallest possible step exceeds
``jump_threshold``; global, the step exceeds it and so does the path's optimal largest step),
``psi`` and ``branch``; greedy adds ``min_step`` where it was computed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.arm_angle import kernels as K
from solvers.arm_angle import tracking as TR
from solvers.base import IKResult, Status

MODES = ("greedy", "global", "none")

_STATUS = {K.ST_SOLVED: Status.SOLVED, K.ST_UNREACHABLE: Status.UNREACHABLE,
           K.ST_JOINT_LIMITS: Status.JOINT_LIMITS, K.ST_SINGULAR: Status.SINGULAR}
_FAILURE_MESSAGES = {K.ST_UNREACHABLE: "wrist centre out of reach",
                     K.ST_JOINT_LIMITS: "no branch has a feasible arm angle"}
BISECTION_RELATIVE = 0.02  # global: the bisection on the largest step stops at 2 % of it
SMOOTHING_SWEEPS = 2  # global: passes over every sample after the beam
HOT_ROUNDS = 2000  # global: passes over the samples next to the largest steps


def _label(index: int) -> tuple[int, int, int]:
    """(s2, s4, s6) of a branch index (the order of ``BRANCH_LABELS``)."""
    return (1 - 2 * (index // 2 % 2), 1 - 2 * (index // 4), 1 - 2 * (index % 2))


def _scratch() -> dict[str, NDArray]:
    return {"state": np.full(K.STATE_SIZE, np.nan), "work": np.empty(K.GEO_SIZE),
            "tabs": np.empty(2 * K.TAB_SIZE), "cand": np.empty(7),
            "buf": np.empty(K.BUF_SIZE), "roots": np.empty(K.ROOTS_SIZE)}


def greedy_arrays(geo: NDArray, targets: NDArray, seed: NDArray, tie_tolerance: float
                  ) -> tuple[NDArray, NDArray, NDArray]:
    """Compiled greedy tracking: ``(q (T, 7), status codes (T,), out (T, OUT_SIZE))``."""
    count = targets.shape[0]
    q = np.full((count, 7), np.nan)
    codes = np.empty(count, dtype=np.int64)
    out = np.empty((count, TR.OUT_SIZE))
    s = _scratch()
    TR.greedy_path(geo, targets, seed, float(tie_tolerance), q, codes, out, s["state"],
                   s["work"], s["tabs"], s["cand"])
    return q, codes, out


def greedy_results(geo: NDArray, targets: NDArray, seed: NDArray, tie_tolerance: float,
                   jump_threshold: float) -> list[IKResult]:
    """Greedy tracking as :class:`IKResult` objects (see the module docstring). The answers'
    ``q`` are rows of one array (read-only views)."""
    q, codes, out = greedy_arrays(geo, targets, seed, tie_tolerance)
    q.setflags(write=False)
    rows = list(q)
    results = []
    previous_branch = None
    solved, singular = K.ST_SOLVED, K.ST_SINGULAR
    for t, (code, row) in enumerate(zip(codes.tolist(), out.tolist())):
        psi, s2, s4, s6, step, smallest, searched = row[:TR.O_SEARCHED + 1]
        if code == solved or code == singular:
            branch = (int(s2), int(s4), int(s6))
            unavoidable = smallest > jump_threshold
            info = {"continuity": "greedy", "psi": psi, "branch": branch, "step": step,
                    "discontinuity": unavoidable,
                    "branch_switched": previous_branch is not None and branch != previous_branch}
            if searched:
                info["min_step"] = smallest
            message = "closed form, greedy tracking"
            if unavoidable:
                message += f"; unavoidable jump: the smallest possible step is {smallest:.3g} rad"
            results.append(IKResult(rows[t], _STATUS[code], 0, message, info))
            previous_branch = branch
        elif code == K.ST_JOINT_LIMITS:
            results.append(IKResult(rows[t], Status.JOINT_LIMITS, 0, _FAILURE_MESSAGES[code],
                                    {"continuity": "greedy", "psi": psi,
                                     "branch": (int(s2), int(s4), int(s6))}))
        else:
            results.append(IKResult(None, Status.UNREACHABLE, 0,
                                    _FAILURE_MESSAGES[K.ST_UNREACHABLE],
                                    {"continuity": "greedy"}))
    return results


class _Beam:
    """Buffers of :func:`tracking.beam_path` for one path."""

    def __init__(self, count: int, per_branch: int) -> None:
        width = 8 * per_branch
        self.per_branch = per_branch
        self.history = np.zeros((count + 1, width, TR.PROBE_SIZE))
        self.counts = np.zeros(count + 1, dtype=np.int64)
        self.children = np.zeros((width * 8 * 16 * TR.CHILDREN_PER_ARC // 4, TR.PROBE_SIZE))
        self.order = np.zeros(self.children.shape[0], dtype=np.int64)
        self.keep = np.zeros(self.children.shape[0], dtype=np.bool_)

    def run(self, geo, tabs_all, usable, seed_probe, d, d_first, anchor, anchor_info, s
            ) -> bool:
        died = TR.beam_path(geo, tabs_all, usable, seed_probe, float(d), float(d_first),
                            self.per_branch, anchor, anchor_info, self.history, self.counts,
                            self.children, self.order, self.keep, s["work"], s["buf"],
                            s["roots"], s["cand"])
        return died < 0

    def read_back(self, count: int) -> tuple[NDArray, NDArray]:
        """The path of the best last probe: (q (T, 7), info (T, 3) = ψ, branch, singular)."""
        last = self.history[count, :self.counts[count]]
        p = int(np.lexsort((last[:, TR.P_SUM], last[:, TR.P_MAX]))[0])
        path = np.empty((count, 7))
        info = np.empty((count, 3))
        for layer in range(count, 0, -1):
            probe = self.history[layer, p]
            path[layer - 1] = probe[TR.P_Q:TR.P_Q + 7]
            info[layer - 1] = probe[TR.P_PSI], probe[TR.P_BRANCH], probe[TR.P_SING]
            p = int(probe[TR.P_PARENT])
        return path, info


def global_results(solver, targets: NDArray, seed: NDArray, tie_tolerance: float,
                   jump_threshold: float, beam_width: int) -> list[IKResult]:
    """Whole-path tracking (see the module docstring) as :class:`IKResult` objects."""
    geo = solver._geo
    count = targets.shape[0]
    greedy = greedy_results(geo, targets, seed, tie_tolerance, jump_threshold)
    s = _scratch()
    tabs_all = np.empty((count, 2 * K.TAB_SIZE))
    usable = np.zeros(count, dtype=np.bool_)
    TR.path_tables(geo, targets, tabs_all, usable, s["buf"], s["roots"])
    used = np.flatnonzero(usable)
    if used.size == 0 or any(greedy[t].q is None for t in used):
        return _relabel(greedy, "global", "greedy kept: no usable sample")
    tabs = np.ascontiguousarray(tabs_all[used])
    anchor_q, anchor_codes, anchor_out = greedy_arrays(geo, np.ascontiguousarray(targets[used]),
                                                       seed, 0.0)
    solved = (anchor_codes == K.ST_SOLVED) | (anchor_codes == K.ST_SINGULAR)
    anchor_q[~solved] = np.nan
    anchor_info = np.column_stack([
        anchor_out[:, TR.O_PSI],
        [4 * (r[TR.O_S4] < 0) + 2 * (r[TR.O_S2] < 0) + (r[TR.O_S6] < 0) for r in anchor_out],
        anchor_codes == K.ST_SINGULAR]).astype(np.float64)
    anchor = (np.ascontiguousarray(anchor_q), np.ascontiguousarray(anchor_info))
    d_first, _ = TR.smallest_step(geo, targets[used[0]], seed, TR.BIG_STEP, s["work"], tabs[0],
                                  s["buf"], s["roots"], 0, s["cand"])
    d_first += TR.STEP_RESOLUTION
    greedy_steps = np.array([greedy[t].info.get("step", 0.0) for t in used[1:]])
    upper = float(greedy_steps.max(initial=0.0))
    anchor_steps = anchor_out[1:, TR.O_STEP][solved[1:]]
    path, info, largest = None, None, np.inf
    # searches with different blind spots (the beam's differ with its width), each smoothed:
    # the best (smoothing can lower a search's largest step several times over, so none is
    # skipped on its threshold alone)
    for planner, width in ((_plan_reach, beam_width), (_plan, beam_width),
                           (_plan, 2 * beam_width)):
        p, i, lg, _ = planner(solver, tabs, seed, d_first, anchor_steps, anchor, width,
                              np.inf, s)
        if p is not None and lg < largest:
            path, info, largest = p, i, lg
    if path is None or largest > upper:  # never worse than greedy
        return _relabel(greedy, "global", "greedy kept: the beam did not beat its largest step")
    steps = _steps(geo, seed, path)
    results = list(greedy)
    for k, t in enumerate(used):
        step = float(steps[k])
        unavoidable = bool(k > 0 and step > jump_threshold and largest > jump_threshold)
        status = Status.SINGULAR if info[k, 2] else Status.SOLVED
        message = "closed form, global tracking"
        if unavoidable:
            message += f"; jump: the whole path's smallest largest step is {largest:.3g} rad"
        results[t] = IKResult(path[k].copy(), status, 0, message, {
            "continuity": "global", "psi": float(info[k, 0]), "branch": _label(int(info[k, 1])),
            "step": step, "discontinuity": unavoidable, "path_largest_step": largest})
    for t in np.flatnonzero(~usable):
        results[t] = _relabel([greedy[t]], "global", "")[0]
    return results


def _smallest_feasible(feasible, start: float, limit: float, beat: float) -> float | None:
    """The smallest threshold d with ``feasible(d)``, to :data:`BISECTION_RELATIVE`: an
    exponential search up from ``start`` (giving up beyond ``limit``), then bisection. With a
    finite ``beat`` (another search's result) only thresholds clearly below it are tried, and
    None is returned when even those fail."""
    lo = 0.0
    if np.isfinite(beat):
        hi = beat * (1.0 - 2.0 * BISECTION_RELATIVE)
        if hi <= 0.0 or not feasible(hi):
            return None
        if start < hi:
            if feasible(start):
                hi = start
            else:
                lo = start
    else:
        d = start
        while not feasible(d):
            lo = d
            if d >= limit:
                return None
            d *= 2.0
        hi = d
    while hi - lo > max(BISECTION_RELATIVE * hi, 2 * TR.STEP_RESOLUTION):
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _start_threshold(steps: NDArray) -> float:
    """Where the threshold search starts: twice the anchor's median step."""
    return max(2.0 * float(np.median(steps)) if steps.size else 0.0, 4 * TR.STEP_RESOLUTION)


def _plan_reach(solver, tabs: NDArray, seed: NDArray, d_first: float, anchor_steps: NDArray,
                anchor, beam_width: int, beat: float, s: dict
                ) -> tuple[NDArray | None, NDArray | None, float, float]:
    """Reachable-set search for the smallest threshold (:func:`_smallest_feasible`), read-back,
    smoothing. Returns (path, info, largest step after the first, threshold) or Nones and
    infinities."""
    geo = solver._geo
    count = tabs.shape[0]
    sets = np.zeros((count, 8, TR.MAX_R, TR.R_SIZE))
    counts = np.zeros((count, 8), dtype=np.int64)
    pieces = np.zeros((4096, TR.PC_SIZE))
    hull = np.zeros((2, 3))
    order = np.zeros(4096, dtype=np.int64)
    cand = np.empty(14)
    path = np.empty((count, 7))
    info = np.empty((count, 3))

    def feasible(d: float) -> bool:
        died = TR.reach_forward(geo, tabs, seed, d, d_first, *anchor, sets, counts, pieces,
                                hull, order, s["work"], s["buf"], s["roots"], cand)
        if died >= 0:
            return False
        return TR.reach_back(geo, tabs, seed, d, d_first, sets, counts, path, info,
                             s["work"], s["buf"], s["roots"], cand) < 0

    upper = max(float(anchor_steps.max(initial=0.0)), TR.STEP_RESOLUTION)
    hi = _smallest_feasible(feasible, _start_threshold(anchor_steps), 4.0 * upper, beat)
    if hi is None:
        return None, None, np.inf, np.inf
    feasible(hi)
    return path, info, _smooth(geo, tabs, seed, path, info, d_first > hi, s), hi


def _plan(solver, tabs: NDArray, seed: NDArray, d_first: float, anchor_steps: NDArray,
          anchor: tuple[NDArray, NDArray], beam_width: int, beat: float, s: dict
          ) -> tuple[NDArray | None, NDArray | None, float, float]:
    """Beam search for the smallest threshold (:func:`_smallest_feasible`), read-back,
    smoothing. Returns (path, info, largest step after the first, threshold) or Nones and
    infinities."""
    geo = solver._geo
    count = tabs.shape[0]
    usable = np.ones(count, dtype=np.bool_)
    seed_probe = np.zeros(TR.PROBE_SIZE)
    seed_probe[TR.P_Q:TR.P_Q + 7] = seed
    branch = solver.branch_of(seed)
    seed_probe[TR.P_BRANCH] = 4 * (branch[1] < 0) + 2 * (branch[0] < 0) + (branch[2] < 0)
    seed_probe[TR.P_PSI] = solver.arm_angle(seed)
    seed_probe[TR.P_PARENT] = -1
    beam = _Beam(count, beam_width)

    def feasible(d: float) -> bool:
        return beam.run(geo, tabs, usable, seed_probe, d, d_first, *anchor, s)

    upper = max(float(anchor_steps.max(initial=0.0)), TR.STEP_RESOLUTION)
    hi = _smallest_feasible(feasible, _start_threshold(anchor_steps), 4.0 * upper, beat)
    if hi is None:
        return None, None, np.inf, np.inf
    feasible(hi)
    path, info = beam.read_back(count)
    return path, info, _smooth(geo, tabs, seed, path, info, d_first > hi, s), hi


def _smooth(geo, tabs, seed, path, info, skip_first, s) -> float:
    """:func:`tracking.smooth_path` with the module's settings; returns the largest step."""
    return float(TR.smooth_path(geo, tabs, seed, path, info, SMOOTHING_SWEEPS, HOT_ROUNDS,
                                skip_first, np.empty(tabs.shape[0]), s["work"], s["buf"],
                                s["roots"], s["cand"]))


def _steps(geo: NDArray, seed: NDArray, path: NDArray) -> NDArray:
    """Step of every sample of ``path`` from the previous one (the seed before the first)."""
    previous = np.vstack([seed[None], path[:-1]])
    return np.array([TR.joint_step(geo, a, b) for a, b in zip(path, previous)])


def _relabel(results: Sequence[IKResult], mode: str, note: str) -> list[IKResult]:
    """The same answers with ``info['continuity']`` set to ``mode`` and a note."""
    out = []
    for r in results:
        info = dict(r.info)
        info["continuity"] = mode
        if note:
            info["note"] = note
        out.append(IKResult(r.q, r.status, r.iterations, r.message, info))
    return out


def as_targets(targets: Sequence[ArrayLike] | NDArray) -> NDArray[np.float64]:
    """Targets as one C-contiguous float64 array (T, 4, 4), checked in one pass by the target
    contract (:func:`testbed.poses.check_poses`: rigid to 1e-9, bottom row exact, det +1)."""
    from testbed.poses import check_poses

    return check_poses(targets, "targets")
