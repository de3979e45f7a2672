"""Facts about the groups of a run that the report and ``compare`` share.

A group is one (robot, variant, task, timing mode). Here:

* :func:`target_hashes`: a sha256 of the targets of each (robot, task, repetition), from the
  stored target columns (positions rounded to 1e-9 m, quaternions to 1e-9), so two runs can
  be checked to hold the same targets;
* :func:`verified_by_repetition`: each repetition's verified counts (k, n) by the task kind's
  own definition (:meth:`testbed.tasks.base.TaskKind.verified_counts`: the time budget
  included), the numbers the summary's ``verified_pct`` is made of;
* :func:`clock_marks`: whether each variant's answers may depend on the wall clock with the
  run's time budget (from the run's metadata, :func:`testbed.runner.clock_facts`).
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pandas as pd

from testbed.errors import TestbedError

GROUP = ["robot", "variant", "task", "timing_mode"]
TARGET_COLUMNS = ["px", "py", "pz", "qw", "qx", "qy", "qz"]
CLOCK_MARK = "⏱"
"""Shown beside a clock-limited variant in tables that have no ``clock`` column."""


def solve_rows(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows of solves (refusal rows, index −1, left out)."""
    return frame[frame["index"] >= 0]


def target_hash(group: pd.DataFrame) -> str:
    """sha256 (16 hex digits) of the distinct targets of rows of one (robot, task,
    repetition): every (index, sample) once, in order, position and quaternion rounded to
    1e-9."""
    keys = ["index", "sample"] if "sample" in group else ["index"]
    rows = group.drop_duplicates(keys).sort_values(keys)
    values = np.round(rows[TARGET_COLUMNS].to_numpy(dtype=np.float64), 9) + 0.0  # no −0.0
    digest = hashlib.sha256(np.ascontiguousarray(values).tobytes())
    digest.update(rows["index"].to_numpy(dtype=np.int64).tobytes())
    return digest.hexdigest()[:16]


def target_hashes(frame: pd.DataFrame) -> dict[tuple[str, str, int], str]:
    """(robot, task, repetition) → :func:`target_hash` of its targets (over every variant)."""
    rows = solve_rows(frame)
    rows = rows[rows["qw"].notna()]
    return {(str(r), str(t), int(k)): target_hash(g)
            for (r, t, k), g in rows.groupby(["robot", "task", "repetition"], sort=False)}


def group_target_hash(hashes: dict[tuple[str, str, int], str], robot: str, task: str) -> str:
    """One hash of a (robot, task) over its repetitions (equal targets in every repetition:
    that hash; several: their joined hash)."""
    mine = [v for (r, t, _), v in sorted(hashes.items()) if r == robot and t == task]
    if not mine:
        return ""
    if len(set(mine)) == 1:
        return mine[0]
    return hashlib.sha256("".join(mine).encode()).hexdigest()[:16]


def verified_by_repetition(group: pd.DataFrame, budget: float) -> pd.DataFrame:
    """Per repetition of one group: ``k`` verified, ``n`` counted, ``pct`` (the kind's
    definition; :meth:`testbed.tasks.base.TaskKind.verified_counts`)."""
    from testbed.tasks import task_kind

    rows = solve_rows(group)
    out = []
    if rows.empty:
        return pd.DataFrame(columns=["repetition", "k", "n", "pct"])
    try:
        plugin = task_kind(str(rows["task_kind"].iloc[0]))
    except TestbedError:
        return pd.DataFrame(columns=["repetition", "k", "n", "pct"])
    for rep, part in rows.groupby("repetition", sort=True):
        k, n = plugin.verified_counts(part, budget)
        out.append({"repetition": int(rep), "k": k, "n": n,
                    "pct": 100.0 * k / n if n else np.nan})
    return pd.DataFrame(out)


def spread_text(per_rep: pd.DataFrame) -> str:
    """The repetitions' verified % as ``min-max`` ('' with fewer than two)."""
    pct = per_rep["pct"].dropna() if "pct" in per_rep else pd.Series(dtype=float)
    if len(pct) < 2:
        return ""
    return f"{pct.min():.3g}-{pct.max():.3g}"


def clock_marks(meta: dict[str, Any]) -> dict[tuple[str, str], str]:
    """(robot, variant) → "yes" (a clock may end its solves with the run's budget: a deadline
    or the solver's own timeout), "no", or absent when the run did not record it."""
    out = {}
    for variant, per_robot in (meta.get("variants") or {}).items():
        for robot, facts in per_robot.items():
            if "clock_limited" in facts:
                out[(robot, variant)] = "yes" if facts["clock_limited"] else "no"
    return out
