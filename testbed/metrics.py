"""Metrics computed by the harness from returned joint vectors and the robot model only."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.poses import wrap_angle
from testbed.robots import Robot


def limit_margin(robot: Robot, q: ArrayLike) -> tuple[float, float]:
    """Joint-limit margin of ``q``: min over the joints that have limits of the distance to the
    nearer limit, in rad and as a fraction of that joint's range (negative when outside the
    limits). Continuous joints have no limits and do not count; an arm of only continuous
    joints has an infinite margin."""
    qv = np.asarray(q, dtype=np.float64)
    limited = ~np.asarray(getattr(robot, "continuous", np.zeros(robot.nq, bool)))
    if not limited.any():
        return float("inf"), float("inf")
    lower, upper = robot.lower[limited], robot.upper[limited]
    distance = np.minimum(qv[limited] - lower, upper - qv[limited])
    return float(distance.min()), float((distance / (upper - lower)).min())


def joint_path(rows) -> NDArray[np.float64]:
    """Stack a column of joint vectors (lists, arrays or None) into (n, nq), NaN for None."""
    rows = list(rows)
    width = next((len(v) for v in rows if v is not None), 0)
    return np.array([np.full(width, np.nan) if v is None else v for v in rows], dtype=float)


def joint_steps(robot: Robot, path: ArrayLike) -> NDArray[np.float64]:
    """Per-step joint jump along a joint path (n, nq): the L∞ norm (rad) of each step.

    A joint moves by the raw difference of its values: one whose range is shorter than 2π
    cannot turn through ±π, so a move of 5.51 rad is 5.51 rad. Only a joint that can really
    turn through ±π may be wrapped: a continuous joint counts its difference wrapped to
    (−π, π]; a joint with a range of at least 2π counts the step to the representative of the
    new value (mod 2π) within its limits nearest the previous value (the one the robot can
    reach). Length n − 1; NaN where either end is missing.
    """
    q = np.asarray(path, dtype=np.float64)
    if q.ndim != 2 or len(q) < 2:
        return np.empty(0)
    return pair_steps(robot, q[:-1], q[1:])


def pair_steps(robot: Robot, before: ArrayLike, after: ArrayLike) -> NDArray[np.float64]:
    """The step of :func:`joint_steps` (L∞, rad) from each row of ``before`` (m, nq) to the
    same row of ``after``; NaN where either row is missing."""
    prev_q = np.asarray(before, dtype=np.float64)
    new_q = np.asarray(after, dtype=np.float64)
    step = new_q - prev_q
    continuous = np.asarray(getattr(robot, "continuous", np.zeros(step.shape[1], bool)))
    wide = (robot.upper - robot.lower >= 2.0 * np.pi) & ~continuous
    if continuous.any():
        step[:, continuous] = wrap_angle(step[:, continuous])
    for j in np.flatnonzero(wide):
        prev, new = prev_q[:, j], new_q[:, j]
        candidates = new[:, None] + 2.0 * np.pi * np.arange(-2, 3)[None, :]
        reachable = (candidates >= robot.lower[j]) & (candidates <= robot.upper[j])
        moves = np.where(reachable, np.abs(candidates - prev[:, None]), np.inf)
        best = moves.min(axis=1)
        step[:, j] = np.where(np.isfinite(best), best, np.abs(new - prev))
    return np.max(np.abs(step), axis=1) if len(step) else np.empty(0)


def previous_verified(verified: ArrayLike) -> NDArray[np.int64]:
    """For each row of a tracked path, the index of the last verified row before it, −1 for
    the start (the seed, which counts as verified), given the harness's verdicts."""
    ok = np.asarray(verified, dtype=bool)
    index = np.where(ok, np.arange(len(ok)), -1)
    last = np.maximum.accumulate(index) if len(ok) else index
    return np.concatenate([[-1], last[:-1]]).astype(np.int64)


def verified_steps(robot: Robot, seed: ArrayLike, path: ArrayLike, verified: ArrayLike
                   ) -> NDArray[np.float64]:
    """The step metric of a tracked path as the harness counts it (the same rule for every
    solver and mode): row i's step is the :func:`pair_steps` step from the last verified
    configuration before it — the seed before the first row — to ``path[i]``, and NaN where
    row i is not verified. So the seed→first step counts like any other, a jump across failed
    samples is measured between their verified neighbours, and an unverified q never enters
    a step. Length n (one value per row)."""
    q = np.asarray(path, dtype=np.float64)
    ok = np.asarray(verified, dtype=bool)
    start = np.asarray(seed, dtype=np.float64).reshape(1, -1)
    before = previous_verified(ok)
    prev_q = np.where((before < 0)[:, None], start, q[np.maximum(before, 0)])
    steps = pair_steps(robot, prev_q, q)
    steps[~ok] = np.nan
    return steps


def _joint_points(robot: Robot, path: NDArray[np.float64], joint: int) -> NDArray[np.float64]:
    """Origin (m) of joint ``joint`` at each row of ``path``; NaN where a row is missing."""
    points = np.full((len(path), 3), np.nan)
    for i, qi in enumerate(path):
        if np.all(np.isfinite(qi)):
            points[i] = robot.joint_placements(qi)[joint][:3, 3]
    return points


def elbow_steps(robot: Robot, path: ArrayLike, joint: int = 3) -> NDArray[np.float64]:
    """Per-step displacement (m) of the origin of joint ``joint`` (0-based; the elbow, joint 4,
    by default) along a joint path; NaN where a configuration is missing."""
    points = _joint_points(robot, np.asarray(path, dtype=np.float64), joint)
    return np.linalg.norm(np.diff(points, axis=0), axis=1)


def verified_elbow_steps(robot: Robot, seed: ArrayLike, path: ArrayLike, verified: ArrayLike,
                         joint: int = 3) -> NDArray[np.float64]:
    """:func:`elbow_steps` by the rule of :func:`verified_steps`: row i's displacement from
    the last verified configuration before it (the seed first); NaN where row i is not
    verified. Length n."""
    q = np.asarray(path, dtype=np.float64)
    ok = np.asarray(verified, dtype=bool)
    points = _joint_points(robot, np.vstack([np.asarray(seed, dtype=np.float64)[None], q]),
                           joint)
    moves = np.linalg.norm(points[1:] - points[previous_verified(ok) + 1], axis=1)
    moves[~ok] = np.nan
    return moves


def shifted_geometric_mean(values: ArrayLike, shift: float) -> float:
    """``exp(mean(log(v + shift))) − shift`` (qpbenchmark's aggregate of run times)."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return float("nan")
    return float(np.exp(np.mean(np.log(v + shift))) - shift)
