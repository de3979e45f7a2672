"""Whole-path tracking (``continuity="global"``): the online path, repaired where it takes a
large step, smoothed, and reported beside a certified lower bound of the best achievable
largest step.

Steps are L∞ joint distances (rad; :func:`tracking.joint_step`). The algorithm:

1. **Online path**: the greedy tracker (:mod:`solvers.arm_angle.online`) over the whole path;
   it is the upper bound the result never exceeds (its answers are returned where nothing
   better is found).
2. **Repair**: a step above :data:`BAD_FACTOR` × the path's median step (and above the
   certified bound below) is a place where the online path ran into a dead end its causal
   rules could not see, or crossed a singularity badly. The reachable sets of
   :func:`tracking.reach_forward` (exact box sets, per branch the ψ intervals reachable by
   steps ≤ d, carried by continuity, with the online path as an anchor through narrow
   passages) are run on a window from :data:`REPAIR_BACK` samples before it to
   :data:`REPAIR_AHEAD` after, at d = twice the median step, doubled (at most
   :data:`REPAIR_DOUBLINGS` times, below the largest step in and just after the window) while
   no path of such steps
   crosses the window (then :data:`REPAIR_BISECTIONS` bisections between the last two d);
   then the window's start moves back (×4) up to the path's start, all within a budget of
   :data:`REPAIR_BUDGET` × the path's length reachable-set samples. A path read
   back through the sets (every step checked exactly) replaces the window, and the online
   tracker continues from its end; the result is kept only when the whole path's largest
   step does not grow (a new, larger step of the continuation is repaired in turn, at most
   :data:`REPAIR_DEPTH` deep, else the window is extended forward over it, at most
   :data:`REPAIR_EXTENSIONS` times), and a window crossed only above :data:`LONGER_FACTOR`
   × its first threshold is retried with longer windows for a smaller one
   (:func:`_repair_at`).
3. **Smoothing**: each sample next to the largest steps is moved to the configuration that
   minimises the larger of its two steps (exact, :func:`tracking.smooth_path`), which never
   raises the largest step.
4. **Certified lower bound** (:func:`path_lower_bound`): every path through these targets
   from the seed has some step at least ``path_lower_bound``: the exact smallest first step
   from the seed, and for every pair of consecutive targets a bound that holds for *any*
   configurations of them: joint 4 is fixed by |SW| up to its sign, so ``|Δq4| ≥ |Δθ4'|``
   exactly (θ4' = acos of the elbow cosine, Paden-Kahan subproblem 3); the tip rotation
   turns by at most ``Σ|Δq_j| ≤ 7|Δq|∞``; the wrist centre W moves by at most ``Σ_{j ≤ 4}
   dist(W, axis j) |Δq_j| ≤ 4 r|Δq|∞`` with r the largest |SW|. ``optimality_gap`` = the
   path's largest step / that bound (1 = provably optimal).

What is guaranteed: every step is checked exactly, the result's largest step is at most the
online path's, and the lower bound holds for every path. Not guaranteed: optimality (the gap
says how far it can be). On a near-S-R-S arm the planning runs on the idealised geometry and
every answer is refined on the true model afterwards (``solver._trajectory_near_srs``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from solvers.arm_angle import kernels as K
from solvers.arm_angle import online as ON
from solvers.arm_angle import tracking as TR
from solvers.arm_angle.tracker import new_buffer
from solvers.base import IKResult, Status

BAD_FACTOR = 4.0  # a step above this × the median step is repaired
REPAIR_BACK = 128  # samples before a large step where the first repair window starts
REPAIR_AHEAD = 64  # samples after it where the repair window ends
MAX_REPAIRS = 64  # repair attempts per path (each large step is tried once)
REPAIR_DOUBLINGS = 4  # d of a repair: twice the median step, doubled at most this often
REPAIR_BISECTIONS = 3  # after a repair at a doubled d, bisections between it and the failed one
REPAIR_BUDGET = 8  # reachable-set samples a path's repairs may compute, × its length
REPAIR_DEPTH = 2  # a continuation's new dead end repaired in turn, at most this deep
REPAIR_EXTENSIONS = 3  # a window extended forward over its continuation's new dead end
LONGER_FACTOR = 4.0  # a window crossed only above this × the first threshold: try longer ones
HOT_ROUNDS = 2000  # smoothing: passes over the samples next to the largest steps


def _label(index: int) -> tuple[int, int, int]:
    """(s2, s4, s6) of a branch index (the order of ``BRANCH_LABELS``)."""
    return (1 - 2 * (index // 2 % 2), 1 - 2 * (index // 4), 1 - 2 * (index % 2))


class _Scratch:
    """Buffers of the compiled planning kernels (the reachable sets are allocated when a
    repair needs them, for its window)."""

    def __init__(self) -> None:
        self.work = np.empty(K.GEO_SIZE)
        self.buf = np.empty(K.BUF_SIZE)
        self.roots = np.empty(K.ROOTS_SIZE)
        self.cand = np.empty(14)
        self.pieces = np.zeros((4096, TR.PC_SIZE))
        self.hull = np.zeros((2, 3))
        self.order = np.zeros(4096, dtype=np.int64)
        self._sets: tuple[NDArray, NDArray] | None = None

    def sets(self, count: int) -> tuple[NDArray, NDArray]:
        """(reachable sets, their counts) for a window of ``count`` samples."""
        if self._sets is None or len(self._sets[1]) < count:
            self._sets = (np.zeros((count, 8, TR.MAX_R, TR.R_SIZE)),
                          np.zeros((count, 8), dtype=np.int64))
        return self._sets[0][:count], self._sets[1][:count]


def path_lower_bound(geo: NDArray, targets: NDArray, seed: NDArray, first_step: float
                     ) -> NDArray[np.float64]:
    """Certified lower bounds (rad) of the step into each target along ``targets`` (T, 4, 4)
    for *any* path (module docstring, item 4): ``first_step`` (the exact smallest step from
    the seed, a lower end) for the first, the pairwise bound for the others. Vectorised."""
    count = len(targets)
    bound = np.zeros(count)
    bound[0] = first_step
    if count < 2:
        return bound
    wrist_in_tip = geo[K.G_WT:K.G_WT + 3]
    wrist = np.einsum("tij,j->ti", targets[:, :3, :3], wrist_in_tip) + targets[:, :3, 3]
    length = np.linalg.norm(wrist - geo[K.G_S:K.G_S + 3], axis=1)
    cosine = np.clip((length ** 2 - geo[K.G_K]) / geo[K.G_RSW], -1.0, 1.0)
    elbow = np.abs(np.diff(np.arccos(cosine)))
    relative = np.einsum("tji,tjk->tik", targets[:-1, :3, :3], targets[1:, :3, :3])
    turn = np.arccos(np.clip((np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    reach = np.sqrt(geo[K.G_K] + abs(geo[K.G_RSW]))
    centre = np.linalg.norm(np.diff(wrist, axis=0), axis=1) / (4.0 * reach)
    # a small allowance for the round-off of these formulas, so that the bound stays below
    bound[1:] = np.maximum(np.maximum(elbow, turn / 7.0), centre) * (1.0 - 1e-9) - 1e-12
    return np.maximum(bound, 0.0)


def _steps(geo: NDArray, seed: NDArray, path: NDArray) -> NDArray[np.float64]:
    """Step of every sample of ``path`` from the previous one (the seed before the first),
    :func:`tracking.joint_step` vectorised (a continuous joint's difference wrapped)."""
    delta = path - np.vstack([seed[None], path[:-1]])
    continuous = geo[K.G_CONT:K.G_CONT + 7] != 0.0
    if continuous.any():
        delta[:, continuous] = np.remainder(delta[:, continuous] + np.pi, 2 * np.pi) - np.pi
    return np.abs(delta).max(axis=1)


def _online_rest(solver, targets: NDArray, prev: NDArray, prev2: NDArray, options
                 ) -> tuple[NDArray, NDArray, NDArray]:
    """The online tracker from ``prev`` (with ``prev2`` before it: the recent motion) over
    ``targets``: (q, codes, out) as :func:`trajectory.online_arrays`."""
    count = len(targets)
    q = np.full((count, 7), np.nan)
    codes = np.empty(count, dtype=np.int64)
    out = np.empty((count, ON.OUT_SIZE))
    buffer = new_buffer(solver)
    ON.configure(buffer, np.ascontiguousarray(prev), *options)
    ON.resume(buffer, np.ascontiguousarray(prev2), np.ascontiguousarray(prev))
    ON.online_path(buffer, targets, q, codes, out)
    return q, codes, out


def _info_rows(out: NDArray, codes: NDArray) -> NDArray[np.float64]:
    """(ψ, branch index, singular) per row of an online ``out`` record."""
    return np.column_stack([
        out[:, ON.O_PSI],
        4 * (out[:, ON.O_S4] < 0) + 2 * (out[:, ON.O_S2] < 0) + (out[:, ON.O_S6] < 0),
        codes == K.ST_SINGULAR]).astype(np.float64)


def _repair_window(geo, tabs, path, info, seed, lo, hi, d, s: _Scratch) -> tuple[bool, int]:
    """Replace samples ``lo … hi − 1`` of ``path`` by a path read back through the reachable
    sets at threshold ``d`` from the configuration before ``lo`` (the seed for ``lo == 0``),
    anchored on the current path. Returns (whether it succeeded — else nothing changed —,
    the samples the reachable sets were computed for)."""
    start = seed if lo == 0 else path[lo - 1]
    window = np.ascontiguousarray(tabs[lo:hi])
    anchor = np.ascontiguousarray(path[lo:hi])
    anchor_info = np.ascontiguousarray(info[lo:hi])
    count = hi - lo
    new_path = np.empty((count, 7))
    new_info = np.empty((count, 3))
    first = max(d, TR.joint_step(geo, path[lo], start)) if lo == 0 else d
    sets, counts = s.sets(count)
    died = TR.reach_forward(geo, window, start, d, first, anchor, anchor_info, sets, counts,
                            s.pieces, s.hull, s.order, s.work, s.buf, s.roots, s.cand)
    if died >= 0:
        return False, died + 1
    if TR.reach_back(geo, window, start, d, first, sets, counts, new_path, new_info, s.work,
                     s.buf, s.roots, s.cand) >= 0:
        return False, count
    path[lo:hi], info[lo:hi] = new_path, new_info
    return True, count


def repair_window_at(geo, tabs, path, info, seed, lo, hi, d, cap, budget, s: _Scratch
               ) -> tuple[float, int]:
    """Repair samples ``lo … hi − 1`` at the smallest threshold that crosses them: from ``d``,
    doubled at most :data:`REPAIR_DOUBLINGS` times while below ``cap`` and the ``budget``
    lasts, then :data:`REPAIR_BISECTIONS` bisections between the last two. Returns (the
    threshold of the replaced window — ``inf`` where none crossed and nothing changed —, the
    reachable-set samples spent)."""
    radius, failed, spent, done = d, 0.0, 0, False
    for _ in range(REPAIR_DOUBLINGS + 1):
        if radius >= cap or spent >= budget:
            break
        done, cost = _repair_window(geo, tabs, path, info, seed, lo, hi, radius, s)
        spent += cost
        if done:
            break
        failed, radius = radius, 2.0 * radius
    if not done:
        return np.inf, spent
    for _ in range(REPAIR_BISECTIONS if failed > 0.0 else 0):
        mid = 0.5 * (failed + radius)  # a smaller d that still crosses the window
        better, cost = _repair_window(geo, tabs, path, info, seed, lo, hi, mid, s)
        spent += cost
        failed, radius = (failed, mid) if better else (mid, radius)
    return radius, spent


def _continue_online(solver, targets, path, info, seed, hi, options) -> None:
    """Re-run the online tracker over ``hi …`` from the (repaired) sample before it, in place;
    the old tail is kept where the tracker fails (not expected)."""
    if hi >= len(path):
        return
    prev2 = path[hi - 2] if hi >= 2 else seed
    q, codes, out = _online_rest(solver, np.ascontiguousarray(targets[hi:]), path[hi - 1],
                                 prev2, options)
    ok = (codes == K.ST_SOLVED) | (codes == K.ST_SINGULAR)
    q[~ok] = path[hi:][~ok]
    path[hi:] = q
    info[hi:] = _info_rows(out, codes)


def _repair_at(solver, targets, tabs, path, info, seed, bound, options, k, typical, budget,
               s: _Scratch, depth: int = 0) -> tuple[bool, int]:
    """Try to remove the large step into sample ``k`` (module docstring, item 2). A window is
    kept only when the whole path's largest step does not grow: where the online tracker's
    continuation after the window runs into a new, larger step, that step is repaired in
    turn (at most :data:`REPAIR_DEPTH` deep), else the window is extended forward over it (at
    most :data:`REPAIR_EXTENSIONS` times) and tried again; and where a
    window crossed only at a threshold above :data:`LONGER_FACTOR` × the first one tried,
    longer windows (the start moved back ×4) are tried for a smaller one. Returns (whether
    the path changed, the reachable-set samples spent)."""
    geo = solver._geo
    count = len(path)
    steps = _steps(geo, seed, path)
    largest = float(steps.max())
    hi = min(count, k + REPAIR_AHEAD)
    d = max(2.0 * typical, 1.01 * float(bound[max(0, k - REPAIR_BACK):hi].max()),
            4 * TR.STEP_RESOLUTION)
    best: tuple[float, NDArray, NDArray] | None = None  # (largest step, path, info)
    spent, back, extensions = 0, REPAIR_BACK, 0
    while spent < budget:
        lo = max(0, k - back)
        cap = float(steps[k:min(count, hi + REPAIR_AHEAD)].max())  # d stays below this
        trial_path, trial_info = path.copy(), info.copy()
        radius, cost = repair_window_at(geo, tabs, trial_path, trial_info, seed, lo, hi, d, cap,
                                  budget - spent, s)
        spent += cost
        if np.isfinite(radius):
            _continue_online(solver, targets, trial_path, trial_info, seed, hi, options)
            trial_steps = _steps(geo, seed, trial_path)
            trial_largest = float(trial_steps.max())
            if trial_largest > largest and depth < REPAIR_DEPTH:
                worse = int(np.argmax(trial_steps[hi:] > largest)) + hi
                _, cost = _repair_at(solver, targets, tabs, trial_path, trial_info, seed,
                                     bound, options, worse, typical, budget - spent, s,
                                     depth + 1)
                spent += cost
                trial_steps = _steps(geo, seed, trial_path)
                trial_largest = float(trial_steps.max())
            if trial_largest <= largest and (best is None or trial_largest < best[0]):
                best = (trial_largest, trial_path, trial_info)
            elif trial_largest > largest and extensions < REPAIR_EXTENSIONS:
                worse = int(np.argmax(trial_steps[hi:] > largest)) + hi
                if worse > hi:  # the continuation's new dead end: cover it and retry
                    hi, extensions = min(count, worse + REPAIR_AHEAD), extensions + 1
                    continue
        if lo == 0 or (best is not None and radius <= LONGER_FACTOR * d):
            break
        back *= 4
    if best is None:
        return False, spent
    path[:], info[:] = best[1], best[2]
    return True, spent


def _repair(solver, targets, tabs, path, info, seed, bound, options, s: _Scratch) -> int:
    """Repair the large steps of ``path`` in place (module docstring, item 2): a pass in path
    order, then one over what remains, the largest first; returns how many windows were
    replaced."""
    geo = solver._geo
    count = len(path)
    repaired = 0
    budget = REPAIR_BUDGET * count
    tried: set[int] = set()
    largest_first = False  # first pass: in path order; second: the largest remaining first
    for _ in range(2 * MAX_REPAIRS):
        steps = _steps(geo, seed, path)
        typical = float(np.median(steps[1:])) if count > 1 else 0.0
        limit = max(BAD_FACTOR * typical, 4 * TR.STEP_RESOLUTION)
        bad = [k for k in np.flatnonzero(steps > limit).tolist()
               if k > 0 and k not in tried and steps[k] > 2.0 * bound[k]]
        if not bad:
            if largest_first:
                return repaired
            largest_first, tried = True, set()
            continue
        if budget <= 0:
            return repaired
        k = max(bad, key=lambda i: steps[i]) if largest_first else bad[0]
        tried.add(k)
        changed, spent = _repair_at(solver, targets, tabs, path, info, seed, bound, options,
                                    k, typical, budget, s)
        budget -= spent
        repaired += changed
    return repaired


def global_results(solver, targets: NDArray, seed: NDArray,
                   online: tuple[NDArray, NDArray, NDArray],
                   options: tuple[float, float, float]) -> list[IKResult]:
    """Whole-path tracking (module docstring) as :class:`IKResult` objects, given the online
    tracker's arrays ``online`` = (q, codes, out) for the same targets
    (:func:`trajectory.online_arrays`) and its ``options`` (ε, δ factor, jump threshold)."""
    from solvers.arm_angle.trajectory import results_from_arrays

    geo = solver._geo
    jump = options[2]
    q_on, codes_on, out_on = online
    count = targets.shape[0]
    s = _Scratch()
    tabs_all = np.empty((count, 2 * K.TAB_SIZE))
    usable = np.zeros(count, dtype=np.bool_)
    TR.path_tables(geo, targets, tabs_all, usable, s.buf, s.roots)
    used = np.flatnonzero(usable)
    solved = (codes_on == K.ST_SOLVED) | (codes_on == K.ST_SINGULAR)
    if used.size == 0 or not solved[used].all():
        return _relabel(results_from_arrays(solver, q_on, codes_on, out_on),
                        "online kept: a sample without an online answer")
    tabs = np.ascontiguousarray(tabs_all[used])
    kept = np.ascontiguousarray(targets[used])
    path = np.ascontiguousarray(q_on[used])
    info = _info_rows(out_on[used], codes_on[used])
    first, _ = TR.smallest_step(geo, kept[0], seed, TR.BIG_STEP, s.work, tabs[0], s.buf,
                                s.roots, 0, s.cand[:7])
    bound = path_lower_bound(geo, kept, seed, max(first - TR.STEP_RESOLUTION, 0.0))
    online_largest = float(_steps(geo, seed, path).max())
    repaired = _repair(solver, kept, tabs, path, info, seed, bound, options, s)
    steps = _steps(geo, seed, path)
    # a first step much larger than the others (a seed away from the path) stays as it is: the
    # smoothing would spread it over the second
    skip_first = bool(len(steps) > 1 and steps[0] > BAD_FACTOR * np.median(steps[1:]))
    TR.smooth_path(geo, tabs, seed, path, info, 0, HOT_ROUNDS, skip_first, np.empty(len(used)),
                   s.work, s.buf, s.roots, s.cand[:7])
    steps = _steps(geo, seed, path)
    largest = float(steps.max())
    if largest > online_largest:  # never worse than the online path
        path = np.ascontiguousarray(q_on[used])
        info = _info_rows(out_on[used], codes_on[used])
        steps = _steps(geo, seed, path)
        largest = online_largest
    lower = float(bound.max())
    gap = largest / lower if lower > 0.0 else np.inf
    path.setflags(write=False)
    rows = list(path)
    results: list[IKResult | None] = [None] * count
    for k, (t, step, psi, branch, singular) in enumerate(zip(
            used.tolist(), steps.tolist(), info[:, 0].tolist(), info[:, 1].tolist(),
            info[:, 2].tolist())):
        flagged = step > jump
        message = "closed form, global tracking"
        if flagged:
            message += f"; jump: step {step:.3g} rad (no path's largest step is below " \
                       f"{lower:.3g} rad)"
        results[t] = IKResult(rows[k], Status.SOLVED, 0, message, {
            "continuity": "global", "psi": psi, "branch": _label(int(branch)), "step": step,
            "discontinuity": flagged, "singular": singular != 0.0,
            "path_largest_step": largest, "path_lower_bound": lower, "optimality_gap": gap,
            "repaired_windows": repaired})
    rest = np.flatnonzero(~usable)
    if rest.size:
        others = results_from_arrays(solver, q_on, codes_on, out_on)
        for t in rest.tolist():
            results[t] = _relabel([others[t]], "")[0]
    return results  # type: ignore[return-value]


def _relabel(results: list[IKResult], note: str) -> list[IKResult]:
    """The same answers with ``info['continuity'] = "global"`` and a note."""
    out = []
    for r in results:
        info = dict(r.info)
        info["continuity"] = "global"
        if note:
            info["note"] = note
        out.append(IKResult(r.q, r.status, r.iterations, r.message, info))
    return out
