"""Online (causal) tracking with the arm-angle closed form: one compiled step per target, the
state kept between steps in one buffer (numba kernels, ``cache=True``, allocation-free).

This is the algorithm of ``continuity="greedy"`` (``solve_trajectory``, which runs
:func:`online_path`) and of the streaming tracker (:mod:`solvers.arm_angle.tracker`, which runs
:func:`online_entry` once per target): both take the same steps on the same targets.

One step from the previous answer ``p`` (the seed before the first target) to target ``T``
----------------------------------------------------------------------------------------------
Steps are L∞ joint distances (:func:`tracking.joint_step`); ``m`` is the smallest step from
``p`` to any within-limits solution of ``T`` over all 8 branches and every ψ (exact box sets,
:mod:`solvers.arm_angle.tracking.boxes`); the tie bound is ``R = (1 + ε) m + δ`` with ``ε =
tie_relative`` and ``δ = tie_tolerance × s̄``, ``s̄`` the recent step size of the path (an
exponential average of the steps taken, each counted at most 4 s̄; never below
:data:`DELTA_FLOOR`).

1. Hu's answer ``h`` from ``p`` (Hu 2020 Sec. 3: ``p``'s branch, the optimal ψ of eq. 30-33;
   :func:`kernels.solve_one`, which also refines it on the true model of a near-S-R-S arm and
   runs the fallbacks of ``solve``).
2. Junction test: ``p`` is at a junction when, within the reach of the recent motion (twice
   the larger of ``s̄`` and the last step's joint velocity), the elbow can become straight or a
   shoulder or wrist middle joint singular: there several continuations meet, and the nearest
   one can be the one that reverses the motion (an elbow folding back instead of going
   through straight). It is near a singular crossing when a middle joint's ``|sin(q_mid +
   φ)| < FUNNEL_SIN``: its triple's outer joints then turn at ~1/|sin| rad per rad of ψ and of
   target motion, and only a path that holds them (a level set of the outer joint, leading
   through the singular configuration where the branch label flips) crosses smoothly; the
   prediction below then holds those two joints where they are, and the step is chosen as at
   a junction.
3. Away from junctions and crossings, ``h`` is taken when it is certified: its step ``d_h ≤
   δ``, or no configuration lies within ``(d_h − δ) / (1 + ε)`` of ``p`` (one exact box-set
   test), which proves ``d_h ≤ R``. This is the common case (one box test beside Hu's solve)
   and keeps Hu's answers wherever they are continuous (the Hu 2020 reproduction).
4. Otherwise ``m`` is bracketed (bisection on box sets, to :func:`resolution` of it: 0.1 % for
   ε = 0, 5 % for ε ≥ 1; the lower end of the bracket is used, so the bound below holds
   exactly) and, unless ``h`` is within ``R`` away from a junction, the configuration within
   ``R`` of ``p`` nearest (L∞) the prediction is taken: ``p + (p − p₋₁)`` (the continuation
   of the recent motion; ``p`` itself when there is none), the held joints of a crossing at
   ``p``. It is found exactly, by bisection on the radius of a second box about the
   prediction. At a junction this picks the continuation that keeps the joints moving as
   they moved; at an exact singularity the outer joints are the family member nearest the
   prediction.

Guarantee (every step): the step taken is at most ``max((1 + ε) m + δ, (1 + r) m)``, ``r`` the
bisection's resolution — the smallest possible step within a factor and a small addition
scaled to the path (for ε = 0: the smallest step to 0.1 %); on a near-S-R-S arm this holds for
the idealised geometry, before the refinement on the true model moves the answer by about the
model's deviation. What is not guaranteed: that the path avoids dead ends whose
cause lies in the future (a causal tracker cannot see them; the ``global`` mode plans the whole
path). Every answer's step is reported, and a step above ``jump_threshold`` is flagged.

Buffer (one float64 array per tracker): the solver's geometry (GEO_SIZE), its solve state
(kernels.STATE_SIZE), then the tracker part (:data:`TRACKER`, offsets ``K_*``; a declared
layout, :mod:`solvers.arm_angle.layout`).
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
    G_Q4S,
    G_REFINE,
    GEO_SIZE,
    ST_BAD_INPUT,
    ST_JOINT_LIMITS,
    ST_SINGULAR,
    ST_SOLVED,
    ST_UNREACHABLE,
    TAB_SIZE,
    TWO_PI,
    branch_tables,
    joints_at,
    wrap,
)
from solvers.arm_angle.intervals import BUF_SIZE, ROOTS_SIZE, branch_arcs, radians
from solvers.arm_angle.jit import kernel
from solvers.arm_angle.kernels import (
    REFINE_WORK_SIZE,
    S_BUF,
    S_REF,
    S_REF_WORK,
    S_ROOTS,
    STATE_SIZE,
    refine,
    solve_one,
)
from solvers.arm_angle.layout import Layout
from solvers.arm_angle.tracking.boxes import (
    _box_feasible,
    _branch_signs,
    _set_end_trig,
    branch_in_box,
    branch_index,
    joint_step,
    nearest_representatives,
    singular_arm_angle,
)

DELTA_FLOOR = 1e-9  # rad: δ never below this (a target that does not move is not a search)
RELATIVE_RESOLUTION = 1e-3  # the bisections stop when their bracket is this fraction of it
COARSE_RESOLUTION = 0.05  # ... when the tie bound is loose (ε ≥ 1): the step then only needs
#                           m to 5 %, and the prediction's nearest point is wanted to 5 %
ABSOLUTE_RESOLUTION = 1e-10  # rad: ... or this narrow
SCALE_RATE = 0.1  # weight of the newest step in the recent step size s̄
FUNNEL_SIN = 0.3  # |sin| of a middle joint below which its triple's outer joints are held
SCALE_CLIP = 4.0  # a step counts in s̄ as at most this many times s̄ (a jump does not inflate δ)

# out[] of one step: what it did
OUT = Layout("online step record", ("PSI", 1), ("S2", 1), ("S4", 1), ("S6", 1), ("STEP", 1),
             ("MIN_LO", 1), ("MIN_HI", 1), ("SEARCHED", 1), ("JUNCTION", 1), ("HU_KEPT", 1),
             ("DISCONTINUITY", 1), ("REFINE_STEPS", 1), ("SINGULAR", 1), ("DELTA", 1))
(O_PSI, O_S2, O_S4, O_S6, O_STEP, O_MIN_LO, O_MIN_HI, O_SEARCHED, O_JUNCTION, O_HU_KEPT,
 O_DISCONTINUITY, O_REFINE_STEPS, O_SINGULAR, O_DELTA) = OUT.offsets
OUT_SIZE = OUT.size

# tracker part of the buffer (offsets from its start)
TRACKER = Layout(
    "online tracker", ("PREV", 7), ("PREV2", 7),  # the previous answer, the one before it
    ("COUNT", 1), ("SCALE", 1),  # answers so far (capped), the recent step size s̄
    ("EPS", 1), ("DREL", 1), ("JUMP", 1),  # options: ε, δ factor, jump threshold
    ("OUT", OUT_SIZE),  # what the last step did (OUT above)
    ("PRED", 7), ("CAND", 14),  # the prediction; candidate joints and scratch
    ("WORK", GEO_SIZE), ("TABS", 2 * TAB_SIZE))  # the geometry with box limits; ψ-tables
(K_PREV, K_PREV2, K_COUNT, K_SCALE, K_EPS, K_DREL, K_JUMP, K_OUT, K_PRED, K_CAND, K_WORK,
 K_TABS) = TRACKER.offsets
K_SIZE = TRACKER.size
BUFFER_SIZE = GEO_SIZE + STATE_SIZE + K_SIZE


@kernel
def configure(buffer, seed, tie_relative, tie_tolerance, jump_threshold):
    """Start (or restart) the tracker in ``buffer`` from ``seed`` with its options; the
    recent motion is forgotten."""
    tk = buffer[GEO_SIZE + STATE_SIZE:]
    for j in range(7):
        tk[K_PREV + j] = seed[j]
        tk[K_PREV2 + j] = seed[j]
    tk[K_COUNT] = 1.0
    tk[K_SCALE] = 0.0
    tk[K_EPS], tk[K_DREL], tk[K_JUMP] = tie_relative, tie_tolerance, jump_threshold
    for i in range(OUT_SIZE):
        tk[K_OUT + i] = 0.0


@kernel
def resume(buffer, prev2, prev):
    """Continue a configured tracker from ``prev`` with ``prev2`` the configuration before it
    (the recent motion, and the step between them as the recent step size)."""
    tk = buffer[GEO_SIZE + STATE_SIZE:]
    step = 0.0
    for j in range(7):
        tk[K_PREV + j] = prev[j]
        tk[K_PREV2 + j] = prev2[j]
        step = max(step, abs(prev[j] - prev2[j]))
    tk[K_COUNT] = 2.0
    tk[K_SCALE] = max(step, DELTA_FLOOR)


@kernel
def _near_junction(geo, p, reach):
    """Whether, within ``reach`` (rad) of ``p``, the elbow can be straight or a middle joint
    singular (q_mid + φ ≡ 0 mod π): where continuations meet."""
    x = wrap(p[3] - geo[G_Q4S])
    if min(abs(x), math.pi - abs(x)) <= reach:
        return True
    for j, phi in ((1, geo[G_PHI_S]), (5, geo[G_PHI_W])):
        y = (p[j] + phi) % math.pi
        if min(y, math.pi - y) <= reach:
            return True
    return False


@kernel
def box_two(geo, a, ra, b, rb, work):
    """``work`` = ``geo`` with each joint's limits narrowed to ``[lo, hi] ∩ [a − ra, a + ra] ∩
    [b − rb, b + rb]`` (a continuous joint's window about ``a``, with ``b`` taken nearest to
    it); an exact singularity resolves nearest ``b``. Returns False when it is empty."""
    for i in range(GEO_SIZE):
        work[i] = geo[i]
    for j in range(7):
        work[G_NEAR + j] = b[j]
    work[G_NEAR_ON] = 1.0
    for j in range(7):
        lo, hi = geo[G_LO + j], geo[G_HI + j]
        bj = b[j]
        if geo[G_CONT + j] != 0.0:
            bj = a[j] + wrap(b[j] - a[j])
            if 2.0 * min(ra, rb) >= TWO_PI:
                continue
            low, high = max(a[j] - ra, bj - rb), min(a[j] + ra, bj + rb)
            if low > high:
                return False
        else:
            low = max(lo, a[j] - ra, bj - rb)
            high = min(hi, a[j] + ra, bj + rb)
            if low > high:
                return False
            if low == lo and high == hi:
                continue
        work[G_LO + j], work[G_HI + j] = low, high
        _set_end_trig(work, j, 0, low)
        _set_end_trig(work, j, 2, high)
    return True


@kernel
def _two_feasible(geo, a, ra, b, rb, work, tabs, buf, roots, first, cand):
    """Branch index with a configuration within ``ra`` of ``a`` and ``rb`` of ``b`` (tried
    from ``first``), or −1."""
    if not box_two(geo, a, ra, b, rb, work):
        return -1
    return branch_in_box(geo, a, ra, work, tabs, buf, roots, first, cand)


@kernel
def _resolved(lo, hi, relative):
    return hi - lo <= max(relative * hi, ABSOLUTE_RESOLUTION)


@kernel
def resolution(eps):
    """Relative resolution of the bisections for tie factor ``eps``: RELATIVE_RESOLUTION for
    an exact smallest step (ε = 0), up to COARSE_RESOLUTION at ε ≥ 1."""
    return max(RELATIVE_RESOLUTION, COARSE_RESOLUTION * min(1.0, eps))


@kernel
def smallest_step_bracket(geo, centre, lo, hi, relative, work, tabs, buf, roots, first,
                          cand):
    """The smallest step from ``centre`` to a within-limits solution (tables in ``tabs``) as a
    bracket ``(lo, hi, branch)``: no configuration within ``lo``, one within ``hi`` on
    ``branch``; ``hi`` must be feasible on entry and ``lo`` infeasible (or 0); bisection to
    ``relative`` of ``hi``."""
    best = first
    while not _resolved(lo, hi, relative):
        mid = 0.5 * (lo + hi)
        e = _box_feasible(geo, centre, mid, work, tabs, buf, roots, best, cand)
        if e >= 0:
            hi, best = mid, e
        else:
            lo = mid
    return lo, hi, best


@kernel
def _pick_in_two(geo, a, ra, b, rb, e, work, tabs, buf, roots, q_out):
    """A configuration of branch ``e`` within ``ra`` of ``a`` and ``rb`` of ``b``: the middle of
    the first box arc whose joints hold (or a singular arm angle). Returns (found, ψ,
    singular)."""
    if not box_two(geo, a, ra, b, rb, work):
        return False, 0.0, False
    s2, s4, s6 = _branch_signs(e)
    tab = tabs[:TAB_SIZE] if s4 > 0.0 else tabs[TAB_SIZE:]
    row, n = branch_arcs(tab, work, s2, s6, buf, roots)
    for k in range(n + 4):
        if k < n:
            psi = 0.5 * (radians(buf[2 * (row + k)]) + radians(buf[2 * (row + k) + 1]))
        else:
            psi = singular_arm_angle(tab, (k - n) // 2, (k - n) % 2)
            if psi != psi:
                continue
        ok, sing = joints_at(tab, work, s2, s6, psi, q_out)
        if ok:
            return True, psi, sing
    return False, 0.0, False


@kernel
def _nearest_to_prediction(geo, p, radius, pred, relative, work, tabs, buf, roots, first,
                           cand, q_out):
    """The configuration within ``radius`` of ``p`` nearest (L∞) the prediction ``pred``:
    bisection on the radius about ``pred`` (exact box sets), then a configuration of the
    smallest feasible one. Returns (found, ψ, branch, singular)."""
    lo = 0.0
    hi = radius + joint_step(geo, pred, p)  # every configuration within radius of p is this near
    best = _two_feasible(geo, p, radius, pred, hi, work, tabs, buf, roots, first, cand)
    if best < 0:
        return False, 0.0, -1, False
    while not _resolved(lo, hi, relative):
        mid = 0.5 * (lo + hi)
        e = _two_feasible(geo, p, radius, pred, mid, work, tabs, buf, roots, best, cand)
        if e >= 0:
            hi, best = mid, e
        else:
            lo = mid
    ok, psi, sing = _pick_in_two(geo, p, radius, pred, hi, best, work, tabs, buf, roots, q_out)
    return ok, psi, best, sing


@kernel
def online_step(geo, state, tk, target, q_out):
    """One online tracking step (module docstring) from the tracker state ``tk`` to
    ``target``; writes the answer into ``q_out`` and what was done into ``tk[K_OUT:]``.
    Returns a status code (ST_*)."""
    prev = tk[K_PREV:K_PREV + 7]
    prev2 = tk[K_PREV2:K_PREV2 + 7]
    out = tk[K_OUT:K_OUT + OUT_SIZE]
    pred = tk[K_PRED:K_PRED + 7]
    cand = tk[K_CAND:K_CAND + 7]
    scratch = tk[K_CAND + 7:K_CAND + 14]
    work = tk[K_WORK:K_WORK + GEO_SIZE]
    tabs = tk[K_TABS:K_TABS + 2 * TAB_SIZE]
    buf = state[S_BUF:S_BUF + BUF_SIZE]
    roots = state[S_ROOTS:S_ROOTS + ROOTS_SIZE]
    for i in range(OUT_SIZE):
        out[i] = 0.0
    out[O_MIN_LO] = out[O_MIN_HI] = -1.0
    code = solve_one(geo, target, prev, q_out, state)
    out[O_PSI], out[O_S2], out[O_S4], out[O_S6] = state[0], state[1], state[2], state[3]
    out[O_REFINE_STEPS] = state[S_REF] if geo[G_REFINE] != 0.0 else 0.0
    if code == ST_BAD_INPUT or code == ST_UNREACHABLE or code == ST_JOINT_LIMITS:
        tk[K_COUNT] = 1.0  # the recent motion is broken
        return code
    hu_ok = code == ST_SOLVED or code == ST_SINGULAR
    eps, scale = tk[K_EPS], tk[K_SCALE]
    delta = max(tk[K_DREL] * scale, DELTA_FLOOR)
    out[O_DELTA] = delta
    moving = tk[K_COUNT] >= 2.0
    velocity = 0.0
    for j in range(7):
        v = prev[j] - prev2[j] if moving else 0.0
        if geo[G_CONT + j] != 0.0:
            v = wrap(v)
        pred[j] = prev[j] + v
        velocity = max(velocity, abs(v))
    junction = _near_junction(geo, prev, 2.0 * max(scale, velocity) + delta)
    for t in range(2):
        j = 1 + 4 * t
        if abs(math.sin(prev[j] + geo[G_PHI_S + t])) < FUNNEL_SIN:
            pred[j - 1], pred[j + 1] = prev[j - 1], prev[j + 1]
            junction = True
    out[O_JUNCTION] = 1.0 if junction else 0.0
    branch_tables(geo, target, 1.0, tabs[:TAB_SIZE])
    branch_tables(geo, target, -1.0, tabs[TAB_SIZE:])
    d_hu = 1e300
    if hu_ok:
        nearest_representatives(geo, prev, q_out)
        d_hu = joint_step(geo, q_out, prev)
    status = code
    take_hu = False
    if hu_ok and not junction and d_hu <= delta:
        take_hu = True
    else:
        first = branch_index(out[O_S2], out[O_S4], out[O_S6])
        lo = 0.0
        if hu_ok and not junction:
            r = (d_hu - delta) / (1.0 + eps)
            if _box_feasible(geo, prev, r, work, tabs, buf, roots, first, scratch) < 0:
                take_hu = True
                out[O_MIN_LO] = r
            else:
                lo = 0.0
        if not take_hu:
            hi = d_hu
            if not hu_ok or _box_feasible(geo, prev, hi, work, tabs, buf, roots, first,
                                          scratch) < 0:
                hi = 1.0
                while _box_feasible(geo, prev, hi, work, tabs, buf, roots, first,
                                    scratch) < 0:
                    if hi > 8.0:
                        tk[K_COUNT] = 1.0
                        return ST_JOINT_LIMITS if not hu_ok else code
                    lo, hi = hi, 2.0 * hi
            relative = resolution(eps)
            lo, hi, first = smallest_step_bracket(geo, prev, lo, hi, relative, work, tabs,
                                                  buf, roots, first, scratch)
            out[O_SEARCHED] = 1.0
            out[O_MIN_LO], out[O_MIN_HI] = lo, hi
            radius = max(hi, (1.0 + eps) * lo + delta)
            if hu_ok and not junction and d_hu <= radius:
                take_hu = True
            else:
                ok, psi, e, sing = _nearest_to_prediction(geo, prev, radius, pred, relative,
                                                          work, tabs, buf, roots, first,
                                                          scratch, cand)
                if ok and geo[G_REFINE] != 0.0:
                    rw = state[S_REF_WORK:S_REF_WORK + REFINE_WORK_SIZE]
                    ok, steps, _, _ = refine(geo, target, cand, True, rw)
                    out[O_REFINE_STEPS] += steps
                if ok:
                    for j in range(7):
                        q_out[j] = cand[j]
                    s2, s4, s6 = _branch_signs(e)
                    out[O_PSI], out[O_S2], out[O_S4], out[O_S6] = psi, s2, s4, s6
                    status = ST_SINGULAR if sing else ST_SOLVED
                elif hu_ok:
                    take_hu = True
                else:
                    tk[K_COUNT] = 1.0
                    return code
    if take_hu:
        out[O_HU_KEPT] = 1.0
    nearest_representatives(geo, prev, q_out)
    step = joint_step(geo, q_out, prev)
    out[O_STEP] = step
    out[O_SINGULAR] = 1.0 if status == ST_SINGULAR else 0.0
    out[O_DISCONTINUITY] = 1.0 if step > tk[K_JUMP] else 0.0
    if scale > 0.0:
        step_seen = min(step, SCALE_CLIP * scale)
    else:
        step_seen = min(step, DELTA_FLOOR)
    tk[K_SCALE] = max(scale + SCALE_RATE * (step_seen - scale), DELTA_FLOOR)
    for j in range(7):
        prev2[j] = prev[j]
        prev[j] = q_out[j]
    tk[K_COUNT] = min(tk[K_COUNT] + 1.0, 3.0)
    return status


@kernel
def online_entry(buffer, target, q_out):
    """One step of the tracker in ``buffer`` (geometry, solve state, tracker state) to
    ``target``; returns the status code."""
    geo = buffer[:GEO_SIZE]
    state = buffer[GEO_SIZE:GEO_SIZE + STATE_SIZE]
    tk = buffer[GEO_SIZE + STATE_SIZE:]
    return online_step(geo, state, tk, target, q_out)


@kernel
def online_path(buffer, targets, q_out, codes, outs):
    """:func:`online_entry` along ``targets`` (T, 4, 4): ``q_out`` (T, 7) the answers (the
    rows of failed steps as the step left them), ``codes`` (T,), ``outs`` (T, OUT_SIZE)."""
    tk = buffer[GEO_SIZE + STATE_SIZE:]
    for t in range(targets.shape[0]):
        codes[t] = online_entry(buffer, targets[t], q_out[t])
        for i in range(OUT_SIZE):
            outs[t, i] = tk[K_OUT + i]
