"""``ik-testbed bench --tracking``: trajectory tracking speed and continuity side by side.

For each robot, a 1000-sample path that is the FK of a random joint-space sweep (three random
in-limit configurations, 0.002 rad per sample, so a continuous solution exists with steps that
small) is tracked from its first configuration by ``arm_angle`` in its three continuity modes
and by the numerical baselines, in one process. Every solver is treated alike
(:mod:`testbed.bench_rules`): its ``warmup()`` and one untimed call on the path first (arm_angle's
compilation is reported apart), then the best of :data:`~testbed.bench_rules.REPEATS` timed
calls, the same path and start for all, each solver at its default settings (their sources are
printed). Each sample is seeded with the previous answer, a new seed per call by construction,
so there is no shared-seed variant. Printed per solver: the whole call's best time, the median
of the repeats, the time per sample, the ratio to ``pinocchio_dls``, the largest joint step
(rad, L∞) and the samples the harness could not verify; the load average before and after.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from testbed.bench_rules import REPEATS, format_load, load_average, settings_source

SAMPLES = 1000
MODES = ("greedy", "global", "none")
BASELINES = ("pinocchio_dls", "mink")


def _path(robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(start, targets (SAMPLES, 4, 4)) of a random joint sweep with steps ≤ 0.002 rad."""
    from testbed.paths import joint_space_path, random_waypoints

    rng = np.random.default_rng(seed)
    waypoints = random_waypoints(robot.lower, robot.upper, 3, 0.05, rng)
    joints = joint_space_path(waypoints, 0.002)[: SAMPLES + 1]
    return joints[0], np.stack([robot.fk(q) for q in joints[1:]])


def _measure(entries: list[tuple[str, Any, dict]], targets: np.ndarray, start: np.ndarray
             ) -> dict[str, tuple[list[float], list]]:
    """``{label: (the REPEATS timed calls' seconds, the last call's results)}``: one untimed
    call of every entry, then REPEATS rounds in which every entry is timed once (round robin,
    so the host's drift falls on all alike)."""
    for _, solver, kwargs in entries:
        solver.solve_trajectory(targets, start, **kwargs)
    timed: dict[str, tuple[list[float], list]] = {label: ([], []) for label, _, _ in entries}
    for _ in range(REPEATS):
        for label, solver, kwargs in entries:
            began = time.perf_counter()
            results = solver.solve_trajectory(targets, start, **kwargs)
            timed[label][0].append(time.perf_counter() - began)
            timed[label] = (timed[label][0], results)
    return timed


def run_tracking_bench(robots: tuple[str, ...], out: str | Path, seed: int = 7) -> dict:
    """Run the benchmark, print the table, write ``out/tracking.json``; returns the figures."""
    import solvers
    from testbed import load_robot, verify
    from testbed.metadata import system_metadata
    from testbed.metrics import verified_steps

    names = ["arm_angle", *(b for b in BASELINES if b in solvers.available())]
    settings = {name: settings_source(name) for name in names}
    load_before = load_average()
    print(f"best of {REPEATS} after an untimed call, every solver; {format_load(load_before)}")
    figures: dict = {"metadata": system_metadata(), "samples": SAMPLES, "repeats": REPEATS,
                     "settings": settings, "robots": {}}
    for name in robots:
        robot = load_robot(name)
        start, targets = _path(robot, seed)
        rows = {}
        arm = solvers.make("arm_angle", robot)
        began = time.perf_counter()
        arm.warmup()
        for mode in MODES:  # the tracking kernels compile (or load) on first use
            arm.solve_trajectory(targets[:2], start, continuity=mode)
        compile_s = time.perf_counter() - began
        entries = [(f"arm_angle[{m}]", arm, {"continuity": m}) for m in MODES]
        for baseline_name in names[1:]:
            baseline = solvers.make(baseline_name, robot)
            baseline.warmup()
            entries.append((baseline_name, baseline, {}))
        for label, (repeats, results) in _measure(entries, targets, start).items():
            seconds = min(repeats)
            path = np.array([np.full(robot.nq, np.nan) if r.q is None else r.q
                             for r in results])
            ok = np.array([verify(robot, t, r.q).success for t, r in zip(targets, results)])
            steps = verified_steps(robot, start, path, ok)  # the harness's rule: seed step too
            failed = int((~ok).sum())
            rows[label] = {"seconds": seconds, "median_seconds": float(np.median(repeats)),
                           "repeats_seconds": repeats,
                           "us_per_sample": 1e6 * seconds / len(targets),
                           "largest_step_rad": float(np.nanmax(steps)), "unverified": failed}
        dls = rows.get("pinocchio_dls", {}).get("seconds", np.nan)
        print(f"\n{robot.name}: {len(targets)}-sample random joint sweep (generating step "
              f"0.002 rad); arm_angle compile/cache load {compile_s:.2f} s")
        print(f"{'solver':<22}{'best s':>9}{'median s':>10}{'µs/sample':>11}{'÷ DLS':>8}"
              f"{'largest step':>14}{'unverified':>12}")
        for label, r in rows.items():
            print(f"{label:<22}{r['seconds']:>9.3f}{r['median_seconds']:>10.3f}"
                  f"{r['us_per_sample']:>11.1f}{r['seconds'] / dls:>8.3f}"
                  f"{r['largest_step_rad']:>14.4f}{r['unverified']:>12d}")
        figures["robots"][robot.name] = {"compile_seconds": compile_s, "solvers": rows}
    print("settings (each solver's defaults):")
    for name, text in settings.items():
        print(f"  {name:<16}{text}")
    load_after = load_average()
    print(format_load(load_after))
    figures["load_average"] = {"before": load_before, "after": load_after}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tracking.json").write_text(json.dumps(figures, indent=2, default=str))
    print(f"\nwrote {out / 'tracking.json'}")
    return figures
