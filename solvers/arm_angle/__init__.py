"""The arm-angle solver for S-R-S 7-DoF arms (Hu et al. 2020; Shimizu et al. 2008)."""

from solvers.arm_angle.geometry import SRSGeometry, srs_geometry
from solvers.arm_angle.jit import refresh_stale_cache
from solvers.arm_angle.solver import BRANCH_LABELS, ArmAngleOptions, ArmAngleSolver, BranchLabel

refresh_stale_cache()  # every kernel module is imported now, and none has run yet

__all__ = [
    "BRANCH_LABELS",
    "ArmAngleOptions",
    "ArmAngleSolver",
    "BranchLabel",
    "SRSGeometry",
    "srs_geometry",
]
