"""Smoothing of whole arm-angle paths (numba kernels, ``cache=True``): each sample moved to
the configuration that minimises the larger of its two steps, exactly (box sets of
:mod:`solvers.arm_angle.tracking.boxes`); it never raises a path's largest step. Steps are L∞
joint distances (rad, :func:`boxes.joint_step`)."""

from __future__ import annotations

from solvers.arm_angle.closed_form import (
    TAB_SIZE,
    joints_at,
)
from solvers.arm_angle.intervals import branch_arcs, radians
from solvers.arm_angle.jit import kernel
from solvers.arm_angle.tracking.boxes import (
    STEP_RESOLUTION,
    _branch_signs,
    _feasible_between,
    box_between,
    joint_step,
    nearest_representatives,
)


@kernel
def smooth_sample(geo, tabs, a, b, q, info, work, buf, roots, cand):
    """Move sample ``q`` (between neighbours ``a`` and ``b``; ``info`` = its ψ, branch index and
    singular flag) to the configuration that minimises the larger of its two steps (exactly:
    bisection on the radius of :func:`box_between`, then the middle of the box arc). Never
    increases that larger step. Returns the new larger step."""
    current = max(joint_step(geo, q, a), joint_step(geo, q, b))
    lo = 0.5 * joint_step(geo, a, b)
    hi = current
    first = int(info[1])
    e_best = -1
    while hi - lo > STEP_RESOLUTION:
        mid = 0.5 * (lo + hi)
        e = _feasible_between(geo, a, b, mid, work, tabs, buf, roots, first, cand)
        if e >= 0:
            hi, first, e_best = mid, e, e
        else:
            lo = mid
    if e_best < 0:
        return current
    box_between(geo, a, b, hi, work)
    s2, s4, s6 = _branch_signs(e_best)
    tab = tabs[:TAB_SIZE] if s4 > 0.0 else tabs[TAB_SIZE:]
    row, n = branch_arcs(tab, work, s2, s6, buf, roots)
    for k in range(n):
        psi = 0.5 * (radians(buf[2 * (row + k)]) + radians(buf[2 * (row + k) + 1]))
        ok, sing = joints_at(tab, work, s2, s6, psi, cand)
        if not ok:
            continue
        nearest_representatives(geo, a, cand)
        new = max(joint_step(geo, cand, a), joint_step(geo, cand, b))
        if new <= current:
            for j in range(7):
                q[j] = cand[j]
            info[0], info[1], info[2] = psi, e_best, 1.0 if sing else 0.0
            return new
    return current


@kernel
def _smooth_at(geo, tabs, seed, path, info, i, work, buf, roots, cand):
    """:func:`smooth_sample` of sample ``i`` between its neighbours (the seed before the
    first; the last one takes the smallest step from its predecessor)."""
    a = seed if i == 0 else path[i - 1]
    b = path[i + 1] if i + 1 < path.shape[0] else a
    smooth_sample(geo, tabs[i], a, b, path[i], info[i], work, buf, roots, cand)


@kernel
def smooth_path(geo, tabs, seed, path, info, full_sweeps, hot_rounds, skip_first, steps, work,
                buf, roots, cand):
    """Lower the steps of a path (T, 7) whose samples all have a feasible configuration
    (``tabs`` their ψ-tables) without raising its largest step: ``full_sweeps`` passes of
    :func:`smooth_sample` over every sample, then up to ``hot_rounds`` passes over the samples
    next to a step within 10 % of the largest, which spreads a peak over its neighbours,
    until the largest step stops falling. With ``skip_first`` the first sample stays (its step
    from the seed is then not part of the minimax). ``steps`` (T,) receives each sample's
    step from its predecessor."""
    count = path.shape[0]
    start = 1 if skip_first else 0
    for _ in range(full_sweeps):
        for i in range(start, count):
            _smooth_at(geo, tabs, seed, path, info, i, work, buf, roots, cand)
    largest = 0.0
    for i in range(count):
        steps[i] = joint_step(geo, path[i], seed if i == 0 else path[i - 1])
        if i >= start:
            largest = max(largest, steps[i])
    for _ in range(hot_rounds):
        if largest == 0.0:
            break
        for i in range(start, count):
            if steps[i] >= 0.9 * largest or (i + 1 < count and steps[i + 1] >= 0.9 * largest):
                _smooth_at(geo, tabs, seed, path, info, i, work, buf, roots, cand)
                steps[i] = joint_step(geo, path[i], seed if i == 0 else path[i - 1])
                if i + 1 < count:
                    steps[i + 1] = joint_step(geo, path[i + 1], path[i])
        new = 0.0
        for i in range(start, count):
            new = max(new, steps[i])
        if new > 0.999 * largest:
            largest = new
            break
        largest = new
    return largest
