"""``ik-testbed bench --hot-path``: what one ``arm_angle`` call costs beside the compiled batch
on the same targets and seeds, and how steady a control loop's per-call time is.

Everything runs in one process, numba on one thread (``solve_batch`` is compiled in parallel:
with one thread its rows run one after another, so a batch row and a ``solve`` do the same
work). ``n`` random reachable targets (:func:`testbed.random_reachable_targets`) are solved
under both seed policies of :mod:`testbed.bench_rules` (``shared``: the mid-range seed for
every call; ``random``: a new seed within the limits per call, the same seeds for every
entry).

Per-target cost (table 1): the targets are cut into blocks of :data:`BLOCK`; in each round one
block is solved by every entry in turn (the order rotates from round to round, so the host's
drift falls on all alike), :data:`PASSES` passes over all blocks. An
entry's figure is the median over rounds of its time per target; its ratio to the batch is
the median over rounds of (entry's time ÷ the batch's time in the same round). Entries:

* ``solve_batch``: the compiled batch (``kernels.solve_many``), one call per block;
* ``kernel, bound overload``: a Python loop calling the compiled ``kernels.entry_into``
  directly (the floor of any per-call path: no Python check, no result);
* ``kernel, numba dispatcher``: the same through numba's dispatcher (type resolution per
  call);
* ``solve_into``: the allocation-free call (input check, solve, answer into one vector);
* ``solve``: the answer as an ``IKResult``, ``info`` not read;
* ``solve, info read``: the same and its ``info`` dict built.

Per-call latency (table 2), each call timed alone (``perf_counter_ns``, Python's garbage
collector paused as in the harness): ``solve`` and ``solve_into`` over all targets with a new
random seed per call, and a control loop that follows the 1 kHz joint stream of ``bench
--stream`` (:func:`testbed.stream_bench.sine_stream`), each target solved from the previous
answer, by ``solve``, ``solve_into`` and the bound kernel alone (the spread of the compiled
work itself: a sample where the previous branch is infeasible searches the others).
p50 / p90 / p99 / p99.9 / max µs and p99 ÷ p50.

Written to ``out/hot_path.json`` and ``out/summary.md``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from testbed.bench_rules import SEED_POLICIES, format_load, load_average, policy_seeds

BLOCK = 2000
"""Targets per round of the per-target table (the batch's fixed cost, ~40 µs a call here, is
then ~1 % of its time)."""
PASSES = 5
"""Passes over all blocks in the per-target table (the rounds: ``PASSES × n / BLOCK``)."""
STREAM_SAMPLES = 5000
"""Samples of the control-loop stream."""
GOAL_SOLVE_VS_BATCH = 1.5
"""Goal: ``solve`` ≤ this × the batch's time per target (random seeds)."""
GOAL_P99_VS_P50 = 3.0
"""Goal: a control loop's p99 ≤ this × its median (on a quiet host)."""
ENTRIES = ("solve_batch", "kernel, bound overload", "kernel, numba dispatcher", "solve_into",
           "solve", "solve, info read")


def _loops(solver: Any) -> dict[str, Any]:
    """``{entry: call(targets (B, 4, 4), target rows, seeds (B, 7), seed rows)}`` of table 1."""
    from solvers.arm_angle import kernels as K
    from solvers.arm_angle import solver as arm

    q_out = np.empty(7)
    solver.solve_into(solver.robot.fk(solver.robot.neutral), None, q_out)  # binds the overload
    bound, dispatcher, buffer = arm._entry_into, K.entry_into, solver._buffer
    solve, solve_into = solver.solve, solver.solve_into

    def batch(targets, rows, seeds, seed_rows):
        solver.solve_batch(targets, seeds)

    def kernel(targets, rows, seeds, seed_rows):
        for target, seed in zip(rows, seed_rows):
            bound(buffer, target, seed, q_out)

    def dispatched(targets, rows, seeds, seed_rows):
        for target, seed in zip(rows, seed_rows):
            dispatcher(buffer, target, seed, q_out)

    def into(targets, rows, seeds, seed_rows):
        for target, seed in zip(rows, seed_rows):
            solve_into(target, seed, q_out)

    def results(targets, rows, seeds, seed_rows):
        for target, seed in zip(rows, seed_rows):
            solve(target, seed)

    def with_info(targets, rows, seeds, seed_rows):
        for target, seed in zip(rows, seed_rows):
            _ = solve(target, seed).info

    return dict(zip(ENTRIES, (batch, kernel, dispatched, into, results, with_info)))


def per_target(solver: Any, targets: np.ndarray, seeds: np.ndarray) -> dict[str, Any]:
    """Table 1 for one seed policy: per entry the median and best µs per target over rounds
    and the median per-round ratio to ``solve_batch``."""
    from testbed.tasks.base import gc_paused

    loops = _loops(solver)
    blocks = [(targets[lo:lo + BLOCK], list(targets[lo:lo + BLOCK]), seeds[lo:lo + BLOCK],
               list(seeds[lo:lo + BLOCK])) for lo in range(0, len(targets), BLOCK)]
    for call in loops.values():  # untimed: every path warm
        call(*[part[:10] for part in blocks[0]])
    times: dict[str, list[float]] = {name: [] for name in loops}
    names = list(loops)
    clock = time.perf_counter
    with gc_paused():
        for r in range(PASSES * len(blocks)):
            block = blocks[r % len(blocks)]
            size = len(block[1])
            shift = r % len(names)
            for name in names[shift:] + names[:shift]:
                began = clock()
                loops[name](*block)
                times[name].append((clock() - began) / size)
    batch = np.array(times["solve_batch"])
    rows = {}
    for name, values in times.items():
        per = np.array(values)
        rows[name] = {"median_us": float(np.median(per) * 1e6), "best_us": float(per.min() * 1e6),
                      "vs_batch": float(np.median(per / batch)),
                      "best_vs_best_batch": float(per.min() / batch.min()),
                      "rounds_us": [round(v * 1e6, 3) for v in values]}
    return {"rounds": len(batch), "entries": rows}


def _percentiles(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1e3
    p50 = float(np.percentile(us, 50))
    return {"p50_us": p50, "p90_us": float(np.percentile(us, 90)),
            "p99_us": float(np.percentile(us, 99)), "p999_us": float(np.percentile(us, 99.9)),
            "max_us": float(us.max()), "p99_vs_p50": float(np.percentile(us, 99) / p50),
            "calls": len(ns)}


def latency(solver: Any, targets: np.ndarray, seeds: np.ndarray) -> dict[str, Any]:
    """Table 2: per-call times of ``solve`` and ``solve_into`` with a new random seed per call
    and of a control loop along the joint stream (each target from the previous answer)."""
    from solvers.arm_angle import solver as arm
    from solvers.base import BATCH_CODES, Status
    from testbed.stream_bench import sine_stream
    from testbed.tasks.base import gc_paused

    UNREACHABLE = BATCH_CODES[Status.UNREACHABLE]  # (the kernel's code 1 too)
    bound, buffer = arm._entry_into, solver._buffer
    robot = solver.robot
    rows, seed_rows = list(targets), list(seeds)
    q_out = np.empty(7)
    clock = time.perf_counter_ns
    out: dict[str, Any] = {}
    joints = sine_stream(robot, STREAM_SAMPLES)
    stream = [robot.fk(q) for q in joints[1:]]
    with gc_paused():
        for name in ("solve", "solve_into"):
            ns = np.empty(len(rows), dtype=np.int64)
            for i, (target, seed) in enumerate(zip(rows, seed_rows)):
                if name == "solve":
                    began = clock()
                    solver.solve(target, seed)
                else:
                    began = clock()
                    solver.solve_into(target, seed, q_out)
                ns[i] = clock() - began
            out[f"{name}, random seed per call"] = _percentiles(ns)
        for name in ("solve", "solve_into", "kernel, bound overload"):
            ns = np.empty(len(stream), dtype=np.int64)
            previous, spare = joints[0].copy(), np.empty(7)
            for i, target in enumerate(stream):
                if name == "kernel, bound overload":  # the compiled work alone, per call
                    began = clock()
                    code = bound(buffer, target, previous, spare)
                    ns[i] = clock() - began
                    if code != UNREACHABLE:
                        previous, spare = spare, previous
                elif name == "solve":
                    began = clock()
                    result = solver.solve(target, previous)
                    ns[i] = clock() - began
                    if result.q is not None:
                        previous = result.q
                else:
                    began = clock()
                    code = solver.solve_into(target, previous, spare)
                    ns[i] = clock() - began
                    if code != UNREACHABLE:  # the answer is the next seed (no allocation)
                        previous, spare = spare, previous
            out[f"{name}, control loop on the 1 kHz stream"] = _percentiles(ns)
    return out


def _table_lines(figures: dict[str, Any]) -> list[str]:
    policies = list(SEED_POLICIES)
    head = " | ".join(f"{p}: median / best µs | {p}: ÷ batch" for p in policies)
    lines = [f"| entry | {head} |", "|---" * (1 + 2 * len(policies)) + "|"]
    for name in ENTRIES:
        cells = []
        for policy in policies:
            r = figures["per_target"][policy]["entries"][name]
            cells.append(f"{r['median_us']:.2f} / {r['best_us']:.2f} | {r['vs_batch']:.2f}")
        lines.append(f"| {name} | {' | '.join(cells)} |")
    return lines


def _latency_lines(figures: dict[str, Any]) -> list[str]:
    lines = ["| calls | p50 / p90 / p99 / p99.9 / max µs | p99 ÷ p50 |", "|---|---|---|"]
    for name, r in figures["latency"].items():
        lines.append(f"| {name} | {r['p50_us']:.2f} / {r['p90_us']:.2f} / {r['p99_us']:.2f} / "
                     f"{r['p999_us']:.1f} / {r['max_us']:.0f} | {r['p99_vs_p50']:.2f} |")
    return lines


def _goal_lines(figures: dict[str, Any]) -> list[str]:
    ratio = figures["per_target"]["random"]["entries"]["solve"]["vs_batch"]
    shared = figures["per_target"]["shared"]["entries"]["solve"]["vs_batch"]
    loop = figures["latency"]["solve, control loop on the 1 kHz stream"]["p99_vs_p50"]
    load = figures["load_average"]["before"]["1min"]
    return [
        f"- solve ÷ batch per target, random seed per call: {ratio:.2f} (goal ≤ "
        f"{GOAL_SOLVE_VS_BATCH:g}: {'met' if ratio <= GOAL_SOLVE_VS_BATCH else 'missed'}); "
        f"shared seed: {shared:.2f}",
        f"- control loop (solve from the previous answer) p99 ÷ p50: {loop:.2f} (goal ≤ "
        f"{GOAL_P99_VS_P50:g} on a quiet host: "
        f"{'met' if loop <= GOAL_P99_VS_P50 else 'missed'}; load average {load:.2f} on "
        f"{figures['metadata']['cpu_count']} cores)"]


def run_hot_path_bench(robot: str, n: int, out: str | Path) -> dict[str, Any]:
    """Run the benchmark of the module docstring on ``robot`` with ``n`` targets; print the
    tables, write ``out/hot_path.json`` and ``out/summary.md``; returns the figures."""
    import numba

    import solvers
    from testbed import load_robot, random_reachable_targets
    from testbed.metadata import system_metadata

    load_before = load_average()
    model = load_robot(robot)
    solver = solvers.make("arm_angle", model)
    began = time.perf_counter()
    solver.warmup()
    compile_s = time.perf_counter() - began
    targets, _ = random_reachable_targets(model, n, seed=1)
    targets = np.ascontiguousarray(targets)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        figures: dict[str, Any] = {
            "robot": model.name, "targets": n, "block": BLOCK, "passes": PASSES,
            "numba_threads": 1, "seed_policies": SEED_POLICIES, "compile_or_load_s": compile_s,
            "per_target": {}, "metadata": system_metadata()}
        for policy in SEED_POLICIES:
            seeds = np.ascontiguousarray(policy_seeds(model, n, policy))
            figures["per_target"][policy] = per_target(solver, targets, seeds)
        figures["latency"] = latency(solver, targets, np.ascontiguousarray(
            policy_seeds(model, n, "random")))
    finally:
        numba.set_num_threads(threads)
    figures["load_average"] = {"before": load_before, "after": load_average()}
    rounds = figures["per_target"]["random"]["rounds"]
    lines = [
        "# The solve call: arm_angle per call beside its compiled batch", "",
        f"Generated by `ik-testbed bench --hot-path --robot {robot} -n {n}` "
        "(`testbed/hot_path_bench.py`): one process, numba on one thread, "
        f"{n} random reachable {model.name} targets, blocks of {BLOCK} in {rounds} rounds per "
        "seed policy. " + format_load(load_before) + " before, " +
        format_load(figures["load_average"]["after"]) + " after.", "",
        "Per target (median over rounds; ÷ batch: median of per-round ratios):", "",
        *_table_lines(figures), "", "Per call:", "", *_latency_lines(figures), "",
        *_goal_lines(figures), ""]
    print("\n".join(lines), flush=True)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "hot_path.json").write_text(json.dumps(figures, indent=2, default=str))
    (out / "summary.md").write_text("\n".join(lines))
    print(f"wrote {out / 'hot_path.json'} and {out / 'summary.md'}")
    return figures
