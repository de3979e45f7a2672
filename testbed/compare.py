"""``ik-testbed compare DIR_A DIR_B``: what changed between two runs, flagged beyond the noise.

Per (robot, variant, task, timing mode) present in both runs:

* **same targets and model**: the targets of each (robot, task) are hashed
  (:func:`testbed.group_stats.target_hashes`) and the robots' URDF sha256, base and tip are
  read from the runs' records; a difference is flagged loudly (``TARGETS DIFFER``, ``ROBOT
  DIFFERS``), since the deltas then compare different problems;
* **verified %**: the task kind's own definition (:meth:`testbed.tasks.base.TaskKind.
  verified_counts`: verified *within the time budget*, trajectories over the targets not
  known to be unreachable), exactly as the summary's ``verified_pct``. The change is tested
  with Fisher's exact test of the 2×2 table (verified, not verified) × (A, B): repetitions
  that time the same targets again are averaged into one set of counts (they are not new
  samples), repetitions with new targets (``resample``) are pooled. A change is flagged when
  its two-sided p-value is below ``alpha`` *and* it exceeds the spread (max − min) of run A's
  own repetitions, so a clock-limited solver's run-to-run noise in A is not a regression;
* **median time**: the ratio B / A of the medians of the per-repetition medians; flagged when
  B's median lies outside A's repetition range widened by ``time_tolerance`` (relative) on
  both sides — one repetition has no range, so then only the tolerance applies;
* **continuity** (trajectories): the largest joint step; flagged when it grows by more than
  ``step_tolerance`` (relative) and 1e-9 rad.

Groups only in one run are listed and flagged. The command exits 1 when anything is flagged
(CI can gate on it), 0 otherwise, 2 for bad input.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from testbed.group_stats import (
    GROUP,
    clock_marks,
    group_target_hash,
    solve_rows,
    target_hashes,
    verified_by_repetition,
)
from testbed.results import Results


def fisher_exact(k_a: int, n_a: int, k_b: int, n_b: int) -> float:
    """Two-sided p-value of Fisher's exact test of the table [[k_a, n_a − k_a], [k_b, n_b −
    k_b]]: under equal success rates, k_a is hypergeometric (N = n_a + n_b, K = k_a + k_b
    successes, n_a draws); p sums the probabilities of every k no more likely than the one
    observed (relative tolerance 1e-7, as R and SciPy do). Computed in logs with the ratio
    recurrence p(x + 1) / p(x) = (K − x)(n_a − x) / ((x + 1)(N − K − n_a + x + 1))."""
    total, successes = n_a + n_b, k_a + k_b
    lo, hi = max(0, n_a - (total - successes)), min(successes, n_a)
    if hi <= lo:
        return 1.0
    x = np.arange(lo, hi, dtype=np.float64)
    ratios = np.log((successes - x) * (n_a - x)) - np.log((x + 1) * (total - successes - n_a
                                                                      + x + 1))
    log_p = np.concatenate([[0.0], np.cumsum(ratios)])
    log_p0 = (math.lgamma(successes + 1) - math.lgamma(lo + 1) - math.lgamma(successes - lo + 1)
              + math.lgamma(total - successes + 1) - math.lgamma(n_a - lo + 1)
              - math.lgamma(total - successes - n_a + lo + 1)
              - math.lgamma(total + 1) + math.lgamma(n_a + 1) + math.lgamma(total - n_a + 1))
    pmf = np.exp(log_p + log_p0)
    observed = pmf[k_a - lo]
    return float(min(1.0, pmf[pmf <= observed * (1 + 1e-7)].sum()))


def _pooled(per_rep: pd.DataFrame, resample: bool) -> tuple[int, int]:
    """(k, n) of a group's repetitions: summed when they drew new targets, else averaged."""
    if per_rep.empty:
        return 0, 0
    if resample:
        return int(per_rep["k"].sum()), int(per_rep["n"].sum())
    return round(float(per_rep["k"].mean())), round(float(per_rep["n"].mean()))


def _per_repetition_times(frame: pd.DataFrame) -> pd.DataFrame:
    rows = solve_rows(frame)
    stats = rows.groupby([*GROUP, "repetition"], dropna=False).agg(
        median_us=("time_ns", lambda t: float(np.median(t)) / 1e3),
        jump_max=("step_jump", "max"))
    return stats.reset_index()


def _robot_differences(meta_a: dict, meta_b: dict) -> dict[str, str]:
    """robot id → what differs between the two runs' records of it (sha256, base, tip)."""
    out = {}
    robots_a, robots_b = meta_a.get("robots") or {}, meta_b.get("robots") or {}
    for rid in set(robots_a) & set(robots_b):
        a, b = robots_a[rid], robots_b[rid]
        changed = [f"{k} {str(a.get(k))[:12]} → {str(b.get(k))[:12]}"
                   for k in ("sha256", "base", "tip") if a.get(k) != b.get(k)]
        if changed:
            out[rid] = ", ".join(changed)
    return out


class _Run:
    """One run's frame, metadata, per-repetition times and target hashes."""

    def __init__(self, path: str | Path) -> None:
        results = Results.read(path)
        self.frame, self.meta = results.frame, results.meta
        given = self.meta.get("time_budget_s")
        self.budget: float | None = float(given) if given is not None else None
        """The run's time budget (s); None when its metadata does not say (a bare table)."""
        self.resample = bool(self.meta.get("resample", False))
        self.times = _per_repetition_times(self.frame)
        self.hashes = target_hashes(self.frame)
        self.clocks = clock_marks(self.meta)
        self.groups = {k: g for k, g in self.frame.groupby(GROUP, dropna=False, sort=False)}


def compare_runs(dir_a: str | Path, dir_b: str | Path, time_tolerance: float = 0.5,
                 step_tolerance: float = 0.05, alpha: float = 1e-3) -> pd.DataFrame:
    """One row per group of both runs with the deltas, the test and a ``flags`` text ('' when
    nothing is flagged; module docstring)."""
    a, b = _Run(dir_a), _Run(dir_b)
    robot_changes = _robot_differences(a.meta, b.meta)
    out = []
    for key in sorted(set(a.groups) | set(b.groups), key=str):
        row: dict[str, Any] = dict(zip(GROUP, key))
        robot, variant, task, _ = key
        row["clock"] = a.clocks.get((robot, variant), b.clocks.get((robot, variant), "?"))
        if key not in a.groups or key not in b.groups:
            row["flags"] = "only in " + ("B" if key not in a.groups else "A")
            out.append(row)
            continue
        flags = []
        hash_a, hash_b = (group_target_hash(r.hashes, robot, task) for r in (a, b))
        row["targets"] = "same" if hash_a == hash_b else f"DIFFER {hash_a[:8]} → {hash_b[:8]}"
        if hash_a != hash_b:
            flags.append(f"TARGETS DIFFER ({hash_a[:8]} → {hash_b[:8]}): the deltas compare "
                         "different targets")
        if robot in robot_changes:
            flags.append(f"ROBOT DIFFERS ({robot_changes[robot]})")
        flags += _verified_flags(row, a, b, key, alpha)
        flags += _time_flags(row, a, b, key, time_tolerance, step_tolerance)
        row["flags"] = "; ".join(flags)
        out.append(row)
    return pd.DataFrame(out)


def _verified_flags(row: dict[str, Any], a: _Run, b: _Run, key: tuple, alpha: float
                    ) -> list[str]:
    """Fill the verified columns of ``row``; the flags of the verified % (module docstring)."""
    fallback = a.budget if a.budget is not None else b.budget
    fallback = np.inf if fallback is None else fallback  # neither run says: no budget
    reps_a = verified_by_repetition(a.groups[key], fallback if a.budget is None else a.budget)
    reps_b = verified_by_repetition(b.groups[key], fallback if b.budget is None else b.budget)
    (k_a, n_a), (k_b, n_b) = _pooled(reps_a, a.resample), _pooled(reps_b, b.resample)
    if not n_a or not n_b:
        return []
    va, vb = 100.0 * k_a / n_a, 100.0 * k_b / n_b
    spread = float(reps_a["pct"].max() - reps_a["pct"].min()) if len(reps_a) > 1 else 0.0
    p = fisher_exact(k_a, n_a, k_b, n_b)
    row.update(verified_a=va, verified_b=vb, verified_delta=vb - va, p_value=p,
               spread_a=spread, counts=f"{k_a}/{n_a} → {k_b}/{n_b}",
               repetitions=f"{len(reps_a)}/{len(reps_b)}")
    flags = []
    if p < alpha and abs(vb - va) > spread:
        what = "drop" if vb < va else "gain"
        flags.append(f"verified {what} {va:.2f}% → {vb:.2f}% (p = {p:.2g} < {alpha:g}, "
                     f"beyond A's repetition spread {spread:.2f})")
    if a.budget is not None and b.budget is not None and a.budget != b.budget:
        flags.append(f"time budget differs ({a.budget:g} → {b.budget:g} s)")
    return flags


def _time_flags(row: dict[str, Any], a: _Run, b: _Run, key: tuple, time_tolerance: float,
                step_tolerance: float) -> list[str]:
    """Fill the time and continuity columns of ``row``; their flags (module docstring)."""
    ga = a.times[(a.times[GROUP] == pd.Series(key, index=GROUP)).all(axis=1)]
    gb = b.times[(b.times[GROUP] == pd.Series(key, index=GROUP)).all(axis=1)]
    if ga.empty or gb.empty:
        return []
    flags = []
    ta, tb = ga["median_us"].median(), gb["median_us"].median()
    lo, hi = ga["median_us"].min() / (1 + time_tolerance), \
        ga["median_us"].max() * (1 + time_tolerance)
    if not lo <= tb <= hi:
        flags.append(f"median time {ta:.3g} → {tb:.3g} µs")
    ja, jb = ga["jump_max"].max(), gb["jump_max"].max()
    if np.isfinite(ja) and np.isfinite(jb) and jb > ja * (1 + step_tolerance) + 1e-9:
        flags.append(f"largest step {ja:.3g} → {jb:.3g} rad")
    row.update(median_us_a=ta, median_us_b=tb, time_ratio=tb / ta if ta > 0 else np.nan,
               jump_max_a=ja, jump_max_b=jb)
    return flags


def print_comparison(table: pd.DataFrame) -> int:
    """Print the comparison; return the number of flagged groups."""
    flagged = table[table["flags"].fillna("") != ""]
    cols = [c for c in ("robot", "variant", "clock", "task", "timing_mode", "verified_a",
                        "verified_b", "p_value", "spread_a", "median_us_a", "median_us_b",
                        "time_ratio", "jump_max_a", "jump_max_b", "targets", "flags")
            if c in table]
    with pd.option_context("display.width", 220, "display.max_columns", 30,
                           "display.max_colwidth", 100):
        print(table[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    differ = table["targets"].fillna("").str.startswith("DIFFER").sum() \
        if "targets" in table else 0
    if differ:
        print(f"\nWARNING: {differ} groups hold DIFFERENT TARGETS in the two runs (another "
              "seed, config or code): their deltas do not measure the solvers")
    clocked = sorted(set(table.loc[table["clock"] == "yes", "variant"])) \
        if "clock" in table else []
    if clocked:
        print(f"clock-limited (clock = yes: a clock can end their solves, so their verified % "
              f"depends on the host's load): {', '.join(clocked)}")
    print(f"\n{len(flagged)} of {len(table)} groups flagged")
    return len(flagged)
