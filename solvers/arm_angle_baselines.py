"""Comparison baselines of the arm-angle solver (Hu et al. 2020, Table 2 and the vendor's
sampled search), sharing its closed form and conventions.

* ``arm_angle_fixed``: ψ held at the seed's arm angle (the paper's "non-optimised" column);
  outside the feasible set it still returns the closed-form joints, with status
  ``joint_limits``, and the harness marks the violation.
* ``arm_angle_grid``: ψ chosen by scanning a grid (``step``, default 0.01 rad, bounds
  1e-4 ≤ step ≤ 1 rad: a solve evaluates up to 8·2π/step closed forms, ~0.2 s at the lower
  bound) with the same weighted objective (eq. 19, evaluated exactly at every sample) — the
  sampled counterpart of the analytic feasible set.

Both inherit ``solve_batch`` from :class:`~solvers.arm_angle.solver.ArmAngleSolver`, which runs
their own mode in the compiled batch (``kernels.solve_many``), so a batch row equals
``solve`` on that row.
"""

from __future__ import annotations

from dataclasses import dataclass

from solvers.arm_angle import kernels as K
from solvers.arm_angle.solver import ArmAngleOptions, ArmAngleSolver
from solvers.base import option
from testbed.robots import Robot

GRID_STEP_MIN, GRID_STEP_MAX = 1e-4, 1.0
"""Bounds of ``arm_angle_grid``'s ``step`` (rad)."""


class ArmAngleFixed(ArmAngleSolver):
    """Closed-form joints at the seed's arm angle and branch; ψ is never changed."""

    name = "arm_angle_fixed"
    description = "closed form with ψ held at the seed's arm angle (Hu 2020 non-optimised)"
    _mode = K.MODE_FIXED


@dataclass(frozen=True)
class GridOptions(ArmAngleOptions):
    """Options of :class:`ArmAngleGrid`: those of ``arm_angle`` plus the grid step."""

    step: float = option(0.01, "grid step of the ψ scan over [−π, π) (rad)",
                         bounds=(GRID_STEP_MIN, GRID_STEP_MAX))


class ArmAngleGrid(ArmAngleSolver):
    """ψ by a grid scan with the weighted objective (the vendor's sampled search)."""

    name = "arm_angle_grid"
    description = "closed form, ψ by a 0.01 rad grid scan of the weighted objective (sampled)"
    Options = GridOptions
    _mode = K.MODE_GRID

    def __init__(self, robot: Robot, options: GridOptions | None = None) -> None:
        super().__init__(robot, options)
        self._geo[K.G_MODE + 1] = self.options.step


__all__ = ["ArmAngleFixed", "ArmAngleGrid"]
