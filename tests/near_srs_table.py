"""The near-S-R-S table of the README (issue 12): for the vendor's NERO URDF (default options)
and built-in arms with one shoulder axis displaced (:mod:`tests.near_srs_arms`), random
reachable targets of the true model, solved by ``arm_angle`` from the mid-range seed and
verified with Pinocchio FK of the true model and its limits.

Run ``.venv/bin/python -m tests.near_srs_table [-n 10000]``. Columns: the model's largest
deviation from S-R-S and the ``axis_tolerance`` used; verified answers of ``solve`` and of
``solve_batch``; false successes (claimed, not verified: solve and batch together); the
statuses that are not a success; verified answers of the idealised closed form alone (the
refinement switched off: what bypassing the S-R-S test gives); median and p95 µs per
``solve`` call (timed back to back through the Python interface, verified afterwards), and
the median of the exactly S-R-S built-in arm timed right after in the same process;
refinement steps per solve (mean, max; over every start tried).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VENDOR_NERO = ROOT / "tests" / "data" / "nero_description.urdf"
# (label, robot source, displaced offset or None, axis_tolerance or None for the default)
CASES = [
    ("vendor NERO URDF (defaults)", "vendor", None, None),
    ("iiwa14, shoulder axis displaced 1e-6 m", "iiwa14", 1e-6, None),
    ("iiwa14, 1e-4 m", "iiwa14", 1e-4, 1e-4),
    ("iiwa14, 0.436 mm (issue 12's real file)", "iiwa14", 4.36e-4, 1e-3),
    ("iiwa14, 1e-3 m", "iiwa14", 1e-3, 1e-3),
    ("nero, 1e-6 m", "nero", 1e-6, None),
    ("nero, 1e-4 m", "nero", 1e-4, 1e-4),
    ("nero, 1e-3 m", "nero", 1e-3, 1e-3),
]


def _timed(solver, targets, seed) -> tuple[list, np.ndarray]:
    results, times = [], np.empty(len(targets))
    for i, target in enumerate(targets):
        start = time.perf_counter_ns()
        results.append(solver.solve(target, seed))
        times[i] = time.perf_counter_ns() - start
    return results, times / 1e3


def measure(label: str, robot, reference, tolerance: float | None, n: int) -> dict:
    """One row of the table."""
    import solvers
    from solvers import Status
    from solvers.arm_angle import kernels as K
    from testbed import random_reachable_targets, verify

    options = {} if tolerance is None else {"axis_tolerance": tolerance}
    solver = solvers.make("arm_angle", robot, **options)
    exact = solvers.make("arm_angle", reference)
    solver.warmup()
    exact.warmup()
    targets, _ = random_reachable_targets(robot, n, seed=2026)
    ref_targets, _ = random_reachable_targets(reference, n, seed=2026)
    results, times = _timed(solver, targets, robot.neutral)
    _, ref_times = _timed(exact, ref_targets, reference.neutral)
    good = np.array([r.q is not None and verify(robot, t, r.q).success
                     for t, r in zip(targets, results)])
    claimed = np.array([r.status in (Status.SOLVED, Status.SINGULAR) for r in results])
    q, status = solver.solve_batch(targets, np.tile(robot.neutral, (n, 1)))
    good_batch = np.array([verify(robot, t, qi).success for t, qi in zip(targets, q)])
    claimed_batch = np.isin(status, (K.ST_SOLVED, K.ST_SINGULAR))
    geo = solver._geo.copy()
    geo[K.G_REFINE] = 0.0  # the idealised closed form alone
    state = np.full(K.STATE_SIZE, np.nan)
    bypass = 0
    for target in targets:
        qi = np.empty(7)
        code = K.solve_one(geo, target, robot.neutral, qi, state)
        bypass += code in (K.ST_SOLVED, K.ST_SINGULAR) and verify(robot, target, qi).success
    steps = np.array([r.iterations for r in results])
    others = Counter(r.status.value for r in results if r.status not in (Status.SOLVED,
                                                                          Status.SINGULAR))
    return {"label": label, "deviation": solver.geometry.deviation.largest,
            "tolerance": solver.geometry.tolerance, "n": n,
            "verified": int(good.sum()), "verified_batch": int(good_batch.sum()),
            "false": int(np.sum(claimed & ~good) + np.sum(claimed_batch & ~good_batch)),
            "others": ", ".join(f"{v} {k}" for k, v in sorted(others.items())) or "none",
            "bypass": int(bypass), "median": float(np.median(times)),
            "p95": float(np.percentile(times, 95)), "exact_median": float(np.median(ref_times)),
            "steps_mean": float(steps.mean()), "steps_max": int(steps.max())}


def table(n: int) -> str:
    from testbed import load_robot
    from tests.near_srs_arms import displaced_shoulder_robot

    folder = Path(tempfile.mkdtemp(prefix="near_srs_"))
    lines = ["| arm | deviation | axis_tolerance | verified (solve / batch) | false successes | "
             "not solved | idealised alone verified | median / p95 µs | exact arm median µs "
             "| refinement steps mean / max |", "|---|---|---|---|---|---|---|---|---|---|"]
    for label, source, offset, tolerance in CASES:
        if source == "vendor":
            robot, reference = load_robot(VENDOR_NERO), load_robot("nero")
        else:
            robot = displaced_shoulder_robot(source, offset, folder)
            reference = load_robot(source)
        r = measure(label, robot, reference, tolerance, n)
        lines.append(
            f"| {r['label']} | {r['deviation']:.2g} | {r['tolerance']:g} | "
            f"{r['verified']} / {r['verified_batch']} of {n} | {r['false']} | {r['others']} | "
            f"{r['bypass']} | {r['median']:.1f} / {r['p95']:.1f} | {r['exact_median']:.1f} | "
            f"{r['steps_mean']:.2f} / {r['steps_max']} |")
        print(lines[-1], flush=True)
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=10_000, help="targets per arm")
    args = parser.parse_args()
    start = time.perf_counter()
    text = table(args.n)
    print("\n" + text + f"\n\n({args.n} targets per arm, {time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
