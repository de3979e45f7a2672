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

from testbed.metrics import shifted_geometric_mean

SHIFT_S = 1e-5


def _time_stats(group: pd.DataFrame, budget: float) -> dict:
    t = group["time_ns"].to_numpy(dtype=float) / 1e9
    charged = np.where(group["verified"].to_numpy(dtype=bool), t, max(budget, 0.0))
    return {
        "median_us": np.median(t) * 1e6, "p95_us": np.percentile(t, 95) * 1e6,
        "p99_us": np.percentile(t, 99) * 1e6,
        "sgm_us": shifted_geometric_mean(charged, SHIFT_S) * 1e6,
    }


def summarize(frame: pd.DataFrame, budget: float, baseline: str | None) -> pd.DataFrame:
    """One row per (robot, variant, task) with the aggregates listed in the module docstring."""
    out = []
    for (robot, variant, task), group in frame.groupby(["robot", "variant", "task"], sort=False):
        kind = group["task_kind"].iloc[0]
        row = {"robot": robot, "variant": variant, "task": task, "kind": kind}
        status = group["status"].iloc[0]
        if status in ("refused", "not_supported"):
            row["note"] = status + ": " + str(group["message"].iloc[0])[:120]
            out.append(row)
            continue
        verified = group["verified"].to_numpy(dtype=bool)
        if kind == "self_motion":
            feasible = group["status"] == "solved"
            row.update(n=int(group["index"].nunique()), feasible_pct=100 * feasible.mean(),
                       verified_pct=100 * verified[feasible.to_numpy()].mean()
                       if feasible.any() else np.nan,
                       drift_max_m=group.loc[feasible, "position_error"].max(),
                       drift_rot_max_rad=group.loc[feasible, "rotation_error"].max(),
                       max_step_rad=group["step_jump"].max(),
                       sweep_us=group.groupby("index")["time_ns"].sum().median() / 1e3)
            out.append(row)
            continue
        row.update(n=len(group), verified_pct=100 * verified.mean(),
                   false_successes=int((group["claimed_success"] & ~group["verified"]).sum()),
                   errors=int((group["status"] == "error").sum()))
        row.update(_time_stats(group, budget))
        margins = group.loc[group["verified"], "margin"]
        row.update(margin_median=margins.median(), margin_min=margins.min())
        if kind == "trajectory":
            row.update(jump_max=group["step_jump"].max(), jump_median=group["step_jump"].median(),
                       jumps_over=int(group["jump_exceeds"].sum()),
                       elbow_step_max_mm=1e3 * group["elbow_step"].max(),
                       psi_step_max=group["psi_step"].abs().max(),
                       failures=int((~group["verified"]).sum()))
            if "claimed_discontinuity" in group:
                row["jumps_reported"] = int(group["claimed_discontinuity"].fillna(False).sum())
            if "reference_step" in group and group["reference_step"].notna().any():
                reference = group["reference_step"].max()
                row.update(reference_jump_max=reference,
                           jump_ratio=row["jump_max"] / reference if reference > 0 else np.nan)
        out.append(row)
    summary = pd.DataFrame(out)
    if baseline and "sgm_us" in summary:
        ref = summary[summary["variant"] == baseline].set_index(["robot", "task"])["sgm_us"]
        summary["ratio_vs_baseline"] = [
            r.sgm_us / ref.get((r.robot, r.task), np.nan) if pd.notna(r.sgm_us) else np.nan
            for r in summary.itertuples()
        ]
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


RANDOM_COLS = ["robot", "variant", "task", "n", "verified_pct", "false_successes", "median_us",
               "p95_us", "p99_us", "sgm_us", "ratio_vs_baseline", "margin_median", "margin_min"]
TRAJ_COLS = ["robot", "variant", "task", "n", "verified_pct", "failures", "false_successes",
             "median_us", "jump_max", "reference_jump_max", "jump_ratio", "jumps_over",
             "jumps_reported", "elbow_step_max_mm", "psi_step_max", "margin_min"]
SELF_COLS = ["robot", "variant", "task", "n", "feasible_pct", "verified_pct", "drift_max_m",
             "drift_rot_max_rad", "max_step_rad", "sweep_us"]


def write_report(run_dir: Path, baseline: str | None = None) -> Path:
    """Write ``summary.{md,csv,tex}`` and the figures into ``run_dir``; returns summary.md."""
    run_dir = Path(run_dir)
    frame = pd.read_parquet(run_dir / "trials.parquet")
    meta = json.loads((run_dir / "metadata.json").read_text())
    baseline = baseline or meta.get("baseline")
    summary = summarize(frame, meta["time_budget_s"], baseline)
    summary.to_csv(run_dir / "summary.csv", index=False)
    from testbed.latex import latex_summary

    (run_dir / "summary.tex").write_text(latex_summary(summary, meta["experiment"]))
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
        ("time budget", f"{meta['time_budget_s']} s per solve (charged to failures)"),
        ("seed / repetitions", f"{meta['seed']} / {meta['repetitions']}"),
        ("wall time", f"{meta['wall_seconds']} s"), ("baseline", baseline or "–"),
    ]
    lines = [f"# {meta['experiment']}", "", meta.get("description", ""), "",
             "| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in header]
    lines += ["", f"**Timing rule.** {meta['timing_rule']}", "",
              "Success is verified by the harness (Pinocchio FK of the returned q and the "
              "joint limits), never taken from the solver. Times are µs; `sgm_us` is the "
              "shifted geometric mean (shift 10 µs) with failures charged the time budget; "
              "`ratio_vs_baseline` divides it by the baseline's. Margins are in rad.", ""]
    for kind, cols, title in (("random_poses", RANDOM_COLS, "Random reachable poses"),
                              ("trajectory", TRAJ_COLS, "Trajectories"),
                              ("self_motion", SELF_COLS, "Self-motion (null-space sweeps)")):
        part = summary[summary["kind"] == kind]
        if part.empty:
            continue
        lines += [f"## {title}", ""]
        rows = part[[c for c in cols if c in part.columns]]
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
              "- Solves of a block run back to back, so caches and branch predictors stay warm; "
              "in an application that does other work between calls, a microsecond solver "
              "takes longer (arm_angle: 7.5 µs median with the harness's verification "
              "interleaved against 4.6 µs back to back, measured once here).", ""]
    path = run_dir / "summary.md"
    path.write_text("\n".join(lines))
    return path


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
    head = ["robot", "path", "generating", *variants]
    lines = ["## Continuity side by side", "",
             "Largest joint step along the path (rad, L∞), failures in brackets; "
             "`generating`: the largest step of the joint path the targets were made from "
             "(a continuous solution exists with steps that small).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    times = ["", "Time per step (µs, the whole `solve_trajectory` call / n):", "",
             "| " + " | ".join(["robot", "path", *variants]) + " |",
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


def _save(fig, path: Path, layout: bool = True) -> Path:
    """Lay out (unless done), write (PNG, 110 dpi) and close a figure."""
    import matplotlib.pyplot as plt

    if layout:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _figures(frame: pd.DataFrame, run_dir: Path, meta: dict | None = None) -> list[Path]:
    """Every figure of the run (:func:`testbed.figures.make_figures`): PNG + SVG, PNG paths."""
    from testbed.figures import make_figures

    return make_figures(frame, run_dir, meta)
