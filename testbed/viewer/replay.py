"""Replay of trajectory and self-motion runs from a results directory (``trials.parquet``).

A :class:`ReplayTrack` is one (variant, task) block of trajectory steps, or one self-motion
sweep (one target, ψ swept), of the viewer's robot, repetition 0, in the order it was solved.
Each frame has the recorded joints (None for a failure), the harness's verdict, the recorded
joint step and whether it is a jump (``jump_exceeds``, else a step above 0.1 rad).

Targets are rebuilt from the run's own config (``metadata.json``) with the runner's
deterministic task builder, and checked against the recorded answers (FK of every verified q
within 1e-4 m). When that is not possible the targets are the FK of the recorded joints, the
reason is kept in ``target_note``, and a failed step without joints has no target of its own
(the previous one is shown).

Frames: ``transform_tip_to_base`` targets (4×4, m), joints in rad.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from testbed.errors import TestbedError
from testbed.robots import Robot

DEFAULT_JUMP = 0.1
"""rad; the runner's default jump threshold, used when a row has no ``jump_exceeds``."""


@dataclass(frozen=True)
class ReplayTrack:
    """One replayable block of a run.

    Attributes:
        label: ``task · variant`` (``· target i`` for a self-motion sweep).
        kind: ``trajectory`` or ``self_motion``.
        targets: (n, 4, 4) target of each frame.
        q: (n, nq) recorded joints, NaN rows where the solver returned none.
        verified: (n,) the harness's verdict recorded in the run.
        status: (n,) the solver's claimed status.
        step_jump: (n,) recorded largest wrapped joint step from the previous frame (rad).
        jump: (n,) whether the step is counted as a jump.
        psi: (n,) recorded arm angle (rad), NaN where absent.
        target_note: how the targets were obtained.
    """

    label: str
    kind: str
    targets: NDArray[np.float64]
    q: NDArray[np.float64]
    verified: NDArray[np.bool_]
    status: tuple[str, ...]
    step_jump: NDArray[np.float64]
    jump: NDArray[np.bool_]
    psi: NDArray[np.float64]
    target_note: str

    def __len__(self) -> int:
        return len(self.targets)

    @property
    def failures(self) -> NDArray[np.int64]:
        """Frames whose answer the harness did not verify (infeasible ψ of a sweep excepted)."""
        gap = np.array([s == "infeasible_psi" for s in self.status], dtype=bool)
        return np.flatnonzero(~self.verified & ~gap)

    @property
    def gaps(self) -> NDArray[np.int64]:
        """Sweep frames at an infeasible ψ (no configuration exists there)."""
        return np.flatnonzero([s == "infeasible_psi" for s in self.status])

    @property
    def jumps(self) -> NDArray[np.int64]:
        """Frames reached by a joint jump."""
        return np.flatnonzero(self.jump)

    def describe(self, k: int) -> str:
        """One line about frame ``k``."""
        parts = [f"frame {k + 1}/{len(self)}", self.status[k],
                 "verified" if self.verified[k] else "NOT verified"]
        if math.isfinite(self.step_jump[k]):
            parts.append(f"step {self.step_jump[k]:.3f} rad" + (" JUMP" if self.jump[k] else ""))
        if math.isfinite(self.psi[k]):
            parts.append(f"ψ = {self.psi[k]:+.3f} rad")
        return ", ".join(parts)


def _column(frame: pd.DataFrame, name: str, default) -> pd.Series:
    return frame[name] if name in frame.columns else pd.Series(default, index=frame.index)


def _rebuilt_targets(run_dir: Path, robot: Robot) -> tuple[dict[str, NDArray] | None, str]:
    """Targets of every task of the run's config for ``robot`` (or None and why not)."""
    meta_path = run_dir / "metadata.json"
    try:
        text = json.loads(meta_path.read_text())["config"]
    except (OSError, KeyError, ValueError) as exc:
        return None, f"{meta_path}: no config to rebuild the targets from ({exc})"
    try:
        try:
            import tomllib
        except ModuleNotFoundError:  # Python < 3.11
            import tomli as tomllib
        from testbed.config import ExperimentConfig
        from testbed.runner import build_task

        config = ExperimentConfig.model_validate(tomllib.loads(text))
        return {task.name: build_task(robot, task, config.seed).targets
                for task in config.tasks if task.kind in ("trajectory", "self_motion")}, ""
    except Exception as exc:  # a config the current code no longer accepts: say so, go on
        return None, f"the run's config could not be rebuilt ({type(exc).__name__}: {exc})"


def _stored_targets(rows: pd.DataFrame) -> NDArray[np.float64] | None:
    """The targets the run stored with its rows (position + quaternion columns), or None when
    the table has none (tables written before targets were stored)."""
    if not {"px", "py", "pz", "qw", "qx", "qy", "qz"} <= set(rows.columns):
        return None
    from testbed.results import targets_of

    targets = targets_of(rows)
    return targets if np.isfinite(targets).all() else None


def _fk_targets(robot: Robot, q: NDArray[np.float64]) -> NDArray[np.float64]:
    targets = np.empty((len(q), 4, 4))
    last = robot.fk(robot.neutral)
    for i, qi in enumerate(q):
        if np.all(np.isfinite(qi)):
            last = robot.fk(qi)
        targets[i] = last
    return targets


def _consistent(robot: Robot, targets: NDArray, q: NDArray, verified: NDArray) -> bool:
    for target, qi, ok in zip(targets, q, verified):
        if ok and np.linalg.norm(robot.fk(qi)[:3, 3] - target[:3, 3]) > 1e-4:
            return False
    return True


def load_tracks(run_dir: str | Path, robot: Robot, robot_id: str | None = None
                ) -> list[ReplayTrack]:
    """Every trajectory and self-motion block of ``robot`` in ``run_dir/trials.parquet``
    (its rows are those of ``robot_id``, the robot's id in the run; default ``robot.name``).

    Raises :class:`TestbedError` when the file is missing or unreadable, or has no such block
    for this robot (naming the robots it has).
    """
    run_dir = Path(run_dir)
    path = run_dir / "trials.parquet"
    if not path.exists():
        raise TestbedError(f"--results {run_dir}: no trials.parquet (run `ik-testbed run "
                           "experiments/trajectory_circle.toml` or self_motion.toml first)")
    try:
        frame = pd.read_parquet(path)
    except Exception as exc:
        raise TestbedError(f"--results {run_dir}: cannot read trials.parquet ({exc})") from None
    missing = {"robot", "variant", "task", "task_kind", "index", "q", "verified"} - \
        set(frame.columns)
    if missing:
        raise TestbedError(f"--results {run_dir}: trials.parquet lacks columns {sorted(missing)}")
    frame = frame[frame["task_kind"].isin(["trajectory", "self_motion"])]
    if "repetition" in frame.columns:
        frame = frame[frame["repetition"] == 0]
    robot_id = robot_id or robot.name
    mine = frame[frame["robot"] == robot_id]
    if mine.empty:
        robots = sorted(frame["robot"].unique())
        raise TestbedError(f"--results {run_dir}: no trajectory or self-motion rows for robot "
                           f"{robot_id!r}" + (f" (it has {', '.join(robots)}; start the "
                                                f"viewer with --robot {robots[0]})" if robots
                                                else ""))
    rebuilt: dict[str, NDArray] | None = None
    note, tried = "", False
    tracks = []
    for (variant, task, kind), block in mine.groupby(["variant", "task", "task_kind"],
                                                     sort=False):
        groups = [(None, block)] if kind == "trajectory" else list(block.groupby("index"))
        for index, rows in groups:
            # refused blocks have one row with index −1; solvers without self-motion one
            # "not_supported" row per target: nothing to replay
            rows = rows[(rows["index"] >= 0)
                        & ~_column(rows, "status", "").isin(["not_supported", "refused"])]
            if rows.empty:
                continue
            q = np.array([np.full(robot.nq, np.nan) if v is None else np.asarray(v, float)
                          for v in rows["q"]])
            verified = rows["verified"].fillna(False).to_numpy(bool)
            step = _column(rows, "step_jump", np.nan).astype(float).to_numpy()
            jump = _column(rows, "jump_exceeds", None)
            jump = jump.fillna(False).to_numpy(bool) if jump.notna().any() else \
                np.nan_to_num(step, nan=0.0) > DEFAULT_JUMP
            targets = _stored_targets(rows)
            if targets is None and not tried:  # only for tables without stored targets
                rebuilt, note = _rebuilt_targets(run_dir, robot)
                tried = True
            how = "targets stored in the run" if targets is not None else note
            if targets is None and rebuilt is not None and task in rebuilt:
                candidate = rebuilt[task]
                if kind == "self_motion":
                    candidate = np.repeat(candidate[int(index)][None], len(rows), axis=0)
                if len(candidate) == len(rows) and _consistent(robot, candidate, q, verified):
                    targets, how = candidate, "targets rebuilt from the run's config"
                else:
                    how = "the rebuilt targets do not match the recorded answers (the code " \
                          "or config changed since the run)"
            if targets is None:
                targets = _fk_targets(robot, q)
                how = f"targets = FK of the recorded joints: {how}"
            label = f"{task} · {variant}" + ("" if index is None else f" · target {index}")
            tracks.append(ReplayTrack(
                label, kind, targets, q, verified,
                tuple(str(s) for s in _column(rows, "status", "")), step, jump,
                _column(rows, "psi", np.nan).astype(float).to_numpy(), how))
    return tracks
