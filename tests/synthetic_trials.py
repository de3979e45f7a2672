"""A small trial DataFrame in the runner's schema (no robot model, no solver), for the report,
figure and LaTeX tests: two robots, four solver variants (two of one solver) and a refused
one, a random-pose task, a joint-space trajectory with failures and jumps, and a self-motion
sweep; plus extra columns a newer runner may add."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

ROBOTS = ("nero", "iiwa14")
VARIANTS = {"arm_angle": "arm_angle", "dls[restarts=0]": "pinocchio_dls",
            "dls[restarts=50]": "pinocchio_dls", "mink": "mink"}
REFUSED = ("eaik[lock=seed]", "eaik")
NQ = 7


def _base(robot, variant, solver, task, kind, rep, index):
    return {"robot": robot, "variant": variant, "solver": solver, "task": task,
            "task_kind": kind, "repetition": rep, "index": index}


def synthetic_frame(n: int = 40, steps: int = 30, seed: int = 0) -> pd.DataFrame:
    """Rows as :mod:`testbed.runner` writes them (times in ns, margins in rad)."""
    rng = np.random.default_rng(seed)
    rows = []
    speed = {"arm_angle": 3e3, "dls[restarts=0]": 4e5, "dls[restarts=50]": 6e5, "mink": 9e5}
    rate = {"arm_angle": 1.0, "dls[restarts=0]": 0.7, "dls[restarts=50]": 0.95, "mink": 0.8}
    for robot in ROBOTS:
        for variant, solver in VARIANTS.items():
            for rep in range(2):
                for i in range(n):
                    ok = bool(rng.random() < rate[variant])
                    q = rng.uniform(-1, 1, NQ)
                    rows.append({**_base(robot, variant, solver, "random_poses", "random_poses",
                                         rep, i),
                                 "status": "solved" if ok else "not_converged",
                                 "claimed_success": ok, "verified": ok,
                                 "position_error": 1e-12 if ok else 1e-2,
                                 "rotation_error": 1e-12 if ok else 1e-2,
                                 "limit_violation": 0.0,
                                 "time_ns": float(round(speed[variant] *
                                                        rng.lognormal(0, 0.4))),
                                 "iterations": 0.0 if solver == "arm_angle" else 12.0,
                                 "margin": float(rng.uniform(0.01, 1.0)),
                                 "margin_fraction": float(rng.uniform(0.0, 0.5)),
                                 "q": [float(v) for v in q], "message": "",
                                 "timing_mode": "blocked", "host": "ci", "target_x": 0.1})
            path = np.cumsum(rng.normal(0, 0.02, (steps, NQ)), axis=0)
            if variant == "mink":
                path[steps // 2:] += 1.0  # a jump
            for i in range(steps):
                failed = variant == "dls[restarts=0]" and i > steps - 4
                jump = np.nan if i == 0 else float(np.max(np.abs(path[i] - path[i - 1])))
                rows.append({**_base(robot, variant, solver, "line", "trajectory", 0, i),
                             "status": "not_converged" if failed else "solved",
                             "claimed_success": not failed, "verified": not failed,
                             "position_error": 1e-12, "rotation_error": 1e-12,
                             "limit_violation": 0.0, "time_ns": 5e3 if solver == "arm_angle"
                             else 2e5, "iterations": 3.0, "margin": 0.3,
                             "margin_fraction": 0.1,
                             "q": None if failed else [float(v) for v in path[i]],
                             "message": "", "step_jump": jump, "elbow_step": 0.001,
                             "psi": 0.1, "psi_step": 0.001,
                             "reference_step": np.nan if i == 0 else 0.02,
                             "jump_exceeds": bool(jump > 0.1),
                             "claimed_discontinuity": variant == "arm_angle" and i == 7,
                             "min_step": np.nan, "timing_mode": "blocked"})
        for rep in range(1):
            rows.append({**_base(robot, REFUSED[0], REFUSED[1], "random_poses", "random_poses",
                                 rep, -1), "status": "refused", "claimed_success": False,
                         "verified": False, "message": "not a 6R arm & no lock_joint_#"})
        for target in range(2):
            for k, psi in enumerate(np.linspace(-np.pi, np.pi, 25)):
                feasible = abs(psi) > 0.5
                rows.append({**_base(robot, "arm_angle", "arm_angle", "self_motion",
                                     "self_motion", 0, target), "psi": float(psi), "sample": k,
                             "status": "solved" if feasible else "infeasible_psi",
                             "claimed_success": feasible, "verified": feasible,
                             "position_error": float(abs(rng.normal(0, 1e-15))) if feasible
                             else np.nan, "rotation_error": 1e-15 if feasible else np.nan,
                             "limit_violation": 0.0, "time_ns": 2e3,
                             "step_jump": np.nan if k == 0 else 0.05,
                             "q": [0.1] * NQ if feasible else None, "message": ""})
    frame = pd.DataFrame(rows)
    defaults = {"shard": "s0", "sample": 0, "target_seed": 0, "px": 0.3, "py": 0.0, "pz": 0.4,
                "qw": 1.0, "qx": 0.0, "qy": 0.0, "qz": 0.0, "host": "test", "seed_q": None}
    for name, value in defaults.items():
        if name not in frame:
            frame[name] = [value] * len(frame)
    frame["sample"] = frame["sample"].fillna(0).astype(int)
    frame["within_budget"] = frame["time_ns"].fillna(np.inf) <= 5e6
    return frame


CONFIG = {"name": "synthetic_run", "tasks": [
    {"kind": "random_poses", "name": "random_poses"},
    {"kind": "trajectory", "name": "line", "path": "joints", "jump_threshold": 0.1},
    {"kind": "self_motion", "name": "self_motion"}]}


def synthetic_meta() -> dict:
    """A metadata.json as the runner writes it (the keys :func:`write_report` reads)."""
    return {
        "experiment": "synthetic_run", "description": "synthetic trials for the tests",
        "date_utc": "2026-12-15T00:00:00", "git_commit": "0" * 40, "git_dirty": False,
        "config_sha256": "0" * 64, "cpu_model": "test CPU", "cpu_count": 2,
        "python": "3.11", "packages": {"numpy": np.__version__},
        "tolerance": {"name": "default", "position": 1e-6, "rotation": 1e-6, "limits": 1e-9,
                      "twist": None},
        "time_budget_s": 0.005, "seed": 0, "repetitions": 2, "baseline": "dls[restarts=0]",
        "setup_seconds": {"nero": {"arm_angle": 0.1}}, "wall_seconds": 1.0,
        "timing_rule": "synthetic", "config": json.dumps(CONFIG),
    }


def write_synthetic_run(run_dir: Path) -> Path:
    """``trials.parquet`` + ``metadata.json`` of :func:`synthetic_frame` in ``run_dir``."""
    run_dir.mkdir(parents=True, exist_ok=True)
    try:  # the typed trial table of testbed.results, where this version has it
        from testbed.results import Results
    except ImportError:
        synthetic_frame().to_parquet(run_dir / "trials.parquet", index=False)
    else:
        Results(synthetic_frame()).write(run_dir / "trials.parquet")
    (run_dir / "metadata.json").write_text(json.dumps(synthetic_meta()))
    return run_dir
