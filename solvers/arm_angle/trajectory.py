"""Trajectory tracking with the arm-angle closed form: the continuity modes of
``solve_trajectory``, every step reported and a step above ``jump_threshold`` flagged.

Step metric: the L∞ joint distance ``max_j |Δq_j|`` in rad (a continuous joint's difference
wrapped to (−π, π], a joint with a range of 2π or more counted to its representative nearest
the previous value), the harness's rule (:func:`testbed.metrics.pair_steps`).

Modes (``continuity``):

* ``"greedy"`` (default): the online tracker's algorithm (:mod:`solvers.arm_angle.online`, the
  same compiled step as ``solver.tracker``): Hu 2020's answer from the previous configuration
  when it is certified within ``(1 + tie_relative) × the smallest possible step + δ`` (δ =
  ``tie_tolerance`` × the path's recent step size), else, and at junctions of branches and
  near singular crossings, the configuration within that bound nearest the continuation of
  the recent motion.
* ``"global"``: the whole path (:mod:`solvers.arm_angle.planning`): the online path repaired
  where it takes large steps (reachable sets on windows), smoothed, never worse than the
  online path, with a certified lower bound of the best achievable largest step
  (``path_lower_bound``, ``optimality_gap``).
* ``"none"``: every sample solved by :meth:`ArmAngleSolver.solve` from the previous answer
  (Hu 2020's rule as published: the previous branch, else the nearest feasible one).

Every result's ``info`` has ``step`` (rad, from the previous configuration; the seed before
the first), ``discontinuity`` (``step > jump_threshold``: one reporting rule for both modes),
``singular`` (an exact singular configuration, claimed as solved), ``psi`` and ``branch``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.arm_angle import kernels as K
from solvers.arm_angle import online as ON
from solvers.arm_angle.tracker import _STATUS, MESSAGES, new_buffer, step_info, step_message
from solvers.base import IKResult, Status

MODES = ("greedy", "global", "none")


def online_arrays(solver, targets: NDArray, seed: NDArray, tie_relative: float,
                  tie_tolerance: float, jump_threshold: float
                  ) -> tuple[NDArray, NDArray, NDArray]:
    """Compiled online tracking (:mod:`solvers.arm_angle.online`): ``(q (T, 7), status codes
    (T,), out (T, online.OUT_SIZE))``."""
    count = targets.shape[0]
    q = np.full((count, 7), np.nan)
    codes = np.empty(count, dtype=np.int64)
    out = np.empty((count, ON.OUT_SIZE))
    buffer = new_buffer(solver)
    ON.configure(buffer, np.ascontiguousarray(seed, dtype=np.float64), float(tie_relative),
                 float(tie_tolerance), float(jump_threshold))
    ON.online_path(buffer, targets, q, codes, out)
    return q, codes, out


def greedy_results(solver, targets: NDArray, seed: NDArray, tie_relative: float,
                   tie_tolerance: float, jump_threshold: float) -> list[IKResult]:
    """Online tracking as :class:`IKResult` objects, answer by answer what the streaming
    tracker's :meth:`~solvers.arm_angle.tracker.ArmAngleTracker.step` returns."""
    return results_from_arrays(solver, *online_arrays(solver, targets, seed, tie_relative,
                                                      tie_tolerance, jump_threshold))


def results_from_arrays(solver, q: NDArray, codes: NDArray, out: NDArray) -> list[IKResult]:
    """The :class:`IKResult` objects of :func:`online_arrays`' output; the answers' ``q`` are
    rows of one array (read-only views)."""
    q.setflags(write=False)
    rows = list(q)
    geometry = solver._geometry_text if solver.near_srs else None
    results = []
    for code, row, record in zip(codes.tolist(), rows, out.tolist()):
        info = step_info(record, code, geometry)
        if code == K.ST_UNREACHABLE:
            results.append(IKResult(None, Status.UNREACHABLE, 0, MESSAGES[code], info))
            continue
        results.append(IKResult(row, _STATUS[code], info.get("refine_steps", 0),
                                step_message(code, info), info))
    return results


def as_targets(targets: Sequence[ArrayLike] | NDArray) -> NDArray[np.float64]:
    """Targets as one C-contiguous float64 array (T, 4, 4), checked in one pass by the target
    contract (:func:`testbed.poses.check_poses`: rigid to 1e-9, bottom row exact, det +1)."""
    from testbed.poses import check_poses

    return check_poses(targets, "targets")
