"""The common solver interface: :class:`Solver`, :class:`IKResult`, :class:`Status`.

A new solver is one subclass in its own module: set ``name``, ``description``, an ``Options``
dataclass (every field has a default and a docstring-like ``metadata["help"]``), implement
``_solve(target, seed)`` and register the class in :mod:`solvers.registry`.

Conventions: ``target`` is ``transform_tip_to_base`` (4×4, metres), ``seed`` and ``q`` are joint
vectors in radians ordered as ``robot.joint_names``.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from types import ModuleType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.errors import InvalidPoseError, SolverError
from testbed.robots import Robot


class Status(str, Enum):
    """Outcome claimed by a solver (the harness verifies ``SOLVED`` independently)."""

    SOLVED = "solved"
    UNREACHABLE = "unreachable"
    JOINT_LIMITS = "joint_limits"
    NOT_CONVERGED = "not_converged"
    SINGULAR = "singular"
    ERROR = "error"


@dataclass(frozen=True, init=False)
class IKResult:
    """One solver answer.

    Attributes:
        q: joint vector (rad), or None when the solver returns no configuration.
        status: the solver's claim.
        iterations: iterations (or restarts × iterations) spent; 0 for closed forms.
        message: human-readable detail.
        info: solver-specific extras (branch, arm angle, restarts, ...).
    """

    q: NDArray[np.float64] | None
    status: Status
    iterations: int = 0
    message: str = ""
    info: Mapping[str, Any] = field(default_factory=dict)

    def __init__(self, q: NDArray[np.float64] | None, status: Status, iterations: int = 0,
                 message: str = "", info: Mapping[str, Any] | None = None) -> None:
        # Written through __dict__ (the instance is still frozen): the generated frozen
        # __init__ calls object.__setattr__ per field, which was ~1 µs of a 5 µs solve.
        fields = self.__dict__
        fields["q"] = q
        fields["status"] = status
        fields["iterations"] = iterations
        fields["message"] = message
        fields["info"] = {} if info is None else info

    @property
    def success(self) -> bool:
        """The solver's own claim: ``status == SOLVED`` (not verified)."""
        return self.status is Status.SOLVED


@dataclass(frozen=True)
class NoOptions:
    """Options of a solver that has none."""


def option(default: Any, help: str, choices: Sequence[Any] | None = None) -> Any:
    """Declare a solver option: a dataclass field with a help text and optional choices."""
    return field(default=default, metadata={"help": help, "choices": choices})


def optional_import(module: str) -> tuple[ModuleType | None, str | None]:
    """Import an optional dependency: ``(module, None)``, or ``(None, the ImportError text)``
    so that the solver can report itself unavailable instead of failing at import."""
    try:
        return importlib.import_module(module), None
    except ImportError as exc:
        return None, str(exc)


def missing_package(pip_name: str, error: str | None) -> str | None:
    """``skip()`` reason for an optional package of the ``peers`` extra (None if importable)."""
    if error is None:
        return None
    return f"package {pip_name} not installed (pip install 'ik-testbed[peers]'): {error}"


def check_target(target: ArrayLike) -> NDArray[np.float64]:
    """Cheap hot-path check of a target: a finite 4×4 float array (orthonormality not checked)."""
    arr = np.asarray(target, dtype=np.float64)
    if arr.shape != (4, 4):
        raise InvalidPoseError(f"target: expected a 4x4 homogeneous matrix, got shape {arr.shape}")
    if not math.isfinite(float(arr.sum())):
        raise InvalidPoseError("target: contains NaN or infinite entries")
    return arr


class Solver(ABC):
    """Base class of every IK solver.

    Subclasses set ``name``, ``description`` and ``Options``, and implement :meth:`_solve`.
    They may override :meth:`check_robot` (refuse robots they cannot handle, with a reason),
    :meth:`skip` (why the solver is unavailable here, e.g. a missing package) and
    :meth:`warmup` (one-time compilation, kept out of timings).
    """

    name: ClassVar[str]
    description: ClassVar[str]
    Options: ClassVar[type] = NoOptions
    deterministic: ClassVar[bool] = True
    """Whether equal (target, seed) always give the same answer (False for time-limited
    randomised searches such as TRAC-IK)."""
    tolerance: ClassVar[str] = "default"
    """The verification profile (:data:`testbed.TOLERANCES`) the solver's own acceptance test
    matches; the conformance suite holds its claims to it."""

    def __init__(self, robot: Robot, options: Any | None = None) -> None:
        self.check_robot(robot)
        self.robot = robot
        self.options = options if options is not None else self.Options()

    # -------------------------------------------------------------- class-level hooks
    @classmethod
    def skip(cls) -> str | None:
        """Reason the solver cannot run here (missing dependency), or None."""
        return None

    @classmethod
    def check_robot(cls, robot: Robot) -> None:
        """Raise :class:`SolverError` if the solver cannot handle ``robot``."""

    @classmethod
    def parse_options(cls, **options: Any) -> Any:
        """Validate keyword options against ``Options`` and build it.

        Unknown names and wrong types raise :class:`SolverError` listing the valid options.
        """
        fields = {f.name: f for f in dataclasses.fields(cls.Options)}
        unknown = sorted(set(options) - set(fields))
        if unknown:
            valid = ", ".join(f"{n} (default {f.default!r})" for n, f in fields.items()) or "none"
            raise SolverError(f"solver {cls.name!r}: unknown option(s) {unknown}; valid: {valid}")
        values = {}
        for key, value in options.items():
            default = fields[key].default
            choices = fields[key].metadata.get("choices")
            if choices is not None and value not in choices:
                raise SolverError(
                    f"solver {cls.name!r}: option {key}={value!r} is not one of {list(choices)}"
                )
            values[key] = _coerce(cls.name, key, value, default)
        return cls.Options(**values)

    # -------------------------------------------------------------- solving
    def solve(self, target: ArrayLike, seed: ArrayLike | None = None) -> IKResult:
        """Solve IK for ``target`` (tip pose in the base frame) starting from ``seed``.

        ``seed`` defaults to the mid-range configuration. Bad input (wrong shape, NaN) raises
        ``ValueError``; an unreachable target is a normal result.
        """
        target = check_target(target)
        seed_q = self.robot.neutral if seed is None else self.robot.check_q(seed, "seed")
        return self._solve(target, seed_q)

    @abstractmethod
    def _solve(self, target: NDArray[np.float64], seed: NDArray[np.float64]) -> IKResult:
        """Solve one validated target from one validated seed."""

    def solve_trajectory(
        self, targets: Sequence[ArrayLike] | NDArray[np.float64], seed: ArrayLike | None = None
    ) -> list[IKResult]:
        """Solve targets in order, warm-starting each from the previous answer.

        When an answer has no ``q``, the next target starts from the last returned ``q``.
        """
        current = self.robot.neutral if seed is None else self.robot.check_q(seed, "seed")
        results = []
        for target in targets:
            result = self.solve(target, current)
            results.append(result)
            if result.q is not None:
                current = result.q
        return results

    def warmup(self) -> None:
        """One-time preparation kept out of the timings (default: one solve at the neutral pose)."""
        self.solve(self.robot.fk(self.robot.neutral), self.robot.neutral)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.robot.name!r}, {self.options})"


def _coerce(solver: str, key: str, value: Any, default: Any) -> Any:
    """Coerce ``value`` to the type of ``default`` (int → float allowed), or raise."""
    if default is None or (isinstance(default, str) and isinstance(value, str)):
        return value
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif isinstance(value, type(default)):
        return value
    raise SolverError(
        f"solver {solver!r}: option {key} expects {type(default).__name__}, got {value!r}"
    )
