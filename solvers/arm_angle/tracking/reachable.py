"""Reachable sets of arm-angle paths (numba kernels, ``cache=True``): per target and branch
the ψ intervals reachable from a seed by steps of at most ``d`` (exact box sets of
:mod:`solvers.arm_angle.tracking.boxes`, carried by continuity), and a path read back through
them; used by the ``global`` mode's repair and the lookahead tracker. Steps are L∞ joint
distances (rad, :func:`boxes.joint_step`)."""

from __future__ import annotations

import math

from solvers.arm_angle.closed_form import (
    TAB_SIZE,
    TWO_PI,
    joints_at,
    wrap,
)
from solvers.arm_angle.intervals import branch_arcs, radians
from solvers.arm_angle.jit import kernel
from solvers.arm_angle.layout import Layout
from solvers.arm_angle.tracking.boxes import (
    STEP_RESOLUTION,
    _branch_signs,
    _flip_possible,
    _signs_of,
    box_limits,
    joint_step,
    nearest_representatives,
    singular_arm_angle,
)

# ------------------------------------------------------------------ whole path: reachable sets
# A reachable set is, per branch, a list of disjoint ψ intervals (radians, within [−π, π]);
# row layout: lo, hi, joints at lo (7), joints at hi (7) (a point interval keeps the
# configuration it was reached with: at an exact singularity that is a member of a family).
INTERVAL = Layout("reachable interval", ("LO", 1), ("HI", 1), ("QLO", 7), ("QHI", 7))
R_LO, R_HI, R_QLO, R_QHI = INTERVAL.offsets
R_SIZE = INTERVAL.size
MAX_R = 6  # intervals kept per branch and target (the narrowest are dropped beyond)
# a piece: branch, lo, hi, point flag, joints (7)
PIECE = Layout("reachable piece", ("B", 1), ("LO", 1), ("HI", 1), ("PT", 1), ("Q", 7))
PC_B, PC_LO, PC_HI, PC_PT, PC_Q = PIECE.offsets
PC_SIZE = PIECE.size
INTERIOR_PROBES = 3  # interior points of an interval probed besides its ends
NEAR_SINGULAR = 0.95  # |x| = |cos(q_mid + φ)| above which an interval's least singular point
#                       is probed too: branch flips happen only there


@kernel
def _twin(e):
    """Index of the branch with the other elbow sign and the same middle signs."""
    return (e + 4) % 8


@kernel
def _add_piece(pieces, n, e, lo, hi, point, q):
    if n >= pieces.shape[0]:
        return n
    p = pieces[n]
    p[PC_B], p[PC_LO], p[PC_HI], p[PC_PT] = e, lo, hi, 1.0 if point else 0.0
    for j in range(7):
        p[PC_Q + j] = q[j]
    return n + 1


@kernel
def _hull_add(hull, k, lo, hi, centre):
    """Extend hull ``k`` (lo, hi unwrapped about ``centre``, count) by the arc [lo, hi]."""
    mid = 0.5 * (lo + hi)
    mid_u = centre + wrap(mid - centre)
    half = 0.5 * (hi - lo)
    if hull[k, 2] == 0.0:
        hull[k, 0], hull[k, 1] = mid_u - half, mid_u + half
    else:
        hull[k, 0] = min(hull[k, 0], mid_u - half)
        hull[k, 1] = max(hull[k, 1], mid_u + half)
    hull[k, 2] += 1.0


@kernel
def _hull_pieces(hull, k, e, pieces, n, dummy):
    """The hull ``k`` as one or two pieces of branch ``e`` within [−π, π]."""
    if hull[k, 2] == 0.0:
        return n
    lo, hi = hull[k, 0], hull[k, 1]
    if hi - lo >= TWO_PI:
        return _add_piece(pieces, n, e, -math.pi, math.pi, False, dummy)
    start = wrap(lo)
    end = start + (hi - lo)
    if end <= math.pi:
        return _add_piece(pieces, n, e, start, end, False, dummy)
    n = _add_piece(pieces, n, e, start, math.pi, False, dummy)
    return _add_piece(pieces, n, e, -math.pi, end - TWO_PI, False, dummy)


@kernel
def _probe(geo, tabs, x, d, source, centre, hull, pieces, n, work, buf, roots, cand):
    """Pieces of every branch within ``d`` of configuration ``x`` (box sets at the next
    target, tables ``tabs``). Arcs on the ``source`` branch and on its elbow twin feed hulls 0
    and 1 (the interval they came from is carried over whole); arcs on flipped branches and
    isolated singular points become pieces as they are."""
    if not box_limits(geo, x, d, work):
        return n
    c2, c6 = _signs_of(geo, x)
    for e in range(8):
        s2, s4, s6 = _branch_signs(e)
        if not _flip_possible(geo, x, d, s2, s6, c2, c6):
            continue
        tab = tabs[:TAB_SIZE] if s4 > 0.0 else tabs[TAB_SIZE:]
        row, m = branch_arcs(tab, work, s2, s6, buf, roots)
        for a in range(m):
            lo, hi = radians(buf[2 * (row + a)]), radians(buf[2 * (row + a) + 1])
            if hi <= lo:
                ok, _ = joints_at(tab, work, s2, s6, lo, cand)
                if ok:
                    nearest_representatives(geo, x, cand)
                    n = _add_piece(pieces, n, e, lo, lo, True, cand)
            elif e == source:
                _hull_add(hull, 0, lo, hi, centre)
            elif source >= 0 and e == _twin(source):
                _hull_add(hull, 1, lo, hi, centre)
            else:
                n = _add_piece(pieces, n, e, lo, hi, False, cand)
        for t in range(2):
            for k in range(2):
                psi = singular_arm_angle(tab, t, k)
                if psi == psi:
                    ok, _ = joints_at(tab, work, s2, s6, psi, cand)
                    if ok:
                        nearest_representatives(geo, x, cand)
                        n = _add_piece(pieces, n, e, psi, psi, True, cand)
    return n


@kernel
def _least_singular(tab, t):
    """(ψ, |x|) of the point of triple ``t`` nearest its singularity (the extreme of
    ``x(ψ)`` of larger magnitude)."""
    x0, x1, x2 = tab[15 * t], tab[15 * t + 1], tab[15 * t + 2]
    rho = math.sqrt(x0 * x0 + x1 * x1)
    if abs(x2 + rho) >= abs(x2 - rho):
        return math.atan2(x0, x1), abs(x2 + rho)
    return math.atan2(-x0, -x1), abs(x2 - rho)


@kernel
def _in_interval(psi, lo, hi):
    return lo <= psi <= hi


@kernel
def _store(geo, tabs, pieces, n, layer, counts, buf, roots, order, cand):
    """Merge the pieces of each branch, intersect them with that branch's feasible arcs and
    store at most MAX_R intervals per branch (the widest) with the joints at their ends."""
    for e in range(8):
        counts[e] = 0
        s2, s4, s6 = _branch_signs(e)
        tab = tabs[:TAB_SIZE] if s4 > 0.0 else tabs[TAB_SIZE:]
        m = 0
        for i in range(n):
            if pieces[i, PC_B] == e:
                order[m] = i
                m += 1
        if m == 0:
            continue
        for i in range(1, m):  # sort by lo
            key = order[i]
            k = i - 1
            while k >= 0 and pieces[order[k], PC_LO] > pieces[key, PC_LO]:
                order[k + 1] = order[k]
                k -= 1
            order[k + 1] = key
        row, nf = branch_arcs(tab, geo, s2, s6, buf, roots)
        for i in range(m):  # points keep their own configuration (a singular family member)
            p = pieces[order[i]]
            if p[PC_PT] != 0.0:
                _store_interval(geo, tab, s2, s6, layer, counts, e, p[PC_LO], p[PC_LO],
                                p[PC_Q:PC_Q + 7], cand)
        i = 0
        while i < m:
            p = pieces[order[i]]
            if p[PC_PT] != 0.0:
                i += 1
                continue
            lo, hi = p[PC_LO], p[PC_HI]
            k = i + 1
            while k < m and (pieces[order[k], PC_PT] != 0.0 or pieces[order[k], PC_LO] <= hi):
                if pieces[order[k], PC_PT] == 0.0:
                    hi = max(hi, pieces[order[k], PC_HI])
                k += 1
            if True:
                for f in range(nf):  # ∩ feasible arcs
                    flo = radians(buf[2 * (row + f)])
                    fhi = radians(buf[2 * (row + f) + 1])
                    a, b = max(lo, flo), min(hi, fhi)
                    if b > a:
                        _store_interval(geo, tab, s2, s6, layer, counts, e, a, b,
                                        p[PC_Q:PC_Q + 7], cand)
            i = k


@kernel
def _store_interval(geo, tab, s2, s6, layer, counts, e, lo, hi, q_point, cand):
    """Append [lo, hi] to branch ``e`` of ``layer`` (MAX_R per branch: a narrower one than
    every stored is dropped, else it replaces the narrowest)."""
    c = int(counts[e])
    slot = c
    if c >= MAX_R:  # points (width taken as infinite) are dropped last
        slot, width = -1, hi - lo if hi > lo else 1e300
        for i in range(MAX_R):
            w = layer[e, i, R_HI] - layer[e, i, R_LO]
            if w == 0.0:
                w = 1e300
            if w < width:
                slot, width = i, w
        if slot < 0:
            return
    else:
        counts[e] = c + 1
    r = layer[e, slot]
    r[R_LO], r[R_HI] = lo, hi
    if hi == lo:
        for j in range(7):
            r[R_QLO + j] = q_point[j]
            r[R_QHI + j] = q_point[j]
        return
    joints_at(tab, geo, s2, s6, lo, r[R_QLO:R_QLO + 7])
    joints_at(tab, geo, s2, s6, hi, r[R_QHI:R_QHI + 7])


@kernel
def reach_forward(geo, tabs_all, seed, d, d_first, anchor, anchor_info, sets, counts, pieces,
                  hull, order, work, buf, roots, cand):
    """Reachable sets at threshold ``d``: ``sets[t]`` (8, MAX_R, R_SIZE), ``counts[t]`` (8,)
    are the (branch, ψ) reachable at target t from the seed by steps ≤ ``d`` (the first,
    from the seed, ≤ ``d_first``). From each interval, the joints at its two ends (and at its
    least singular point when near a singularity) are probed with exact box sets; the source
    branch's (and its elbow twin's) arcs are joined into one hull — the interval's interior
    is carried by continuity — and arcs on flipped branches are kept as found. The
    configurations of a reference path ``anchor`` (T, 7, NaN where none; ``anchor_info``: ψ,
    branch, singular) are added as points wherever they are within ``d`` of the previous set:
    it carries narrow passages (near-singular crossings) that the ends of the intervals
    straddle. :data:`INTERIOR_PROBES` evenly spaced interior points of every interval are
    probed too: near a singular crossing the joints turn fast along ψ, and a passage that
    opens from the middle of an interval is not in the hull of its ends' box sets (the 8 s
    NERO stream at samples 7 726-7 736 without them). Returns the first target with an empty
    set, or −1."""
    count = tabs_all.shape[0]
    for j in range(7):
        cand[j] = seed[j]
    hull[:, 2] = 0.0
    n = _probe(geo, tabs_all[0], seed, d_first, -1, 0.0, hull, pieces, 0, work, buf, roots,
               cand[7:14])
    a = anchor[0]
    if a[0] == a[0] and joint_step(geo, a, seed) <= d_first:
        n = _add_piece(pieces, n, anchor_info[0, 1], anchor_info[0, 0], anchor_info[0, 0],
                       True, a)
    _store(geo, tabs_all[0], pieces, n, sets[0], counts[0], buf, roots, order, cand[7:14])
    if counts[0].sum() == 0:
        return 0
    for t in range(count - 1):
        n = 0
        tabs = tabs_all[t + 1]
        for e in range(8):
            s2, s4, s6 = _branch_signs(e)
            tab_here = tabs_all[t, :TAB_SIZE] if s4 > 0.0 else tabs_all[t, TAB_SIZE:]
            for i in range(counts[t, e]):
                r = sets[t, e, i]
                lo, hi = r[R_LO], r[R_HI]
                centre = 0.5 * (lo + hi)
                hull[:, 2] = 0.0
                n = _probe(geo, tabs, r[R_QLO:R_QLO + 7], d, e, centre, hull, pieces, n, work,
                           buf, roots, cand)
                if hi > lo:
                    n = _probe(geo, tabs, r[R_QHI:R_QHI + 7], d, e, centre, hull, pieces, n,
                               work, buf, roots, cand)
                    for k in range(2):
                        psi, x = _least_singular(tab_here, k)
                        if x >= NEAR_SINGULAR and _in_interval(psi, lo, hi):
                            joints_at(tab_here, geo, s2, s6, psi, cand[7:14])
                            n = _probe(geo, tabs, cand[7:14], d, e, centre, hull, pieces, n,
                                       work, buf, roots, cand)
                    for k in range(1, INTERIOR_PROBES + 1):
                        psi = lo + (hi - lo) * k / (INTERIOR_PROBES + 1)
                        ok, _ = joints_at(tab_here, geo, s2, s6, psi, cand[7:14])
                        if ok:
                            nearest_representatives(geo, r[R_QLO:R_QLO + 7], cand[7:14])
                            n = _probe(geo, tabs, cand[7:14], d, e, centre, hull, pieces, n,
                                       work, buf, roots, cand)
                n = _hull_pieces(hull, 0, e, pieces, n, cand)
                n = _hull_pieces(hull, 1, _twin(e), pieces, n, cand)
        a = anchor[t + 1]
        if a[0] == a[0]:
            ok, _, _, _ = _in_set_within(geo, tabs_all[t], a, d, sets[t], counts[t], work, buf,
                                         roots, cand[7:14])
            if ok:
                n = _add_piece(pieces, n, anchor_info[t + 1, 1], anchor_info[t + 1, 0],
                               anchor_info[t + 1, 0], True, a)
        _store(geo, tabs, pieces, n, sets[t + 1], counts[t + 1], buf, roots, order, cand)
        if counts[t + 1].sum() == 0:
            return t + 1
    return -1


@kernel
def _nearest_in_set(geo, tabs, x, d, layer, counts, work, buf, roots, cand, out_q):
    """A configuration of the reachable set ``layer`` within ``d`` of ``x`` — the nearest to
    it (bisection on the radius, to STEP_RESOLUTION) — into ``out_q``; returns (found, ψ,
    branch, singular)."""
    lo, hi = 0.0, d
    found, best_psi, best_e, best_sing = False, 0.0, -1, False
    for _ in range(64):
        mid = hi if not found else 0.5 * (lo + hi)
        ok, psi, e, sing = _in_set_within(geo, tabs, x, mid, layer, counts, work, buf, roots,
                                          cand)
        if ok:
            found, best_psi, best_e, best_sing = True, psi, e, sing
            for j in range(7):
                out_q[j] = cand[j]
            hi = mid
        elif not found:
            return False, 0.0, -1, False
        else:
            lo = mid
        if hi - lo <= STEP_RESOLUTION:
            break
    if found:  # the nearest point lies on the set's frontier: take slack, away from round-off
        ok, psi, e, sing = _in_set_within(geo, tabs, x, min(d, 2.0 * hi + STEP_RESOLUTION),
                                          layer, counts, work, buf, roots, cand)
        if ok:
            best_psi, best_e, best_sing = psi, e, sing
            for j in range(7):
                out_q[j] = cand[j]
    return found, best_psi, best_e, best_sing


@kernel
def _in_set_within(geo, tabs, x, r, layer, counts, work, buf, roots, cand):
    """A configuration within ``r`` of ``x`` in the reachable set ``layer``: the middle of
    the first non-empty intersection of a box arc with a stored interval (or a stored point
    within the box). Returns (found, ψ, branch, singular)."""
    if not box_limits(geo, x, r, work):
        return False, 0.0, -1, False
    c2, c6 = _signs_of(geo, x)
    for e in range(8):
        if counts[e] == 0:
            continue
        s2, s4, s6 = _branch_signs(e)
        if not _flip_possible(geo, x, r, s2, s6, c2, c6):
            continue
        tab = tabs[:TAB_SIZE] if s4 > 0.0 else tabs[TAB_SIZE:]
        row, m = branch_arcs(tab, work, s2, s6, buf, roots)
        for i in range(counts[e]):
            s_lo, s_hi = layer[e, i, R_LO], layer[e, i, R_HI]
            if s_hi == s_lo:  # a stored point: its own configuration
                q = layer[e, i, R_QLO:R_QLO + 7]
                if joint_step(geo, q, x) <= r:
                    for j in range(7):
                        cand[j] = q[j]
                    return True, s_lo, e, False
                continue
            for a in range(m):
                lo = max(s_lo, radians(buf[2 * (row + a)]))
                hi = min(s_hi, radians(buf[2 * (row + a) + 1]))
                if hi >= lo:
                    psi = 0.5 * (lo + hi)
                    ok, sing = joints_at(tab, work, s2, s6, psi, cand)
                    if ok:
                        nearest_representatives(geo, x, cand)
                        return True, psi, e, sing
    return False, 0.0, -1, False


@kernel
def reach_back(geo, tabs_all, seed, d, d_first, sets, counts, path, info, work, buf, roots,
               cand):
    """Read a path back through the reachable sets of :func:`reach_forward`: the last
    sample at the middle of the widest interval, then each earlier one the configuration of
    its set nearest the later one (exact box sets). Returns the first target (from the end)
    where no configuration was within ``d`` — the forward hulls over-approximated there — or
    −1 when the path was read back whole."""
    count = tabs_all.shape[0]
    last = count - 1
    best_e, best_i, width = -1, -1, -1.0
    for e in range(8):
        for i in range(counts[last, e]):
            w = sets[last, e, i, R_HI] - sets[last, e, i, R_LO]
            if w > width:
                best_e, best_i, width = e, i, w
    if best_e < 0:
        return last
    r = sets[last, best_e, best_i]
    s2, s4, s6 = _branch_signs(best_e)
    tab = tabs_all[last, :TAB_SIZE] if s4 > 0.0 else tabs_all[last, TAB_SIZE:]
    psi = 0.5 * (r[R_LO] + r[R_HI])
    if width > 0.0:
        _, sing = joints_at(tab, geo, s2, s6, psi, path[last])
    else:
        sing = False
        for j in range(7):
            path[last, j] = r[R_QLO + j]
    info[last, 0], info[last, 1], info[last, 2] = psi, best_e, 1.0 if sing else 0.0
    slack = d * (1.0 + 1e-6) + 1e-9  # the sets' frontiers are exactly d away: round-off
    for t in range(last - 1, -1, -1):
        ok, psi, e, sing = _nearest_in_set(geo, tabs_all[t], path[t + 1], slack, sets[t],
                                           counts[t], work, buf, roots, cand, path[t])
        if not ok:
            return t
        info[t, 0], info[t, 1], info[t, 2] = psi, e, 1.0 if sing else 0.0
    if joint_step(geo, path[0], seed) > d_first * (1.0 + 1e-6) + STEP_RESOLUTION:
        return 0
    return -1
