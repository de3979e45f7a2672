"""Other solvers' answers for the viewer's target, each timed, verified and given a margin.

The viewer shows them as ghost arms beside the arm-angle answer. Every answer is judged by the
harness (:func:`testbed.verify`, Pinocchio FK and joint limits), never by the solver's claim.
Times are of one ``solve`` call in the viewer's process (``perf_counter_ns``): an indication,
not a benchmark (``ik-testbed bench`` measures speed).

:class:`ComparisonWorker` runs the solvers on its own thread so that the arm-angle arm never
waits for a slower solver; when targets arrive faster than the solvers answer, only the newest
is solved.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import solvers
from testbed.errors import TestbedError
from testbed.metrics import limit_margin
from testbed.robots import Robot
from testbed.verify import verify


@dataclass(frozen=True)
class SolverAnswer:
    """One solver's answer for one target.

    Attributes:
        solver: registered solver name.
        q: the returned joints (rad), None when the solver returned none or could not run.
        status: the solver's claimed status, or ``refused`` / ``error``.
        time_us: duration of the ``solve`` call (µs), NaN when it did not run.
        verified: the harness's verdict (FK within 1e-5 m / 1e-4 rad and joint limits).
        reason: the verdict's reason, the refusal or the exception text.
        margin: joint-limit margin of ``q`` (rad, min over joints), NaN without q.
        position_error: ‖p − p*‖ of ``q`` (m), inf without q.
    """

    solver: str
    q: NDArray[np.float64] | None
    status: str
    time_us: float
    verified: bool
    reason: str
    margin: float
    position_error: float


def comparable_solvers(exclude: Sequence[str] = ("arm_angle",)) -> list[str]:
    """Registered solvers that can run here (missing optional packages left out), minus
    ``exclude``."""
    return [name for name in solvers.available() if name not in exclude]


class SolverPool:
    """Solvers made on first use for one robot; a refusal is remembered with its reason."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self._made: dict[str, object | str] = {}

    def get(self, name: str):
        """The warmed-up solver, or the refusal text (str)."""
        if name not in self._made:
            try:
                solver = solvers.make(name, self.robot)
            except TestbedError as exc:
                self._made[name] = f"refused: {exc}"
                return self._made[name]
            try:
                solver.warmup()
            except Exception:  # as in the runner: the timed solve will show the error
                pass
            self._made[name] = solver
        return self._made[name]

    def answer(self, name: str, target: NDArray[np.float64],
               seed: NDArray[np.float64]) -> SolverAnswer:
        """Solve ``target`` from ``seed`` with solver ``name``; time, verify, margin."""
        solver = self.get(name)
        if isinstance(solver, str):
            return SolverAnswer(name, None, "refused", math.nan, False, solver, math.nan,
                                math.inf)
        start = time.perf_counter_ns()
        try:
            result = solver.solve(target, seed)
        except Exception as exc:  # a solver that raises is shown, the viewer goes on
            return SolverAnswer(name, None, "error", math.nan, False,
                                f"{type(exc).__name__}: {exc}", math.nan, math.inf)
        elapsed_us = (time.perf_counter_ns() - start) / 1e3
        verdict = verify(self.robot, target, result.q)
        margin = limit_margin(self.robot, result.q)[0] if result.q is not None and \
            np.all(np.isfinite(result.q)) else math.nan
        q = None if result.q is None else np.array(result.q, dtype=float)
        # a solver's own failure (Status.ERROR, e.g. its library raised) carries the reason
        reason = result.message if result.status.value == "error" and result.message else \
            verdict.reason
        return SolverAnswer(name, q, result.status.value, elapsed_us, verdict.success,
                            reason, margin, verdict.position_error)


class ComparisonWorker:
    """A thread that answers ``(target, seed, names)`` requests, newest first, stale ones
    dropped; ``on_answers(request_id, answers)`` is called on that thread."""

    def __init__(self, pool: SolverPool,
                 on_answers: Callable[[int, list[SolverAnswer]], None]) -> None:
        self.pool = pool
        self.on_answers = on_answers
        self._pending: tuple[int, NDArray, NDArray, tuple[str, ...]] | None = None
        self._wake = threading.Condition()
        self._stopped = False
        self._thread = threading.Thread(target=self._loop, name="viewer-solvers", daemon=True)
        self._thread.start()

    def submit(self, request_id: int, target: NDArray[np.float64], seed: NDArray[np.float64],
               names: Sequence[str]) -> None:
        """Queue a request; replaces any request not yet started."""
        with self._wake:
            self._pending = (request_id, np.array(target), np.array(seed), tuple(names))
            self._wake.notify()

    def stop(self) -> None:
        with self._wake:
            self._stopped = True
            self._wake.notify()
        self._thread.join(timeout=5)

    def _loop(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._stopped:
                    self._wake.wait()
                if self._stopped:
                    return
                request_id, target, seed, names = self._pending
                self._pending = None
            try:
                answers = [self.pool.answer(name, target, seed) for name in names]
                self.on_answers(request_id, answers)
            except Exception as exc:  # shown, and the worker goes on with the next request
                print(f"ik-testbed viewer: solver comparison failed: {exc!r}", file=sys.stderr)
