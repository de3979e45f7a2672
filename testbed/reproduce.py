"""Paper reproductions: ``ik-testbed reproduce hu2020``.

Hu, Zhang, Dong, Wu, "Inverse kinematic optimization for 7-DoF serial manipulators with joint
limits", J. Tsinghua Univ. (Sci. & Tech.) 60(12), 2020. The arc experiment of Sec. 4 is run by
the experiment runner from ``experiments/hu2020_arc.toml``; this module then writes
``table2.md`` (the paper's final joints at T1 beside ours, per joint and column) and
``figure9.png`` / ``.svg`` (joint positions over time, one panel per method, labelled limits,
the paper's final values overlaid).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from testbed.config import load_config
from testbed.errors import TestbedError
from testbed.metrics import joint_path
from testbed.report import write_report
from testbed.runner import run_experiment

# Hu 2020, Table 2: final joint positions at T1 (degrees), joints 1-7.
TABLE2 = {
    "non-optimised (ψ held at 1 rad)": [8.69, 85.95, 57.17, 35.39, -26.49, -124.31, -24.39],
    "the paper's method": [6.27, 98.68, 101.31, 35.39, -75.30, -113.16, -34.68],
    "ref. [3] (Shimizu), r_r = 0.4, r_w = 0.6": [26.16, 78.63, -11.72, 35.39, 52.30, -119.59,
                                                 -0.47],
}
OURS = {
    "non-optimised (ψ held at 1 rad)": "arm_angle_fixed",
    "the paper's method": "arm_angle",
    "ref. [3] (Shimizu), r_r = 0.4, r_w = 0.6": None,
}
SHIMIZU_NOTE = (
    "not implemented: the redundancy-resolution objective of Shimizu et al. 2008 with "
    "parameters r_r, r_w is not among the facts available to this project, so no column is "
    "produced rather than an invented objective"
)
PERIOD_S = 1e-3  # the paper's control period


def find_config(name: str) -> Path:
    """``experiments/<name>`` relative to the working directory or to the source checkout."""
    for base in (Path.cwd(), Path(__file__).resolve().parent.parent):
        path = base / "experiments" / name
        if path.is_file():
            return path
    raise TestbedError(f"experiments/{name} not found (run from the project checkout)")


def _final(frame: pd.DataFrame, variant: str) -> np.ndarray:
    g = frame[(frame["variant"] == variant) & (frame["repetition"] == 0)]
    return np.rad2deg(np.asarray(g["q"].iloc[-1], dtype=float))


def write_table2(frame: pd.DataFrame, out: Path) -> Path:
    """``table2.md``: paper vs ours per joint and column, plus margins, θ6 and grid figures."""
    lines = ["# Hu et al. 2020, Table 2: final joint positions at T1 (degrees)", "",
             "Paper values from Table 2; ours from `ik-testbed reproduce hu2020` (robot "
             "`hu2020`, d_BS = 338 mm). Difference = ours − paper.", ""]
    header = "| column | | " + " | ".join(f"θ{i}" for i in range(1, 8)) + " | max abs |"
    lines += [header, "|---|---|" + "---|" * 8]
    for column, paper in TABLE2.items():
        variant = OURS[column]
        lines.append(f"| {column} | paper | " + " | ".join(f"{v:.2f}" for v in paper) + " | |")
        if variant is None:
            lines.append(f"| | ours | {SHIMIZU_NOTE} |" + " |" * 7)
            continue
        ours = _final(frame, variant)
        diff = ours - np.asarray(paper)
        lines.append(f"| | ours (`{variant}`) | " + " | ".join(f"{v:.3f}" for v in ours) + " | |")
        lines.append("| | difference | " + " | ".join(f"{v:+.3f}" for v in diff) +
                     f" | {np.abs(diff).max():.3f} |")
    lines += ["", "## Along the run", "",
              "| method | verified % | min joint-limit margin (°) | min θ6 (°) | max θ6 (°) | "
              "max step jump (°) | median time per step (µs) |", "|---|---|---|---|---|---|---|"]
    stats = {}
    for variant, g in frame.groupby("variant", sort=False):
        g = g[g["repetition"] == 0]
        q = joint_path(g["q"])
        stats[variant] = {"time": float(np.median(g["time_ns"])) / 1e3}
        lines.append(
            f"| `{variant}` | {100 * g['verified'].mean():.1f} | "
            f"{np.rad2deg(np.nanmin(g['margin'])):.2f} | {np.rad2deg(np.nanmin(q[:, 5])):.2f} | "
            f"{np.rad2deg(np.nanmax(q[:, 5])):.2f} | {np.rad2deg(np.nanmax(g['step_jump'])):.3f} |"
            f" {stats[variant]['time']:.1f} |")
    if {"arm_angle", "arm_angle_grid"} <= set(stats):
        diff = _final(frame, "arm_angle_grid") - _final(frame, "arm_angle")
        ratio = stats["arm_angle_grid"]["time"] / stats["arm_angle"]["time"]
        lines += ["", "## Grid search against the analytic method (same objective)", "",
                  "Final joints of `arm_angle_grid` (0.01 rad grid, exact eq. 19 per sample) "
                  "minus `arm_angle` (eq. 28-33 linearised, analytic feasible set), degrees: "
                  + ", ".join(f"θ{i + 1} {v:+.2f}" for i, v in enumerate(diff)) + ".", "",
                  f"Median time per step: grid / analytic = {ratio:.1f}×."]
    path = out / "table2.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_figure9(frame: pd.DataFrame, robot_lower: np.ndarray, robot_upper: np.ndarray,
                  out: Path) -> Path:
    """``figure9.png`` and ``figure9.svg``: joint positions (°) over time (s, the paper's 1 ms
    period), one panel per method (repetition 0). Each dashed line is a joint limit labelled
    with its joints; where the method has a column in the paper's Table 2 (:data:`OURS`), the
    paper's final joints at T1 are overlaid as open circles at the end of the run and the
    panel's title gives the largest difference. Returns the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from testbed.figures import JOINT_COLOURS, label_limits, save_figure

    paper_of = {variant: column for column, variant in OURS.items() if variant}
    variants = list(dict.fromkeys(frame["variant"]))
    nq = len(robot_lower)
    colours = list(JOINT_COLOURS[:nq])
    fig, axes = plt.subplots(len(variants), 1, figsize=(9, 2.3 * len(variants) + 0.9),
                             sharex=True, squeeze=False, layout="constrained")
    for ax, variant in zip(axes[:, 0], variants):
        g = frame[(frame["variant"] == variant) & (frame["repetition"] == 0)]
        q = np.rad2deg(joint_path(g["q"]))
        t = np.arange(len(q)) * PERIOD_S
        for j in range(nq):
            ax.plot(t, q[:, j], color=colours[j], lw=1.2)
        ax.set_ylim(-165, 165)
        label_limits(ax, robot_lower, robot_upper, colours=colours, scale=180.0 / np.pi)
        title = variant
        column = paper_of.get(variant)
        if column is not None and len(q):
            paper = np.asarray(TABLE2[column], dtype=float)
            for j in range(nq):
                ax.plot(t[-1], paper[j], "o", ms=7, mfc="none", mec=colours[j], mew=1.4,
                        zorder=5)
            title += (f" — Table 2 \u201c{column}\u201d: largest |ours − paper| at T1 = "
                      f"{np.nanmax(np.abs(q[-1] - paper)):.3f}°")
        ax.set_title(title, fontsize=8.5, loc="left")
        ax.set_ylabel("joint (°)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(lw=0.4, alpha=0.4)
    axes[-1, 0].set_xlabel("time (s)")
    handles = [Line2D([], [], color=c, lw=1.5) for c in colours]
    labels = [f"θ{j + 1}" for j in range(nq)]
    handles += [Line2D([], [], ls="", marker="o", ms=7, mfc="none", mec="0.2", mew=1.4),
                Line2D([], [], color="0.45", ls="--", lw=0.8)]
    labels += ["paper, Table 2 (at T1)", "joint limit"]
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8,
               frameon=False)
    fig.suptitle("Hu et al. 2020, Fig. 9 reproduced: joints along the arc T0 → T1",
                 fontsize=10)
    return save_figure(fig, Path(out), "figure9")


def reproduce_hu2020(out: Path | None = None, progress: bool = True) -> Path:
    """Run the arc experiment and write the runner's summary, table2.md and figure9.png."""
    from testbed.robots import load_robot

    config, text, digest = load_config(find_config("hu2020_arc.toml"))
    out = Path(out) if out else Path("results") / "hu2020"
    run_experiment(config, out, text, digest, progress=progress, force=True)
    write_report(out)
    frame = pd.read_parquet(out / "trials.parquet")
    robot = load_robot("hu2020")
    write_table2(frame, out)
    write_figure9(frame, robot.lower, robot.upper, out)
    meta = json.loads((out / "metadata.json").read_text())
    print(f"wrote {out}/table2.md, figure9.png and summary.md ({meta['wall_seconds']} s)")
    return out
