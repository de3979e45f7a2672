"""The solver registry: names → classes, imported lazily so a missing optional dependency makes a
solver *unavailable* (with the reason) instead of breaking ``import solvers``."""

from __future__ import annotations

import importlib
from functools import cache
from typing import Any

from solvers.base import Solver
from testbed.errors import SolverError, SolverUnavailableError
from testbed.robots import Robot

# name -> "module:Class" (imported lazily) or a Solver subclass. Order is the display order.
REGISTRY: dict[str, str | type[Solver]] = {
    "arm_angle": "solvers.arm_angle.solver:ArmAngleSolver",
    "arm_angle_fixed": "solvers.arm_angle_baselines:ArmAngleFixed",
    "arm_angle_grid": "solvers.arm_angle_baselines:ArmAngleGrid",
    "pinocchio_dls": "solvers.pinocchio_dls:PinocchioDLS",
    "mink": "solvers.mink_ik:MinkSolver",
    "trac_ik": "solvers.trac_ik:TracIKSolver",
    "eaik": "solvers.eaik_ik:EAIKSolver",
    "ik_geo": "solvers.ik_geo_ik:IKGeoSolver",
    "rtb_lm": "solvers.rtb_ik:RTBLevenbergMarquardt",
    "rtb_nr": "solvers.rtb_ik:RTBNewtonRaphson",
    "rtb_gn": "solvers.rtb_ik:RTBGaussNewton",
    "ikpy": "solvers.ikpy_ik:IKPySolver",
    "pybullet": "solvers.pybullet_ik:PyBulletSolver",
    "pink": "solvers.pink_ik:PinkSolver",
    "drake": "solvers.drake_ik:DrakeSolver",
}


@cache
def _load(name: str) -> tuple[type[Solver] | None, str | None]:
    """(class, None) or (None, reason it is unavailable)."""
    entry = REGISTRY[name]
    if isinstance(entry, str):
        module_name, class_name = entry.split(":")
        try:
            cls = getattr(importlib.import_module(module_name), class_name)
        except ImportError as exc:
            return None, f"import failed: {exc}"
    else:
        cls = entry
    reason = cls.skip()
    return (None, reason) if reason else (cls, None)


def register(name: str, cls: type[Solver] | str) -> None:
    """Register a solver class (or a lazy ``"module:Class"`` path) under ``name``."""
    if isinstance(cls, type) and not issubclass(cls, Solver):
        raise SolverError(f"{cls!r} is not a Solver subclass")
    REGISTRY[name] = cls
    _load.cache_clear()


def unregister(name: str) -> None:
    """Remove a registered solver (no error if absent)."""
    REGISTRY.pop(name, None)
    _load.cache_clear()


def registered() -> list[str]:
    """Every registered solver name, available here or not."""
    return list(REGISTRY)


def available() -> list[str]:
    """Names of the solvers that can run here."""
    return [name for name in REGISTRY if _load(name)[0] is not None]


def unavailable() -> dict[str, str]:
    """Registered solvers that cannot run here, with the reason."""
    return {name: reason for name in REGISTRY if (reason := _load(name)[1]) is not None}


def solver_class(name: str) -> type[Solver]:
    """The class of a registered, available solver; clear errors otherwise."""
    if name not in REGISTRY:
        raise SolverError(f"unknown solver {name!r}; registered solvers: {', '.join(REGISTRY)}")
    cls, reason = _load(name)
    if cls is None:
        raise SolverUnavailableError(f"solver {name!r} is unavailable here: {reason}")
    return cls


def make(name: str, robot: Robot, **options: Any) -> Solver:
    """Build solver ``name`` for ``robot`` with keyword ``options``.

    Raises :class:`SolverError` for an unknown name or option (listing the valid ones), and when
    the solver cannot handle the robot (with the reason).
    """
    cls = solver_class(name)
    return cls(robot, cls.parse_options(**options))
