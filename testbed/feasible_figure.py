"""Feasible-arm-angle figure in the style of Hu et al. 2020, Fig. 3-5.

For one target: every joint against the arm angle ψ ∈ (−π, π] for the chosen branch (bold) and
the other branches (faint), the joint limits (dashed, each labelled "θj lower/upper"), the
analytic feasible ψ set of the chosen branch shaded, and the chosen ψ marked. Written as PNG
and SVG (same stem).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from testbed.errors import InvalidInputError


def plot_feasible_arm_angles(solver, target: NDArray[np.float64], path: str | Path,
                             psi: float | None = None, branch: tuple[int, int, int] | None = None,
                             samples: int = 1441) -> Path:
    """Write the figure for ``target`` with an ``arm_angle`` solver; ``psi`` and ``branch``
    default to those of ``solver.solve(target)``. Writes the PNG and a vector copy with the
    stem of ``path`` (``.svg``, or ``.pdf`` for a ``path`` ending so); returns ``path`` when it
    names the vector file, else the PNG's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if psi is None or branch is None:
        result = solver.solve(target)
        if result.q is None:
            raise InvalidInputError("target is unreachable: nothing to plot")
        psi = result.info["psi"] if psi is None else psi
        branch = result.info["branch"] if branch is None else branch
    robot = solver.robot
    psis = np.linspace(-np.pi, np.pi, samples)
    intervals = solver.feasible_intervals(target)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from testbed.figures import save_figure

    fig, axes = plt.subplots(robot.nq, 1, figsize=(8, 1.5 * robot.nq + 0.6), sharex=True,
                             layout="constrained")
    for label in intervals:
        q, _ = solver.sweep(target, psis, label)
        jumps = np.abs(np.diff(q, axis=0)) > np.pi  # break lines at 2π wraps
        q = q.copy()
        q[1:][jumps] = np.nan
        chosen = label == tuple(branch)
        for j, ax in enumerate(axes):
            ax.plot(psis, np.rad2deg(q[:, j]), color="C0" if chosen else "0.75",
                    lw=1.6 if chosen else 0.7, zorder=3 if chosen else 1)
    for j, ax in enumerate(axes):
        for lo, hi in intervals.get(tuple(branch), []):
            ax.axvspan(lo, hi, color="C2", alpha=0.15, lw=0)
        ax.axvline(psi, color="k", lw=0.8)
        ax.set_ylabel(f"θ{j + 1} (°)", fontsize=8)
        ax.set_ylim(np.rad2deg(robot.lower[j]) - 40, np.rad2deg(robot.upper[j]) + 40)
        for side, limit in (("lower", robot.lower[j]), ("upper", robot.upper[j])):
            value = np.rad2deg(limit)
            ax.axhline(value, color="C3", ls="--", lw=0.8)
            ax.annotate(f"θ{j + 1} {side} {value:.4g}°".replace("-", "−"), (1.005, value),
                        xycoords=("axes fraction", "data"), fontsize=7, color="C3",
                        va="center", annotation_clip=False)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("arm angle ψ (rad)")
    fig.suptitle(f"{robot.name}: joints against the arm angle ψ, chosen ψ = {psi:.3f} rad on "
                 f"branch {tuple(branch)}", fontsize=10)
    handles = [Line2D([], [], color="C0", lw=1.6), Line2D([], [], color="0.75", lw=0.7),
               Patch(color="C2", alpha=0.15), Line2D([], [], color="k", lw=0.8),
               Line2D([], [], color="C3", ls="--", lw=0.8)]
    labels = [f"branch {tuple(branch)}", "other branches", "feasible ψ (analytic)",
              "chosen ψ", "joint limit"]
    fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize=8, frameon=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower().lstrip(".")
    vector = suffix if suffix in ("svg", "pdf") else "svg"
    png = save_figure(fig, path.parent, path.stem, vector)
    return path if suffix == vector else png
