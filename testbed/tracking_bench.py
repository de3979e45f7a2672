"""``ik-testbed bench --tracking``: trajectory tracking speed and continuity side by side.

For each robot, a 1000-sample path that is the FK of a random joint-space sweep (three random
in-limit configurations, 0.002 rad per sample, so a continuous solution exists with steps that
small) is tracked from its first configuration by ``arm_angle`` in its three continuity modes
and by the numerical baselines, in one process. Printed per solver: the whole call's time, the
time per sample, the ratio to ``pinocchio_dls``, the largest joint step (rad, L∞) and the
samples the harness could not verify. ``arm_angle``'s modes are timed best of 3 after a warm-up
(their compilation is reported apart); the baselines once.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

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


def _measure(solver, targets, start, repeats: int, **kwargs) -> tuple[float, list]:
    best, results = np.inf, []
    for _ in range(repeats):
        began = time.perf_counter()
        results = solver.solve_trajectory(targets, start, **kwargs)
        best = min(best, time.perf_counter() - began)
    return best, results


def run_tracking_bench(robots: tuple[str, ...], out: str | Path, seed: int = 7) -> dict:
    """Run the benchmark, print the table, write ``out/tracking.json``; returns the figures."""
    import solvers
    from testbed import load_robot, verify
    from testbed.metadata import system_metadata
    from testbed.metrics import verified_steps

    figures: dict = {"metadata": system_metadata(), "samples": SAMPLES, "robots": {}}
    for name in robots:
        robot = load_robot(name)
        start, targets = _path(robot, seed)
        rows = {}
        arm = solvers.make("arm_angle", robot)
        began = time.perf_counter()
        arm.warmup()
        compile_s = time.perf_counter() - began
        entries = [(f"arm_angle[{m}]", arm, {"continuity": m}, 3) for m in MODES]
        entries += [(b, solvers.make(b, robot), {}, 1) for b in BASELINES
                    if b in solvers.available()]
        for label, solver, kwargs, repeats in entries:
            seconds, results = _measure(solver, targets, start, repeats, **kwargs)
            path = np.array([np.full(robot.nq, np.nan) if r.q is None else r.q
                             for r in results])
            ok = np.array([verify(robot, t, r.q).success for t, r in zip(targets, results)])
            steps = verified_steps(robot, start, path, ok)  # the harness's rule: seed step too
            failed = int((~ok).sum())
            rows[label] = {"seconds": seconds, "us_per_sample": 1e6 * seconds / len(targets),
                           "largest_step_rad": float(np.nanmax(steps)), "unverified": failed}
        dls = rows.get("pinocchio_dls", {}).get("seconds", np.nan)
        print(f"\n{robot.name}: {len(targets)}-sample random joint sweep (generating step "
              f"0.002 rad); arm_angle compile/cache load {compile_s:.2f} s")
        print(f"{'solver':<22}{'total s':>9}{'µs/sample':>11}{'÷ DLS':>8}{'largest step':>14}"
              f"{'unverified':>12}")
        for label, r in rows.items():
            print(f"{label:<22}{r['seconds']:>9.3f}{r['us_per_sample']:>11.1f}"
                  f"{r['seconds'] / dls:>8.3f}{r['largest_step_rad']:>14.4f}"
                  f"{r['unverified']:>12d}")
        figures["robots"][robot.name] = {"compile_seconds": compile_s, "solvers": rows}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tracking.json").write_text(json.dumps(figures, indent=2, default=str))
    print(f"\nwrote {out / 'tracking.json'}")
    return figures
