"""``ik_geo``: ik-geo (Elias & Wen, "IK-Geo: Unified robot inverse kinematics using subproblem
decomposition", Mechanism and Machine Theory 2025; Rust, Python bindings) on a 7-DoF arm with one
joint locked; see :mod:`solvers.locked_joint` for the conventions and the lock policy.

ik-geo has no joint locking, so the 6R arm left at each locked value is built here (Rodrigues
rotation of the later axes in one compiled call, :func:`solvers.locked_joint.locked_chain_into`)
and cached per value. ik-geo's bindings read nested lists or tuples faster than numpy arrays
(measured in one process: its factory 3× as fast, ``get_ik`` 1.7×), so both are given those. For
an S-R-S arm with joint 1, 2 or 3 locked the chain is "spherical wrist, first two axes
intersecting", the kinematic family ik-geo's documentation lists as
``Robot.spherical_two_intersecting``; it needs reference points at the axis intersections.
Other arms and locked joints are refused: ik-geo's general 6R solver ``Robot.gen_six_dof``
returned no correct solution here (panda, joint 3 locked: 30 solutions flagged exact on 20
targets, none within 1e-6 of the target by FK; NERO, joint 4 locked: none). ik-geo takes and
returns rotations transposed relative to the usual ``R_tip_to_base`` (checked by forward
kinematics), so the target rotation is passed as ``Rᵀ`` (computed by a compiled helper);
solutions it flags as least-squares are dropped while its lists are flattened into one array
for the compiled candidate pick (:func:`solvers.locked_joint.pick`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from solvers.arm_angle.geometry import srs_geometry
from solvers.base import missing_package, optional_import
from solvers.locked_joint import LockedJointSolver, LockedOptions, locked_chain_into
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
def library_frame(target: NDArray, home_rotation_t: NDArray
                  ) -> tuple[tuple[tuple[float, float, float], tuple[float, float, float],
                                   tuple[float, float, float]],
                             tuple[float, float, float]]:  # pragma: no cover - compiled
    """ik-geo's inputs for ``target`` (4, 4), as tuples (ik-geo reads them as fast as lists;
    its numpy input path is slower): the rotation (R · R_homeᵀ)ᵀ (ik-geo's transposed
    convention, the tool's rotation at q = 0 taken off; rows of the tuple) and the position
    p."""
    t, h = target, home_rotation_t
    return (_column(t, h, 0), _column(t, h, 1), _column(t, h, 2)), (t[0, 3], t[1, 3], t[2, 3])


@njit(cache=True, inline="always")
def _column(t: NDArray, h: NDArray, b: int) -> tuple[float, float, float]:  # pragma: no cover
    """Column ``b`` of R · R_homeᵀ (``t`` the target, ``h`` = R_homeᵀ): row ``b`` of its
    transpose."""
    return (t[0, 0] * h[0, b] + t[0, 1] * h[1, b] + t[0, 2] * h[2, b],
            t[1, 0] * h[0, b] + t[1, 1] * h[1, b] + t[1, 2] * h[2, b],
            t[2, 0] * h[0, b] + t[2, 1] * h[1, b] + t[2, 2] * h[2, b])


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
        self._chain_axes, self._chain_offsets = np.empty((6, 3)), np.empty((7, 3))

    def _build(self, value: float) -> tuple[Any, NDArray]:
        home_rotation = np.empty((3, 3))
        locked_chain_into(value, self._axes, self._ref_points, self._home, self._locked,
                          self._chain_axes, self._chain_offsets, home_rotation)
        return ik_geo.Robot.spherical_two_intersecting(
            self._chain_axes.tolist(), self._chain_offsets.tolist()), home_rotation.T.copy()

    def _candidates(self, library: tuple[Any, NDArray], target: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        robot, home_rotation_t = library
        exact: list[float] = []
        extend = exact.extend
        for q, least_squares in robot.get_ik(*library_frame(target, home_rotation_t)):
            if not least_squares:
                extend(q)
        return np.array(exact, dtype=np.float64).reshape(-1, 6), _NO_FLAGS
