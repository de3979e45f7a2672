"""A/B check of the arm-angle kernels against a previous commit (not a test: run
``python -m tests.ab_arm_angle [--base REV] [-n 10000]``).

A is ``solvers/arm_angle`` as of ``--base`` (default ``main``), extracted with ``git show``
into a temporary package (its imports renamed, its own numba cache); B is the working tree.
Both run in this process on the same exactly S-R-S robots and targets:

1. answers: ``solve`` from the mid-range seed and from random seeds, ``solve_batch``,
   ``feasible_intervals`` and ``branches`` at random ψ: counts of targets whose q, status and
   info (ψ, branch) or intervals differ bitwise;
2. speed: ``solve`` through the Python interface, timed in blocks that alternate A and B
   (the host's speed drifts), median per call of each block, then the median over blocks and
   the B/A ratio; with ``--aa`` also the ratio of two A instances timed the same way (the
   method's own noise).
"""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "solvers/arm_angle"


def old_package(base: str) -> str:
    """Extract ``solvers/arm_angle`` at ``base`` as the importable package ``ab_old_arm_angle``
    in a temporary directory; returns its name."""
    folder = Path(tempfile.mkdtemp(prefix="ab_arm_angle_"))
    target = folder / "ab_old_arm_angle"
    target.mkdir()
    names = subprocess.run(["git", "ls-tree", "-r", "--name-only", f"{base}:{PACKAGE}"],
                           cwd=ROOT, check=True, capture_output=True, text=True).stdout.split()
    for name in names:  # subpackages included
        if not name.endswith(".py"):
            continue
        text = subprocess.run(["git", "show", f"{base}:{PACKAGE}/{name}"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout
        (target / name).parent.mkdir(parents=True, exist_ok=True)
        (target / name).write_text(text.replace("solvers.arm_angle", "ab_old_arm_angle"))
    sys.path.insert(0, str(folder))
    return "ab_old_arm_angle"


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))


def compare(robot, old, new, n: int, rng: np.random.Generator) -> dict[str, int]:
    """Counts of differing answers (see the module docstring)."""
    from testbed import random_reachable_targets

    targets, _ = random_reachable_targets(robot, n, seed=11)
    seeds = robot.random_q(rng, n)
    diff = dict.fromkeys(("solve_mid", "solve_random_seed", "batch", "intervals", "branches"), 0)
    for t, seed in zip(targets, seeds):
        for key, s in (("solve_mid", None), ("solve_random_seed", seed)):
            a, b = old.solve(t, s), new.solve(t, s)
            same = (_same(a.q, b.q) and a.status == b.status
                    and a.info.get("psi") == b.info.get("psi")
                    and a.info.get("branch") == b.info.get("branch"))
            diff[key] += not same
    qa, sa = old.solve_batch(targets, seeds)
    qb, sb = new.solve_batch(targets, seeds)
    diff["batch"] = int(np.sum(~np.all((qa == qb) | (np.isnan(qa) & np.isnan(qb)), axis=1)
                               | (sa != sb)))
    for t in targets[: max(1, n // 10)]:
        diff["intervals"] += old.feasible_intervals(t) != new.feasible_intervals(t)
        psi = float(rng.uniform(-np.pi, np.pi))
        ba = old.branches(t, psi)
        bb = new.branches(t, psi)
        diff["branches"] += len(ba) != len(bb) or not all(_same(x, y) for x, y in zip(ba, bb))
    return diff


def timing(robot, old, new, rounds: int, block: int) -> tuple[float, float]:
    """Median per-solve time (µs) of A and B over alternating blocks."""
    from testbed import random_reachable_targets

    targets, _ = random_reachable_targets(robot, block, seed=12)
    seed = robot.neutral
    medians = {"A": [], "B": []}
    for r in range(rounds):
        order = (("A", old), ("B", new)) if r % 2 == 0 else (("B", new), ("A", old))
        for key, solver in order:
            times = np.empty(block)
            for i, t in enumerate(targets):
                start = time.perf_counter_ns()
                solver.solve(t, seed)
                times[i] = time.perf_counter_ns() - start
            medians[key].append(np.median(times) / 1e3)
    return float(np.median(medians["A"])), float(np.median(medians["B"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="main", help="git revision of A (default main)")
    parser.add_argument("-n", type=int, default=10_000, help="targets per robot (answers)")
    parser.add_argument("--rounds", type=int, default=20, help="A/B timing rounds")
    parser.add_argument("--block", type=int, default=2000, help="solves per timing block")
    parser.add_argument("--aa", action="store_true",
                        help="also time A against a second A instance (the noise of the method)")
    args = parser.parse_args()
    old_mod = importlib.import_module(old_package(args.base) + ".solver")
    from solvers.arm_angle.solver import ArmAngleSolver
    from testbed import load_robot

    rev = subprocess.run(["git", "rev-parse", "--short", args.base], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    print(f"A = {args.base} ({rev}), B = working tree; {args.n} targets per robot")
    print("| robot | solve (mid-range seed) | solve (random seed) | solve_batch | "
          "feasible_intervals | branches | A median µs | B median µs | B/A |"
          + (" A/A |" if args.aa else ""))
    print("|---|---|---|---|---|---|---|---|---|" + ("---|" if args.aa else ""))
    for name in ("nero", "iiwa14", "hu2020"):
        robot = load_robot(name)
        old, new = old_mod.ArmAngleSolver(robot), ArmAngleSolver(robot)
        old.warmup()
        new.warmup()
        d = compare(robot, old, new, args.n, np.random.default_rng(3))
        a, b = timing(robot, old, new, args.rounds, args.block)
        m = max(1, args.n // 10)
        line = (f"| {name} | {d['solve_mid']}/{args.n} differ | {d['solve_random_seed']}/"
                f"{args.n} | {d['batch']}/{args.n} | {d['intervals']}/{m} | {d['branches']}/{m} |"
                f" {a:.2f} | {b:.2f} | {b / a:.3f} |")
        if args.aa:
            twin = old_mod.ArmAngleSolver(robot)
            twin.warmup()
            a1, a2 = timing(robot, old, twin, args.rounds, args.block)
            line += f" {a2 / a1:.3f} |"
        print(line)


if __name__ == "__main__":
    main()
