"""Task kind ``self_motion``: null-space sweeps of the arm angle with the end effector fixed."""

from __future__ import annotations

import time
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
import pandas as pd
from pydantic import Field, model_validator

from testbed.metrics import joint_steps
from testbed.robots import Robot
from testbed.tasks.base import (
    MAX_TARGETS,
    Count,
    Name,
    RunContext,
    TaskInstance,
    TaskKind,
    TaskSpec,
)
from testbed.tasks.reachability import all_reachable
from testbed.tasks.streams import uniform_rows


class SelfMotionSpec(TaskSpec):
    """For ``n`` random reachable targets, a sweep of ``n_psi`` arm angles over [−π, π]
    (solvers with a ``self_motion(target, psis)`` method; others get ``not_supported``)."""

    kind: Literal["self_motion"]
    name: Name = "self_motion"
    n: Count = Field(5, description="targets swept")
    n_psi: Annotated[int, Field(ge=2, le=MAX_TARGETS)] = Field(
        721, description="arm angles per sweep, evenly spaced over [−π, π]")

    @model_validator(mode="after")
    def _bounded(self) -> SelfMotionSpec:
        if self.n * self.n_psi > MAX_TARGETS:
            raise ValueError(f"n × n_psi = {self.n * self.n_psi} exceeds {MAX_TARGETS} sweep "
                             "points")
        return self


class SelfMotion(TaskKind):
    """Self-motion: every ψ of a sweep is one row (its q verified against the fixed target)."""

    kind = "self_motion"
    Spec = SelfMotionSpec
    title = "Self-motion (null-space sweeps)"
    summary_columns: ClassVar[list[str]] = [
        "robot", "variant", "clock", "task", "n", "feasible_pct", "verified_pct", "drift_max_m",
        "drift_rot_max_rad", "max_step_rad", "sweep_us"]

    def build(self, robot: Robot, spec: Any, seed: int) -> TaskInstance:
        return self.build_chunk(robot, spec, seed, (0, spec.n))

    def build_chunk(self, robot: Robot, spec: Any, seed: int, span: tuple[int, int]
                    ) -> TaskInstance:
        """Targets ``span`` only (rows of the seeded uniform draw of
        :func:`testbed.tasks.streams.uniform_rows`, as :meth:`build` makes them)."""
        from testbed.verify_batch import fk_rows

        lo, hi = span
        qs = uniform_rows(seed, robot.lower, robot.upper, lo, hi)
        targets = fk_rows(robot, qs) if hi > lo else np.zeros((0, 4, 4))
        return TaskInstance(spec.name, self.kind, targets, seed,
                            extra={"psis": np.linspace(-np.pi, np.pi, spec.n_psi)},
                            reachability=all_reachable(hi - lo), offset=lo)

    def chunks(self, spec: Any, chunk_size: int) -> list[tuple[int, int]]:
        per = max(1, chunk_size // spec.n_psi)  # chunk_size counts sweep points
        n = spec.n
        return [(i, min(i + per, n)) for i in range(0, n, per)]

    def run(self, solver: Any, inst: TaskInstance, span: tuple[int, int], ctx: RunContext
            ) -> dict[str, Any]:
        psis = inst.extra["psis"]
        lo, hi = span
        m = len(psis)
        index = np.repeat(np.arange(lo, hi), m)
        if not hasattr(solver, "self_motion"):
            n = len(index)
            return {"index": index, "sample": np.tile(np.arange(m), hi - lo),
                    "psi": np.tile(psis, hi - lo), "status": ["not_supported"] * n,
                    "claimed_success": np.zeros(n, bool), "q": np.full((n, solver.robot.nq),
                                                                       np.nan),
                    "message": ["solver has no self_motion"] * n, "_targets": index}
        solver.self_motion(inst.targets[lo], psis[:2])  # warm-up
        paths, times = [], []
        for i in range(lo, hi):
            start = time.perf_counter_ns()
            paths.append(np.asarray(solver.self_motion(inst.targets[i], psis), dtype=float))
            times.append(time.perf_counter_ns() - start)
        q = np.concatenate(paths)
        feasible = np.all(np.isfinite(q), axis=1)
        steps = np.concatenate([np.concatenate([[np.nan], joint_steps(solver.robot, p)])
                                for p in paths])
        return {"index": index, "sample": np.tile(np.arange(m), hi - lo),
                "psi": np.tile(psis, hi - lo), "q": q,
                "status": np.where(feasible, "solved", "infeasible_psi").tolist(),
                "claimed_success": feasible, "time_ns": np.repeat(np.asarray(times) // m, m),
                "step_jump": steps, "message": [""] * len(q), "_targets": index}

    def verified_counts(self, group: pd.DataFrame, budget: float) -> tuple[int, int]:
        """Verified ψ samples over the feasible ones (no time budget: a sweep is one call)."""
        feasible = (group["status"] == "solved").to_numpy()
        verified = group["verified"].fillna(False).to_numpy(dtype=bool)
        return int((verified & feasible).sum()), int(feasible.sum())

    def summarize(self, group: pd.DataFrame, budget: float) -> dict[str, Any]:
        feasible = (group["status"] == "solved").to_numpy()
        verified = group["verified"].to_numpy(dtype=bool)
        return {"n": int(group["index"].nunique()), "feasible_pct": 100 * feasible.mean(),
                "verified_pct": 100 * verified[feasible].mean() if feasible.any() else np.nan,
                "drift_max_m": group.loc[feasible, "position_error"].max(),
                "drift_rot_max_rad": group.loc[feasible, "rotation_error"].max(),
                "max_step_rad": group["step_jump"].max(),
                "sweep_us": group.groupby("index")["time_ns"].sum().median() / 1e3}
