"""Where the first (cold-cache) numba compilation of a command spends its time.

Runs a command (default ``ik-testbed demo -n 5``) in a child process whose numba cache is an
empty temporary directory, and records every compilation through numba's ``numba:compile``
events: the kernel, its signature, and its exclusive time (its own compile minus the kernels
it compiled inside it) in CPU seconds of the process (numba compiles in the calling thread, so
the shares hold on a loaded machine). Prints the time per kernel group (module), per step of
the arm-angle solver's warm-up that triggered it, the kernels compiled in more than one
specialisation, and the total against the child's CPU and wall time::

    python tests/compile_profile.py                      # demo
    python tests/compile_profile.py -- run experiments/self_motion.toml --out /tmp/x --force
    python tests/compile_profile.py --groups solve,near,batch,tracking,tools

``--groups`` instead times the arm-angle kernel groups of
:mod:`solvers.arm_angle.compile_notice` on NERO, in the order given, in one child process with
an empty cache: ``solve`` the warm-up of ``arm_angle`` and ``arm_angle_fixed``, ``near`` that of
``arm_angle`` on a near-S-R-S arm (the vendor's NERO URDF), ``batch`` their
first ``solve_batch``, ``tracking`` a greedy and a global ``solve_trajectory`` and a tracker
step, ``tools`` ``feasible_intervals``, ``branches``, ``self_motion`` and ``sweep`` (the CPU
seconds of each step; a group timed first also compiles the solve kernels it calls).

Read the figures as shares: CPU seconds differ between machines.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, os, sys, time
from numba.core import event

records, stack, phase = [], [], ["harness (outside a solver method)"]


class Recorder(event.Listener):
    def on_start(self, ev):
        stack.append((time.process_time(), 0.0))

    def on_end(self, ev):
        start, children = stack.pop()
        total = time.process_time() - start
        if stack:
            parent_start, parent_children = stack[-1]
            stack[-1] = (parent_start, parent_children + total)
        d = ev.data["dispatcher"]
        records.append({"module": getattr(d.py_func, "__module__", "?"),
                        "name": d.py_func.__qualname__, "args": str(ev.data["args"]),
                        "exclusive": total - children, "depth": len(stack),
                        "phase": phase[-1]})


def label(name, method):
    def wrapped(self, *args, **kwargs):
        phase.append(f"{self.name}.{name}")
        try:
            return method(self, *args, **kwargs)
        finally:
            phase.pop()
    return wrapped


event.register("numba:compile", Recorder())
cpu0, wall0 = time.process_time(), time.perf_counter()
import solvers
from solvers.base import Solver
from solvers.arm_angle.solver import ArmAngleSolver

Solver.warmup = label("warmup", Solver.warmup)
for cls in {solvers.solver_class(n) for n in solvers.available()}:
    if "warmup" in vars(cls):
        cls.warmup = label("warmup", vars(cls)["warmup"])
for name in ("solve", "solve_batch", "feasible_intervals", "branches", "self_motion",
             "solve_trajectory"):
    setattr(ArmAngleSolver, name, label(name, getattr(ArmAngleSolver, name)))
from testbed.cli import main

code = main(sys.argv[1:])
print("PROFILE " + json.dumps({"records": records, "code": code,
                               "cpu": time.process_time() - cpu0,
                               "wall": time.perf_counter() - wall0}))
"""


GROUPS_CHILD = r"""
import sys, time
import numpy as np
import solvers
from testbed.robots import load_robot

from tests.solve_reference import VENDOR_NERO

robot = load_robot("nero")
arm, fixed = solvers.make("arm_angle", robot), solvers.make("arm_angle_fixed", robot)
target, seed = robot.fk(robot.neutral), robot.neutral
path = np.stack([target, robot.fk(seed + 0.01)])
steps = {
    "solve": lambda: (arm.warmup(), fixed.warmup()),
    "near": lambda: solvers.make("arm_angle", load_robot(VENDOR_NERO)).warmup(),
    "batch": lambda: [s.solve_batch(target[None], seed[None]) for s in (arm, fixed)],
    "tracking": lambda: ([arm.solve_trajectory(path, seed, continuity=m)
                          for m in ("greedy", "global")], arm.tracker(seed).step(target)),
    "tools": lambda: (arm.feasible_intervals(target), arm.branches(target, 0.0),
                      arm.self_motion(target, np.zeros(3)), arm.sweep(target, [0.0], (1, 1, 1))),
}
for name in sys.argv[1].split(","):
    start = time.process_time()
    steps[name]()
    print(f"{name}: {time.process_time() - start:.1f} CPU-s", flush=True)
"""


def group_times(order: str) -> str:
    """The CPU seconds of each arm-angle kernel group in ``order`` (module docstring)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
        proc = subprocess.run([sys.executable, "-c", GROUPS_CHILD, order], cwd=ROOT, env=env,
                              capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f"the child failed:\n{proc.stderr[-2000:]}")
    return proc.stdout


def profile(argv: list[str]) -> dict:
    """The compile records of ``ik-testbed ARGV`` run with an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
        proc = subprocess.run([sys.executable, "-c", CHILD, *argv], cwd=ROOT, env=env,
                              capture_output=True, text=True)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("PROFILE ")), None)
    if line is None:
        raise SystemExit(f"the child failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return json.loads(line[len("PROFILE "):])


def _table(title: str, rows: dict[str, float], total: float, limit: int = 40) -> None:
    print(f"\n{title}")
    for key, seconds in sorted(rows.items(), key=lambda kv: -kv[1])[:limit]:
        print(f"  {seconds:8.1f} s  {100 * seconds / total:5.1f} %  {key}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("command", nargs="*", default=["demo", "-n", "5"],
                        help="the ik-testbed command line to profile (after --)")
    parser.add_argument("--json", help="also write the records to this file")
    parser.add_argument("--groups", help="time these arm-angle kernel groups in order instead "
                        "(solve, near, batch, tracking, tools; comma-separated)")
    args = parser.parse_args(argv)
    if args.groups:
        print(group_times(args.groups), end="")
        return 0
    result = profile(args.command)
    records = result["records"]
    total = sum(r["exclusive"] for r in records)
    groups, phases, kernels = defaultdict(float), defaultdict(float), defaultdict(float)
    signatures = defaultdict(set)
    for r in records:
        groups[r["module"]] += r["exclusive"]
        phases[r["phase"]] += r["exclusive"]
        key = f"{r['module']}.{r['name']}"
        kernels[key] += r["exclusive"]
        signatures[key].add(r["args"])
    print(f"ik-testbed {' '.join(args.command)} with an empty numba cache: exit "
          f"{result['code']}, {result['cpu']:.0f} CPU-s, {result['wall']:.0f} s wall; "
          f"{len(records)} compilations of {len(kernels)} kernels, {total:.0f} CPU-s in numba's "
          f"compiler ({100 * total / max(result['cpu'], 1e-9):.0f} % of the CPU time)")
    _table("by kernel group (module):", groups, total)
    _table("by the step that triggered it (solver.method):", phases, total)
    _table("the 25 most expensive kernels (all their specialisations):", kernels, total, 25)
    multi = {k: v for k, v in kernels.items() if len(signatures[k]) > 1}
    _table("kernels compiled in more than one specialisation:", multi, total)
    for key in sorted(multi, key=lambda k: -multi[k]):
        print(f"    {key}: " + " | ".join(sorted(signatures[key]))[:600])
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
