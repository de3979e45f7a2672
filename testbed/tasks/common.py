"""Trial columns shared by the task kinds: a solver's results and the harness's verdicts."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.results import target_columns
from testbed.robots import Robot
from testbed.verify import Tolerance


def result_columns(nq: int, results: Sequence[Any], errors: Sequence[str],
                   times_ns: Sequence[int]) -> dict[str, Any]:
    """Columns of the solver's own answers: q (n, nq; NaN rows: none), status,
    claimed_success, iterations, time_ns, message, deadline_hit."""
    from solvers.base import Status

    solved = Status.SOLVED
    n = len(results)
    q = np.full((n, nq), np.nan)
    status, message = [""] * n, [""] * n
    claimed, iterations = np.zeros(n, bool), np.zeros(n, np.int64)
    deadline = np.zeros(n, bool)
    for i, result in enumerate(results):
        if result is None:
            status[i], message[i] = "error", errors[i]
            continue
        if result.q is not None:
            q[i] = result.q
        status[i] = result.status.value
        claimed[i] = result.status is solved  # = result.success
        iterations[i] = result.iterations
        message[i] = result.message
        deadline[i] = bool((result.info or {}).get("deadline_hit", False))
    return {"q": q, "status": status, "claimed_success": claimed, "iterations": iterations,
            "time_ns": np.asarray(times_ns, dtype=np.int64), "message": message,
            "deadline_hit": deadline}


def limit_margins(robot: Robot, qs: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """Per row (rad, fraction of range) the joint-limit margin of :func:`testbed.metrics.
    limit_margin`, vectorised; NaN for rows with no (finite) answer."""
    qs = np.asarray(qs, dtype=np.float64)
    limited = ~np.asarray(robot.continuous, dtype=bool)
    n = len(qs)
    if not limited.any():
        return np.full(n, np.inf), np.full(n, np.inf)
    lower, upper = robot.lower[limited], robot.upper[limited]
    distance = np.minimum(qs[:, limited] - lower, upper - qs[:, limited])
    margin = distance.min(axis=1) if n else np.empty(0)
    fraction = (distance / (upper - lower)).min(axis=1) if n else np.empty(0)
    bad = ~np.all(np.isfinite(qs), axis=1)
    margin[bad] = np.nan
    fraction[bad] = np.nan
    return margin, fraction


def verify_columns(robot: Robot, targets: NDArray[np.float64], qs: NDArray[np.float64],
                   tol: Tolerance) -> dict[str, Any]:
    """The harness's verdict columns of answers ``qs`` (n, nq; NaN rows: no answer) to
    ``targets`` (n, 4, 4): verified, position_error, rotation_error, limit_violation, margin,
    margin_fraction, and the target columns. Batched (:func:`testbed.verify_batch.
    verify_rows`); each row means exactly what :func:`testbed.verify.verify` says."""
    from testbed.verify_batch import verify_rows

    verdict = verify_rows(robot, targets, qs, tol)
    cols = {k: verdict[k] for k in ("verified", "position_error", "rotation_error",
                                    "limit_violation")}
    margin, fraction = limit_margins(robot, qs)
    ok = np.isfinite(cols["limit_violation"])
    cols["margin"] = np.where(ok, margin, np.nan)
    cols["margin_fraction"] = np.where(ok, fraction, np.nan)
    cols.update(target_columns(targets))
    return cols


def time_stats(group: Any, budget: float) -> dict[str, float]:
    """Median / p95 / p99 of a group's solve times (µs) and the shifted geometric mean (shift
    10 µs) with every solve that is not verified within the budget charged the budget
    (qpbenchmark's rule)."""
    from testbed.metrics import shifted_geometric_mean

    t = group["time_ns"].to_numpy(dtype=float) / 1e9
    ok = group["verified"].to_numpy(dtype=bool) & (t <= budget)
    charged = np.where(ok, t, max(budget, 0.0))
    return {"median_us": float(np.median(t) * 1e6), "p95_us": float(np.percentile(t, 95) * 1e6),
            "p99_us": float(np.percentile(t, 99) * 1e6),
            "sgm_us": shifted_geometric_mean(charged, 1e-5) * 1e6}


def success_stats(group: Any, budget: float) -> dict[str, Any]:
    """Claimed vs verified success side by side (qpbenchmark's success rate vs correct rate),
    over-budget successes, and false successes by cause (position/rotation beyond the
    tolerance, limits exceeded)."""
    from testbed.tasks.base import verified_within_budget

    claimed = group["claimed_success"].to_numpy(dtype=bool)
    verified = group["verified"].to_numpy(dtype=bool)
    within = verified_within_budget(group, budget)
    over = verified & ~within
    false = claimed & ~verified
    limits = group["limit_violation"].to_numpy(dtype=float)
    limit_cause = false & (limits > 0) & np.isfinite(limits)
    return {"n": len(group), "claimed_pct": 100 * claimed.mean(),
            "verified_pct": 100 * within.mean(),
            "over_budget": int(over.sum()), "false_successes": int(false.sum()),
            "false_pose": int((false & ~limit_cause).sum()),
            "false_limits": int(limit_cause.sum()),
            "errors": int((group["status"] == "error").sum())}


def failure_reasons(status: Sequence[str], message: Sequence[str], claimed: Any,
                    verified: Any, limit_violation: Any, time_ns: Any, budget: float
                    ) -> dict[str, int]:
    """Why each solve that does not count as verified failed, counted by reason (largest
    first): ``over budget`` (verified, slower than the budget), ``claimed, beyond limits`` /
    ``claimed, pose off`` (a false success), ``stopped at the budget`` (the deadline),
    ``not converged: <message>``, ``error: <exception type>``, or the solver's status
    (``unreachable``, ``joint_limits``, ``singular``...)."""
    out: dict[str, int] = {}
    over = np.asarray(time_ns, dtype=float) > budget * 1e9
    for i, state in enumerate(status):
        if verified[i] and not over[i]:
            continue
        if verified[i]:
            reason = "over budget"
        elif claimed[i]:
            limits = float(limit_violation[i])
            reason = "claimed, beyond limits" if np.isfinite(limits) and limits > 0 \
                else "claimed, pose off"
        elif state == "error":
            reason = "error: " + (str(message[i]).split(":", 1)[0] or "?")
        elif state == "not_converged":
            text = str(message[i])
            reason = "stopped at the budget" if "budget" in text else \
                f"not converged: {text[:40]}"
        else:
            reason = state
        out[reason] = out.get(reason, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def reachability_stats(group: Any, budget: float) -> dict[str, Any]:
    """Targets by reachability class (:mod:`testbed.tasks.reachability`; rows of runs that
    predate the column count as unknown): ``unreachable`` and ``unknown`` counts,
    ``verified_pct`` over the targets not known to be unreachable, ``verified_all_pct`` over
    all, and ``verified_unreachable``: answers verified (within the tolerance) on targets
    classified unreachable — an exact pose beyond the boundary by less than the tolerance."""
    from testbed.tasks.base import verified_within_budget

    classes = group["reachability"].astype(object).where(group["reachability"].notna(),
                                                         "unknown").to_numpy()
    within = verified_within_budget(group, budget)
    unreachable = classes == "unreachable"
    counted = ~unreachable
    return {"unreachable": int(unreachable.sum()), "unknown": int((classes == "unknown").sum()),
            "verified_pct": 100 * within[counted].mean() if counted.any() else np.nan,
            "verified_all_pct": 100 * within.mean() if len(within) else np.nan,
            "verified_unreachable": int((within & unreachable).sum())}
