"""Feasible-arm-angle figure in the style of Hu et al. 2020, Fig. 3-5.

For one target: every joint against the arm angle ψ ∈ (−π, π] for the chosen branch (bold) and
the other branches (faint), the joint limits (dashed), the analytic feasible ψ set of the chosen
branch shaded, and the chosen ψ marked.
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
    default to those of ``solver.solve(target)``. Returns the PNG path."""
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
    fig, axes = plt.subplots(robot.nq, 1, figsize=(7, 1.5 * robot.nq), sharex=True)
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
        for limit in (robot.lower[j], robot.upper[j]):
            ax.axhline(np.rad2deg(limit), color="C3", ls="--", lw=0.8)
        for lo, hi in intervals.get(tuple(branch), []):
            ax.axvspan(lo, hi, color="C2", alpha=0.15, lw=0)
        ax.axvline(psi, color="k", lw=0.8)
        ax.set_ylabel(f"θ{j + 1} (°)", fontsize=8)
        ax.set_ylim(np.rad2deg(robot.lower[j]) - 40, np.rad2deg(robot.upper[j]) + 40)
    axes[-1].set_xlabel("arm angle ψ (rad)")
    axes[0].set_title(f"{robot.name}: joints against ψ, branch {tuple(branch)} (bold), "
                      f"feasible ψ shaded, chosen ψ = {psi:.3f} rad", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
