"""What a solver answers: :class:`Status` (its claim), :class:`IKResult` (one answer) and the
status codes of batches (:data:`BATCH_STATUSES`, :data:`BATCH_CODES`).

Re-exported by :mod:`solvers.base` (import them from there or from :mod:`solvers`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from enum import Enum
from operator import attrgetter
from typing import Any

import numpy as np
from numpy.typing import NDArray


class Status(str, Enum):
    """Outcome claimed by a solver (the harness verifies ``SOLVED`` independently)."""

    SOLVED = "solved"
    UNREACHABLE = "unreachable"
    JOINT_LIMITS = "joint_limits"
    NOT_CONVERGED = "not_converged"
    SINGULAR = "singular"
    ERROR = "error"
    INVALID_INPUT = "invalid_input"
    """Only in batches: the row's target or seed breaks the input contract."""


BATCH_STATUSES: tuple[Status, ...] = (
    Status.SOLVED, Status.UNREACHABLE, Status.JOINT_LIMITS, Status.SINGULAR,
    Status.INVALID_INPUT, Status.NOT_CONVERGED, Status.ERROR)
"""Status of each code of :meth:`Solver.solve_batch` (code = index): 0 solved, 1 unreachable,
2 joint limits, 3 singular, 4 invalid input, 5 not converged, 6 error (0-4 are also the
arm-angle kernels' codes)."""
BATCH_CODES: dict[Status, int] = {status: code for code, status in enumerate(BATCH_STATUSES)}
"""Code of each status in :meth:`Solver.solve_batch`."""


def _frozen_field(slot: str, doc: str) -> property:
    """A read-only attribute of :class:`IKResult` over its private slot ``slot``: reading is
    one C-level slot read; assigning raises :class:`dataclasses.FrozenInstanceError`, as a
    frozen dataclass does."""
    name = slot[1:]

    def refuse(self: IKResult, value: Any) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r}")

    return property(attrgetter(slot), refuse, None, doc)


class IKResult:
    """One solver answer (immutable).

    Attributes:
        q: joint vector (rad), or None when the solver returns no configuration.
        status: the solver's claim.
        iterations: iterations (or restarts × iterations) spent; 0 for closed forms.
        message: human-readable detail.
        info: solver-specific extras (branch, arm angle, restarts, ...): a dict, one per
            answer (a caller may add to it).

    Built as ``IKResult(q, status, iterations=0, message="", info=None)``. It behaves as a
    frozen dataclass of those five fields (the same ``repr``, ``==`` comparing the fields in
    order, unhashable while ``info`` is a dict, assigning a field raises
    :class:`dataclasses.FrozenInstanceError`), kept in slots so that building one costs a few
    hundred nanoseconds. A solver on a hot path may return :func:`deferred_result` instead: the
    same object whose ``info`` dict is built from a small record on first read (then kept).
    """

    __slots__ = ("_build", "_info", "_iterations", "_message", "_q", "_record", "_status")
    __match_args__ = ("q", "status", "iterations", "message", "info")

    q = _frozen_field("_q", "joint vector (rad), or None when the solver returns none")
    status = _frozen_field("_status", "the solver's claim (:class:`Status`)")
    iterations = _frozen_field("_iterations", "iterations spent; 0 for closed forms")
    message = _frozen_field("_message", "human-readable detail")

    def __init__(self, q: NDArray[np.float64] | None, status: Status, iterations: int = 0,
                 message: str = "", info: Mapping[str, Any] | None = None) -> None:
        self._q = q
        self._status = status
        self._iterations = iterations
        self._message = message
        self._info = {} if info is None else info  # (_build, _record: read only when None)

    def _read_info(self) -> Mapping[str, Any]:
        info = self._info
        if info is None:  # deferred: built from the record once, then kept
            info = self._info = self._build(self._record)
            self._record = None
        return info

    def _refuse_info(self, value: Any) -> None:
        raise dataclasses.FrozenInstanceError("cannot assign to field 'info'")

    info = property(_read_info, _refuse_info, None,
                    "solver-specific extras (a dict; built on first read for a deferred "
                    "result)")

    @property
    def success(self) -> bool:
        """The solver's own claim: ``status == SOLVED`` (not verified)."""
        return self._status is Status.SOLVED

    def _fields(self) -> tuple[Any, ...]:
        return (self._q, self._status, self._iterations, self._message, self.info)

    def __repr__(self) -> str:
        return (f"{type(self).__qualname__}(q={self._q!r}, status={self._status!r}, "
                f"iterations={self._iterations!r}, message={self._message!r}, "
                f"info={self.info!r})")

    def __eq__(self, other: object) -> bool:
        if other.__class__ is self.__class__:
            return self._fields() == other._fields()  # type: ignore[attr-defined]
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self._fields())

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return type(self), self._fields()


_new_result = object.__new__


def deferred_result(q: NDArray[np.float64] | None, status: Status, iterations: int,
                    message: str, build: Callable[[Any], Mapping[str, Any]], record: Any
                    ) -> IKResult:
    """An :class:`IKResult` whose ``info`` is ``build(record)``, called on the first read of
    ``info`` (and by ``repr``, ``==`` and pickling), so that a caller who reads only ``q`` and
    ``status`` never pays for the dict. ``record`` must not change afterwards (a tuple of the
    compiled call's outputs, say); ``build`` must return a new dict on every call."""
    result = _new_result(IKResult)
    result._q = q
    result._status = status
    result._iterations = iterations
    result._message = message
    result._info = None
    result._build = build
    result._record = record
    return result
