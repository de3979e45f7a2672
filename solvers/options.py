"""Solver options: :func:`option` declares one (a dataclass field with a help text, choices and
bounds), :func:`parse_options` builds a solver's ``Options`` from keyword values and
:func:`check_options` holds a built one to its bounds.

Re-exported by :mod:`solvers.base`; :meth:`solvers.base.Solver.parse_options` is
:func:`parse_options` of the solver's class.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from testbed.errors import SolverError


@dataclass(frozen=True)
class NoOptions:
    """Options of a solver that has none."""


def option(default: Any, help: str, choices: Sequence[Any] | None = None,
           bounds: tuple[float | None, float | None] | None = None) -> Any:
    """Declare a solver option: a dataclass field with a help text, optional choices and
    optional inclusive ``bounds=(lo, hi)`` (None for an open end). The bounds are appended to
    the help text; every float option must be finite whatever its bounds."""
    if bounds is not None:
        help = f"{help}; {_span('value', bounds)}"
    return field(default=default, metadata={"help": help, "choices": choices,
                                            "bounds": bounds})


def parse_options(solver: str, options_type: type, options: dict[str, Any]) -> Any:
    """Validate keyword ``options`` of solver ``solver`` against ``options_type`` (its
    ``Options`` dataclass) and build it.

    Unknown names, wrong types, values outside an option's ``bounds`` and non-finite floats
    raise :class:`SolverError` naming the option and what it expects.
    """
    fields = {f.name: f for f in dataclasses.fields(options_type)}
    unknown = sorted(set(options) - set(fields))
    if unknown:
        valid = ", ".join(f"{n} (default {f.default!r})" for n, f in fields.items()) or "none"
        raise SolverError(f"solver {solver!r}: unknown option(s) {unknown}; valid: {valid}")
    values = {}
    for key, value in options.items():
        default = fields[key].default
        choices = fields[key].metadata.get("choices")
        if choices is not None and value not in choices:
            raise SolverError(
                f"solver {solver!r}: option {key}={value!r} is not one of {list(choices)}"
            )
        values[key] = _coerce(solver, key, value, default,
                              fields[key].metadata.get("bounds") is not None)
        _check_bounds(solver, key, values[key], fields[key].metadata.get("bounds"))
    return options_type(**values)


def check_options(solver: str, options: Any) -> None:
    """Raise :class:`SolverError` if a field of the built ``options`` of solver ``solver`` is
    not finite or outside its ``bounds`` (however ``Options`` was built)."""
    for f in dataclasses.fields(options):
        _check_bounds(solver, f.name, getattr(options, f.name), f.metadata.get("bounds"))


def _check_bounds(solver: str, key: str, value: Any,
                  bounds: tuple[float | None, float | None] | None) -> None:
    """Raise :class:`SolverError` if a numeric option is not finite or outside ``bounds``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if isinstance(value, float) and not math.isfinite(value):
        raise SolverError(f"solver {solver!r}: option {key}={value!r} must be a finite number")
    if bounds is None:
        return
    lo, hi = bounds
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise SolverError(f"solver {solver!r}: option {key}={value!r} is out of bounds; "
                          f"expected {_span(key, bounds)}")


def _span(key: str, bounds: tuple[float | None, float | None]) -> str:
    """``lo ≤ key ≤ hi`` (integers in full, floats in %g)."""
    def shown(v: float | None, open_end: str) -> str:
        return open_end if v is None else str(v) if isinstance(v, int) else f"{v:g}"
    return f"{shown(bounds[0], '−∞')} ≤ {key} ≤ {shown(bounds[1], '∞')}"


def _coerce(solver: str, key: str, value: Any, default: Any, numeric: bool = False) -> Any:
    """Coerce ``value`` to the type of ``default`` (int → float allowed), or raise. A
    ``numeric`` option (one with bounds) whose default is None takes None or a number (as a
    float)."""
    if default is None and numeric:
        if value is None:
            return None
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise SolverError(f"solver {solver!r}: option {key} expects a number or None, got "
                          f"{value!r}")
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
