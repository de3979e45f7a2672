"""``eaik``: EAIK (analytical IK by subproblem decomposition) on the 6R arm left when one joint
is locked; see :mod:`solvers.locked_joint` for the conventions and the lock policy."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from solvers.base import missing_package, optional_import
from solvers.locked_joint import LockedJointSolver, LockedOptions
from testbed.errors import SolverError
from testbed.robots import Robot

_eaik_hp, _IMPORT_ERROR = optional_import("eaik.IK_HP")  # optional extra "peers"


class EAIKSolver(LockedJointSolver):
    """EAIK on the locked-joint 6R chain (H, P from the model)."""

    name = "eaik"
    description = "EAIK subproblem-decomposition IK, one joint locked (extra: peers)"

    @classmethod
    def skip(cls) -> str | None:
        return missing_package("EAIK", _IMPORT_ERROR)

    def __init__(self, robot: Robot, options: LockedOptions | None = None) -> None:
        super().__init__(robot, options)
        # EAIK raises at IK time for a chain it has no decomposition for: refuse it here
        probe = _eaik_hp.HPRobot(*self.locked_chain(float(robot.neutral[self._locked]))[:2])
        if not probe.hasKnownDecomposition():
            raise SolverError(f"eaik: no subproblem decomposition is known for {robot.name} with "
                              f"joint {self._locked + 1} locked ({probe.getKinematicFamily()})")

    def _candidates(self, value: float, target: NDArray[np.float64]) -> list[NDArray]:
        axes, offsets, home = self.locked_chain(value)
        robot = _eaik_hp.HPRobot(axes, offsets)  # EAIK remodels the reference points itself
        goal = target.copy()
        goal[:3, :3] = target[:3, :3] @ home[:3, :3].T
        solution = robot.IK(goal)
        return [q for q, ls in zip(np.asarray(solution.Q), solution.is_LS) if not ls]
