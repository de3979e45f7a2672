"""The solver registry: names → classes, imported lazily so a missing optional dependency makes a
solver *unavailable* (with the reason) instead of breaking ``import solvers``.

Out-of-tree solvers are found through the entry-point group ``ik_testbed.solvers``
(:mod:`testbed.plugins`, ``docs/plugins.md``): each entry point ``name = "module:Class"`` adds
``name`` after the built-in solvers, discovered on first use of the registry and imported only
when the solver is first needed. A plugin that cannot be used (its import fails, it is not a
:class:`Solver` subclass, its class's ``name`` differs from the entry point's, two packages
declare one name) is listed as unavailable with the reason, like a solver whose package is
missing. A plugin named like a solver already registered (a built-in) never replaces it: it is
listed, unavailable, as ``name@package``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from functools import cache
from importlib.metadata import EntryPoint
from typing import Any

from solvers.base import Solver
from testbed import plugins
from testbed.errors import SolverError, SolverUnavailableError
from testbed.robots import Robot
from testbed.suggest import did_you_mean


@dataclass(frozen=True)
class Unusable:
    """A registry entry that can never be loaded (a broken plugin), with the reason."""

    reason: str


# name -> "module:Class" (imported lazily), a Solver subclass, a plugin's EntryPoint (loaded
# lazily) or an Unusable plugin. Order is the display order.
REGISTRY: dict[str, str | type[Solver] | EntryPoint | Unusable] = {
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


BUILTIN: frozenset[str] = frozenset(REGISTRY)
"""Names of the solvers that ship with the testbed."""
_plugin_keys: list[str] = []  # REGISTRY keys added by discover_plugins
_plugins_found = False


def discover_plugins(refresh: bool = False) -> None:
    """Add the ``ik_testbed.solvers`` entry points to :data:`REGISTRY` (once; again with
    ``refresh``, e.g. after installing a package in a running process). Reads metadata only:
    a plugin's module is imported when the solver is first needed (:func:`solver_class`)."""
    global _plugins_found
    if _plugins_found and not refresh:
        return
    _plugins_found = True
    for key in _plugin_keys:
        REGISTRY.pop(key, None)
    _plugin_keys.clear()
    for name, ep in plugins.find_entry_points(plugins.SOLVER_GROUP).items():
        if name not in REGISTRY:
            key, entry = name, (Unusable(ep) if isinstance(ep, str) else ep)
        else:  # never replace a built-in (or a solver registered in code)
            dist = getattr(ep, "dist", None) if not isinstance(ep, str) else None
            key = f"{name}@{dist.name if dist is not None else 'plugin'}"
            what = "the built-in solver" if name in BUILTIN else "the registered solver"
            where = ep if isinstance(ep, str) else plugins.origin(ep)
            entry = Unusable(f"{where}: the name {name!r} is taken by {what} {name!r}; "
                             "rename the entry point")
        REGISTRY[key] = entry
        _plugin_keys.append(key)
    _load.cache_clear()


def _plugin_class(name: str, ep: EntryPoint) -> tuple[type[Solver] | None, str | None]:
    """Load a plugin's class and check it is a usable Solver registered under its own name."""
    obj = plugins.load_entry_point(ep)
    if isinstance(obj, str):
        return None, obj
    if not (isinstance(obj, type) and issubclass(obj, Solver)):
        return None, (f"{plugins.origin(ep)} is {type(obj).__name__} {obj!r:.80}, not a "
                      "subclass of solvers.base.Solver")
    if getattr(obj, "name", None) != name:
        return None, (f"{plugins.origin(ep)}: class {obj.__name__} has name "
                      f"{getattr(obj, 'name', None)!r}; it must equal the entry point's name "
                      f"{name!r} (rows are labelled with it)")
    return obj, None


@cache
def _load(name: str) -> tuple[type[Solver] | None, str | None]:
    """(class, None) or (None, reason it is unavailable)."""
    discover_plugins()
    entry = REGISTRY[name]
    if isinstance(entry, Unusable):
        return None, entry.reason
    if plugins.is_entry_point(entry):
        cls, reason = _plugin_class(name, entry)
        if cls is None:
            return None, reason
        try:
            reason = cls.skip()
        except Exception as exc:  # a plugin's own hook must not break the listing
            return None, f"{plugins.origin(entry)}: skip() raised {type(exc).__name__}: {exc}"
        return (None, reason) if reason else (cls, None)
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
    """Every registered solver name (built-in, then plugins), available here or not."""
    discover_plugins()
    return list(REGISTRY)


def available() -> list[str]:
    """Names of the solvers that can run here."""
    discover_plugins()
    return [name for name in REGISTRY if _load(name)[0] is not None]


def unavailable() -> dict[str, str]:
    """Registered solvers that cannot run here, with the reason."""
    discover_plugins()
    return {name: reason for name in REGISTRY if (reason := _load(name)[1]) is not None}


def solver_class(name: str) -> type[Solver]:
    """The class of a registered, available solver; clear errors otherwise."""
    discover_plugins()
    if name not in REGISTRY:
        raise SolverError(f"unknown solver {name!r}{did_you_mean(name, REGISTRY)}; registered "
                          f"solvers: {', '.join(REGISTRY)}")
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
