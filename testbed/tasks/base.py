"""The task-kind plugin interface: one :class:`TaskKind` subclass per kind of experiment task.

A task kind owns everything about its kind (qpbenchmark's ``TestSet`` is the model):

* ``Spec``: its config schema, a pydantic model with a ``kind`` literal (validated strictly,
  documented field by field: ``ik-testbed config --schema`` prints it);
* :meth:`TaskKind.build`: the concrete targets for one robot, deterministic from a seed;
* :meth:`TaskKind.chunks`: how its targets split into shards (units of work);
* :meth:`TaskKind.build_chunk`: the targets of one shard only, equal row by row to those of
  :meth:`TaskKind.build` (so memory is bounded by the shard and a Dask worker builds only
  its own shards; the default builds the whole task);
* :meth:`TaskKind.run`: the timed run of one solver over one chunk, returning trial columns
  (:mod:`testbed.results`; the harness verifies them afterwards);
* :meth:`TaskKind.summarize`: the aggregates of one (robot, variant, task) group, and
  ``summary_columns`` / ``title`` for the report.

Adding a task kind is one module with one subclass, registered in :mod:`testbed.tasks` (or by
an ``ik_testbed.tasks`` entry point).
"""

from __future__ import annotations

import functools
import gc
import time
import warnings
from abc import ABC, abstractmethod
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from testbed.robots import Robot
from testbed.verify import Tolerance

MAX_TARGETS = 1_000_000
"""Largest number of targets (poses) of one task, and of ψ samples × targets of a sweep."""
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$"
"""Experiment, task and label names: safe as file names (they name result files)."""

Name = Annotated[str, Field(pattern=NAME_PATTERN)]
Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Matrix3 = Annotated[list[Vector3], Field(min_length=3, max_length=3)]
Count = Annotated[int, Field(ge=1, le=MAX_TARGETS)]


class Strict(BaseModel):
    """A strictly validated, frozen config model (unknown keys refused, floats finite)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class TaskSpec(Strict):
    """Fields every task has; a kind's ``Spec`` adds ``kind: Literal[...]`` and its own."""

    name: Name
    robots: list[str] | None = Field(None, min_length=1,
                                     description="robots the task is for, by id or as "
                                     "`robots` names them (default: all)")


@dataclass
class TaskInstance:
    """A task made concrete for one robot: targets (n, 4, 4) and what the kind needs."""

    name: str
    kind: str
    targets: NDArray[np.float64]
    target_seed: int
    seeds: NDArray[np.float64] | None = None  # one initial guess per target
    start: NDArray[np.float64] | None = None  # trajectories: the first seed
    extra: dict[str, Any] = field(default_factory=dict)
    reachability: NDArray[np.str_] | None = None
    """Per target: "reachable", "unreachable" or "unknown" (:mod:`testbed.tasks.
    reachability`); None: not classified."""
    offset: int = 0
    """Task index of ``targets[0]``: 0 for a whole task, a chunk's start for the instance of
    :meth:`TaskKind.build_chunk` (the spans given to :meth:`TaskKind.run` index
    ``targets``; the rows' ``index`` column adds the offset)."""


@dataclass(frozen=True)
class RunContext:
    """What the runner gives a task's :meth:`TaskKind.run`."""

    tolerance: Tolerance
    time_budget: float
    """s per solve (per target of a trajectory); passed to solvers that accept it."""


def budget_kwargs(solver: Any, budget: float) -> dict[str, float]:
    """``{"time_budget": budget}`` when ``solver.solve`` takes that keyword, else ``{}``."""
    import inspect

    try:
        params = inspect.signature(solver.solve).parameters
    except (TypeError, ValueError):
        params = {}
    if "time_budget" in params:
        return {"time_budget": budget}
    _warn_no_budget(type(solver).__name__)
    return {}


@functools.cache
def _warn_no_budget(solver_class: str) -> None:
    """Say once per solver class that it runs without the deadline (never silently)."""
    warnings.warn(f"{solver_class}.solve() takes no time_budget keyword: it runs without the "
                  "config's deadline (the report still charges failures the budget)",
                  stacklevel=3)


@contextmanager
def gc_paused():
    """Pause Python's garbage collector for a block of timed solves (as ``timeit`` does)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def timed_call(call, *args, **kwargs) -> tuple[Any, int, str]:
    """(result or None, elapsed ns, error text) of one call; an exception is recorded."""
    start = time.perf_counter_ns()
    try:
        result, error = call(*args, **kwargs), ""
    except Exception as exc:  # a solver that raises is recorded, the run goes on
        result, error = None, f"{type(exc).__name__}: {exc}"
    return result, time.perf_counter_ns() - start, error


class TaskKind(ABC):
    """One kind of task (module docstring)."""

    kind: ClassVar[str]
    Spec: ClassVar[type[TaskSpec]]
    title: ClassVar[str]
    """Heading of the kind's section in a report."""
    summary_columns: ClassVar[list[str]]
    """Columns of :meth:`summarize` shown in summary.md (the CSV has all)."""
    interleavable: ClassVar[bool] = False
    """Whether the kind runs in the ``interleaved`` timing mode (variants take turns)."""

    @abstractmethod
    def build(self, robot: Robot, spec: Any, seed: int) -> TaskInstance:
        """The concrete task for ``robot``, deterministic from ``seed``."""

    def build_chunk(self, robot: Robot, spec: Any, seed: int, span: tuple[int, int]
                    ) -> TaskInstance:
        """The targets ``span`` = [start, stop) of the task only, with ``offset`` = start,
        equal row by row to those of :meth:`build` with the same seed. Default: the whole
        task (offset 0), for kinds whose targets depend on each other (a path)."""
        return self.build(robot, spec, seed)

    def validate_for_robot(self, robot: Robot, spec: Any, key: str, config_seed: int) -> None:
        """Check ``spec`` against ``robot`` (ConfigError naming ``key``); default: nothing."""

    def size(self, spec: Any) -> int:
        """Number of targets ``spec`` makes, known without building it (default ``spec.n``);
        the runner plans shards with it."""
        return int(spec.n)

    def chunks(self, spec: Any, chunk_size: int) -> list[tuple[int, int]]:
        """``[start, stop)`` target index ranges of the shards of ``spec``, planned without
        building it (default: ``chunk_size`` of its :meth:`size` targets each)."""
        n = self.size(spec)
        return [(i, min(i + chunk_size, n)) for i in range(0, n, chunk_size)]

    @abstractmethod
    def run(self, solver: Any, inst: TaskInstance, span: tuple[int, int], ctx: RunContext
            ) -> dict[str, Any]:
        """Time ``solver`` on targets ``span`` of ``inst`` (indices into ``inst.targets``);
        trial columns (numpy arrays or lists of equal length; keys of
        :data:`testbed.results.COLUMNS`; an ``index`` or ``_targets`` column indexes
        ``inst.targets`` too, the runner adds ``inst.offset``)."""

    def run_interleaved(self, solvers: list[tuple[str, Any]], inst: TaskInstance,
                        span: tuple[int, int], ctx: RunContext) -> dict[str, dict[str, Any]]:
        """Interleaved timing (only where ``interleavable``): per variant, trial columns."""
        from testbed.errors import ConfigError

        raise ConfigError(f"task kind {self.kind!r} has no interleaved mode")

    @abstractmethod
    def summarize(self, group: pd.DataFrame, budget: float) -> dict[str, Any]:
        """Aggregates of one (robot, variant, task, timing mode) group."""

    def verified_counts(self, group: pd.DataFrame, budget: float) -> tuple[int, int]:
        """(solves that count as verified, solves counted) of a group: the kind's
        ``verified_pct`` is 100 k / n, and ``compare`` tests exactly these counts. Default:
        verified within the time budget (``time_ns`` ≤ ``budget``), over every solve."""
        ok = verified_within_budget(group, budget)
        return int(ok.sum()), len(group)


def verified_within_budget(group: pd.DataFrame, budget: float) -> NDArray[np.bool_]:
    """Per row: the harness verified the answer and the solve took at most ``budget`` s."""
    verified = group["verified"].fillna(False).to_numpy(dtype=bool)
    t = group["time_ns"].to_numpy(dtype=float)
    return verified & ~(t > budget * 1e9)
