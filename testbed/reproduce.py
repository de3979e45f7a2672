"""Paper reproductions: ``ik-testbed reproduce hu2020``.

Hu, Zhang, Dong, Wu, "Inverse kinematic optimization for 7-DoF serial manipulators with joint
limits", J. Tsinghua Univ. (Sci. & Tech.) 60(12), 2020. The arc experiment of Sec. 4 is run by
the experiment runner from ``experiments/hu2020_arc.toml``; this module then writes
``table2.md`` (the paper's final joints at T1 beside ours, per joint and column) and
``figure9.png`` (joint positions over time, one panel per method, limits drawn).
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
    """``figure9.png``: joint positions (°) over time (s), one panel per method, limits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = list(dict.fromkeys(frame["variant"]))
    fig, axes = plt.subplots(len(variants), 1, figsize=(8, 2.4 * len(variants)), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, variant in zip(np.atleast_1d(axes), variants):
        g = frame[(frame["variant"] == variant) & (frame["repetition"] == 0)]
        q = joint_path(g["q"])
        t = np.arange(len(q)) * PERIOD_S
        for j in range(7):
            ax.plot(t, np.rad2deg(q[:, j]), color=colours[j], lw=1.2, label=f"θ{j + 1}")
        for value in sorted(set(np.round(np.rad2deg(np.r_[robot_lower, robot_upper]), 6))):
            ax.axhline(value, color="0.5", lw=0.6, ls="--")
        ax.set_ylabel(f"{variant}\njoint (°)", fontsize=8)
        ax.set_ylim(-160, 160)
    np.atleast_1d(axes)[0].legend(ncol=7, fontsize=7, loc="upper center",
                                  bbox_to_anchor=(0.5, 1.35))
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.suptitle("Hu 2020 Fig. 9 reproduced: joints along the arc (dashed: joint limits)",
                 y=0.995, fontsize=10)
    fig.tight_layout()
    path = out / "figure9.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
