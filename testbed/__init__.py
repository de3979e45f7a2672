"""ik-testbed: a comparative inverse-kinematics testbed (the harness package).

Public API: :func:`load_robot`, :class:`Robot`, :func:`random_reachable_targets`,
:func:`verify`, :class:`Tolerance`; the runner's :func:`run`, :func:`load_results`,
:func:`write_report` and :class:`Results` (:mod:`testbed.api`); ``testbed.report(results)``
builds a report in memory (:mod:`testbed.report` is a callable module).
Conventions are stated in :mod:`testbed.poses`.
"""

from __future__ import annotations

from testbed import report
from testbed.api import load_results, run, write_report
from testbed.errors import TestbedError
from testbed.results import Results
from testbed.robots import Robot, load_robot, robot_names
from testbed.targets import random_reachable_targets
from testbed.verify import TOLERANCES, Tolerance, Verdict, verify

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
__version__ = "0.1.0"
