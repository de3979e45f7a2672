"""``pybullet``: PyBullet's ``calculateInverseKinematics`` (Coumans & Bai, "PyBullet, a Python
module for physics simulation for games, robotics and machine learning", 2016-2021; damped least
squares of Buss's IK library) with null-space joint limits, on a DIRECT (headless) client that
loads the robot's chain URDF.

Settings from the PyBullet Quickstart Guide (section "Inverse Kinematics"): the null-space form
of ``calculateInverseKinematics`` with ``lowerLimits``, ``upperLimits``, ``jointRanges`` and
``restPoses``; ``currentPositions`` gives the seed; the solver ``IK_DLS`` (the default);
``maxNumIterations`` and ``residualThreshold`` per call. One call stops far from the target
(PyBullet's default 20 iterations and 1e-4 residual), so the call is iterated as PyBullet's
own example does for accurate IK (``examples/inverse_kinematics*.py``, "accurate IK"): set the
joints to the answer, measure the tip with PyBullet's forward kinematics (``getLinkState``
with ``computeForwardKinematics``), call again from there, until the tip is within
``position_tolerance`` and ``rotation_tolerance`` or ``max_calls`` is reached. The rest pose is
the current iterate, so the null-space term steers inside the limits without pulling the
converged answer off the target (a fixed rest pose kept every answer ~1e-3 m off in tests).
Answers are clamped to the limits after each call (the null-space limits are soft).

Measured (100 random targets, seed mid-range): the null-space form converges slowly (iiwa14
70 %, NERO 48 % verified within 50 calls, 85 % / 71 % within 200, 3-7 ms); without it and with
``joint_damping = 1e-6`` (options ``null_space = false, joint_damping = 1e-6``) the same loop
verifies 85 % / 78 % in ~80 µs, the limits then being kept by the clamping alone. The default
follows the null-space form, with 200 calls; the other is worth running as a variant.

A solve ends within ``max_calls × iterations`` DLS iterations (at most 10⁶ within the options'
bounds: 5 s here on an unreachable target), or earlier at the deadline of the interface
``time_budget`` (:meth:`solvers.base.Solver.solve`), checked between calls (one call of 20
iterations takes ~25 µs here). The tolerances are half the default profile's
because PyBullet's link frames agree with Pinocchio's only to ~3e-8 m; the harness verifies
every answer with Pinocchio anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solvers.base import IKResult, Solver, Status, option
from solvers.peer_support import (
    captured_setup_output,
    chain_urdf_file,
    check_library_model,
    import_peer,
    missing_module,
)
from testbed.errors import SolverError
from testbed.robots import Robot

PACKAGE = MODULE = "pybullet"  # optional extra "peers"


@dataclass(frozen=True)
class PyBulletOptions:
    """Options of :class:`PyBulletSolver`."""

    max_calls: int = option(200, "calculateInverseKinematics calls per solve",
                            bounds=(1, 5000))
    iterations: int = option(20, "maxNumIterations of each call (PyBullet's default)",
                             bounds=(1, 200))
    residual_threshold: float = option(1e-10, "residualThreshold of each call",
                                       bounds=(0.0, 1.0))
    null_space: bool = option(True, "null-space form with joint limits and ranges")
    joint_damping: float = option(0.1, "jointDamping of every joint (PyBullet's default 0.1)",
                                  bounds=(0.0, 1e6))
    position_tolerance: float = option(5e-6, "claimed solved below this position error (m)",
                                       bounds=(1e-15, 1.0))
    rotation_tolerance: float = option(5e-5, "claimed solved below this rotation error (rad)",
                                       bounds=(1e-15, 1.0))


class PyBulletSolver(Solver):
    """PyBullet ``calculateInverseKinematics``, iterated, on a DIRECT client."""

    name = "pybullet"
    description = "PyBullet calculateInverseKinematics (DLS, null-space limits), iterated " \
                  "(extra: peers)"
    Options = PyBulletOptions
    honours_deadline = True
    # Bullet's C++ code reports on stdout (b3Warning), as its URDF importer does at load: what
    # it prints while solving goes to info["stdout"]
    captures_stdout = True

    @classmethod
    def skip(cls) -> str | None:
        return missing_module(PACKAGE, MODULE)

    def __init__(self, robot: Robot, options: PyBulletOptions | None = None) -> None:
        super().__init__(robot, options)
        opt = self.options
        self._p = p = import_peer(PACKAGE, MODULE)
        self._client = p.connect(p.DIRECT)
        with chain_urdf_file(robot) as path, captured_setup_output(f"pybullet {robot.name}"):
            self._body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=self._client)
        infos = [p.getJointInfo(self._body, i, physicsClientId=self._client)
                 for i in range(p.getNumJoints(self._body, physicsClientId=self._client))]
        self._joints = [i for i, info in enumerate(infos) if info[2] == p.JOINT_REVOLUTE]
        names = tuple(infos[i][1].decode() for i in self._joints)
        tips = [i for i, info in enumerate(infos) if info[12].decode() == robot.tip]
        if names != tuple(robot.joint_names) or len(tips) != 1:
            raise SolverError(f"pybullet read joints {names} and {len(tips)} tip link(s) for "
                              f"{robot.name}; expected {robot.joint_names} and one {robot.tip!r}")
        self._tip = tips[0]
        lower, upper = robot.lower, robot.upper
        self._limits = {"lowerLimits": lower.tolist(), "upperLimits": upper.tolist(),
                        "jointRanges": (upper - lower).tolist()} if opt.null_space else {}
        self._limits["jointDamping"] = [opt.joint_damping] * robot.nq
        check_library_model(self.name, robot, self._fk_matrix, tolerance=1e-6)

    def __del__(self) -> None:
        client, p = getattr(self, "_client", None), getattr(self, "_p", None)
        if client is not None and p is not None and p.isConnected(client):
            p.disconnect(client)

    def _tip_pose(self, q: list[float]) -> tuple[tuple, tuple]:
        """PyBullet's tip position and quaternion ``(x, y, z, w)`` at ``q``."""
        p, client = self._p, self._client
        for joint, value in zip(self._joints, q):
            p.resetJointState(self._body, joint, value, physicsClientId=client)
        state = p.getLinkState(self._body, self._tip, computeForwardKinematics=True,
                               physicsClientId=client)
        return state[4], state[5]

    def _fk_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        position, quaternion = self._tip_pose(list(q))
        out = np.eye(4)
        out[:3, :3] = np.reshape(self._p.getMatrixFromQuaternion(quaternion), (3, 3))
        out[:3, 3] = position
        return out

    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        p, opt, client = self._p, self.options, self._client
        w, x, y, z = _quaternion_wxyz(target)
        position = target[:3, 3].tolist()
        orientation = [x, y, z, w]
        lower, upper = self.robot.lower.tolist(), self.robot.upper.tolist()
        q = np.clip(seed, self.robot.lower, self.robot.upper).tolist()
        for call in range(1, opt.max_calls + 1):
            rest = {"restPoses": q} if opt.null_space else {}
            answer = p.calculateInverseKinematics(
                self._body, self._tip, position, orientation, currentPositions=q,
                maxNumIterations=opt.iterations, residualThreshold=opt.residual_threshold,
                physicsClientId=client, **self._limits, **rest)
            q = [min(max(v, lo), hi) for v, lo, hi in zip(answer, lower, upper)]
            reached, quaternion = self._tip_pose(q)
            if math.dist(reached, position) <= opt.position_tolerance and \
                    _angle_between(quaternion, orientation) <= opt.rotation_tolerance:
                return IKResult(np.array(q), Status.SOLVED, call * opt.iterations,
                                "converged (PyBullet forward kinematics)", {"calls": call})
            if call < opt.max_calls and self._past_deadline():
                return IKResult(np.array(q), Status.NOT_CONVERGED, call * opt.iterations,
                                f"time budget reached after {call} calls", {"calls": call})
        return IKResult(np.array(q), Status.NOT_CONVERGED, opt.max_calls * opt.iterations,
                        f"not within tolerance after {opt.max_calls} calls",
                        {"calls": opt.max_calls})


def _angle_between(a: tuple, b: list) -> float:
    """Rotation angle (rad) between two unit quaternions ``(x, y, z, w)``: ``2·asin‖v‖`` of the
    vector part ``v`` of ``a⁻¹b``, well conditioned near zero (``acos`` of the dot product
    would turn PyBullet's ~1e-8 quaternion rounding into ~1e-4 rad)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    vx = aw * bx - bw * ax - (ay * bz - az * by)
    vy = aw * by - bw * ay - (az * bx - ax * bz)
    vz = aw * bz - bw * az - (ax * by - ay * bx)
    return 2.0 * math.asin(min(1.0, math.sqrt(vx * vx + vy * vy + vz * vz)))


def _quaternion_wxyz(target: NDArray[np.float64]) -> tuple[float, float, float, float]:
    from testbed.poses import rotation_to_quat

    w, x, y, z = rotation_to_quat(target[:3, :3])
    return float(w), float(x), float(y), float(z)
