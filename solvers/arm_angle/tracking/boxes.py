"""Box sets of arm-angle configurations (numba kernels, ``cache=True``): the step metric, the
configurations within an L∞ box of a previous one, and the smallest joint step that reaches a
target — the tool behind the online tracker (:mod:`solvers.arm_angle.online`), smoothing and
reachable sets (this package's other modules).

Step metric
-----------
The step between two configurations is the L∞ joint distance ``max_j |a_j − b_j|`` (rad), the
difference of a continuous joint (``G_CONT``) wrapped to (−π, π]. A joint whose range is at
least 2π is represented by the value within its limits nearest the previous one.

Box sets (the tool behind everything here)
------------------------------------------
For a previous configuration ``c`` and a radius ``d``, the configurations of a branch within
``d`` of ``c`` are the ψ at which every joint lies in ``[lo_j, hi_j] ∩ [c_j − d, c_j + d]``: the
feasible-arc computation of :mod:`intervals` (Hu 2020 eq. 13-17, closed-form roots) run with
those boxes as limits. This is exact — no sampling — and stays exact at shoulder and wrist
singularities, where the outer joints turn at ~1/|sin q_mid| rad per rad of ψ and any ψ grid
misses the continuation. The smallest step to a target over all 8 branches and all ψ is then
the smallest ``d`` whose box set is not empty (monotone in ``d``: bisection).
"""

from __future__ import annotations

import math

from solvers.arm_angle.closed_form import (
    G_CONT,
    G_HI,
    G_LO,
    G_NEAR,
    G_NEAR_ON,
    G_PHI_S,
    G_PHI_W,
    G_TRIG,
    GEO_SIZE,
    ST_SOLVED,
    TAB_SIZE,
    TWO_PI,
    branch_tables,
    joints_at,
    wrap,
)
from solvers.arm_angle.intervals import branch_arcs, radians
from solvers.arm_angle.jit import kernel

STEP_RESOLUTION = 1e-6  # rad: bisection stops when the bracket of the smallest step is this narrow
BIG_STEP = 8.0  # rad: larger than any step between configurations within limits of range < 2π


# ------------------------------------------------------------------ metric and representation
@kernel
def joint_step(geo, a, b):
    """L∞ step between configurations ``a`` and ``b`` (continuous joints wrapped)."""
    m = 0.0
    for j in range(7):
        d = a[j] - b[j]
        if geo[G_CONT + j] != 0.0:
            d = wrap(d)
        m = max(m, abs(d))
    return m


@kernel
def nearest_representatives(geo, q_prev, q):
    """For each joint whose range is at least 2π, replace ``q[j]`` by its representative
    (mod 2π) within the limits nearest ``q_prev[j]``; other joints have one representative."""
    for j in range(7):
        lo, hi = geo[G_LO + j], geo[G_HI + j]
        if hi - lo < TWO_PI:
            continue
        v = q_prev[j] + wrap(q[j] - q_prev[j])
        if v > hi:
            v -= TWO_PI
        elif v < lo:
            v += TWO_PI
        if lo <= v <= hi:
            q[j] = v


@kernel
def _branch_signs(e):
    """(s2, s4, s6) of branch index ``e`` ∈ 0..7, in the order of ``BRANCH_LABELS``."""
    return 1.0 - 2.0 * (e // 2 % 2), 1.0 - 2.0 * (e // 4), 1.0 - 2.0 * (e % 2)


@kernel
def branch_index(s2, s4, s6):
    """Inverse of :func:`_branch_signs`."""
    return int(4 * (s4 < 0.0) + 2 * (s2 < 0.0) + (s6 < 0.0))


# ------------------------------------------------------------------ box sets
@kernel
def _set_end_trig(work, j, k, end):
    """cos and sin of limit ``end`` of joint ``j`` into slot ``k`` (0 lower, 2 upper) of the
    trig table, as ``geometry.srs_geometry`` stores them (middle joints shifted by φ, their sine
    set to 0 where the shifted limit is 0 or π and cannot bound a branch)."""
    i = G_TRIG + 4 * j + k
    if j == 1 or j == 5:
        e = wrap(end + (work[G_PHI_S] if j == 1 else work[G_PHI_W]))
        work[i] = math.cos(e)
        work[i + 1] = 0.0 if (e == 0.0 or abs(e) >= math.pi) else math.sin(e)
    else:
        work[i] = math.cos(end)
        work[i + 1] = math.sin(end)


@kernel
def box_limits(geo, centre, d, work):
    """``work`` = ``geo`` with the limits of each joint j narrowed to ``[lo_j, hi_j] ∩
    [centre_j − d, centre_j + d]`` (a continuous joint: the window ``centre_j ± d`` on the
    circle). Returns False when some joint's box is empty."""
    return _narrow(geo, centre, d, centre, work, False)


@kernel
def box_between(geo, a, b, r, work):
    """``work`` = ``geo`` with each joint's limits narrowed to the configurations within ``r``
    of both ``a`` and ``b``: the window of half-width ``r − |a_j − b_j| / 2`` about their
    midpoint, within the limits. Returns False when it is empty."""
    return _narrow(geo, a, r, b, work, True)


@kernel
def _narrow(geo, a, r, b, work, two):
    """Shared body of :func:`box_limits` (``two`` False: centre ``a``, radius ``r``) and
    :func:`box_between` (centre midway between ``a`` and ``b``)."""
    for i in range(GEO_SIZE):
        work[i] = geo[i]
    for j in range(7):  # an exact singularity resolves nearest to a (closed_form._triple_at)
        work[G_NEAR + j] = a[j]
    work[G_NEAR_ON] = 1.0
    for j in range(7):
        lo, hi = geo[G_LO + j], geo[G_HI + j]
        c, d = a[j], r
        if two:
            half = b[j] - a[j]
            if geo[G_CONT + j] != 0.0:
                half = wrap(half)
            half *= 0.5
            c += half
            d -= abs(half)
            if d < 0.0:
                return False
        if geo[G_CONT + j] != 0.0:
            if 2.0 * d >= TWO_PI:
                continue
            low, high = c - d, c + d
        else:
            low, high = max(lo, c - d), min(hi, c + d)
            if low > high:
                return False
            if low == lo and high == hi:
                continue
        work[G_LO + j], work[G_HI + j] = low, high
        _set_end_trig(work, j, 0, low)
        _set_end_trig(work, j, 2, high)
    return True


@kernel
def _flip_possible(geo, centre, d, s2, s6, c2, c6):
    """Whether a branch with middle signs (s2, s6) can hold a configuration within ``d`` of
    ``centre`` whose own signs are (c2, c6): a middle joint changes sign only through its
    singular value (q_mid + φ ≡ 0 mod π), so a flipped sign needs that value within ``d``."""
    if s2 != c2:
        x = (centre[1] + geo[G_PHI_S]) % math.pi
        if min(x, math.pi - x) > d:
            return False
    if s6 != c6:
        x = (centre[5] + geo[G_PHI_W]) % math.pi
        if min(x, math.pi - x) > d:
            return False
    return True


@kernel
def _signs_of(geo, q):
    s2 = 1.0 if math.sin(q[1] + geo[G_PHI_S]) >= 0.0 else -1.0
    s6 = 1.0 if math.sin(q[5] + geo[G_PHI_W]) >= 0.0 else -1.0
    return s2, s6


@kernel
def _arc_holds(tab, work, s2, s6, buf, row, n, cand):
    """Whether the middle of one of the ``n`` box arcs (from ``row`` of ``buf``) gives joints
    within the box. The arcs treat each joint alone; at an exact singularity of a triple its
    two outer joints are coupled (only their combination is defined), so an isolated arc
    point there must be checked with the joints themselves."""
    for a in range(n):
        lo, hi = buf[2 * (row + a)], buf[2 * (row + a) + 1]
        if hi > lo:
            return True
        ok, _ = joints_at(tab, work, s2, s6, radians(lo), cand)
        if ok:
            return True
    return False


@kernel
def singular_arm_angle(tab, t, k):
    """The arm angle at which triple ``t`` (0 shoulder, 1 wrist) of the table is singular
    (its middle joint's ``x = cos(q_mid + φ)`` reaching +1 for ``k = 0`` or −1 for ``k = 1``,
    the extremes of the sinusoid ``x(ψ)``), or NaN when it does not get there (to 1e-12).
    There the outer joints form a one-parameter family that the feasible arcs, which treat
    joints one by one, cannot see; the tracking kernels test that point separately."""
    x0, x1, x2 = tab[15 * t], tab[15 * t + 1], tab[15 * t + 2]
    rho = math.sqrt(x0 * x0 + x1 * x1)
    if k == 0:
        if x2 + rho < 1.0 - 1e-12:
            return math.nan
        return math.atan2(x0, x1)
    if x2 - rho > -1.0 + 1e-12:
        return math.nan
    return math.atan2(-x0, -x1)


@kernel
def _box_feasible(geo, centre, d, work, tabs, buf, roots, first, cand):
    """Whether some branch has a configuration within ``d`` of ``centre`` within limits; the
    branch ``first`` is tried first. Returns the branch index found, or −1."""
    if not box_limits(geo, centre, d, work):
        return -1
    return branch_in_box(geo, centre, d, work, tabs, buf, roots, first, cand)


@kernel
def branch_in_box(geo, x, r, work, tabs, buf, roots, first, cand):
    """The first branch (tried from ``first``) with a configuration within the joint limits
    already written into ``work`` (a box of radius ``r`` about ``x``, intersected with any
    other box: :func:`box_limits`, ``online.box_two``), or −1. The branch flips a box of
    radius ``r`` about ``x`` cannot reach are skipped (:func:`_flip_possible`)."""
    c2, c6 = _signs_of(geo, x)
    for k in range(8):
        e = (first + k) % 8
        s2, s4, s6 = _branch_signs(e)
        if not _flip_possible(geo, x, r, s2, s6, c2, c6):
            continue
        tab = tabs[:TAB_SIZE] if s4 > 0.0 else tabs[TAB_SIZE:]
        row, n = branch_arcs(tab, work, s2, s6, buf, roots)
        if n > 0 and _arc_holds(tab, work, s2, s6, buf, row, n, cand):
            return e
        if _singular_holds(tab, work, s2, s6, cand):
            return e
    return -1


@kernel
def _singular_holds(tab, work, s2, s6, cand):
    """Whether a singular arm angle of the branch (:func:`singular_arm_angle`) gives joints
    within the box of ``work`` (the family member nearest its reference)."""
    for t in range(2):
        for k in range(2):
            psi = singular_arm_angle(tab, t, k)
            if psi == psi:
                ok, _ = joints_at(tab, work, s2, s6, psi, cand)
                if ok:
                    return True
    return False


@kernel
def smallest_step(geo, target, centre, upper, work, tabs, buf, roots, first, cand):
    """The smallest L∞ step from ``centre`` to a within-limits solution of ``target`` over all
    branches and ψ (tables already in ``tabs``), to :data:`STEP_RESOLUTION`, given that
    ``upper`` is feasible. Returns (smallest step, a branch that attains it)."""
    lo, hi = 0.0, upper
    best = first
    while hi - lo > STEP_RESOLUTION:
        mid = 0.5 * (lo + hi)
        e = _box_feasible(geo, centre, mid, work, tabs, buf, roots, best, cand)
        if e >= 0:
            hi, best = mid, e
        else:
            lo = mid
    return hi, best


# ------------------------------------------------------------------ whole-path tracking
@kernel
def any_feasible(geo, tabs, buf, roots):
    """Whether any branch of the tables ``tabs`` has a feasible ψ (true limits)."""
    for e in range(8):
        s2, s4, s6 = _branch_signs(e)
        tab = tabs[:TAB_SIZE] if s4 > 0.0 else tabs[TAB_SIZE:]
        _, n = branch_arcs(tab, geo, s2, s6, buf, roots)
        if n > 0:
            return True
    return False


@kernel
def path_tables(geo, targets, tabs_all, usable, buf, roots):
    """ψ-tables of both elbow branches of every target into ``tabs_all`` (T, 2·TAB_SIZE), and
    whether each target has a feasible configuration at all (``usable``)."""
    for t in range(targets.shape[0]):
        tabs = tabs_all[t]
        ok = branch_tables(geo, targets[t], 1.0, tabs[:TAB_SIZE]) == ST_SOLVED
        if ok:
            branch_tables(geo, targets[t], -1.0, tabs[TAB_SIZE:])
            ok = any_feasible(geo, tabs, buf, roots)
        usable[t] = ok


@kernel
def _feasible_between(geo, a, b, r, work, tabs, buf, roots, first, cand):
    """Branch index with a configuration within ``r`` of both ``a`` and ``b`` (tried from
    ``first``), or −1."""
    if not box_between(geo, a, b, r, work):
        return -1
    return branch_in_box(geo, a, r, work, tabs, buf, roots, first, cand)
