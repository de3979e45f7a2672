"""``rtb_lm``, ``rtb_nr``, ``rtb_gn``: the C++ numerical IK solvers of roboticstoolbox-python
(Corke & Haviland, "Not your grandmother's toolbox - the Robotics Toolbox reinvented for Python",
ICRA 2021; solvers after Haviland & Corke, "Manipulator Differential Kinematics", arXiv
2207.01796/2207.01794, 2022): Levenberg-Marquardt ``ETS.ik_LM``, Newton-Raphson ``ETS.ik_NR``
and Gauss-Newton ``ETS.ik_GN``.

The ETS (elementary transform sequence) comes from the toolbox's own URDF reader applied to the
robot's chain URDF, ``base → tip``; one FK comparison at set-up checks it against the robot.

Settings: the toolbox's documented defaults (``ilimit = 30`` iterations per search,
``slimit = 100`` searches, later searches from random configurations; ``ik_LM`` with Chan's
damping ``method = "chan"``, ``k = 1.0``; ``ik_NR``/``ik_GN`` with ``pinv = True``) and
``joint_limits = True`` (solutions beyond a limit are rejected and the search goes on; the
limits the toolbox read are checked at set-up to be no wider than the robot's, so its
answers are never beyond the robot's limits). The
toolbox accepts a solution when ``E = ½ eᵀ W_e e < tol`` with ``e`` the position error (m)
stacked on the angle-axis rotation error (rad) and ``W_e = I``. Its default ``tol = 1e-6``
allows ‖e‖ up to 1.4e-3, far outside the testbed's default profile (1e-5 m, 1e-4 rad); here
``tol = 4e-11`` (‖e‖ < 8.9e-6), so that its acceptance implies the default profile.

Restarts draw from the C++ extension's random generator, whose state carries over between
calls: equal (target, seed) can give different answers, so the solvers are marked
non-deterministic. A solve ends within ``ilimit × slimit`` iterations (at most 10⁶ within the
options' bounds: 3.5 s for ``ik_LM``, 14 s for ``ik_NR`` here on an unreachable target).

Time budget: the toolbox has no time limit. With an interface ``time_budget``
(:meth:`solvers.base.Solver.solve`) the searches are run one per call (``slimit = 1``: the
first from the seed, the later ones from configurations drawn uniformly within the robot's
limits by a generator of this solver, as the toolbox draws its own), and the deadline is checked
between searches; ``iterations`` and ``info["searches"]`` count them all. A search of 30
iterations takes ~0.1 ms here, so a solve ends within about one search of its deadline.
Without a budget a solve is the toolbox's single call, unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option
from solvers.peer_support import (
    chain_urdf_file,
    check_library_limits,
    check_library_model,
    import_peer,
    missing_module,
)
from testbed.errors import SolverError
from testbed.robots import Robot

PACKAGE, MODULE = "roboticstoolbox-python", "roboticstoolbox"  # optional extra "peers"


@dataclass(frozen=True)
class RTBOptions:
    """Options of the roboticstoolbox solvers."""

    ilimit: int = option(30, "iterations per search (toolbox default)", bounds=(1, 1000))
    slimit: int = option(100, "searches, the later ones from random q (toolbox default)",
                         bounds=(1, 1000))
    tol: float = option(4e-11, "acceptance on E = ½eᵀe; 4e-11 implies the default profile",
                        bounds=(1e-30, 1.0))


def load_ets(robot: Robot) -> Any:
    """The toolbox's ETS of the robot's chain, read by its URDF reader."""
    rtb = import_peer(PACKAGE, MODULE)
    reader = import_peer(PACKAGE, "roboticstoolbox.models.URDF.URDFRobot")
    with chain_urdf_file(robot) as path:
        links, name = reader.URDF_file(str(path))[:2]
    return rtb.Robot(links, name=name).ets(start=robot.base, end=robot.tip)


class RTBSolver(Solver):
    """Base of the roboticstoolbox C++ solvers; subclasses name the ETS method."""

    Options = RTBOptions
    deterministic = False  # random restarts from the extension's global generator
    honours_deadline = True
    method: ClassVar[str]
    extra: ClassVar[dict[str, Any]] = {}

    @classmethod
    def skip(cls) -> str | None:
        return missing_module(PACKAGE, MODULE)

    def __init__(self, robot: Robot, options: RTBOptions | None = None) -> None:
        super().__init__(robot, options)
        self.ets = load_ets(robot)
        if self.ets.n != robot.nq:
            raise SolverError(f"{self.name}: the toolbox read {self.ets.n} joints for "
                              f"{robot.name}, which has {robot.nq}")
        check_library_model(self.name, robot, lambda q: self.ets.fkine(q).A)
        check_library_limits(self.name, robot, *self.ets.qlim)
        self._call = getattr(self.ets, self.method)
        self._rng = np.random.default_rng()

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        if self.deadline is not None:
            return self._solve_sliced(target, seed)
        opt = self.options
        sol = self._call(target, q0=seed, ilimit=opt.ilimit, slimit=opt.slimit, tol=opt.tol,
                         **self.extra)
        info = {"searches": sol.searches, "residual": sol.residual}
        if sol.success:
            return IKResult(sol.q, Status.SOLVED, sol.iterations, "converged", info)
        return IKResult(sol.q, Status.NOT_CONVERGED, sol.iterations,
                        f"no solution in {sol.searches} searches", info)

    def _solve_sliced(self, target: NDArray[np.float64], seed: NDArray[np.float64]
                      ) -> IKResult:
        """The searches one call at a time, the deadline checked between them."""
        opt = self.options
        iterations = 0
        start = seed
        for search in range(1, opt.slimit + 1):
            sol = self._call(target, q0=start, ilimit=opt.ilimit, slimit=1, tol=opt.tol,
                             **self.extra)
            iterations += sol.iterations
            info = {"searches": search, "residual": sol.residual}
            if sol.success:
                return IKResult(sol.q, Status.SOLVED, iterations, "converged", info)
            if search < opt.slimit and self._past_deadline():
                return IKResult(sol.q, Status.NOT_CONVERGED, iterations,
                                f"no solution in {search} searches: time budget reached", info)
            start = self.robot.random_q(self._rng)
        return IKResult(sol.q, Status.NOT_CONVERGED, iterations,
                        f"no solution in {opt.slimit} searches", info)


class RTBLevenbergMarquardt(RTBSolver):
    """``ETS.ik_LM`` (Chan's damping)."""

    name = "rtb_lm"
    description = "roboticstoolbox-python C++ Levenberg-Marquardt ik_LM (extra: peers)"
    method = "ik_LM"
    extra: ClassVar[dict[str, Any]] = {"method": "chan", "k": 1.0}


class RTBNewtonRaphson(RTBSolver):
    """``ETS.ik_NR``."""

    name = "rtb_nr"
    description = "roboticstoolbox-python C++ Newton-Raphson ik_NR (extra: peers)"
    method = "ik_NR"
    extra: ClassVar[dict[str, Any]] = {"pinv": True}


class RTBGaussNewton(RTBSolver):
    """``ETS.ik_GN``."""

    name = "rtb_gn"
    description = "roboticstoolbox-python C++ Gauss-Newton ik_GN (extra: peers)"
    method = "ik_GN"
    extra: ClassVar[dict[str, Any]] = {"pinv": True}
