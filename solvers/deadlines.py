"""Time budgets of solves: :func:`check_time_budget` (the interface's ``time_budget``, checked)
and its bound :data:`MAX_TIME_BUDGET`. The deadline itself is kept by
:class:`solvers.base.Solver` (module docstring of :mod:`solvers.base`: the deadline contract).

Re-exported by :mod:`solvers.base`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from testbed.errors import InvalidInputError

MAX_TIME_BUDGET = 3600.0
"""Largest ``time_budget`` (s) a solve accepts (the experiment configuration's bound)."""


def check_time_budget(time_budget: Any) -> float | None:
    """A solve's ``time_budget`` (s) as a float, or None for no budget.

    Raises :class:`~testbed.errors.InvalidInputError` naming ``time_budget`` unless it is None
    or a real number (not a bool) that is finite, > 0 and ≤ :data:`MAX_TIME_BUDGET`."""
    if type(time_budget) is float and 0.0 < time_budget <= MAX_TIME_BUDGET:
        return time_budget  # the common case, fast (NaN and inf fail the comparison)
    if time_budget is None:
        return None
    if isinstance(time_budget, (bool, np.bool_)) or not isinstance(
            time_budget, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"time_budget must be a number of seconds or None, got "
                                f"{type(time_budget).__name__} {time_budget!r}")
    value = float(time_budget)
    if not (math.isfinite(value) and 0.0 < value <= MAX_TIME_BUDGET):
        raise InvalidInputError(f"time_budget must be finite, > 0 and ≤ {MAX_TIME_BUDGET:g} s, "
                                f"got {time_budget!r}")
    return value
