"""``ik-testbed bench``: arm_angle against the baselines in one run, through the same runner.

Prints the median and p95 per-solve time of every solver on random reachable targets (seed =
mid-range configuration), the ratios against ``arm_angle``, the one-time set-up (compile) cost,
and the throughput of ``solve_batch``. Figures go to the run directory's summary as well.
``overhead=True`` instead times every peer's wrapper against its bare library call
(:mod:`testbed.overhead`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from testbed.config import ExperimentConfig
from testbed.report import summarize, write_report
from testbed.results import Results
from testbed.runner import run_experiment

BENCH_SOLVERS = ("arm_angle", "pinocchio_dls", "mink")


def run_bench(robot: str, n: int, batch: int, out: str | Path, overhead: bool = False) -> dict:
    """Run the benchmark and print the figures side by side; returns them as a dict.

    With ``overhead``, run the wrapper-vs-bare-library timing of the peers instead
    (``n`` targets, figures in ``out/overhead.json``)."""
    if overhead:
        from testbed.overhead import run_overhead

        return run_overhead(robot, n, out)
    import solvers
    from testbed import load_robot, random_reachable_targets

    config = ExperimentConfig.model_validate({
        "name": "bench", "description": f"ik-testbed bench: {n} random {robot} targets, "
        "blocked and interleaved timing", "robots": [robot], "baseline": "arm_angle",
        "timing": ["blocked", "interleaved"], "chunk_size": max(n, 1),
        "solvers": [{"name": s} for s in BENCH_SOLVERS if s in solvers.available()],
        "tasks": [{"kind": "random_poses", "name": "random_poses", "n": n}],
    })
    out = Path(out)
    run_experiment(config, out, json.dumps(config.model_dump()), "bench", progress=True,
                   force=True)
    write_report(out)
    results = Results.read(out)
    meta = results.meta
    summary = summarize(results.frame, meta["time_budget_s"], None)
    rows: dict[str, dict] = {}
    print(f"\n{n} random reachable {robot} targets, seed = mid-range q, single thread "
          f"({meta['cpu_model']}, {meta['cpu_count']} cores); blocked: a solver's solves back "
          "to back; interleaved: the solvers take turns per target")
    print(f"{'solver':<16}{'mode':<13}{'verified':>10}{'median µs':>12}{'p95 µs':>12}"
          f"{'median ×':>11}{'p95 ×':>9}")
    for mode, part in summary.groupby("timing_mode", sort=False):
        by = part.set_index("variant")
        ref = by.loc["arm_angle"]
        for variant, r in by.iterrows():
            rows.setdefault(variant, {})[mode] = {
                "median_us": float(r.median_us), "p95_us": float(r.p95_us),
                "verified_pct": float(r.verified_pct)}
            print(f"{variant:<16}{mode:<13}{r.verified_pct:>9.2f}%{r.median_us:>12.1f}"
                  f"{r.p95_us:>12.1f}{r.median_us / ref.median_us:>11.1f}"
                  f"{r.p95_us / ref.p95_us:>9.1f}")
    setup = meta["setup_seconds"][robot]
    print("set-up incl. compile/cache load (s): " + ", ".join(
        f"{k} {v:.3g}" for k, v in setup.items() if isinstance(v, float)))

    robot_model = load_robot(robot)
    solver = solvers.make("arm_angle", robot_model)
    solver.warmup()
    targets, _ = random_reachable_targets(robot_model, min(batch, 10_000), seed=1)
    targets = np.ascontiguousarray(np.resize(targets, (batch, 4, 4)))
    rng = np.random.default_rng(2)
    seed_sets = {"shared mid-range seed": np.tile(robot_model.neutral, (batch, 1)),
                 "a random seed per target": rng.uniform(robot_model.lower, robot_model.upper,
                                                         size=(batch, robot_model.nq))}
    import numba

    rates = {}
    for label, seeds in seed_sets.items():
        best = np.inf
        for _ in range(3):
            start = time.perf_counter()
            _, status = solver.solve_batch(targets, seeds)
            best = min(best, time.perf_counter() - start)
        rates[label] = batch / best
        print(f"solve_batch: {batch} targets in {best * 1e3:.1f} ms = "
              f"{rates[label] / 1e6:.2f} M targets/s (best of 3, {numba.get_num_threads()} "
              f"threads, {label}), solved {100 * np.mean(status == 0):.2f}%")
    result = {"per_solve": rows, "setup_seconds": setup,
              "batch_targets_per_s": rates["shared mid-range seed"],
              "batch_targets_per_s_random_seeds": rates["a random seed per target"],
              "batch_size": batch}
    (out / "bench.json").write_text(json.dumps(result, indent=2))
    return result
