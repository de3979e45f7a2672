"""``ikpy``: IKPy (Manceron, "IKPy", https://github.com/Phylliade/ikpy; an optimisation-based IK
library in pure Python on SciPy) on the robot's chain URDF.

The chain comes from IKPy's own URDF reader (``Chain.from_urdf_file`` from the base link, the
revolute joints active, the fixed ones inactive); one FK comparison at set-up checks it against
the robot. Settings: IKPy's documented defaults for a full-pose target,
``inverse_kinematics_frame(target, initial_position, orientation_mode="all")`` with its default
optimiser ``least_squares`` (SciPy's bounded trust-region reflective least squares on the
position error stacked on the rotation-matrix entries' error, the joint limits as bounds) and
its default tolerances. IKPy returns a configuration but no success flag, so the claim is
decided by IKPy's own forward kinematics against the default tolerance profile (1e-5 m,
1e-4 rad): one FK of the one answer, which the harness then verifies independently.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option
from solvers.peer_support import (
    chain_urdf_file,
    check_library_model,
    import_peer,
    missing_module,
)
from testbed.errors import SolverError
from testbed.poses import position_error, rotation_error
from testbed.robots import Robot

PACKAGE, MODULE = "ikpy", "ikpy"  # optional extra "peers"


@dataclass(frozen=True)
class IKPyOptions:
    """Options of :class:`IKPySolver`."""

    position_tolerance: float = option(1e-5, "claimed solved below this position error (m)")
    rotation_tolerance: float = option(1e-4, "claimed solved below this rotation error (rad)")


class IKPySolver(Solver):
    """IKPy's ``inverse_kinematics_frame`` (SciPy least squares within the joint bounds)."""

    name = "ikpy"
    description = "IKPy optimisation IK (SciPy least_squares, bounded) on the chain URDF " \
                  "(extra: peers)"
    Options = IKPyOptions

    @classmethod
    def skip(cls) -> str | None:
        return missing_module(PACKAGE, MODULE)

    def __init__(self, robot: Robot, options: IKPyOptions | None = None) -> None:
        super().__init__(robot, options)
        ikpy_chain = import_peer(PACKAGE, "ikpy.chain")
        with chain_urdf_file(robot) as path:
            with warnings.catch_warnings():  # the probe (all links active) warns on fixed ones
                warnings.simplefilter("ignore", UserWarning)
                probe = ikpy_chain.Chain.from_urdf_file(str(path), base_elements=[robot.base])
            mask = [link.joint_type == "revolute" for link in probe.links]
            self.chain = ikpy_chain.Chain.from_urdf_file(
                str(path), base_elements=[robot.base], active_links_mask=mask)
        self._active = np.flatnonzero(mask)
        if len(self._active) != robot.nq:
            raise SolverError(f"ikpy read {len(self._active)} revolute joints for {robot.name}, "
                              f"which has {robot.nq}")
        self._full = np.zeros(len(mask))
        check_library_model(self.name, robot, self._fk)

    def _fk(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        full = self._full.copy()
        full[self._active] = q
        return self.chain.forward_kinematics(full)

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        start = self._full.copy()
        start[self._active] = seed
        with warnings.catch_warnings():  # a seed on a bound is nudged inside with a warning
            warnings.simplefilter("ignore", UserWarning)
            full = self.chain.inverse_kinematics_frame(target, initial_position=start,
                                                       orientation_mode="all")
        q = np.asarray(full, dtype=np.float64)[self._active]
        pose = self.chain.forward_kinematics(full)
        opt = self.options
        if position_error(pose, target) <= opt.position_tolerance and \
                rotation_error(pose, target) <= opt.rotation_tolerance:
            return IKResult(q, Status.SOLVED, 0, "converged (IKPy forward kinematics)")
        return IKResult(q, Status.NOT_CONVERGED, 0, "optimiser stopped away from the target")
