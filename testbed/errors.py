"""The exception hierarchy: every error the project raises derives from :class:`TestbedError`.

An unreachable target is *not* an error: solvers return it as a normal result. An exception
raised inside a solver (by the solver's own code or a peer library) after its input was
validated is not an error of the caller either: :meth:`solvers.base.Solver.solve` returns it as
``IKResult(None, Status.ERROR, message=...)``.

Every class below also derives from :class:`ValueError` (except :class:`TestbedError` itself),
so code written against the standard library's convention still catches bad input.
``tests/test_contract.py`` enforces the root: no module of ``testbed`` or ``solvers`` raises a
built-in exception class for bad input.
"""

from __future__ import annotations


class TestbedError(Exception):
    """Root of all errors raised by ``testbed`` and ``solvers``."""

    __test__ = False  # not a pytest test class


class InvalidInputError(TestbedError, ValueError):
    """A value given to a public function has the wrong type, shape or range."""


class InvalidPoseError(InvalidInputError):
    """A pose is not a real, finite 4×4 rigid transform (see :mod:`testbed.poses`)."""


class InvalidJointsError(InvalidInputError):
    """A joint vector (seed, configuration) has the wrong length or non-finite or out-of-bound
    entries (see :func:`testbed.poses.check_joints`)."""


class RobotModelError(TestbedError, ValueError):
    """A robot cannot be loaded: unknown name, bad URDF, no serial chain, unsupported joint."""


class RobotIdentityError(RobotModelError):
    """Two robots of a config cannot be told apart, or a run's robot record does not match."""


class SolverError(TestbedError, ValueError):
    """Unknown solver, unknown, ill-typed or out-of-bounds option, or a robot the solver cannot
    handle."""


class SolverUnavailableError(SolverError):
    """The solver is registered but an optional dependency is missing."""


class ConfigError(TestbedError, ValueError):
    """An experiment configuration is invalid."""


class RunDataError(TestbedError, ValueError):
    """A run directory (``trials.parquet``, ``metadata.json``) is missing, unreadable or has no
    rows of the kind asked for."""


class RunDirectoryError(TestbedError, ValueError):
    """The run directory cannot be used as asked (exists without ``--resume``/``--force``,
    belongs to another config, or is locked by another run)."""


class DiskWriteError(TestbedError):
    """A file of the run could not be written (a full disk, a quota, an I/O error); the
    message names the file. Exit code 2."""


class RunInterrupted(TestbedError):
    """The run was interrupted (SIGINT); finished shards are saved (exit code 130)."""


class UsageError(TestbedError, ValueError):
    """A command-line argument is malformed (exit code 2)."""
