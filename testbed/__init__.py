"""ik-testbed: a comparative inverse-kinematics testbed (the harness package).

Public API: :func:`load_robot`, :class:`Robot`, :func:`random_reachable_targets`,
:func:`verify`, :class:`Tolerance`; the runner's :func:`run`, :func:`load_results`,
:func:`write_report` and :class:`Results` (:mod:`testbed.api`); ``testbed.report(results)``
builds a report in memory (:mod:`testbed.report` is a callable module).
Conventions are stated in :mod:`testbed.poses`.

The package face is lazy (PEP 562): ``import testbed`` (and so ``import solvers``, which uses
the harness's core modules) loads none of these names until one is first used, so a solver
user does not pay for the harness's pandas, pyarrow, matplotlib or dask.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_LAZY: dict[str, str] = {
    "TOLERANCES": "testbed.verify",
    "Results": "testbed.results",
    "Robot": "testbed.robots",
    "TestbedError": "testbed.errors",
    "Tolerance": "testbed.verify",
    "Verdict": "testbed.verify",
    "load_results": "testbed.api",
    "load_robot": "testbed.robots",
    "random_reachable_targets": "testbed.targets",
    "robot_names": "testbed.robots",
    "run": "testbed.api",
    "verify": "testbed.verify",
    "write_report": "testbed.api",
}
"""Public name → the module that defines it (imported on first use)."""

_SUBMODULES = frozenset({"report"})
"""Public names that are submodules themselves (:mod:`testbed.report` is callable)."""

__all__ = [
    "TOLERANCES",
    "Results",
    "Robot",
    "TestbedError",
    "Tolerance",
    "Verdict",
    "load_results",
    "load_robot",
    "random_reachable_targets",
    "report",
    "robot_names",
    "run",
    "verify",
    "write_report",
]

if TYPE_CHECKING:  # what type checkers and IDEs see
    from testbed import report
    from testbed.api import load_results, run, write_report
    from testbed.errors import TestbedError
    from testbed.results import Results
    from testbed.robots import Robot, load_robot, robot_names
    from testbed.targets import random_reachable_targets
    from testbed.verify import TOLERANCES, Tolerance, Verdict, verify


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562) and keep the name."""
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'testbed' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | _SUBMODULES)


class _Face(ModuleType):
    """The package's module type: a public name that is also a submodule's name (``verify``
    the function, :mod:`testbed.verify` the module) stays the public name when the import
    system binds the submodule on the package after loading it."""

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, ModuleType) and value.__name__ == f"{__name__}.{name}" \
                and _LAZY.get(name) == value.__name__:
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Face
