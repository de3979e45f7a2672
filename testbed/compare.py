"""``ik-testbed compare DIR_A DIR_B``: what changed between two runs, flagged beyond the noise.

Per (robot, variant, task, timing mode) present in both runs:

* verified %: flagged when the difference exceeds the spread of the repetitions (max − min of
  the per-repetition verified % over both runs) plus three binomial standard errors;
* median time: the ratio B / A of the medians of the per-repetition medians; flagged when B's
  median lies outside A's repetition range widened by ``time_tolerance`` (relative) on both
  sides — one repetition has no range, so then only the tolerance applies;
* continuity (trajectories): the largest joint step; flagged when it grows by more than
  ``step_tolerance`` (relative) and 1e-9 rad.

Groups only in one run are listed. The exit code of the command is 1 when anything is flagged,
so it can gate CI.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from testbed.results import Results

GROUP = ["robot", "variant", "task", "timing_mode"]


def _per_repetition(frame: pd.DataFrame) -> pd.DataFrame:
    rows = frame[frame["index"] >= 0]
    stats = rows.groupby([*GROUP, "repetition"], dropna=False).agg(
        verified=("verified", "mean"), n=("verified", "size"),
        median_us=("time_ns", lambda t: float(np.median(t)) / 1e3),
        jump_max=("step_jump", "max"))
    return stats.reset_index()


def compare_runs(dir_a: str | Path, dir_b: str | Path, time_tolerance: float = 0.5,
                 step_tolerance: float = 0.05) -> pd.DataFrame:
    """One row per group of both runs with the deltas and a ``flags`` text ('' when none)."""
    a = _per_repetition(Results.read(dir_a).frame)
    b = _per_repetition(Results.read(dir_b).frame)
    out = []
    keys_a = {tuple(k) for k in a[GROUP].itertuples(index=False)}
    keys_b = {tuple(k) for k in b[GROUP].itertuples(index=False)}
    for key in sorted(keys_a | keys_b, key=str):
        ga = a[(a[GROUP] == pd.Series(key, index=GROUP)).all(axis=1)]
        gb = b[(b[GROUP] == pd.Series(key, index=GROUP)).all(axis=1)]
        row = dict(zip(GROUP, key))
        if ga.empty or gb.empty:
            row["flags"] = "only in " + ("B" if ga.empty else "A")
            out.append(row)
            continue
        flags = []
        va, vb = 100 * ga["verified"].median(), 100 * gb["verified"].median()
        both = pd.concat([ga, gb])
        spread = 100 * (both["verified"].max() - both["verified"].min()) \
            if len(ga) > 1 or len(gb) > 1 else 0.0
        p = np.clip((va + vb) / 200, 1e-3, 1 - 1e-3)
        se = 100 * np.sqrt(p * (1 - p) / max(int(ga["n"].iloc[0]), 1))
        if abs(vb - va) > spread + 3 * se:
            flags.append(f"verified {va:.2f}% → {vb:.2f}%")
        ta, tb = ga["median_us"].median(), gb["median_us"].median()
        lo, hi = ga["median_us"].min() / (1 + time_tolerance), \
            ga["median_us"].max() * (1 + time_tolerance)
        if not lo <= tb <= hi:
            flags.append(f"median time {ta:.3g} → {tb:.3g} µs")
        ja, jb = ga["jump_max"].max(), gb["jump_max"].max()
        if np.isfinite(ja) and np.isfinite(jb) and jb > ja * (1 + step_tolerance) + 1e-9:
            flags.append(f"largest step {ja:.3g} → {jb:.3g} rad")
        row.update(verified_a=va, verified_b=vb, median_us_a=ta, median_us_b=tb,
                   time_ratio=tb / ta if ta > 0 else np.nan, jump_max_a=ja, jump_max_b=jb,
                   repetitions=f"{len(ga)}/{len(gb)}", flags="; ".join(flags))
        out.append(row)
    return pd.DataFrame(out)


def print_comparison(table: pd.DataFrame) -> int:
    """Print the comparison; return the number of flagged groups."""
    flagged = table[table["flags"].fillna("") != ""]
    cols = [c for c in ("robot", "variant", "task", "timing_mode", "verified_a", "verified_b",
                        "median_us_a", "median_us_b", "time_ratio", "jump_max_a",
                        "jump_max_b", "flags") if c in table]
    with pd.option_context("display.width", 200, "display.max_columns", 20,
                           "display.max_colwidth", 80):
        print(table[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"\n{len(flagged)} of {len(table)} groups flagged")
    return len(flagged)
