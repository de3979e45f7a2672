"""``ik-testbed bench``: arm_angle against the baselines in one run, through the same runner.

Every solver gets the same treatment (:mod:`testbed.bench_rules`): the same random reachable
targets, solved once each under both seed policies side by side (``shared``: the mid-range
configuration for every call; ``random``: a new configuration within the limits per call, the
same seeds for every solver), in both timing modes (blocked: a solver's solves back to back;
interleaved: the solvers take turns per target), each solver at its default settings (where
they come from is printed). Printed: the median and p95 per-solve time of every solver, the
ratios against ``arm_angle`` in the same policy and mode, the verified share, the one-time
set-up (compile) cost, and the throughput of ``arm_angle``'s compiled ``solve_batch`` under
both seed policies (best of :data:`~testbed.bench_rules.REPEATS`; the other solvers'
``solve_batch`` is a loop over ``solve``, whose per-call times are the table). Figures go to
``bench.json`` and the run directory's summary. ``overhead=True`` instead times every peer's
wrapper against its bare library call (:mod:`testbed.overhead`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from testbed.bench_rules import (
    REPEATS,
    SEED_POLICIES,
    format_load,
    load_average,
    policy_seeds,
    settings_source,
)
from testbed.config import ExperimentConfig
from testbed.report import summarize, write_report
from testbed.results import Results
from testbed.runner import run_experiment

BENCH_SOLVERS = ("arm_angle", "pinocchio_dls", "mink")
TASK_POLICIES = {"shared_seed": "shared", "random_seed": "random"}
"""The benchmark's tasks (names in the run directory) and their seed policies."""
RUNNER_POLICY = {"shared": "neutral", "random": "random"}
"""The ``random_poses`` task's ``seed_policy`` of each seed policy."""


def bench_config(robot: str, n: int, solver_names: list[str]) -> ExperimentConfig:
    """The benchmark's experiment: ``n`` random reachable targets on ``robot``, one
    ``random_poses`` task per seed policy (the same targets: same experiment seed), blocked
    and interleaved timing, one repetition, every solver at its defaults."""
    return ExperimentConfig.model_validate({
        "name": "bench", "description": f"ik-testbed bench: {n} random {robot} targets, shared "
        "and random seeds, blocked and interleaved timing", "robots": [robot],
        "baseline": "arm_angle", "timing": ["blocked", "interleaved"], "chunk_size": max(n, 1),
        "solvers": [{"name": s} for s in solver_names],
        "tasks": [{"kind": "random_poses", "name": task, "n": n,
                   "seed_policy": RUNNER_POLICY[policy]}
                  for task, policy in TASK_POLICIES.items()],
    })


def _per_solve_table(summary: Any) -> dict[str, dict]:
    """``{solver: {policy: {mode: figures}}}`` from the run's summary, with the ratios to
    ``arm_angle`` in the same policy and mode."""
    rows: dict[str, dict] = {}
    for (task, mode), part in summary.groupby(["task", "timing_mode"], sort=False):
        by = part.set_index("variant")
        ref = by.loc["arm_angle"]
        for variant, r in by.iterrows():
            rows.setdefault(variant, {}).setdefault(TASK_POLICIES[task], {})[mode] = {
                "median_us": float(r.median_us), "p95_us": float(r.p95_us),
                "verified_pct": float(r.verified_pct),
                "median_vs_arm_angle": float(r.median_us / ref.median_us),
                "p95_vs_arm_angle": float(r.p95_us / ref.p95_us)}
    return rows


def _print_per_solve(rows: dict[str, dict]) -> None:
    head = "".join(f"{f'{p}: verified / median / p95 µs':>36}{'× arm_angle':>13}"
                   for p in SEED_POLICIES)
    print(f"{'solver':<16}{'mode':<13}{head}")
    for variant, policies in rows.items():
        for mode in ("blocked", "interleaved"):
            cells = ""
            for policy in SEED_POLICIES:
                r = policies.get(policy, {}).get(mode)
                if r is None:
                    cells += f"{'-':>36}{'-':>13}"
                    continue
                cells += (f"{r['verified_pct']:>15.2f}% {r['median_us']:>9.1f} "
                          f"{r['p95_us']:>9.1f}{r['median_vs_arm_angle']:>13.1f}")
            print(f"{variant:<16}{mode:<13}{cells}")


def _batch_rates(robot_model: Any, batch: int) -> dict[str, float]:
    """arm_angle's ``solve_batch`` throughput (targets/s) per seed policy, best of REPEATS."""
    import numba

    import solvers
    from testbed import random_reachable_targets

    solver = solvers.make("arm_angle", robot_model)
    solver.warmup()
    targets, _ = random_reachable_targets(robot_model, min(batch, 10_000), seed=1)
    targets = np.ascontiguousarray(np.resize(targets, (batch, 4, 4)))
    rates = {}
    for policy, label in SEED_POLICIES.items():
        seeds = policy_seeds(robot_model, batch, policy)
        solver.solve_batch(targets[:1], seeds[:1])  # untimed warm-up, as for every figure
        best = np.inf
        for _ in range(REPEATS):
            start = time.perf_counter()
            _, status = solver.solve_batch(targets, seeds)
            best = min(best, time.perf_counter() - start)
        rates[policy] = batch / best
        print(f"arm_angle solve_batch: {batch} targets in {best * 1e3:.1f} ms = "
              f"{rates[policy] / 1e6:.2f} M targets/s (best of {REPEATS}, "
              f"{numba.get_num_threads()} threads, {label}), solved "
              f"{100 * np.mean(status == 0):.2f}%")
    return rates


def run_bench(robot: str, n: int, batch: int, out: str | Path, overhead: bool = False) -> dict:
    """Run the benchmark and print the figures side by side; returns them as a dict.

    With ``overhead``, run the wrapper-vs-bare-library timing of the peers instead
    (``n`` targets, figures in ``out/overhead.json``)."""
    if overhead:
        from testbed.overhead import run_overhead

        return run_overhead(robot, n, out)
    import solvers
    from testbed import load_robot

    load_before = load_average()
    names = [s for s in BENCH_SOLVERS if s in solvers.available()]
    config = bench_config(robot, n, names)
    out = Path(out)
    run_experiment(config, out, json.dumps(config.model_dump()), "bench", progress=True,
                   force=True)
    write_report(out)
    results = Results.read(out)
    meta = results.meta
    summary = summarize(results.frame, meta["time_budget_s"], None)
    rows = _per_solve_table(summary)
    print(f"\n{n} random reachable {robot} targets, each solved once per seed policy (shared: "
          f"{SEED_POLICIES['shared']}; random: {SEED_POLICIES['random']}), single thread "
          f"({meta['cpu_model']}, {meta['cpu_count']} cores); blocked: a solver's solves back "
          "to back; interleaved: the solvers take turns per target")
    _print_per_solve(rows)
    setup = meta["setup_seconds"][robot]
    print("set-up incl. compile/cache load (s): " + ", ".join(
        f"{k} {v:.3g}" for k, v in setup.items() if isinstance(v, float)))
    settings = {name: settings_source(name) for name in names}
    print("settings (each solver's defaults):")
    for name, text in settings.items():
        print(f"  {name:<16}{text}")
    rates = _batch_rates(load_robot(robot), batch)
    load_after = load_average()
    print(format_load(load_after))
    result = {"per_solve": rows, "seed_policies": SEED_POLICIES, "setup_seconds": setup,
              "settings": settings,
              "batch_targets_per_s": rates["shared"],
              "batch_targets_per_s_random_seeds": rates["random"],
              "batch_size": batch, "batch_repeats": REPEATS,
              "load_average": {"before": load_before, "after": load_after}}
    (out / "bench.json").write_text(json.dumps(result, indent=2))
    return result
