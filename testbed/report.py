"""Reports of a run directory: ``summary.md``, ``summary.csv``, ``summary.tex`` and figures.

Aggregates (per robot × solver variant × task):

* verified success: fraction of solves whose q passes :func:`testbed.verify.verify`;
* false successes: solves the solver claimed solved that fail verification;
* time: median / p95 / p99 of every solve, and the shifted geometric mean (shift 10 µs) with
  every unverified solve charged the time budget (qpbenchmark's rule);
* speed ratio: shifted geometric mean divided by the baseline variant's on the same robot and
  task (below 1 is faster than the baseline);
* margin: median and minimum joint-limit margin of the verified solutions (rad);
* trajectories: max and median per-step joint jump (L∞, rad; a joint's raw difference, wrapped
  only for joints that can turn through ±π), steps above the threshold, jumps the solver
  reported as unavoidable, failures, max elbow displacement per step (mm), max arm-angle change
  per step, and for paths defined in joint space the generating path's largest step and the
  ratio to it; the time of a trajectory row is the whole ``solve_trajectory`` call / n;
* self-motion: feasible ψ fraction, end-effector drift along the sweep, max joint step.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from testbed.errors import TestbedError
from testbed.group_stats import (
    CLOCK_MARK,
    clock_marks,
    group_target_hash,
    spread_text,
    target_hashes,
    verified_by_repetition,
)
from testbed.metadata import load_warning
from testbed.results import Results
from testbed.shards import atomic_write_text
from testbed.tasks import task_kind, task_kinds


def summarize(frame: pd.DataFrame, budget: float, baseline: str | None,
              meta: dict | None = None) -> pd.DataFrame:
    """One row per (robot, variant, task, timing mode): the task kind's aggregates
    (:meth:`testbed.tasks.base.TaskKind.summarize`), refusals as a ``note``, the speed
    ratio to the baseline variant on the same robot, task and timing mode, and per group
    ``clock`` (whether a clock may end the variant's solves: :func:`testbed.group_stats.
    clock_marks`, from ``meta``), ``verified_spread`` (min-max of the repetitions' verified %)
    and ``deadline_hits`` (solves stopped at the time budget)."""
    clocks = clock_marks(meta or {})
    out = []
    keys = ["robot", "variant", "task", "timing_mode"]
    for (robot, variant, task, mode), group in frame.groupby(keys, sort=False, dropna=False):
        kind = group["task_kind"].iloc[0]
        row = {"robot": robot, "variant": variant, "task": task, "timing_mode": mode,
               "kind": kind}
        status = group["status"].iloc[0]
        if status in ("refused", "not_supported"):
            row["note"] = status + ": " + str(group["message"].iloc[0])[:400]
            out.append(row)
            continue
        try:
            plugin = task_kind(kind)
        except TestbedError:
            row["note"] = f"task kind {kind!r} is not installed here"
            out.append(row)
            continue
        row.update(plugin.summarize(group, budget))
        row["clock"] = clocks.get((robot, variant), "?")
        row["verified_spread"] = spread_text(verified_by_repetition(group, budget))
        if "deadline_hit" in group:
            row["deadline_hits"] = int(group["deadline_hit"].fillna(False).astype(bool).sum())
        out.append(row)
    summary = pd.DataFrame(out)
    if baseline and "sgm_us" in summary:
        ref = summary[summary["variant"] == baseline].set_index(
            ["robot", "task", "timing_mode"])["sgm_us"]
        summary["ratio_vs_baseline"] = [
            r.sgm_us / ref.get((r.robot, r.task, r.timing_mode), np.nan)
            if pd.notna(r.sgm_us) else np.nan for r in summary.itertuples()]
    return summary


def _fmt(value) -> str:
    if isinstance(value, (float, np.floating)):
        if np.isnan(value):
            return "–"
        if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
            return f"{value:.2e}"
        return f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"
    return str(value)


def _markdown_table(frame: pd.DataFrame) -> str:
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in frame.iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) for c in cols) + " |")
    return "\n".join(lines)


SUMMARY_GLOSSARY: dict[str, tuple[str, str]] = {
    "n": ("", "solves (self-motion: targets swept)"),
    "claimed_pct": ("%", "solves the solver claimed solved"),
    "verified_pct": ("%", "solves the harness verified (FK within tolerance, limits) within "
                     "the time budget (trajectories: over the targets not known to be "
                     "unreachable)"),
    "false_successes": ("", "claimed solved but not verified (false_pose: pose beyond the "
                        "tolerance; false_limits: beyond a joint limit)"),
    "over_budget": ("", "verified, but slower than the time budget (not counted verified)"),
    "errors": ("", "solves that raised inside the solver"),
    "median_us": ("µs", "median solve time (several repetitions: median of their medians)"),
    "p95_us": ("µs", "95th percentile of solve time"), "p99_us": ("µs", "99th percentile"),
    "spread_us": ("µs", "min-max of the repetitions' median times"),
    "sgm_us": ("µs", "shifted geometric mean of solve time (shift 10 µs), every solve not "
               "verified within the budget charged the budget (qpbenchmark's rule)"),
    "ratio_vs_baseline": ("", "sgm_us / the baseline variant's sgm_us (same robot, task, "
                          "timing mode; < 1 is faster)"),
    "margin_median": ("rad", "median joint-limit margin of verified solutions (distance of "
                      "the closest joint to its nearer limit)"),
    "margin_min": ("rad", "smallest joint-limit margin of verified solutions"),
    "failures": ("", "trajectory samples not verified (unreachable targets not counted)"),
    "jump_max": ("rad", "largest per-step joint jump along the path (L∞)"),
    "reference_jump_max": ("rad", "largest step of the generating joint path (joint-space "
                           "paths: a continuous solution exists with steps this small)"),
    "jump_ratio": ("", "jump_max / reference_jump_max"),
    "jumps_over": ("", "steps larger than the task's jump_threshold"),
    "jumps_reported": ("", "steps the solver itself reported as unavoidable jumps"),
    "elbow_step_max_mm": ("mm", "largest elbow displacement between samples"),
    "psi_step_max": ("rad", "largest arm-angle change between samples (S-R-S robots)"),
    "feasible_pct": ("%", "self-motion: arm angles of the sweep with a solution in limits"),
    "drift_max_m": ("m", "self-motion: largest end-effector position drift along the sweep"),
    "drift_rot_max_rad": ("rad", "self-motion: largest orientation drift along the sweep"),
    "max_step_rad": ("rad", "self-motion: largest joint step between ψ samples"),
    "sweep_us": ("µs", "self-motion: median time of one whole sweep"),
    "timing_mode": ("", "blocked (a variant's solves back to back) or interleaved (variants "
                    "take turns per target)"),
    "clock": ("", "yes: a clock can end the variant's solves with the run's time budget (a "
              "deadline it honours or its own timeout), so its verified % depends on the "
              "host's speed and load (marked ⏱ and † elsewhere); no: it cannot; ?: not recorded"),
    "verified_spread": ("%", "min-max of the repetitions' verified % (several repetitions)"),
    "deadline_hits": ("", "solves the time budget's deadline stopped"),
    "unreachable": ("", "trajectory targets no configuration within the joint limits reaches "
                    "(exact S-R-S geometry), not counted in verified_pct"),
    "unknown": ("", "trajectory targets whose reachability is not known (not an S-R-S robot, "
                "no witness); counted in verified_pct"),
    "verified_all_pct": ("%", "trajectories: verified within the budget over all targets, "
                         "unreachable ones included"),
    "verified_unreachable": ("", "answers verified (within the tolerance) on targets "
                             "classified unreachable: the exact pose lies just beyond reach"),
    "targets_sha256": ("", "hash of the task's targets on the robot (compare checks it)"),
}
"""Meaning and unit of every summary column (written into each summary.md)."""


def _glossary(columns: list[str]) -> list[str]:
    lines = ["## Columns", "", "| column | unit | meaning |", "|---|---|---|"]
    for c in columns:
        if c in SUMMARY_GLOSSARY:
            unit, doc = SUMMARY_GLOSSARY[c]
            lines.append(f"| `{c}` | {unit or '–'} | {doc} |")
    return [*lines, ""]


def write_report(run_dir: Path, baseline: str | None = None) -> Path:
    """Write ``summary.{md,csv,tex}`` and the figures into ``run_dir``; returns summary.md."""
    run_dir = Path(run_dir)
    results = Results.read(run_dir)
    frame, meta = results.frame, results.meta
    baseline = baseline or meta.get("baseline")
    summary = summarize(frame, meta["time_budget_s"], baseline, meta)
    hashes = target_hashes(frame)
    summary["targets_sha256"] = [group_target_hash(hashes, r, t)
                                 for r, t in zip(summary["robot"], summary["task"])]
    summary.to_csv(run_dir / "summary.csv", index=False)
    from testbed.latex import latex_summary

    (run_dir / "summary.tex").write_text(_latex(summary, meta["experiment"], latex_summary))
    figures = _figures(frame, run_dir, meta)

    tol = meta["tolerance"]
    header = [
        ("experiment", meta["experiment"]), ("date (UTC)", meta["date_utc"]),
        ("git commit", f"{meta['git_commit']} (dirty: {meta['git_dirty']})"),
        ("config sha256", meta["config_sha256"][:16]), ("CPU", meta["cpu_model"]),
        ("cores", meta["cpu_count"]), ("python", meta["python"]),
        ("packages", ", ".join(f"{k} {v}" for k, v in meta["packages"].items() if v)),
        ("tolerance", f"{tol['name']}: {tol['position']} m, {tol['rotation']} rad, limits "
                      f"±{tol['limits']} rad" + (f", twist {tol['twist']}" if tol["twist"]
                                                   else "")),
        ("time budget", f"{meta['time_budget_s']} s per solve (given to every solver that "
                        "takes a deadline; solves not verified within it are charged it)"),
        ("seed / repetitions", f"{meta['seed']} / {meta['repetitions']}"
                               + (" (new targets each)" if meta.get("resample") else
                                  " (the same targets)")),
        ("timing modes", ", ".join(meta.get("timing_modes", ["blocked"]))),
        ("executor", meta.get("executor", "serial")),
        ("status", f"{meta.get('status', 'complete')}, {len(meta.get('shards', {}))} of "
                   f"{len(meta.get('planned_shards', [])) or '?'} shards"),
        ("wall time", f"{meta['wall_seconds']} s"), ("baseline", baseline or "–"),
    ]
    header += robot_lines(meta, run_dir)
    header += host_lines(meta)
    if meta.get("modes_not_supported"):
        header.append(("modes not run", ", ".join(meta["modes_not_supported"])
                       + " (the task kind has no interleaved mode)"))
    lines = [f"# {meta['experiment']}", "", meta.get("description", ""), "",
             "| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in header]
    warning = load_warning(meta)
    if warning:
        lines += ["", f"**Warning: {warning}.**"]
    clocked = sorted({v for v, c in zip(summary["variant"], summary.get("clock", []))
                      if c == "yes"})
    if clocked:
        lines += ["", f"**Clock-limited** ({CLOCK_MARK}, column `clock`): "
                  f"{', '.join(clocked)} — a clock can end their solves (the time budget as a "
                  "deadline, or the solver's own timeout), so their verified % depends on the "
                  "host's speed and load; `verified_spread` gives its range over the "
                  "repetitions, `deadline_hits` the solves the deadline stopped."]
    if "unreachable" in summary and summary["unreachable"].fillna(0).sum() > 0:
        lines += ["", "**Unreachable targets** (column `unreachable`: no configuration within "
                  "the joint limits reaches them, by the S-R-S geometry) are not counted as "
                  "failures: `verified_pct` is over the other targets, `verified_all_pct` over "
                  "all; `unknown` targets could not be classified and count in both."]
    lines += ["", f"**Timing rule.** {meta['timing_rule']}", "",
              "Success is verified by the harness (Pinocchio FK of the returned q and the "
              "joint limits), never taken from the solver. Times are µs; `sgm_us` is the "
              "shifted geometric mean (shift 10 µs) with failures charged the time budget; "
              "`ratio_vs_baseline` divides it by the baseline's. Margins are in rad.", ""]
    shown: list[str] = []
    for kind, plugin in task_kinds().items():
        part = summary[summary["kind"] == kind]
        if part.empty:
            continue
        lines += [f"## {plugin.title}", ""]
        cols = [c for c in plugin.summary_columns if c in part.columns
                and not (c == "timing_mode" and part[c].nunique() < 2)]
        shown += [c for c in cols if c not in shown]
        rows = part[cols]
        if "note" in part:
            done = part["note"].isna()
            lines.append(_markdown_table(rows[done.to_numpy()]))
            for _, r in part[~done].iterrows():
                lines.append(f"\n- {r['robot']} / {r['variant']} / {r['task']}: {r['note']}")
        else:
            lines.append(_markdown_table(rows))
        lines.append("")
    lines += continuity_side_by_side(summary)
    setup = meta.get("setup_seconds", {})
    lines += ["## Set-up time (construction + warm-up/JIT, s, not in the per-solve times)", ""]
    for robot, items in setup.items():
        lines.append(f"- {robot}: " + ", ".join(
            f"{k} {v:.3g}" if isinstance(v, float) else f"{k} ({v[:60]})"
            for k, v in items.items()))
    lines += ["", "## Figures", ""] + [f"![{f.stem}]({f.name})" for f in figures]
    lines += ["", "## Known limitations", "",
              "- Times are wall-clock on a shared machine; compare ratios within one run.",
              "- Python call overhead is part of every solver's time (all solvers are called "
              "through the same Python interface).",
              "- In the blocked mode a variant's solves run back to back, so caches and branch "
              "predictors stay warm; the interleaved mode (variants taking turns per target) "
              "shows the latency of a solver called among other work, which is higher for "
              "microsecond solvers. Compare both where the run has both.",
              "- A false success is a claim the harness did not verify; the cause split counts a "
              "claim beyond a joint limit under limits, any other under pose.", ""]
    lines += _glossary(shown)
    lines += ["## Resolved configuration (every default the run used)", "", "```json",
              json.dumps(meta.get("config_resolved", {}), indent=1), "```", ""]
    path = run_dir / "summary.md"
    atomic_write_text(path, "\n".join(lines))
    return path


def robot_lines(meta: dict, run_dir: Path) -> list[tuple[str, str]]:
    """Header rows: each robot of the run with its source, chain and file hash (and a note
    when its original file has changed since the run)."""
    from testbed.robots.identity import changed_note

    out = []
    for rid, record in (meta.get("robots") or {}).items():
        source = record.get("builtin") or record.get("path")
        note = changed_note(record)
        out.append((f"robot {rid}", f"{source}, {record.get('base')} → {record.get('tip')}, "
                    f"{record.get('nq')} joints, sha256 {str(record.get('sha256'))[:12]} "
                    f"(copy: {record.get('copy')})" + (f"; **{note}**" if note else "")))
    return out


def host_lines(meta: dict) -> list[tuple[str, str]]:
    """Header rows: the host's load average and CPU frequencies at the start and end of each
    session of the run (:func:`testbed.metadata.host_load`)."""
    out = []
    for k, session in enumerate(meta.get("host_load") or []):
        parts = []
        for when in ("start", "end"):
            sample = session.get(when)
            if not sample:
                continue
            load = "/".join(f"{v:g}" for v in sample.get("load_avg") or []) or "?"
            mhz = sample.get("cpu_mhz")
            freq = f", {min(mhz)}-{max(mhz)} MHz" if mhz else ""
            parts.append(f"{when} {load} on {sample.get('cpus_usable')} CPUs{freq}")
        name = "host load" + (f" (session {k + 1})" if len(meta["host_load"]) > 1 else "")
        out.append((name, "; ".join(parts) + " (load average 1/5/15 min)"))
    return out


def _latex(summary: pd.DataFrame, experiment: str, render) -> str:
    """``summary.tex`` with clock-limited variants marked † and a note saying so."""
    if "clock" not in summary or not (summary["clock"] == "yes").any():
        return render(summary, experiment)
    marked = summary.assign(variant=[f"{v} †" if c == "yes" else v
                                     for v, c in zip(summary["variant"], summary["clock"])])
    return render(marked, experiment) + ("\\noindent † clock-limited: a clock can end these "
                                         "solvers' solves, so their success rate depends on "
                                         "the host's speed and load.\n")


def continuity_side_by_side(summary: pd.DataFrame) -> list[str]:
    """Markdown lines: per (robot, trajectory) and solver variant, the largest joint step (rad)
    with the failures in brackets, the generating path's largest step where the path was
    defined in joint space, and the time per step (µs)."""
    if "jump_max" not in summary:
        return []
    part = summary[(summary["kind"] == "trajectory") & summary["jump_max"].notna()]
    if part.empty or part["variant"].nunique() < 2:
        return []
    variants = list(dict.fromkeys(part["variant"]))
    clocked = set(part.loc[part.get("clock", pd.Series(dtype=str)) == "yes", "variant"]) \
        if "clock" in part else set()
    head = ["robot", "path", "generating",
            *[f"{v} {CLOCK_MARK}" if v in clocked else v for v in variants]]
    lines = ["## Continuity side by side", "",
             "Largest joint step along the path (rad, L∞), failures in brackets; "
             "`generating`: the largest step of the joint path the targets were made from "
             "(a continuous solution exists with steps that small).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    times = ["", "Time per step (µs, the whole `solve_trajectory` call / n):", "",
             "| " + " | ".join(["robot", "path", *head[3:]]) + " |",
             "|" + "---|" * (len(variants) + 2)]
    for (robot, task), group in part.groupby(["robot", "task"], sort=False):
        by = group.set_index("variant")
        ref = by["reference_jump_max"].max() if "reference_jump_max" in by else np.nan
        cells = [robot, task, _fmt(ref)]
        for v in variants:
            if v not in by.index:
                cells.append("–")
                continue
            failures = int(by.loc[v, "failures"]) if "failures" in by else 0
            cells.append(_fmt(by.loc[v, "jump_max"]) + (f" ({failures})" if failures else ""))
        lines.append("| " + " | ".join(cells) + " |")
        times.append("| " + " | ".join([robot, task] + [
            _fmt(by.loc[v, "median_us"]) if v in by.index else "–" for v in variants]) + " |")
    return lines + times + [""]


def _figures(frame: pd.DataFrame, run_dir: Path, meta: dict | None = None) -> list[Path]:
    """Every figure of the run (:func:`testbed.figures.make_figures`): PNG + SVG, PNG paths."""
    from testbed.figures import make_figures

    return make_figures(frame, run_dir, meta)
