"""Degenerate-pose sets of the arm-angle solver (issue 12) and their audit.

Every target is the forward kinematics of a configuration within the joint limits, so every
target is reachable. The sets (``KINDS``), per robot, from the S-R-S constants of
:func:`solvers.arm_angle.srs_geometry` (singular values of the middle joints ``q = −φ mod π``,
the straight elbow ``q4_straight``; only values within the limits are used):

* ``stretched``: shoulder singular and elbow straight: S, E, W on axis 1 (q = 0 of iiwa14);
* ``elbow_wrist``: elbow straight and wrist singular (axes 5 and 7 aligned);
* ``shoulder_wrist``: shoulder and wrist singular, elbow bent;
* ``triple``: all three at once;
* ``exact_limits``: every joint exactly on a limit (random side);
* ``singular_limits``: a random one of the four singular sets above with every other joint
  exactly on a limit;
* ``wrist_on_axis1``: the wrist centre on axis 1 (q3 chosen so that the elbow plane contains
  axis 2's normal, then q2 bends S→W onto axis 1), elbow bent.

A set that the limits exclude (NERO's wrist cannot reach its singularity) is empty.

:func:`audit` counts, for one solver, what the issue asks for: reachable targets on which
``solve`` (from the mid-range seed and from the generating configuration) or ``solve_batch``
does not return a verified answer, false successes, and configurations outside the limits
that ``feasible_intervals`` / ``branches`` / ``sweep`` / ``self_motion`` present as feasible.

Run ``.venv/bin/python -m tests.degenerate_poses [-n 2000]`` to print the table of counts.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from numpy.typing import NDArray

from testbed.robots import Robot

KINDS = ("stretched", "elbow_wrist", "shoulder_wrist", "triple", "exact_limits",
         "singular_limits", "wrist_on_axis1")
LIMIT_TOL = 1e-9  # the default verification profile's allowance beyond a limit (rad)


def _values_within(robot: Robot, j: int, base: float, period: float) -> list[float]:
    """Every ``base + k·period`` within joint ``j``'s limits."""
    lo, hi = float(robot.lower[j]), float(robot.upper[j])
    k0, k1 = math.ceil((lo - base) / period - 1e-12), math.floor((hi - base) / period + 1e-12)
    return [min(hi, max(lo, base + k * period)) for k in range(k0, k1 + 1)]


def singular_values(robot: Robot, geometry) -> dict[str, list[float]]:
    """Joint values within limits of the shoulder singularity (q2), the straight elbow (q4) and
    the wrist singularity (q6)."""
    return {"shoulder": _values_within(robot, 1, -geometry.phi[0], math.pi),
            "elbow": _values_within(robot, 3, geometry.q4_straight, 2 * math.pi),
            "wrist": _values_within(robot, 5, -geometry.phi[1], math.pi)}


def _rotation(axis: NDArray, angle: float) -> NDArray:
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _wrist_on_axis1(robot: Robot, geometry, rng: np.random.Generator) -> NDArray | None:
    """A configuration within limits with W on axis 1, or None (this draw failed)."""
    axes, points, s = geometry.axes, geometry.points, geometry.shoulder
    q = robot.random_q(rng)
    v = _rotation(axes[3], q[3]) @ (geometry.wrist0 - points[3]) + points[3] - s  # S→W, q1..3 = 0
    w1, w2, w3 = axes[0], axes[1], axes[2]
    # q3: R3 v ⊥ ω2 (a cos + b sin + c = 0 about ω3)
    par = (v @ w3) * w3
    perp = v - par
    a, b, c = perp @ w2, np.cross(w3, perp) @ w2, par @ w2
    r = math.hypot(a, b)
    if r < 1e-12 or abs(c) > r:
        return None
    base = math.atan2(b, a)
    q3 = base + rng.choice([1.0, -1.0]) * math.acos(-c / r)
    v3 = _rotation(w3, q3) @ v
    # q2: rotate v3 about ω2 onto ±ω1 (its part ⊥ ω2 is all of it)
    target = rng.choice([1.0, -1.0]) * w1
    q2 = math.atan2(w2 @ np.cross(v3, target), v3 @ target)
    q[1], q[2] = q2, q3
    q = robot.lower + np.mod(q - robot.lower, 2 * math.pi)  # 2π representative above lower
    if not robot.within_limits(q):
        return None
    wrist = geometry.shoulder + _rotation(w1, q[0]) @ _rotation(w2, q2) @ v3
    if np.linalg.norm(np.cross(wrist - s, w1)) > 1e-12:
        return None
    return q


def configurations(robot: Robot, geometry, kind: str, n: int, seed: int = 0) -> NDArray:
    """``n`` configurations (rows) of set ``kind`` within limits; (0, 7) if the set is empty."""
    rng = np.random.default_rng(seed)
    values = singular_values(robot, geometry)
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    pins = {"stretched": {1: "shoulder", 3: "elbow"}, "elbow_wrist": {3: "elbow", 5: "wrist"},
            "shoulder_wrist": {1: "shoulder", 5: "wrist"},
            "triple": {1: "shoulder", 3: "elbow", 5: "wrist"}}
    rows = []
    attempts = 0
    while len(rows) < n and attempts < 50 * n:
        attempts += 1
        if kind == "wrist_on_axis1":
            q = _wrist_on_axis1(robot, geometry, rng)
            if q is not None:
                rows.append(q)
            continue
        q = robot.random_q(rng)
        if kind == "exact_limits":
            rows.append(np.where(rng.integers(0, 2, 7) == 1, upper, lower))
            continue
        chosen = kind
        if kind == "singular_limits":
            chosen = ("stretched", "elbow_wrist", "shoulder_wrist", "triple")[rng.integers(4)]
            q = np.where(rng.integers(0, 2, 7) == 1, upper, lower)
        fixed = pins[chosen]
        if any(not values[name] for name in fixed.values()):
            if kind == "singular_limits":
                continue
            return np.empty((0, 7))
        for j, name in fixed.items():
            q[j] = values[name][rng.integers(len(values[name]))]
        rows.append(q)
    return np.array(rows).reshape(-1, 7)


def _outside(robot: Robot, q: NDArray) -> bool:
    return bool(robot.limit_violation(q) > LIMIT_TOL)


def audit(solver, qs: NDArray, psi_samples: int = 48) -> dict[str, int]:
    """Counts for the targets ``fk(q)`` of ``qs`` (see the module docstring).

    Keys: ``targets``; ``solve_fail`` / ``solve_fail_seed_q`` (no verified answer from the
    mid-range seed / from q itself), ``batch_fail``, ``false_success`` (a claimed success that
    the harness's verification refuses, over all solves), ``outside_limits`` (configurations
    presented as feasible but beyond a limit: branches at ψ inside a feasible interval, sweep
    rows flagged within limits, self-motion rows, solve answers), ``inconsistent`` (ψ inside a
    feasible interval whose closed-form joints are beyond a limit is counted under
    ``outside_limits``; this counts sweep rows within limits at ψ the intervals call
    infeasible, away from a boundary)."""
    from solvers import Status
    from testbed import verify

    robot = solver.robot
    counts = dict.fromkeys(("targets", "solve_fail", "solve_fail_seed_q", "batch_fail",
                            "false_success", "outside_limits", "inconsistent"), 0)
    if len(qs) == 0:
        return counts
    targets = np.array([robot.fk(q) for q in qs])
    counts["targets"] = len(qs)
    ok_status = (Status.SOLVED, Status.SINGULAR)
    for key, seeds in (("solve_fail", [None] * len(qs)), ("solve_fail_seed_q", list(qs))):
        for target, seed in zip(targets, seeds):
            result = solver.solve(target, seed)
            good = result.q is not None and verify(robot, target, result.q).success
            if result.status in ok_status:
                counts["false_success"] += not good
                counts["outside_limits"] += result.q is not None and _outside(robot, result.q)
            counts[key] += not (good and result.status in ok_status)
    q_batch, status = solver.solve_batch(targets, np.tile(robot.neutral, (len(qs), 1)))
    for target, q, code in zip(targets, q_batch, status):
        good = verify(robot, target, q).success
        counts["batch_fail"] += not (good and code in (0, 3))
        counts["false_success"] += code in (0, 3) and not good
    grid = np.linspace(-math.pi, math.pi, psi_samples, endpoint=False) + 0.5 * math.pi / psi_samples
    for target in targets:
        intervals = solver.feasible_intervals(target)
        for label, arcs in intervals.items():
            probe = [p for lo, hi in arcs for p in (lo, 0.5 * (lo + hi), hi)]
            for psi in probe:
                q = dict(solver.branches(target, psi, labels=True))[label]
                counts["outside_limits"] += _outside(robot, q)
            q_rows, within = solver.sweep(target, grid, label)
            inside = np.zeros(grid.size, dtype=bool)
            near = np.zeros(grid.size, dtype=bool)
            for lo, hi in arcs:
                inside |= (grid >= lo) & (grid <= hi)
                near |= (np.abs(grid - lo) < 1e-6) | (np.abs(grid - hi) < 1e-6)
            counts["outside_limits"] += sum(_outside(robot, q) for q in q_rows[within])
            counts["inconsistent"] += int(np.sum(within & ~inside & ~near))
        path = solver.self_motion(target, grid)
        rows = path[~np.isnan(path[:, 0])]
        counts["outside_limits"] += sum(_outside(robot, q) for q in rows)
    return counts


def table(n: int, robots: tuple[str, ...] = ("nero", "iiwa14", "hu2020")) -> str:
    """Markdown table of :func:`audit` for every robot and set."""
    import solvers
    from testbed import load_robot

    lines = ["| robot | set | targets | solve fails (seed mid-range / q) | batch fails | "
             "false successes | outside limits | sweep/interval mismatches |",
             "|---|---|---|---|---|---|---|---|"]
    for name in robots:
        solver = solvers.make("arm_angle", load_robot(name))
        for kind in KINDS:
            qs = configurations(solver.robot, solver.geometry, kind, n, seed=KINDS.index(kind))
            c = audit(solver, qs)
            if c["targets"] == 0:
                lines.append(f"| {name} | {kind} | 0 (excluded by the limits) | | | | | |")
                continue
            lines.append(f"| {name} | {kind} | {c['targets']} | {c['solve_fail']} / "
                         f"{c['solve_fail_seed_q']} | {c['batch_fail']} | {c['false_success']}"
                         f" | {c['outside_limits']} | {c['inconsistent']} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=2000, help="targets per set and robot")
    args = parser.parse_args()
    start = time.perf_counter()
    print(table(args.n))
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
