"""The experiment runner: every (robot, solver variant, task) of a config, timed and verified.

Timing rule: the harness times each ``solve`` call alone with ``perf_counter_ns``; each solver
variant runs its solves of a task as one consecutive block after an untimed warm-up solve, and
the order of the blocks rotates between repetitions. Within a block the solves run back to
back with Python's garbage collector paused (as ``timeit`` does), and every answer is verified
after the block, so the harness's own work neither runs inside a timed call nor evicts the
solver from the caches between calls. Construction and compilation (JIT) are timed separately
(``setup_seconds`` in the metadata). BLAS and OpenMP run single-threaded.

Every metric comes from the returned q and the robot model (:func:`testbed.verify.verify`,
:mod:`testbed.metrics`), never from the solver's claim.
"""

from __future__ import annotations

import gc
import json
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from threadpoolctl import threadpool_info, threadpool_limits

import solvers
from testbed.config import ExperimentConfig, RandomPosesTask, SelfMotionTask, TrajectoryTask
from testbed.errors import TestbedError
from testbed.metadata import system_metadata
from testbed.metrics import elbow_steps, joint_steps, limit_margin
from testbed.paths import (
    arc_path,
    circle_path,
    joint_space_path,
    line_path,
    random_waypoints,
)
from testbed.poses import wrap_angle
from testbed.robots import Robot, load_robot
from testbed.targets import random_reachable_targets
from testbed.verify import TOLERANCES, Tolerance, verify


@dataclass
class TaskInstance:
    """A task made concrete for one robot: targets and seeds (or the start of a path)."""

    name: str
    kind: str
    targets: NDArray[np.float64]
    seeds: NDArray[np.float64] | None = None  # random poses: one per target
    start: NDArray[np.float64] | None = None  # trajectories: the first seed
    psis: NDArray[np.float64] | None = None  # self-motion sweep
    reference: NDArray[np.float64] | None = None  # trajectories: the generating joint path
    jump_threshold: float = 0.1
    extra: dict[str, Any] = field(default_factory=dict)


def _task_seed(base: int, robot: str, task: str) -> int:
    return int(np.random.SeedSequence([base, *map(ord, robot + "/" + task)]).generate_state(1)[0])


def _arm_angle_helper(robot: Robot):
    """A geometric arm-angle evaluator for S-R-S robots (None otherwise)."""
    try:
        return solvers.make("arm_angle", robot)
    except TestbedError:
        return None


def build_task(robot: Robot, task: Any, base_seed: int) -> TaskInstance:
    """Make a configured task concrete for ``robot`` (deterministic from ``base_seed``)."""
    seed = _task_seed(base_seed, robot.name, task.name)
    rng = np.random.default_rng([seed, 1])  # a stream independent of the targets' generator
    if isinstance(task, RandomPosesTask):
        targets, qs = random_reachable_targets(robot, task.n, seed)
        if task.seed_policy == "neutral":
            seeds = np.tile(robot.neutral, (task.n, 1))
        elif task.seed_policy == "random":
            seeds = robot.random_q(rng, task.n)
        else:
            seeds = np.clip(qs + rng.normal(0.0, task.sigma, qs.shape), robot.lower, robot.upper)
        return TaskInstance(task.name, task.kind, targets, seeds=seeds)
    if isinstance(task, SelfMotionTask):
        targets, _ = random_reachable_targets(robot, task.n, seed)
        psis = np.linspace(-np.pi, np.pi, task.n_psi)
        return TaskInstance(task.name, task.kind, targets, psis=psis)
    assert isinstance(task, TrajectoryTask)
    if task.path in ("joints", "random_joints"):
        return _joint_path_task(robot, task, rng)
    start_q = robot.check_q(task.start_q, "start_q") if task.start_q is not None else \
        robot.random_q(rng) * 0.5 + robot.neutral * 0.5
    start_pose = robot.fk(start_q)
    if task.path == "circle":
        targets = circle_path(start_pose, task.radius, task.plane, task.n)
    elif task.path == "line":
        targets = line_path(start_pose, np.asarray(task.displacement), task.n,
                            task.acceleration_fraction)
    else:
        r0 = np.asarray(task.start_rotation) if task.start_rotation else start_pose[:3, :3]
        r1 = np.asarray(task.end_rotation) if task.end_rotation else r0
        targets = arc_path(np.asarray(task.points), r0, r1, task.n, task.acceleration_fraction)
    start = start_q
    if task.initial_psi is not None:
        helper = _arm_angle_helper(robot)
        if helper is None:
            raise TestbedError(f"task {task.name}: initial_psi needs an S-R-S robot")
        branch = tuple(task.initial_branch) if task.initial_branch else helper.branch_of(start_q)
        start = dict(helper.branches(targets[0], task.initial_psi, labels=True))[branch]
    return TaskInstance(task.name, task.kind, targets, start=start,
                        jump_threshold=task.jump_threshold)


def _joint_path_task(robot: Robot, task: TrajectoryTask, rng: np.random.Generator
                     ) -> TaskInstance:
    """Targets = FK of a joint path sampled at ``max_step`` (a continuous in-limits solution
    exists by construction): through ``waypoints``, or ``waypoint_count`` random in-limit
    configurations (limits shrunk by ``margin``). The first waypoint is the start."""
    if task.path == "joints":
        points = np.asarray(task.waypoints, dtype=np.float64)
    else:
        points = random_waypoints(robot.lower, robot.upper, task.waypoint_count, task.margin,
                                  rng)
    reference = joint_space_path(points, task.max_step)
    targets = np.stack([robot.fk(q) for q in reference[1:]])
    return TaskInstance(task.name, task.kind, targets, start=reference[0],
                        reference=reference[1:], jump_threshold=task.jump_threshold)


def _row(robot: Robot, variant: str, solver_name: str, inst: TaskInstance, rep: int, index: int,
         target: NDArray, result, elapsed_ns: int, tol: Tolerance, error: str = "") -> dict:
    q = None if result is None else result.q
    verdict = verify(robot, target, q, tol)
    margin, fraction = limit_margin(robot, q) if verdict.limit_violation < np.inf and \
        q is not None else (np.nan, np.nan)
    return {
        "robot": robot.name, "variant": variant, "solver": solver_name, "task": inst.name,
        "task_kind": inst.kind, "repetition": rep, "index": index,
        "status": "error" if result is None else result.status.value,
        "claimed_success": bool(result is not None and result.success),
        "verified": verdict.success, "position_error": verdict.position_error,
        "rotation_error": verdict.rotation_error, "limit_violation": verdict.limit_violation,
        "time_ns": elapsed_ns, "iterations": 0 if result is None else result.iterations,
        "margin": margin, "margin_fraction": fraction,
        "q": None if q is None else [float(v) for v in q],
        "message": error or ("" if result is None else result.message),
    }


def _timed_solve(solver, target, seed):
    start = time.perf_counter_ns()
    try:
        result = solver.solve(target, seed)
        error = ""
    except Exception as exc:  # a solver that raises is recorded, the run goes on
        result, error = None, f"{type(exc).__name__}: {exc}"
    return result, time.perf_counter_ns() - start, error


def _warm(solver, target, seed) -> None:
    """One untimed solve before a block; an exception here is left to the timed solves."""
    try:
        solver.solve(target, seed)
    except Exception:
        pass


@contextmanager
def _gc_paused():
    """Pause Python's garbage collector for a block of timed solves (as ``timeit`` does)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _verified_rows(solver, variant, inst, rep, tol, tick, timed) -> list[dict]:
    """One row per timed solve ``(result, elapsed, error)``, verified after the block."""
    rows = []
    for i, (target, (result, elapsed, error)) in enumerate(zip(inst.targets, timed)):
        rows.append(_row(solver.robot, variant, solver.name, inst, rep, i, target, result,
                         elapsed, tol, error))
        tick()
    return rows


def _run_random(solver, variant, inst, rep, tol, tick) -> list[dict]:
    """Random poses: every solve timed alone, back to back, verified after the block."""
    _warm(solver, inst.targets[0], inst.seeds[0])
    with _gc_paused():
        timed = [_timed_solve(solver, target, seed)
                 for target, seed in zip(inst.targets, inst.seeds)]
    return _verified_rows(solver, variant, inst, rep, tol, tick, timed)


def _run_trajectory(solver, variant, inst, rep, tol, tick, helper) -> list[dict]:
    """A trajectory solved by ``solver.solve_trajectory`` (each solver's own tracking: the
    base class warm-starts every target from the previous answer; arm_angle applies its
    ``continuity`` mode), timed as one call: each row's time is the call's time / n."""
    robot = solver.robot
    count = len(inst.targets)
    try:
        solver.solve_trajectory(inst.targets[:2], inst.start)  # warm-up, untimed
    except Exception:
        pass
    with _gc_paused():
        start = time.perf_counter_ns()
        try:
            results, error = solver.solve_trajectory(inst.targets, inst.start), ""
        except Exception as exc:  # a solver that raises is recorded, the run goes on
            results, error = [None] * count, f"{type(exc).__name__}: {exc}"
        elapsed = time.perf_counter_ns() - start
    timed = [(r, elapsed // count, error) for r in results]
    rows = _verified_rows(solver, variant, inst, rep, tol, tick, timed)
    path = np.asarray([np.full(robot.nq, np.nan) if r is None or r.q is None else r.q
                       for r in results])
    jumps = np.concatenate([[np.nan], joint_steps(robot, path)])
    elbow = np.concatenate([[np.nan], elbow_steps(robot, path)])
    if inst.reference is not None:
        reference = np.concatenate([[np.nan], joint_steps(robot, inst.reference)])
    else:
        reference = np.full(count, np.nan)
    if helper is not None:
        psi = np.array([helper.arm_angle(q) if np.all(np.isfinite(q)) else np.nan for q in path])
        dpsi = np.concatenate([[np.nan], wrap_angle(np.diff(psi))])
    else:
        psi = dpsi = np.full(count, np.nan)
    for row, result, jump, el, p, d, ref in zip(rows, results, jumps, elbow, psi, dpsi,
                                                reference):
        info = {} if result is None else result.info
        row.update(step_jump=jump, elbow_step=el, psi=p, psi_step=d, reference_step=ref,
                   jump_exceeds=bool(jump > inst.jump_threshold),
                   claimed_discontinuity=bool(info.get("discontinuity", False)),
                   min_step=float(info.get("min_step", np.nan)))
    return rows


def _run_self_motion(solver, variant, inst, rep, tol, tick) -> list[dict]:
    robot = solver.robot
    rows = []
    if not hasattr(solver, "self_motion"):
        for i in range(len(inst.targets)):
            rows.append({"robot": robot.name, "variant": variant, "solver": solver.name,
                         "task": inst.name, "task_kind": inst.kind, "repetition": rep,
                         "index": i, "status": "not_supported", "claimed_success": False,
                         "verified": False, "message": "solver has no self_motion"})
            tick()
        return rows
    solver.self_motion(inst.targets[0], inst.psis[:2])  # warm-up
    for i, target in enumerate(inst.targets):
        start = time.perf_counter_ns()
        path = solver.self_motion(target, inst.psis)
        elapsed = time.perf_counter_ns() - start
        jumps = np.concatenate([[np.nan], joint_steps(robot, path)])
        for k, (psi, q) in enumerate(zip(inst.psis, path)):
            feasible = bool(np.all(np.isfinite(q)))
            verdict = verify(robot, target, q if feasible else None, tol)
            rows.append({"robot": robot.name, "variant": variant, "solver": solver.name,
                         "task": inst.name, "task_kind": inst.kind, "repetition": rep,
                         "index": i, "psi": float(psi),
                         "status": "solved" if feasible else "infeasible_psi",
                         "claimed_success": feasible, "verified": verdict.success,
                         "position_error": verdict.position_error,
                         "rotation_error": verdict.rotation_error,
                         "limit_violation": verdict.limit_violation,
                         "time_ns": elapsed // len(inst.psis), "step_jump": jumps[k],
                         "q": [float(v) for v in q] if feasible else None, "message": ""})
        tick()
    return rows


def _refused_rows(robot, variant, solver_name, inst, rep, reason) -> list[dict]:
    return [{"robot": robot.name, "variant": variant, "solver": solver_name, "task": inst.name,
             "task_kind": inst.kind, "repetition": rep, "index": -1, "status": "refused",
             "claimed_success": False, "verified": False, "message": reason}]


def run_experiment(config: ExperimentConfig, out_dir: Path, config_text: str, config_hash: str,
                   progress: bool = True) -> Path:
    """Run every (robot, variant, task); write ``trials.parquet`` and ``metadata.json``."""
    from tqdm import tqdm

    out_dir.mkdir(parents=True, exist_ok=True)
    tol = TOLERANCES[config.tolerance]
    rows: list[dict] = []
    setup: dict[str, dict[str, float | str]] = {}
    metadata = system_metadata()  # the code and machine as the run starts
    started = time.time()
    with threadpool_limits(1):
        threads = threadpool_info()
        plans = []
        for robot_name in config.robots:
            robot = load_robot(robot_name)
            insts = [build_task(robot, task, config.seed) for task in config.tasks
                     if getattr(task, "robots", None) in (None, []) or robot_name in task.robots]
            made: dict[str, Any] = {}
            setup[robot.name] = {}
            for variant, name, options in config.variants():
                start = time.perf_counter()
                try:
                    solver = solvers.make(name, robot, **options)
                except TestbedError as exc:
                    made[variant] = str(exc)
                    setup[robot.name][variant] = f"refused: {exc}"
                    continue
                try:
                    solver.warmup()
                except Exception as exc:
                    setup[robot.name][f"{variant} warm-up error"] = repr(exc)
                made[variant] = solver
                setup[robot.name][variant] = time.perf_counter() - start
            plans.append((robot, insts, made))
        total = sum(len(i.targets) for _, insts, _ in plans for i in insts) * \
            len(config.variants()) * config.repetitions
        bar = tqdm(total=total, disable=not progress, unit="solve", smoothing=0.05)
        for robot, insts, made in plans:
            helper = _arm_angle_helper(robot)
            variants = config.variants()
            for rep in range(config.repetitions):
                order = variants[rep % len(variants):] + variants[:rep % len(variants)]
                for inst in insts:
                    for variant, name, _ in order:
                        bar.set_description(f"{robot.name} {inst.name} {variant}")
                        solver = made[variant]
                        if isinstance(solver, str):
                            rows += _refused_rows(robot, variant, name, inst, rep, solver)
                            bar.update(len(inst.targets))
                            continue
                        tick = lambda: bar.update(1)  # noqa: E731
                        try:
                            if inst.kind == "random_poses":
                                rows += _run_random(solver, variant, inst, rep, tol, tick)
                            elif inst.kind == "trajectory":
                                rows += _run_trajectory(solver, variant, inst, rep, tol, tick,
                                                        helper)
                            else:
                                rows += _run_self_motion(solver, variant, inst, rep, tol, tick)
                        except Exception as exc:  # a crash outside solve(): record and go on
                            rows += _refused_rows(robot, variant, name, inst, rep,
                                                  f"error: {exc!r} {traceback.format_exc(-1)}")
        bar.close()
    frame = pd.DataFrame(rows)
    frame.to_parquet(out_dir / "trials.parquet", index=False)
    metadata.update({
        "experiment": config.name, "description": config.description,
        "config": config_text, "config_sha256": config_hash, "seed": config.seed,
        "tolerance": TOLERANCES[config.tolerance].__dict__, "time_budget_s": config.time_budget,
        "repetitions": config.repetitions, "baseline": config.baseline,
        "setup_seconds": setup, "threadpools": threads,
        "wall_seconds": round(time.time() - started, 1),
        "timing_rule": __doc__.split("Timing rule: ")[1].split("\n\n")[0].replace("\n", " "),
    })
    (out_dir / "metadata.json").write_text(json.dumps(metadata, indent=2, default=str))
    return out_dir
