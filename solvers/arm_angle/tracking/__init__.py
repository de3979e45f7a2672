"""Continuity of arm-angle paths, compiled (numba kernels, ``cache=True``), one module per
algorithm:

* :mod:`~solvers.arm_angle.tracking.boxes` — the step metric (L∞, rad), exact box sets and the
  smallest step to a target (used by the online tracker, :mod:`solvers.arm_angle.online`);
* :mod:`~solvers.arm_angle.tracking.smoothing` — smoothing of a whole path;
* :mod:`~solvers.arm_angle.tracking.reachable` — reachable sets and paths read back through
  them (the ``global`` mode's repair, :mod:`solvers.arm_angle.planning`, and the lookahead
  tracker, :mod:`solvers.arm_angle.lookahead`).

This face re-exports what the planners call.
"""

from __future__ import annotations

from solvers.arm_angle.tracking.boxes import (
    BIG_STEP,
    STEP_RESOLUTION,
    joint_step,
    path_tables,
    smallest_step,
)
from solvers.arm_angle.tracking.reachable import MAX_R, PC_SIZE, R_SIZE, reach_back, reach_forward
from solvers.arm_angle.tracking.smoothing import smooth_path

__all__ = ["BIG_STEP", "MAX_R", "PC_SIZE", "R_SIZE", "STEP_RESOLUTION", "joint_step",
           "path_tables", "reach_back", "reach_forward", "smallest_step", "smooth_path"]
