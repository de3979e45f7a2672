"""A/B timing of the arm-angle input check (not a test: run ``python -m tests.ab_input_check``).

A is the check before the input contract (finite 4×4 target and finite 7-vector seed, by one
sum), B the current ``kernels.bad_input`` (bottom row, finite translation, RᵀR = I to 1e-9,
det R > 0, |q| ≤ 1e6). Both are compiled here from source with the kernels' settings, and so
is a private copy of the solve chain (``_search`` / ``_fixed`` → ``idealised_one`` →
``entry_into`` → ``entry``) for each, so that A and B differ only in the check. Measured in one
process, alternating A and B in blocks, since the host's speed drifts:

1. the check alone, inside a compiled loop over 10 000 valid targets;
2. the compiled entry point called from Python (one solve: check + closed form);
3. ``ArmAngleSolver.solve`` as a whole: the previous method (A: type, dtype and ndim tests
   before the kernel) against the current one (B: also ``flags.carray``), each with its kernel.
"""

from __future__ import annotations

import math
import time
import types

import numpy as np
from numba import njit

import solvers
from solvers.arm_angle import kernels as K
from solvers.base import IKResult, Status
from testbed import load_robot, random_reachable_targets

_SETTINGS = {"cache": False, "error_model": "numpy", "_nrt": False}


def _old_bad_input(target, seed):
    """The check before the input contract (copied from the previous kernels.py)."""
    if target.shape[0] != 4 or target.shape[1] != 4 or seed.shape[0] != 7:
        return True
    acc = 0.0
    for i in range(4):
        for k in range(4):
            acc += target[i, k]
    for j in range(7):
        acc += seed[j]
    return not math.isfinite(acc)


def _chain(check):
    """Compile ``check`` and a private copy of the solve chain that calls it; returns
    (compiled check, compiled entry)."""
    env = dict(vars(K))
    compiled_check = njit(**_SETTINGS)(check)
    env["bad_input"] = compiled_check
    for name in ("_search", "_fixed", "idealised_one", "entry_into", "entry"):
        py = getattr(K, name).py_func
        env[name] = njit(**_SETTINGS)(types.FunctionType(py.__code__, env, name,
                                                         py.__defaults__, py.__closure__))
    return compiled_check, env["entry"]


def _loop(check):
    @njit(**_SETTINGS)
    def run(targets, seed, repeats):
        bad = 0
        for _ in range(repeats):
            for i in range(targets.shape[0]):
                bad += check(targets[i], seed)
        return bad
    return run


def _median_ns(fn, reps):
    times = np.empty(reps)
    for k in range(reps):
        start = time.perf_counter_ns()
        fn()
        times[k] = time.perf_counter_ns() - start
    return float(np.median(times))


def main(rounds: int = 201) -> None:
    robot = load_robot("nero")
    solver = solvers.make("arm_angle", robot)
    targets, _ = random_reachable_targets(robot, 10_000, seed=1)
    seed = robot.neutral.copy()
    check_a, entry_a = _chain(_old_bad_input)
    check_b, entry_b = _chain(K.bad_input.py_func)
    loop_a, loop_b = _loop(check_a), _loop(check_b)
    buffer, q = solver._buffer, np.empty(7)
    for entry in (entry_a, entry_b):
        entry(buffer, targets[0], seed, q)
    loop_a(targets, seed, 1), loop_b(targets, seed, 1)
    assert loop_a(targets, seed, 1) == 0 and loop_b(targets, seed, 1) == 0

    f64, ndarray, empty = np.dtype(np.float64), np.ndarray, np.empty

    def solve_a(target, seed=None):  # the previous ArmAngleSolver.solve, with kernel A
        if type(target) is not ndarray or target.dtype is not f64 or target.ndim != 2:
            raise AssertionError
        if type(seed) is not ndarray or seed.dtype is not f64 or seed.ndim != 1:
            raise AssertionError
        out = empty(7)
        code, psi, s2, s4, s6, switched, _, mask = entry_a(buffer, target, seed, out)
        if code == K.ST_BAD_INPUT:
            raise ValueError
        details = {"psi": psi, "branch": (s2, s4, s6), "branch_switched": switched == 1,
                   "dangerous_joints": mask}
        return IKResult(out, Status.SOLVED, 0, "closed form", details)

    def solve_b(target, seed=None):  # the current ArmAngleSolver.solve, with kernel B
        if type(target) is not ndarray or target.dtype is not f64 or target.ndim != 2 \
                or not target.flags.carray:
            raise AssertionError
        if type(seed) is not ndarray or seed.dtype is not f64 or seed.ndim != 1 \
                or not seed.flags.carray:
            raise AssertionError
        out = empty(7)
        code, psi, s2, s4, s6, switched, _, mask = entry_b(buffer, target, seed, out)
        if code == K.ST_BAD_INPUT:
            raise ValueError
        details = {"psi": psi, "branch": (s2, s4, s6), "branch_switched": switched == 1,
                   "dangerous_joints": mask}
        return IKResult(out, Status.SOLVED, 0, "closed form", details)

    subset = targets[:500]

    pairs = {
        "check": (lambda: loop_a(targets, seed, 2), lambda: loop_b(targets, seed, 2),
                  2 * len(targets)),
        "entry": (lambda: [entry_a(buffer, t, seed, q) for t in subset],
                  lambda: [entry_b(buffer, t, seed, q) for t in subset], len(subset)),
        "solve": (lambda: [solve_a(t, seed) for t in subset],
                  lambda: [solve_b(t, seed) for t in subset], len(subset)),
    }
    print(f"{robot.name}: {rounds} rounds, each timing A and B back to back (order alternating), "
          "ns per call; median over rounds [interquartile range]")
    for part, (run_a, run_b, calls) in pairs.items():
        a, b = np.empty(rounds), np.empty(rounds)
        for k in range(rounds):
            order = ((a, run_a), (b, run_b)) if k % 2 == 0 else ((b, run_b), (a, run_a))
            for out, run in order:
                out[k] = _median_ns(run, 3) / calls
        d = b - a
        q1, q3 = np.percentile(d, [25, 75])
        print(f"  {part}: A {np.median(a):7.1f}  B {np.median(b):7.1f}  B − A {np.median(d):+6.1f}"
              f" [{q1:+.1f}, {q3:+.1f}]")


if __name__ == "__main__":
    main()
