"""Compiled solve of the arm-angle solver (numba, ``cache=True``): optimal arm angle, branch
search, batch, and the comparison baselines' modes.

The closed form is in :mod:`solvers.arm_angle.closed_form`, the feasible sets in
:mod:`solvers.arm_angle.intervals`; this module re-exports what ``solver.py`` uses, so the
Python side imports one module.

A solve from Python is one call of :func:`entry` (``solve``: it returns the answer's record)
or :func:`entry_into` (``solve_into``: only the status) with one buffer, allocated once per
solver: the geometry and options (:data:`GEO_SIZE`) followed by the state (:data:`STATE_SIZE`:
the outputs, the seed cache and all scratch space), so a solve allocates nothing but its
answer (``solve_into``: nothing at all). A near-S-R-S arm's solve is :func:`entry_near` /
:func:`entry_into_near` (the same, then the refinement on the true model): separate kernels, so
an exactly S-R-S arm never compiles the refinement; likewise the batch, :func:`solve_many` and
:func:`solve_many_near`, each for every mode of the solver.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from solvers.arm_angle.closed_form import (  # noqa: F401  (re-exported for solver.py)
    G_AX,
    G_CONT,
    G_HI,
    G_K,
    G_LO,
    G_MODE,
    G_NEAR,
    G_NEAR_ON,
    G_OPT,
    G_PHI_S,
    G_PHI_W,
    G_PM,
    G_PT,
    G_Q4CS,
    G_Q4S,
    G_REACH,
    G_REF,
    G_REFINE,
    G_RM,
    G_RSW,
    G_S,
    G_TAX,
    G_TPT,
    G_TRIG,
    G_W0,
    G_WT,
    G_WV,
    GEO_SIZE,
    LIMIT_EPS,
    REACH_EPS,
    ST_BAD_INPUT,
    ST_JOINT_LIMITS,
    ST_NOT_CONVERGED,
    ST_SINGULAR,
    ST_SOLVED,
    ST_UNREACHABLE,
    TAB_SIZE,
    TWO_PI,
    branch_tables,
    configuration_arm_angle,
    elbow_cosine,
    joints_at,
    represent,
    sweep,
    sweep_nearest,
    tables_for,
    wrap,
    wrist_target,
)
from solvers.arm_angle.intervals import (  # noqa: F401
    BUF_SIZE,
    MAX_IV,
    ROOTS_SIZE,
    branch_arcs,
    branch_intervals,
    pseudo,
    radians,
)
from solvers.arm_angle.jit import kernel, register
from solvers.arm_angle.refine import WORK_SIZE as REFINE_WORK_SIZE
from solvers.arm_angle.refine import refine, refine_rows  # noqa: F401

MODE_OPTIMAL, MODE_FIXED, MODE_GRID = 0, 1, 2  # what entry() computes

# ------------------------------------------------------------------ state buffer layout
S_INFO = 0  # 7: ψ, s2, s4, s6, branch switched, feasible branches, dangerous mask
S_CACHE = 8  # CACHE_SIZE: the last seed, its state, weights and mask
CACHE_SIZE = 19
S_TAB = 32  # two ψ-tables: the seed's elbow branch, then the other
S_WORK = S_TAB + 2 * TAB_SIZE  # 4 × 8: two linearisation samples, a candidate, a spare
S_BUF = S_WORK + 32  # BUF_SIZE: feasible-arc scratch
S_ROOTS = S_BUF + BUF_SIZE  # ROOTS_SIZE: crossing scratch
S_SEED = S_ROOTS + ROOTS_SIZE  # 8: the seed, each joint represented within its range
S_REF = S_SEED + 8  # 4: refinement on the true model: steps, position and rotation errors
S_FIRST = S_REF + 4  # 8: the first refined attempt, while other starts are tried
S_REF_WORK = S_FIRST + 8  # REFINE_WORK_SIZE: refinement scratch
STATE_SIZE = S_REF_WORK + REFINE_WORK_SIZE


# ------------------------------------------------------------------ optimal arm angle
@kernel
def limit_weight(x, a, b):
    """Hu 2020 eq. 20: w(x) = b x / (e^{a(1−x)} − 1) for x ≥ 0, −b x / (e^{a(1+x)} − 1) for x < 0,
    with x clipped to (−1, 1)."""
    x = min(1.0 - 1e-12, max(-1.0 + 1e-12, x))
    if x >= 0.0:
        return b * x / math.expm1(a * (1.0 - x))
    return -b * x / math.expm1(a * (1.0 + x))


@kernel
def _arc_radians(buf, row, n, i, merge):
    """(lo, hi) in radians of arc ``i`` of the ``n`` arcs from row ``row`` of ``buf``; with
    ``merge``, the first and last arcs (split at ±π) are one arc, returned with hi beyond π."""
    if merge and (i == 0 or i == n - 1):
        return radians(buf[2 * (row + n - 1)]), radians(buf[2 * row + 1]) + TWO_PI
    return radians(buf[2 * (row + i)]), radians(buf[2 * (row + i) + 1])


@kernel
def choose_arm_angle(psi, flat, buf, row, n):
    """The arm angle of a branch's answer, from its feasible arcs (``row``, ``n`` of
    :func:`branch_arcs`, n ≥ 1) and the candidate ψ: the linearised optimum ψ*, or ψ_prev when
    the objective is flat.

    * Not flat: ψ* when feasible, else the nearest arc boundary (circular distance) pulled
      inside by min(1e-7, width/2), so the joints are strictly within limits (Hu 2020 Fig. 7).
    * Flat: every feasible ψ is optimal; the documented tie-break is the centre of the arc
      containing, or else nearest to, ψ_prev; arcs split at ±π count as one.

    ψ is located among the arcs in diamond angles, and only the boundaries of the one or two
    arcs next to it are converted to radians.
    """
    p = pseudo(math.sin(psi), math.cos(psi))
    k = 0  # first arc starting after ψ
    while k < n and buf[2 * (row + k)] <= p:
        k += 1
    merge = n > 1 and buf[2 * row] <= -2.0 and buf[2 * (row + n - 1) + 1] >= 2.0
    if k > 0 and p <= buf[2 * (row + k - 1) + 1]:  # ψ is feasible
        if not flat:
            return psi
        lo, hi = _arc_radians(buf, row, n, k - 1, merge)
        return wrap(0.5 * (lo + hi))
    before = k - 1 if k > 0 else n - 1  # the arcs ending before and starting after ψ
    after = k if k < n else 0
    if not flat:  # nearest boundary: the end of `before` or the start of `after`
        lo_b, hi_b = _arc_radians(buf, row, n, before, False)
        lo_a, hi_a = _arc_radians(buf, row, n, after, False)
        d_b, d_a = abs(wrap(psi - hi_b)), abs(wrap(psi - lo_a))
        # ties: the endpoint listed first (arcs in order, start before end)
        if d_a < d_b or (d_a == d_b and after <= before):
            return lo_a + min(1e-7, 0.5 * (hi_a - lo_a))
        return hi_b - min(1e-7, 0.5 * (hi_b - lo_b))
    best, best_d, best_pos = psi, 1e300, n
    for i in (before, after):
        pos = n - 1 if merge and i == 0 else i  # the merged arc is listed last
        lo, hi = _arc_radians(buf, row, n, i, merge)
        d = min(abs(wrap(psi - lo)), abs(wrap(psi - hi)))
        if d < best_d or (d == best_d and pos < best_pos):
            best, best_d, best_pos = wrap(0.5 * (lo + hi)), d, pos
    return best


@kernel
def unconstrained_optimum(tab, geo, s2, s6, q_prev, weights, psi_prev, th0, th1):
    """Hu 2020 Sec. 3: minimise f(ψ) = Σ w_i(x_i) (θ_i(ψ) − θ_i,prev)² (eq. 19) with the joints
    linearised about ψ_prev by a finite difference Δψ (eq. 28-29), in closed form
    ψ* = −B / 2A (eq. 30-33), written as ψ_prev − Σ w k (θ⁰ − θ_prev) / Σ w k². Returns ψ*
    wrapped to (−π, π], and whether the objective is flat (A ≈ 0, e.g. every weight zero
    because the previous configuration is at mid-range). ``weights`` are w(x_i) of eq. 20 at
    ``q_prev``; ``th0``, ``th1`` are scratch 7-vectors."""
    total = 0.0
    for j in range(7):
        total += weights[j]
    if total == 0.0:  # every joint at mid-range: f is flat, no need to linearise
        return psi_prev, True
    dpsi = geo[G_OPT + 2]
    joints_at(tab, geo, s2, s6, psi_prev, th0)
    joints_at(tab, geo, s2, s6, psi_prev + dpsi, th1)
    num, den = 0.0, 0.0
    for j in range(7):
        weight = weights[j]
        k = wrap(th1[j] - th0[j]) / dpsi
        num += weight * k * (th0[j] - q_prev[j])
        den += weight * k * k
    if den > 1e-12:
        return wrap(psi_prev - num / den), False
    return psi_prev, True


@kernel
def branch_solution(tab, geo, s2, s6, q_prev, weights, psi_prev, q_out, state, arcs_first):
    """Optimal feasible solution of one branch: ψ* (eq. 30-33), kept if all joints are within
    limits there, else moved to the nearest feasible arm angle (Fig. 7) of the analytic
    feasible set. When the objective is flat (every weight zero) every feasible ψ is optimal;
    the documented tie-break is the centre of the feasible arc containing (or nearest to)
    ψ_prev. The feasible set is computed only when needed, or first with ``arcs_first`` (for a
    branch that is likely infeasible: an empty set then costs no joint evaluation). An answer
    counts as found only where the joints are within their limits (to LIMIT_EPS).
    Returns (found, ψ, singular)."""
    buf = state[S_BUF:S_BUF + BUF_SIZE]
    roots = state[S_ROOTS:S_ROOTS + ROOTS_SIZE]
    row = n = 0
    if arcs_first:
        row, n = branch_arcs(tab, geo, s2, s6, buf, roots)
        if n == 0:
            return False, psi_prev, False
    psi, flat = unconstrained_optimum(tab, geo, s2, s6, q_prev, weights, psi_prev,
                                      state[S_WORK:S_WORK + 7], state[S_WORK + 8:S_WORK + 15])
    if not flat:
        ok, sing = joints_at(tab, geo, s2, s6, psi, q_out)
        if ok:
            return True, psi, sing
    if not arcs_first:
        row, n = branch_arcs(tab, geo, s2, s6, buf, roots)
        if n == 0:
            return False, psi, False
    n = _arcs_of_width(buf, row, n)
    psi = choose_arm_angle(psi, flat, buf, row, n)
    ok, sing = joints_at(tab, geo, s2, s6, psi, q_out)
    if not ok and not flat:
        # Near a singularity of a triple its outer joints turn fast with ψ, so a point just
        # inside a boundary may still violate a limit: take the arc's centre instead.
        psi = choose_arm_angle(psi, True, buf, row, n)
        ok, sing = joints_at(tab, geo, s2, s6, psi, q_out)
    return ok, psi, sing


@kernel
def _arcs_of_width(buf, row, n):
    """Keep only the arcs of positive width among the ``n`` from ``row`` when there are any
    (an isolated feasible point has no margin: it is used only when nothing else is feasible).
    Returns the count. An answer is accepted only where the joints are within limits
    (:func:`branch_solution`), so a point that round-off spoils is refused."""
    kept = 0
    for i in range(n):
        lo, hi = buf[2 * (row + i)], buf[2 * (row + i) + 1]
        if hi > lo:
            buf[2 * (row + kept)], buf[2 * (row + kept) + 1] = lo, hi
            kept += 1
    return kept if kept > 0 else n  # only points: untouched, nothing was overwritten


# ------------------------------------------------------------------ seed handling
@kernel
def bad_input(target, seed):
    """True unless ``target`` meets the target contract of :mod:`testbed.poses` and ``seed``
    the joint-vector contract: a 4×4 with the bottom row exactly [0, 0, 0, 1], every
    translation entry |p_i| ≤ :data:`MAX_TRANSLATION`, |(RᵀR − I)_ij| ≤ :data:`POSE_TOLERANCE`
    for every entry and det R > 0, and a 7-vector with every |q_j| ≤ :data:`MAX_JOINT_ABS`.
    Each entry of RᵀR and the determinant are computed with the operations and order of
    ``testbed.poses`` (no fused multiply-add), so the compiled and the Python check decide
    alike. A non-finite rotation entry makes a diagonal entry of RᵀR non-finite, which the ≤
    comparison rejects (as it rejects NaN everywhere).
    """
    if target.shape[0] != 4 or target.shape[1] != 4 or seed.shape[0] != 7:
        return True
    if target[3, 0] != 0.0 or target[3, 1] != 0.0 or target[3, 2] != 0.0 or \
            target[3, 3] != 1.0:
        return True
    bound = MAX_TRANSLATION
    if not (abs(target[0, 3]) <= bound and abs(target[1, 3]) <= bound
            and abs(target[2, 3]) <= bound):
        return True
    a, b, c = target[0, 0], target[0, 1], target[0, 2]
    d, e, f = target[1, 0], target[1, 1], target[1, 2]
    g, h, i = target[2, 0], target[2, 1], target[2, 2]
    tol = POSE_TOLERANCE
    if not (abs(a * a + d * d + g * g - 1.0) <= tol and abs(a * b + d * e + g * h) <= tol
            and abs(a * c + d * f + g * i) <= tol and abs(b * b + e * e + h * h - 1.0) <= tol
            and abs(b * c + e * f + h * i) <= tol and abs(c * c + f * f + i * i - 1.0) <= tol):
        return True
    if not a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0.0:
        return True
    for j in range(7):
        if not abs(seed[j]) <= MAX_JOINT_ABS:
            return True
    return False


@kernel
def normalise_seed(geo, seed, out):
    """``out`` (7) = the seed with each joint represented within its limits when a 2π shift
    allows it (else the representative nearest to them): a joint is an angle, so ``q + 2πk``
    is the same configuration, and this keeps the distances and limit weights of a solve
    finite and meaningful for any finite seed (a seed of 1e160 overflowed them). A seed
    within the limits is copied unchanged."""
    for j in range(7):
        out[j], _ = represent(seed[j], geo[G_LO + j], geo[G_HI + j])


@kernel
def seed_state(geo, seed, cache):
    """(ψ, s2, s4, s6) of the seed, reusing ``cache`` (CACHE_SIZE,: the last seed, its state,
    its limit weights w(x_i) of eq. 20 and the dangerous-joint mask) when the seed is the same
    as last time."""
    same = cache[0] == cache[0]  # False while the cache is empty (NaN)
    for j in range(7):
        same &= cache[j] == seed[j]
    if not same:
        psi, s2, s4, s6 = configuration_arm_angle(geo, seed)
        mask = 0
        for j in range(7):
            cache[j] = seed[j]
            lo, hi = geo[G_LO + j], geo[G_HI + j]
            x = 2.0 * (seed[j] - 0.5 * (hi + lo)) / (hi - lo)
            cache[11 + j] = limit_weight(x, geo[G_OPT], geo[G_OPT + 1])
            if abs(x) > geo[G_OPT + 3]:
                mask |= 1 << j
        cache[7], cache[8], cache[9], cache[10] = psi, s2, s4, s6
        cache[18] = mask
    return cache[7], cache[8], cache[9], cache[10]


# ------------------------------------------------------------------ one complete solve
@kernel
def _grid_branch(tab, geo, s2, s6, seed, weights, psi_prev, step, flat, q_out, cand):
    """Best grid sample of one branch: the within-limits ψ on the grid −π + k·step minimising
    f(ψ) = Σ w_i (θ_i(ψ) − θ_i,seed)² (Hu 2020 eq. 19, not linearised); with a flat f, the
    feasible sample nearest ψ_prev. Returns (found, ψ)."""
    count = math.floor(TWO_PI / step - 1e-9) + 1
    best_f, best_psi, found = 1e300, 0.0, False
    for k in range(count):
        psi = -math.pi + k * step
        ok, _ = joints_at(tab, geo, s2, s6, psi, cand)
        if not ok:
            continue
        if flat:
            f = abs(wrap(psi - psi_prev))
        else:
            f = 0.0
            for j in range(7):
                f += weights[j] * (cand[j] - seed[j]) ** 2
        if f < best_f:
            best_f, best_psi, found = f, psi, True
            for j in range(7):
                q_out[j] = cand[j]
    return found, best_psi


@kernel(inline=True)
def _branch_answer(mode, tab, geo, s2, s6, seed, weights, psi_prev, step, flat, q_out, state,
                   other):
    """One branch's answer: the optimal feasible ψ (MODE_OPTIMAL) or the best grid sample
    (MODE_GRID); ``other`` marks a branch other than the seed's. Returns (found, ψ,
    singular)."""
    if mode == MODE_GRID:
        found, psi = _grid_branch(tab, geo, s2, s6, seed, weights, psi_prev, step, flat, q_out,
                                  state[S_WORK + 24:S_WORK + 31])
        return found, psi, False
    return branch_solution(tab, geo, s2, s6, seed, weights, psi_prev, q_out, state, other)


@kernel(literal=("mode",))
def _search(mode, geo, target, seed, step, q_out, state):
    """The seed's branch first; if it has no feasible answer, the feasible branch whose answer
    is nearest the seed (reported in the info part of ``state``). Shared by the optimal and the
    grid modes."""
    if bad_input(target, seed):
        return ST_BAD_INPUT
    seed_r = state[S_SEED:S_SEED + 7]  # the seed as an angle within (or nearest) its range
    normalise_seed(geo, seed, seed_r)
    cache = state[S_CACHE:S_CACHE + CACHE_SIZE]
    info = state[S_INFO:S_INFO + 7]
    psi_prev, p2, p4, p6 = seed_state(geo, seed_r, cache)
    weights = cache[11:18]
    flat = True
    for j in range(7):
        flat &= weights[j] == 0.0
    info[6] = cache[18]
    tab_seed = state[S_TAB:S_TAB + TAB_SIZE]
    tab_other = state[S_TAB + TAB_SIZE:S_TAB + 2 * TAB_SIZE]
    st = branch_tables(geo, target, p4, tab_seed)
    info[0], info[1], info[2], info[3], info[4], info[5] = psi_prev, p2, p4, p6, 0.0, -1.0
    if st == ST_UNREACHABLE:
        return ST_UNREACHABLE
    ok, psi, sing = _branch_answer(mode, tab_seed, geo, p2, p6, seed_r, weights, psi_prev, step,
                                   flat, q_out, state, False)
    if ok:
        info[0] = psi
        return ST_SINGULAR if sing else ST_SOLVED
    branch_tables(geo, target, -p4, tab_other)
    cand = state[S_WORK + 16:S_WORK + 23]
    best_d = 1e300
    found = 0
    status = ST_JOINT_LIMITS
    for e in range(2):
        b4 = 1.0 - 2.0 * e
        tab = tab_seed if b4 == p4 else tab_other
        for b2 in (1.0, -1.0):
            for b6 in (1.0, -1.0):
                if b4 == p4 and b2 == p2 and b6 == p6:
                    continue
                ok, psi, sing = _branch_answer(mode, tab, geo, b2, b6, seed_r, weights, psi_prev,
                                               step, flat, cand, state, True)
                if not ok:
                    continue
                found += 1
                d = 0.0
                for j in range(7):
                    d += (cand[j] - seed_r[j]) ** 2
                if d < best_d or found == 1:  # (the first one even if d overflowed)
                    best_d = d
                    for j in range(7):
                        q_out[j] = cand[j]
                    info[0], info[1], info[2], info[3] = psi, b2, b4, b6
                    status = ST_SINGULAR if sing else ST_SOLVED
    info[4], info[5] = 1.0, found
    if found == 0:  # report the closed-form joints of the seed's branch at the seed's ψ
        joints_at(tab_seed, geo, p2, p6, psi_prev, q_out)
    return status


@kernel(inline=True)
def solve_one(geo, target, seed, q_out, state):
    """Full arm-angle solve from the seed's branch and arm angle (Hu 2020 Sec. 3).

    ``geo`` also carries the limits and options (G_LO, G_HI, G_OPT). ``state``
    (:data:`STATE_SIZE`) receives in its first 7 floats ψ, s2, s4, s6, branch switched (0/1),
    number of feasible branches (−1 when not searched), bit mask of the dangerous joints
    (|x| > danger threshold at the seed); it also holds the last seed and what follows from it,
    so a repeated seed costs nothing. Answers are never cached, so results depend only on
    (target, seed). Returns a status code (ST_*); ST_BAD_INPUT for a non-finite or misshapen
    target or seed.
    """
    code = _search(MODE_OPTIMAL, geo, target, seed, 0.0, q_out, state)
    if geo[G_REFINE] != 0.0:
        code = on_true_model(geo, target, code, q_out, state)
    return code


@kernel
def on_true_model(geo, target, code, q_out, state):
    """Near-S-R-S arms: refine a solved answer of the idealised closed form on the model's own
    axes (:func:`refine.refine`, within the limits). If that fails, or the idealised geometry
    has no feasible arm angle (ST_JOINT_LIMITS), other starts are refined
    (:func:`_other_starts`). Returns ``code`` (or the status of the start that worked) when a
    refined answer meets the claim thresholds; else ST_NOT_CONVERGED (``q_out`` then holds the
    first refined attempt, within limits) or ST_JOINT_LIMITS unchanged (``q_out`` unchanged).
    Steps (over every attempt) and the final errors go to ``state[S_REF:S_REF + 3]`` (zeros
    when nothing was refined; errors infinite when no attempt was kept)."""
    state[S_REF], state[S_REF + 1], state[S_REF + 2] = 0.0, 0.0, 0.0
    if code != ST_SOLVED and code != ST_SINGULAR and code != ST_JOINT_LIMITS:
        return code
    perr = rerr = math.inf
    if code != ST_JOINT_LIMITS:
        work = state[S_REF_WORK:S_REF_WORK + REFINE_WORK_SIZE]
        ok, steps, perr, rerr = refine(geo, target, q_out, True, work)
        state[S_REF], state[S_REF + 1], state[S_REF + 2] = steps, perr, rerr
        if ok:
            return code
    first = state[S_FIRST:S_FIRST + 7]
    for j in range(7):
        first[j] = q_out[j]
    found = _other_starts(geo, target, q_out, state)
    if found >= 0:
        return found
    for j in range(7):
        q_out[j] = first[j]
    state[S_REF + 1], state[S_REF + 2] = perr, rerr
    return ST_JOINT_LIMITS if code == ST_JOINT_LIMITS else ST_NOT_CONVERGED


START_FRACTIONS = (0.5, 0.1, 0.9, 0.3, 0.7)  # where in a feasible arc another start is taken
GRID_STARTS = 12  # arm angles per branch of the clamped starts
MAX_STARTS = 96  # other starts refined at most


@kernel
def _start_works(geo, target, q_out, state, work):
    """Refine the start in ``q_out``; on success record ψ, branch (of the idealised geometry),
    errors and steps in ``state``. Returns the status (ST_SOLVED / ST_SINGULAR) or −1."""
    good, steps, perr, rerr = refine(geo, target, q_out, True, work)
    state[S_REF] += steps
    if not good:
        return -1
    state[S_REF + 1], state[S_REF + 2] = perr, rerr
    psi, b2, b4, b6 = configuration_arm_angle(geo, q_out)
    info = state[S_INFO:S_INFO + 7]
    if b2 != info[1] or b4 != info[2] or b6 != info[3]:
        info[4] = 1.0
    info[0], info[1], info[2], info[3] = psi, b2, b4, b6
    singular = (abs(math.sin(q_out[1] + geo[G_PHI_S])) < 1e-9
                or abs(math.sin(q_out[5] + geo[G_PHI_W])) < 1e-9)
    return ST_SINGULAR if singular else ST_SOLVED


@kernel
def _other_starts(geo, target, q_out, state):
    """Refine other closed-form answers of the idealised geometry until one meets the claim
    thresholds, at most :data:`MAX_STARTS` of them, in three rounds:

    1. arm angles spread over the feasible arcs (:data:`START_FRACTIONS`, one fraction at a
       time over every branch, the seed's first), a near-straight elbow solved bent
       (``closed_form.tables_for``);
    2. the same with it solved as in the first attempt (only for a near-straight elbow:
       otherwise the tables are the same);
    3. :data:`GRID_STARTS` arm angles over (−π, π] per branch, bent, the joints clamped into
       their limits.

    Needed near the boundary of the workspace and of the limits, where the true arm's reach
    and joints depend on the shoulder configuration (its axes miss): only some branches and
    arm angles reach, a straight elbow can hold Gauss-Newton, or the idealised geometry has no
    feasible arm angle where the true one has. Returns the status of the first that works (its
    ψ and branch, of the idealised geometry, in the info part of ``state``), or −1."""
    work = state[S_REF_WORK:S_REF_WORK + REFINE_WORK_SIZE]
    tab = state[S_TAB:S_TAB + TAB_SIZE]  # the search is over: its tables can be reused
    buf = state[S_BUF:S_BUF + BUF_SIZE]
    roots = state[S_ROOTS:S_ROOTS + ROOTS_SIZE]
    p2, p4, p6 = state[S_CACHE + 8], state[S_CACHE + 9], state[S_CACHE + 10]
    _, length = wrist_target(geo, target)
    straight = abs(elbow_cosine(geo, length)) > 1.0 - geo[G_REACH]  # bent ≠ mirrored tables
    tried = 0
    for phase in range(3):
        if phase == 1 and not straight:
            continue
        count = GRID_STARTS if phase == 2 else len(START_FRACTIONS)
        for m in range(count):
            for b in range(8):
                b4 = p4 if b < 4 else -p4
                b2 = p2 if b % 4 < 2 else -p2
                b6 = p6 if b % 2 == 0 else -p6
                if tables_for(geo, target, b4, tab, phase != 1) == ST_UNREACHABLE:
                    continue
                if phase == 2:
                    joints_at(tab, geo, b2, b6, -math.pi + (m + 0.5) * TWO_PI / GRID_STARTS,
                              q_out)
                    for j in range(7):
                        if geo[G_CONT + j] == 0.0:
                            q_out[j] = min(geo[G_HI + j], max(geo[G_LO + j], q_out[j]))
                    if tried >= MAX_STARTS:
                        return -1
                    tried += 1
                    code = _start_works(geo, target, q_out, state, work)
                    if code >= 0:
                        return code
                    continue
                row, n = branch_arcs(tab, geo, b2, b6, buf, roots)
                f = START_FRACTIONS[m]
                for i in range(n):
                    lo = radians(buf[2 * (row + i)])
                    hi = radians(buf[2 * (row + i) + 1])
                    if hi == lo and m > 0:
                        continue
                    ok, _ = joints_at(tab, geo, b2, b6, lo + f * (hi - lo), q_out)
                    if not ok:
                        continue
                    if tried >= MAX_STARTS:
                        return -1
                    tried += 1
                    code = _start_works(geo, target, q_out, state, work)
                    if code >= 0:
                        return code
    return -1


# ------------------------------------------------------------------ comparison baselines
@kernel
def _fixed(geo, target, seed, q_out, state):
    """Closed-form joints at the seed's own arm angle and branch, limits ignored (the
    "non-optimised" column of Hu 2020 Table 2), on the solver's geometry. Returns ST_SOLVED,
    ST_JOINT_LIMITS (q_out is still filled), ST_UNREACHABLE or ST_BAD_INPUT."""
    if bad_input(target, seed):
        return ST_BAD_INPUT
    cache = state[S_CACHE:S_CACHE + CACHE_SIZE]
    seed_r = state[S_SEED:S_SEED + 7]
    normalise_seed(geo, seed, seed_r)
    psi, p2, p4, p6 = seed_state(geo, seed_r, cache)
    tab = state[S_TAB:S_TAB + TAB_SIZE]
    st = branch_tables(geo, target, p4, tab)
    info = state[S_INFO:S_INFO + 7]
    info[0], info[1], info[2], info[3], info[4], info[5], info[6] = (psi, p2, p4, p6, 0.0, -1.0,
                                                                     cache[18])
    if st == ST_UNREACHABLE:
        return ST_UNREACHABLE
    ok, sing = joints_at(tab, geo, p2, p6, psi, q_out)
    if not ok:
        return ST_JOINT_LIMITS
    return ST_SINGULAR if sing else ST_SOLVED


# ------------------------------------------------------------------ entry points
@kernel(inline=True)
def idealised_one(geo, target, seed, q_out, state):
    """The answer of the mode in ``geo`` (G_MODE) on the solver's geometry, not refined: the
    optimal arm angle (:func:`_search` in MODE_OPTIMAL), the seed's fixed ψ (:func:`_fixed`)
    or the grid scan of step ``geo[G_MODE + 1]`` (:func:`_search` in MODE_GRID). The whole
    answer of an exactly S-R-S arm; a near-S-R-S arm's is then refined (:func:`refined_one`)."""
    mode = int(geo[G_MODE])
    if mode == MODE_FIXED:
        return _fixed(geo, target, seed, q_out, state)
    if mode == MODE_GRID:
        return _search(MODE_GRID, geo, target, seed, geo[G_MODE + 1], q_out, state)
    return _search(MODE_OPTIMAL, geo, target, seed, 0.0, q_out, state)


@kernel(inline=True)
def refined_one(geo, target, seed, q_out, state):
    """:func:`idealised_one`, its answer then refined on the true model of a near-S-R-S arm
    (``geo[G_REFINE]`` set: :func:`on_true_model`); the same as :func:`idealised_one` on an
    exactly S-R-S arm, but compiled with the refinement."""
    code = idealised_one(geo, target, seed, q_out, state)
    if geo[G_REFINE] != 0.0:
        code = on_true_model(geo, target, code, q_out, state)
    return code


@kernel(inline=True)
def _c_layout(target, seed):
    """Whether ``target`` (4, 4) and ``seed`` (7,) are laid out C-contiguously (strides (32,
    8) and (8,) bytes)."""
    return target.strides[0] == 32 and target.strides[1] == 8 and seed.strides[0] == 8


@kernel(inline=True)
def _nan_if_unreachable(code, q_out):
    """``code``, with ``q_out`` set to NaN when it is ST_UNREACHABLE."""
    if code == ST_UNREACHABLE:
        for j in range(7):
            q_out[j] = math.nan
    return code


@kernel(inline=True)
def entry_into(buffer, target, seed, q_out):
    """One solve of an exactly S-R-S arm from Python, the whole of it in one compiled call:
    ``buffer`` is the solver's geometry (:data:`GEO_SIZE`, with the mode and grid step at
    G_MODE) followed by its state (:data:`STATE_SIZE`); ``target`` (4, 4) and ``seed`` (7,)
    are checked against the input contract (:func:`bad_input`, returning ST_BAD_INPUT with
    ``q_out`` untouched), then solved into ``q_out`` (7,) by the mode's kernel
    (:func:`idealised_one`: the optimal arm angle, the seed's fixed ψ, or the grid scan), NaN
    when the wrist centre is out of reach. Returns the status code; ψ, the branch, whether it
    switched, the feasible branches and the dangerous-joint mask are in the state's first 7
    floats (S_INFO). A near-S-R-S arm's solve is :func:`entry_into_near` (this kernel is
    compiled without the refinement).

    ``target`` and ``seed`` that are not laid out C-contiguously (strides (32, 8) and (8,)
    bytes) are refused as ST_BAD_INPUT before any entry is read: the compiled overload that
    ``solver.py`` binds is called on any float64 array of the right number of dimensions,
    whose layout is checked here rather than in Python (the caller then copies and retries).

    Inlined into :func:`entry` (compiled apart only when Python calls it: ``solve_into``)."""
    if not _c_layout(target, seed):
        return ST_BAD_INPUT
    geo = buffer[:GEO_SIZE]
    state = buffer[GEO_SIZE:]
    return _nan_if_unreachable(idealised_one(geo, target, seed, q_out, state), q_out)


@kernel(inline=True)
def entry_into_near(buffer, target, seed, q_out):
    """:func:`entry_into` of a near-S-R-S arm: the answer is refined on the true model
    (:func:`refined_one`); the refinement's steps and errors are at S_REF of the state."""
    if not _c_layout(target, seed):
        return ST_BAD_INPUT
    geo = buffer[:GEO_SIZE]
    state = buffer[GEO_SIZE:]
    return _nan_if_unreachable(refined_one(geo, target, seed, q_out, state), q_out)


@kernel(inline=True)
def _record(code, buffer):
    """(status, ψ, s2, s4, s6, branch switched, feasible branches, dangerous mask) of a solve
    that returned ``code`` (the state's S_INFO part)."""
    state = buffer[GEO_SIZE:]
    return (code, state[0], int(state[1]), int(state[2]), int(state[3]), int(state[4]),
            int(state[5]), int(state[6]))


@kernel
def entry(buffer, target, seed, q_out):
    """:func:`entry_into` returning plain values: (status, ψ, s2, s4, s6, branch switched,
    feasible branches, dangerous mask), so that a solve's whole record comes back from the one
    compiled call. Exactly S-R-S arms only (:func:`entry_near` for the others)."""
    return _record(entry_into(buffer, target, seed, q_out), buffer)


@kernel
def entry_near(buffer, target, seed, q_out):
    """:func:`entry` of a near-S-R-S arm (:func:`entry_into_near`): compiled on a near-S-R-S
    arm's first solve, so an exactly S-R-S arm never compiles the refinement."""
    return _record(entry_into_near(buffer, target, seed, q_out), buffer)


# ------------------------------------------------------------------ input contract, batches
POSE_TOLERANCE = 1e-9  # testbed.poses.POSE_TOLERANCE (a test checks they are equal)
MAX_JOINT_ABS = 1e6  # testbed.poses.MAX_JOINT_ABS (a test checks they are equal)
MAX_TRANSLATION = 1e9  # testbed.poses.MAX_TRANSLATION (a test checks they are equal)


@register
@njit(cache=True, error_model="numpy", parallel=True)
def solve_many(geo, targets, seeds, q_out, status):
    """:func:`idealised_one` over a batch (an exactly S-R-S arm, in the solver's mode), in
    parallel over contiguous chunks of targets; each chunk has its own state, so a batch with
    a shared seed computes its arm angle once per chunk. Row by row what :func:`entry` gives."""
    count = targets.shape[0]
    chunks = min(count, 64)
    for c in prange(chunks):
        state = np.full(STATE_SIZE, np.nan)
        for i in range(c * count // chunks, (c + 1) * count // chunks):
            status[i] = idealised_one(geo, targets[i], seeds[i], q_out[i], state)


@register
@njit(cache=True, error_model="numpy", parallel=True)
def solve_many_near(geo, targets, seeds, q_out, status):
    """:func:`solve_many` of a near-S-R-S arm: every row refined on the true model
    (:func:`refined_one`), row by row what :func:`entry_near` gives."""
    count = targets.shape[0]
    chunks = min(count, 64)
    for c in prange(chunks):
        state = np.full(STATE_SIZE, np.nan)
        for i in range(c * count // chunks, (c + 1) * count // chunks):
            status[i] = refined_one(geo, targets[i], seeds[i], q_out[i], state)
