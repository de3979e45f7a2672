"""Facts about the groups of a run that the report and ``compare`` share.

A group is one (robot, variant, task, timing mode). Here:

* :func:`target_hashes`: a sha256 of the targets of each (robot, task, repetition), from the
  stored target columns (positions rounded to 1e-9 m, quaternions to 1e-9), so two runs can
  be checked to hold the same targets; :class:`TargetHasher` computes the same hashes from
  Arrow batches, holding 8 bytes per distinct target instead of the rows;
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


class TargetHasher:
    """:func:`target_hashes` of a trial table fed to it in pieces (:meth:`add`, in the
    table's row order), with equal results: per (robot, task, repetition) the distinct
    (index, sample) keys accepted so far (8 bytes each) and a running sha256 of their rounded
    targets. That works while each piece brings only keys beyond those already accepted
    (parts of a run come in index order per robot, task and repetition; rows of other
    variants repeat keys and are skipped). A (robot, task, repetition) whose keys come out of
    order, whose ``sample`` is null on some rows only, or whose index or sample does not fit
    the 64-bit key is listed in :attr:`unordered`: its hash must be computed from its rows
    (:func:`target_hash`), which :meth:`hashes` leaves to the caller."""

    def __init__(self) -> None:
        self._state: dict[tuple[str, str, int], _KeyState] = {}
        self.unordered: set[tuple[str, str, int]] = set()

    def add(self, robot: np.ndarray, task: np.ndarray, repetition: np.ndarray,
            index: np.ndarray, sample: np.ndarray, values: np.ndarray) -> None:
        """Rows of the table, in order: object arrays ``robot`` and ``task`` (None: null),
        float ``repetition`` (NaN: null), integer ``index``, float ``sample`` (NaN: null)
        and the target columns ``values`` (n, 7) in :data:`TARGET_COLUMNS` order. Rows of
        refusals (index < 0), without a target (``qw`` NaN) or with a null key are left
        out, as :func:`target_hashes` leaves them."""
        keep = (index >= 0) & ~np.isnan(values[:, 3]) & ~np.isnan(repetition)
        keep &= np.array([r is not None and t is not None for r, t in zip(robot, task)],
                         dtype=bool) if len(robot) else keep
        if not keep.any():
            return
        if not keep.all():
            robot, task, repetition = robot[keep], task[keep], repetition[keep]
            index, sample, values = index[keep], sample[keep], values[keep]
        pairs: dict[tuple[str, str, int], list[int]] = {}
        for i, key in enumerate(zip(robot.tolist(), task.tolist(), repetition.tolist())):
            pairs.setdefault((str(key[0]), str(key[1]), int(key[2])), []).append(i)
        for key, rows in pairs.items():
            if key in self.unordered:
                continue
            at = np.asarray(rows) if len(pairs) > 1 else slice(None)
            state = self._state.setdefault(key, _KeyState())
            if not state.add(index[at], sample[at], values[at]):
                self.unordered.add(key)
                del self._state[key]

    def hashes(self) -> dict[tuple[str, str, int], str]:
        """(robot, task, repetition) → hash, for every key not in :attr:`unordered`."""
        return {key: state.digest() for key, state in self._state.items()}


class _KeyState:
    """One (robot, task, repetition) of a :class:`TargetHasher`."""

    def __init__(self) -> None:
        self.codes = np.empty(1024, dtype=np.int64)
        self.n = 0
        self.sha = hashlib.sha256()
        self.null_sample: bool | None = None

    def add(self, index: np.ndarray, sample: np.ndarray, values: np.ndarray) -> bool:
        """Accept the rows' new keys (False: they cannot be hashed in order)."""
        index = np.asarray(index, dtype=np.int64)
        sample = np.asarray(sample, dtype=np.float64)
        null = np.isnan(sample)
        if null.all():
            kind = True
        elif not null.any():
            kind = False
        else:
            return False
        if self.null_sample is not None and self.null_sample != kind:
            return False
        self.null_sample = kind
        if index.max() >= 2**31 or (not kind and (sample.min() < -1 or
                                                  sample.max() > 2**32 - 2)):
            return False
        codes = index << 32
        if not kind:
            codes += (sample + 1).astype(np.int64)
        unique, first = np.unique(codes, return_index=True)
        if self.n:
            held = self.codes[:self.n]
            at = np.minimum(np.searchsorted(held, unique), self.n - 1)
            new = held[at] != unique
            unique, first = unique[new], first[new]
            if not len(unique):
                return True
            if unique[0] < held[-1]:
                return False
        if self.n + len(unique) > len(self.codes):
            grown = np.empty(max(2 * len(self.codes), self.n + len(unique)), dtype=np.int64)
            grown[:self.n] = self.codes[:self.n]
            self.codes = grown
        self.codes[self.n:self.n + len(unique)] = unique
        self.n += len(unique)
        rounded = np.round(np.asarray(values, dtype=np.float64)[first], 9) + 0.0  # no −0.0
        self.sha.update(np.ascontiguousarray(rounded).tobytes())
        return True

    def digest(self) -> str:
        """The hash of :func:`target_hash`: the rounded targets in key order, then their
        indices."""
        sha = self.sha.copy()
        sha.update(np.ascontiguousarray(self.codes[:self.n] >> 32).tobytes())
        return sha.hexdigest()[:16]


def group_target_hash(hashes: dict[tuple[str, str, int], str], robot: str, task: str) -> str:
    """One hash of a (robot, task) over its repetitions (equal targets in every repetition:
    that hash; several: their joined hash)."""
    mine = [v for (r, t, _), v in sorted(hashes.items()) if r == robot and t == task]
    if not mine:
        return ""
    if len(set(mine)) == 1:
        return mine[0]
    return hashlib.sha256("".join(mine).encode()).hexdigest()[:16]


def verified_by_repetition(group: pd.DataFrame, budget: float,
                           kind: str | None = None) -> pd.DataFrame:
    """Per repetition of one group: ``k`` verified, ``n`` counted, ``pct`` (the kind's
    definition; :meth:`testbed.tasks.base.TaskKind.verified_counts`). ``kind``: the group's
    task kind (default: the ``task_kind`` of its first solve row)."""
    from testbed.tasks import task_kind

    rows = solve_rows(group)
    out = []
    if rows.empty:
        return pd.DataFrame(columns=["repetition", "k", "n", "pct"])
    try:
        plugin = task_kind(str(rows["task_kind"].iloc[0]) if kind is None else kind)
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
