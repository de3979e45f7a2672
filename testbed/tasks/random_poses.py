"""Task kind ``random_poses``: random reachable targets, each solved from one initial guess."""

from __future__ import annotations

import time
from typing import Any, ClassVar, Literal

import numpy as np
import pandas as pd
from pydantic import Field

from testbed.robots import Robot
from testbed.tasks.base import (
    Count,
    Name,
    RunContext,
    TaskInstance,
    TaskKind,
    TaskSpec,
    budget_kwargs,
    gc_paused,
    timed_call,
)
from testbed.tasks.common import result_columns, success_stats, time_stats
from testbed.tasks.reachability import all_reachable
from testbed.tasks.streams import normal_rows, uniform_rows


class RandomPosesSpec(TaskSpec):
    """``n`` targets: the FK of q drawn uniformly within the limits (so each is reachable);
    each solved from an initial guess chosen by ``seed_policy``: ``neutral`` (mid-range q),
    ``random`` (uniform within the limits), ``near`` (the generating q plus Gaussian noise of
    ``sigma`` rad, clipped to the limits)."""

    kind: Literal["random_poses"]
    name: Name = "random_poses"
    n: Count = Field(1000, description="number of targets")
    seed_policy: Literal["neutral", "random", "near"] = Field(
        "neutral", description="initial guess of every solve")
    sigma: float = Field(0.1, ge=0.0, le=10.0, description="rad; noise of the 'near' policy")


class RandomPoses(TaskKind):
    """Random reachable poses: every solve timed alone, verified after the block."""

    kind = "random_poses"
    Spec = RandomPosesSpec
    title = "Random reachable poses"
    interleavable = True
    summary_columns: ClassVar[list[str]] = [
        "robot", "variant", "clock", "task", "timing_mode", "n", "claimed_pct", "verified_pct",
        "verified_spread", "false_successes", "over_budget", "median_us", "p95_us", "p99_us",
        "spread_us", "sgm_us", "ratio_vs_baseline", "margin_median", "margin_min"]

    def build(self, robot: Robot, spec: Any, seed: int) -> TaskInstance:
        return self.build_chunk(robot, spec, seed, (0, spec.n))

    def build_chunk(self, robot: Robot, spec: Any, seed: int, span: tuple[int, int]
                    ) -> TaskInstance:
        """Targets ``span`` only: target i is the FK of row i of
        ``default_rng(seed).uniform(lower, upper, (n, nq))`` and its ``random`` seed row i of
        the same draw from ``default_rng([seed, 1])`` (:func:`testbed.tasks.streams.
        uniform_rows`: equal to the whole draw's rows bit for bit); the ``near`` policy adds
        Gaussian noise of ``sigma`` made per row (:func:`testbed.tasks.streams.
        normal_rows`, stream ``[seed, 2]``) to the generating q, clipped to the limits. A
        subclass that overrides :meth:`build` only (a plugin kind built on this one) gets its
        whole task from it, as :meth:`TaskKind.build_chunk` does by default."""
        from testbed.verify_batch import fk_rows

        if type(self).build is not RandomPoses.build:  # a subclass with targets of its own
            return self.build(robot, spec, seed)  # the whole task (the default's contract)
        lo, hi = span
        qs = uniform_rows(seed, robot.lower, robot.upper, lo, hi)
        targets = fk_rows(robot, qs) if hi > lo else np.zeros((0, 4, 4))
        if spec.seed_policy == "neutral":
            seeds = np.tile(robot.neutral, (hi - lo, 1))
        elif spec.seed_policy == "random":
            seeds = uniform_rows([seed, 1], robot.lower, robot.upper, lo, hi)
        else:
            noise = normal_rows([seed, 2], spec.sigma, robot.nq, lo, hi)
            seeds = np.clip(qs + noise, robot.lower, robot.upper)
        return TaskInstance(spec.name, self.kind, targets, seed, seeds=seeds,
                            reachability=all_reachable(hi - lo), offset=lo)

    def run(self, solver: Any, inst: TaskInstance, span: tuple[int, int], ctx: RunContext
            ) -> dict[str, Any]:
        lo, hi = span
        kwargs = budget_kwargs(solver, ctx.time_budget)
        targets, seeds = inst.targets[lo:hi], inst.seeds[lo:hi]
        timed_call(solver.solve, targets[0], seeds[0], **kwargs)  # untimed warm-up
        n = len(targets)
        results: list[Any] = [None] * n
        errors = [""] * n
        times = np.empty(n, dtype=np.int64)
        solve, clock = solver.solve, time.perf_counter_ns
        with gc_paused():
            for i in range(n):  # timed_call inlined: the harness's own cost per solve
                start = clock()
                try:
                    results[i] = solve(targets[i], seeds[i], **kwargs)
                except Exception as exc:  # recorded, the run goes on
                    errors[i] = f"{type(exc).__name__}: {exc}"
                times[i] = clock() - start
        cols = result_columns(solver.robot.nq, results, errors, times)
        cols["seed_q"] = seeds
        return cols

    def run_interleaved(self, solvers: list[tuple[str, Any]], inst: TaskInstance,
                        span: tuple[int, int], ctx: RunContext) -> dict[str, dict[str, Any]]:
        """The variants take turns target by target (the order rotating per target), each
        solve timed alone: the latency a planner sees when IK calls are spread among other
        work that evicts the solver's data and code from the caches."""
        lo, hi = span
        per = {v: [] for v, _ in solvers}
        kwargs = {v: budget_kwargs(s, ctx.time_budget) for v, s in solvers}
        for variant, solver in solvers:  # untimed warm-up of each
            timed_call(solver.solve, inst.targets[lo], inst.seeds[lo], **kwargs[variant])
        k = len(solvers)
        with gc_paused():
            for i in range(lo, hi):
                shift = i % k
                for variant, solver in solvers[shift:] + solvers[:shift]:
                    per[variant].append(timed_call(solver.solve, inst.targets[i],
                                                   inst.seeds[i], **kwargs[variant]))
        out = {}
        for variant, solver in solvers:
            results, times, errors = zip(*per[variant])
            cols = result_columns(solver.robot.nq, results, errors, times)
            cols["seed_q"] = inst.seeds[lo:hi]
            out[variant] = cols
        return out

    def summarize(self, group: pd.DataFrame, budget: float) -> dict[str, Any]:
        row = success_stats(group, budget)
        row.update(time_stats(group, budget))
        reps = group.groupby("repetition")["time_ns"].median() / 1e3
        if len(reps) > 1:  # median of the repetitions' medians, with their min-max
            row["median_us"] = float(reps.median())
            row["median_min_us"], row["median_max_us"] = float(reps.min()), float(reps.max())
            row["spread_us"] = f"{reps.min():.3g}-{reps.max():.3g}"
        margins = group.loc[group["verified"].to_numpy(dtype=bool), "margin"]
        row.update(margin_median=margins.median(), margin_min=margins.min())
        return row
