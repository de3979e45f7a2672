"""``ik-testbed bench --stream``: IK as a control loop calls it — one call per sample of a joint
stream, targets arriving one by one — per-call latency and continuity side by side.

Stream (per robot): ``q(t) = mid + 0.6 · half-range · sin(2π f t + φ)`` sampled at 1 kHz, f
uniform in 0.05-0.3 Hz and φ uniform per joint (seed 5): smooth motion within the limits with
repeated shoulder, elbow and wrist singular crossings; the targets are its forward
kinematics, so a continuous solution exists with steps of the stream's own size.

Entries, all in one process on the same targets from the stream's first configuration:

* ``arm_angle tracker.step_into`` — the compiled tracker, allocation-free call;
* ``arm_angle tracker.step`` — the same tracker returning an ``IKResult``;
* ``arm_angle solve`` — a plain ``solve`` from the previous answer (Hu 2020's rule);
* the warm-started peers (``pinocchio_dls``, ``mink``): their base-class tracker, each
  target solved from the previous answer;
* ``arm_angle global`` — the whole stream planned at once (time per sample = the call / n).

The three arm-angle entries run in alternating blocks of :data:`BLOCK` samples (the host's
speed drifts over minutes; each entry keeps its own state across blocks). Each call is timed
alone (``perf_counter_ns``, Python's garbage collector paused as in the harness). Reported
per entry: p50 / p99 / p99.9 / max µs per call, mean,
the ratio of its p50 and mean to ``solve``'s, the largest step (L∞ rad, between verified
configurations, the seed→first step included: :func:`testbed.metrics.verified_steps`),
the samples the harness could not verify and the steps flagged. Written to
``out/stream.json`` and ``out/summary.md``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

RATE = 1000.0  # Hz
AMPLITUDE = 0.6  # fraction of each joint's half-range
STREAM_SEED = 5
BLOCK = 500  # samples per alternating block of the arm-angle entries
PEERS = ("pinocchio_dls", "mink")
VENDOR_NERO = Path(__file__).resolve().parents[1] / "tests" / "data" / "nero_description.urdf"
ROBOTS = ("nero", "iiwa14", str(VENDOR_NERO))
"""The built-in NERO and iiwa14, and the vendor's NERO URDF (a near-S-R-S file: the tracker
refines every answer on its true model)."""


def _shown_source(name: str) -> str:
    """A robot's name as given, a URDF inside the checkout relative to it (tables name no
    machine's paths)."""
    path = Path(name)
    root = Path(__file__).resolve().parents[1]
    if path.is_absolute() and path.is_relative_to(root):
        return str(path.relative_to(root))
    return name


def sine_stream(robot: Any, count: int, seed: int = STREAM_SEED) -> np.ndarray:
    """(count + 1, nq) joint stream of the module docstring (row 0: the start)."""
    rng = np.random.default_rng(seed)
    frequency = rng.uniform(0.05, 0.3, robot.nq)
    phase = rng.uniform(0.0, 2.0 * np.pi, robot.nq)
    mid, half = 0.5 * (robot.lower + robot.upper), 0.5 * (robot.upper - robot.lower)
    t = np.arange(count + 1)[:, None] / RATE
    return mid + AMPLITUDE * half * np.sin(2.0 * np.pi * frequency * t + phase)


def _percentiles(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1e3
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "p999_us": float(np.percentile(us, 99.9)), "max_us": float(us.max()),
            "mean_us": float(us.mean())}


def _continuity(robot: Any, targets: np.ndarray, start: np.ndarray, q: np.ndarray,
                flagged: int) -> dict[str, Any]:
    from testbed.metrics import verified_steps
    from testbed.verify_batch import verify_rows

    ok = verify_rows(robot, targets, q, "default")["verified"]
    steps = verified_steps(robot, start, q, ok)
    return {"largest_step_rad": float(np.nanmax(steps)) if ok.any() else float("nan"),
            "steps_over_0.05": int(np.nansum(steps > 0.05)),
            "steps_over_0.1": int(np.nansum(steps > 0.1)),
            "unverified": int((~ok).sum()), "flagged": flagged}


class _Entry:
    """One streamed entry: a per-target call, its answers, per-call times and flags."""

    def __init__(self, label: str, call: Any, count: int) -> None:
        self.label, self.call = label, call
        self.q = np.full((count, 7), np.nan)
        self.ns = np.zeros(count, dtype=np.int64)
        self.flagged = 0

    def run(self, targets: np.ndarray, lo: int, hi: int) -> None:
        from testbed.tasks.base import gc_paused

        clock = time.perf_counter_ns
        with gc_paused():  # as the harness times solves
            for i in range(lo, hi):
                target = targets[i]
                began = clock()
                flag = self.call(target, self.q[i])
                self.ns[i] = clock() - began
                self.flagged += flag


def _arm_angle_entries(arm: Any, start: np.ndarray, count: int) -> list[_Entry]:
    into = arm.tracker(start)
    full = arm.tracker(start)
    previous = [start.copy()]

    def step_into(target, q_out):
        into.step_into(target, q_out)
        return 0  # its flags are counted from the steps afterwards (same rule)

    def step(target, q_out):
        result = full.step(target)
        if result.q is not None:
            q_out[:] = result.q
        return int(bool(result.info.get("discontinuity", False)))

    def solve(target, q_out):
        result = arm.solve(target, previous[0])
        if result.q is not None:
            q_out[:] = result.q
            previous[0] = result.q
        return 0

    return [_Entry("arm_angle tracker.step_into", step_into, count),
            _Entry("arm_angle tracker.step", step, count),
            _Entry("arm_angle solve (Hu's rule)", solve, count)]


def _peer_entry(solver: Any, start: np.ndarray, count: int) -> _Entry:
    tracker = solver.tracker(start)

    def step(target, q_out):
        result = tracker.step(target)
        if result.q is not None:
            q_out[:] = result.q
        return int(bool(result.info.get("discontinuity", False)))

    return _Entry(f"{solver.name} tracker (warm start)", step, count)


def stream_robot(name: str, count: int, peers: tuple[str, ...]) -> dict[str, Any]:
    """The benchmark of the module docstring for one robot: its figures."""
    import solvers
    from testbed.robots import load_robot

    robot = load_robot(name)
    joints = sine_stream(robot, count)
    start, targets = joints[0], np.stack([robot.fk(q) for q in joints[1:]])
    arm = solvers.make("arm_angle", robot)
    began = time.perf_counter()
    arm.warmup()
    arm.tracker(start).step(targets[0])
    compile_s = time.perf_counter() - began
    entries = _arm_angle_entries(arm, start, count)
    for b, lo in enumerate(range(0, count, BLOCK)):
        order = entries if b % 2 == 0 else entries[::-1]
        for entry in order:
            entry.run(targets, lo, min(count, lo + BLOCK))
    rows: dict[str, dict[str, Any]] = {}
    for entry in entries:
        flags = entry.flagged
        if entry.label.endswith("step_into"):  # the same rule as step's, from its answers
            from testbed.metrics import pair_steps

            prev = np.vstack([start[None], entry.q[:-1]])
            flags = int(np.nansum(pair_steps(robot, prev, entry.q) > arm.options.jump_threshold))
        rows[entry.label] = {**_percentiles(entry.ns),
                             **_continuity(robot, targets, start, entry.q, flags)}
    from testbed.tasks.base import gc_paused

    arm.solve_trajectory(targets[:2], start, continuity="global")  # untimed: its kernels
    with gc_paused():
        began = time.perf_counter()
        planned = arm.solve_trajectory(targets, start, continuity="global")
        seconds = time.perf_counter() - began
    q = np.array([np.full(7, np.nan) if r.q is None else r.q for r in planned])
    rows["arm_angle global (whole stream)"] = {
        "mean_us": 1e6 * seconds / count, "path_lower_bound": planned[0].info.get(
            "path_lower_bound"), "optimality_gap": planned[0].info.get("optimality_gap"),
        **_continuity(robot, targets, start, q,
                      sum(bool(r.info.get("discontinuity")) for r in planned))}
    available = solvers.available()
    for peer in peers:
        if peer not in available:
            rows[f"{peer} tracker (warm start)"] = {"skipped": "not available here"}
            continue
        solver = solvers.make(peer, robot)
        solver.warmup()
        entry = _peer_entry(solver, start, count)
        entry.run(targets, 0, count)
        rows[entry.label] = {**_percentiles(entry.ns),
                             **_continuity(robot, targets, start, entry.q, entry.flagged)}
    base = rows["arm_angle solve (Hu's rule)"]
    for row in rows.values():
        if "p50_us" in row:
            row["p50_vs_solve"] = row["p50_us"] / base["p50_us"]
        if "mean_us" in row:
            row["mean_vs_solve"] = row["mean_us"] / base["mean_us"]
    dls = rows.get("pinocchio_dls tracker (warm start)", {}).get("mean_us")
    if dls:
        rows["arm_angle global (whole stream)"]["mean_vs_dls"] = \
            rows["arm_angle global (whole stream)"]["mean_us"] / dls
    generating = float(np.abs(np.diff(joints, axis=0)).max())
    return {"robot": robot.name, "source": _shown_source(name), "samples": count,
            "rate_hz": RATE,
            "generating_step_rad": generating, "compile_or_load_s": compile_s,
            "near_srs": bool(arm.near_srs), "entries": rows}


def _table(figures: dict[str, Any]) -> list[str]:
    lines = [f"### {figures['robot']} ({figures['source']}; {figures['samples']} samples at "
             f"{figures['rate_hz']:g} Hz, generating step {figures['generating_step_rad']:.4f}"
             " rad)", "",
             "| entry | p50 / p99 / p99.9 / max µs per call | mean µs | p50 ÷ solve | mean ÷ "
             "solve | largest step rad | steps > 0.05 / > 0.1 | unverified | flagged |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, r in figures["entries"].items():
        if "skipped" in r:
            lines.append(f"| {label} | {r['skipped']} | | | | | | | |")
            continue
        calls = (f"{r['p50_us']:.1f} / {r['p99_us']:.1f} / {r['p999_us']:.1f} / "
                 f"{r['max_us']:.0f}") if "p50_us" in r else "(one call for the stream)"
        extra = ""
        if r.get("path_lower_bound") is not None:
            extra = f" (certified bound {r['path_lower_bound']:.4f}, gap " \
                    f"{r['optimality_gap']:.2f}"
            if r.get("mean_vs_dls") is not None:
                extra += f"; time per sample {r['mean_vs_dls']:.3f} × DLS's mean"
            extra += ")"
        lines.append(
            f"| {label} | {calls} | {r['mean_us']:.1f} | "
            f"{r.get('p50_vs_solve', float('nan')):.2f} | {r['mean_vs_solve']:.2f} | "
            f"{r['largest_step_rad']:.4f}{extra} | {r['steps_over_0.05']} / "
            f"{r['steps_over_0.1']} | {r['unverified']} | {r['flagged']} |")
    return lines


def run_stream_bench(robots: tuple[str, ...], count: int, out: str | Path,
                     peers: tuple[str, ...] = PEERS) -> dict[str, Any]:
    """Run the benchmark for ``robots``, print and write the tables; returns the figures."""
    from testbed.metadata import system_metadata

    figures: dict[str, Any] = {"metadata": system_metadata(),
                               "load_average": list(os.getloadavg()), "robots": []}
    lines = ["# Streaming IK: one call per sample", "",
             "Generated by `ik-testbed bench --stream`; see `testbed/stream_bench.py` for the "
             "stream and the timing rule. Load average (1, 5, 15 min) at the start: "
             f"{', '.join(f'{v:.2f}' for v in figures['load_average'])}.", ""]
    for name in robots:
        result = stream_robot(name, count, peers)
        figures["robots"].append(result)
        table = _table(result)
        print("\n".join(table) + "\n", flush=True)
        lines += [*table, ""]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "stream.json").write_text(json.dumps(figures, indent=2, default=str))
    (out / "summary.md").write_text("\n".join(lines))
    print(f"wrote {out / 'stream.json'} and {out / 'summary.md'}")
    return figures
