"""``ik_geo``: ik-geo (Elias & Wen, "IK-Geo: Unified robot inverse kinematics using subproblem
decomposition", Mechanism and Machine Theory 2025; Rust, Python bindings) on a 7-DoF arm with one
joint locked; see :mod:`solvers.locked_joint` for the conventions and the lock policy.

ik-geo has no joint locking, so the 6R arm left at each locked value is built here (Rodrigues
rotation of the later axes, :meth:`LockedJointSolver.locked_chain`) and cached per value. For an
S-R-S arm with joint 1, 2 or 3 locked the chain is "spherical wrist, first two axes
intersecting", the kinematic family ik-geo's documentation lists as
``Robot.spherical_two_intersecting``; it needs reference points at the axis intersections.
Other arms and locked joints are refused: ik-geo's general 6R solver ``Robot.gen_six_dof``
returned no correct solution here (panda, joint 3 locked: 30 solutions flagged exact on 20
targets, none within 1e-6 of the target by FK; NERO, joint 4 locked: none). ik-geo takes and
returns rotations
transposed relative to the usual ``R_tip_to_base`` (checked by forward kinematics), so the target
rotation is passed as ``Rᵀ`` (written by a compiled helper into buffers the solver owns); solutions
it flags as least-squares are dropped while its lists are flattened into one array for the
compiled candidate pick (:func:`solvers.locked_joint.pick`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from solvers.arm_angle.geometry import srs_geometry
from solvers.base import missing_package, optional_import
from solvers.locked_joint import LockedJointSolver, LockedOptions
from testbed.errors import SolverError
from testbed.robots import Robot

ik_geo, _IMPORT_ERROR = optional_import("ik_geo")  # optional extra "peers"
SPHERICAL_LOCKS = (0, 1, 2)
"""Locked joints (0-based) of an S-R-S arm that leave a spherical-wrist 6R arm whose first two
axes intersect (at the shoulder)."""


def intersection_points(robot: Robot, axes: NDArray, points: NDArray) -> NDArray | None:
    """Reference points at the axis intersections of an S-R-S arm (S for joints 1-3, the point
    of axis 4 nearest S, W for joints 5-7), as subproblem decompositions need; None if the
    robot is not S-R-S."""
    try:
        geometry = srs_geometry(robot)
    except SolverError:
        return None
    out = points.copy()
    out[0:3] = geometry.shoulder
    out[4:7] = geometry.wrist0
    out[3] = points[3] + axes[3] * ((geometry.shoulder - points[3]) @ axes[3])
    return out


_NO_FLAGS = np.zeros(0, dtype=np.bool_)
"""The least-squares flags given to the pick: none (those solutions are dropped before)."""


@njit(cache=True)
def library_frame(target: NDArray, home_rotation_t: NDArray, rotation: NDArray,
                  position: NDArray) -> None:  # pragma: no cover - compiled
    """ik-geo's inputs for ``target`` (4, 4): ``rotation`` = (R · R_homeᵀ)ᵀ (ik-geo's
    transposed convention, the tool's rotation at q = 0 taken off) and ``position`` = p."""
    for a in range(3):
        for b in range(3):
            rotation[b, a] = target[a, 0] * home_rotation_t[0, b] + \
                target[a, 1] * home_rotation_t[1, b] + target[a, 2] * home_rotation_t[2, b]
        position[a] = target[a, 3]


class IKGeoSolver(LockedJointSolver):
    """ik-geo on the locked-joint 6R chain, one ik-geo robot per locked value (cached)."""

    name = "ik_geo"
    description = "ik-geo subproblem IK (Rust), one joint locked (extra: peers)"
    solutions_include_locked = False

    @classmethod
    def skip(cls) -> str | None:
        return missing_package("ik-geo", _IMPORT_ERROR)

    @classmethod
    def decomposition_problem(cls, robot: Robot, locked: int) -> str | None:
        try:
            srs_geometry(robot)
        except SolverError as exc:
            return (f"the arm is not S-R-S ({exc}), and ik-geo's general 6R solver gave no "
                    f"correct solution in our tests")
        if locked not in SPHERICAL_LOCKS:
            return (f"only joints {[j + 1 for j in SPHERICAL_LOCKS]} (shoulder) leave ik-geo's "
                    f"'spherical wrist, first two axes intersecting' family; its general 6R "
                    f"solver gave no correct solution in our tests")
        return None

    def __init__(self, robot: Robot, options: LockedOptions | None = None) -> None:
        super().__init__(robot, options)
        self._ref_points = intersection_points(robot, self._axes, self._points)
        self._rotation = np.empty((3, 3))  # the target in ik-geo's convention, per solve
        self._position = np.empty(3)

    def _build(self, value: float) -> tuple[Any, NDArray]:
        axes, offsets, home = self.locked_chain(value, self._ref_points)
        return ik_geo.Robot.spherical_two_intersecting(axes, offsets), home[:3, :3].T.copy()

    def _candidates(self, library: tuple[Any, NDArray], target: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        robot, home_rotation_t = library
        rotation, position = self._rotation, self._position
        library_frame(target, home_rotation_t, rotation, position)
        exact: list[float] = []
        extend = exact.extend
        for q, least_squares in robot.get_ik(rotation, position):  # ik-geo's lists
            if not least_squares:
                extend(q)
        return np.array(exact, dtype=np.float64).reshape(-1, 6), _NO_FLAGS
