"""Feasible arm angles, analytically (numba kernels, ``cache=True``): for one branch, the set of
ψ ∈ (−π, π] at which every joint is within its limits (Hu 2020 Sec. 2, eq. 13-17).

Sorting and intersecting arcs needs only the order of angles, so boundaries are kept as
trig-free "diamond angles" (:func:`pseudo`) and converted to radians once, at the end.
"""

from __future__ import annotations

import math

from solvers.arm_angle.closed_form import (
    G_HI,
    G_LO,
    G_PHI_S,
    G_TRIG,
    LIMIT_EPS,
    SINGULAR_EPS,
    T_Q4,
    TWO_PI,
    _coupled_last,
    _triple_at,
    exact_joint,
    joints_at,
    sinusoid,
    wrap,
)
from solvers.arm_angle.jit import kernel

MAX_IV = 16  # maximum number of feasible intervals per branch (upper bound is 13)
ROOTS_SIZE = 16  # scratch floats for the crossings of one joint (at most 4, plus 2 ends)
BUF_SIZE = 6 * MAX_IV  # flat scratch of three interval lists
NEAR_TOUCH = 1e-8  # diamond-angle gap or width (≤ 2e-8 rad) below which an arc is settled on
#                    the joints themselves (:func:`_settle_narrow`): a feasible set that is one
#                    arm angle (joints exactly on limits) has ends from different equations
#                    that agree only to ~1e-11 rad
SETTLE_EPS = 0.25 * LIMIT_EPS  # violation accepted at a settled point (a quarter of the
#                                 allowance of joints_at: its radians round trip stays within)
SETTLE_ITERATIONS = 60  # golden-section steps of _settle_narrow (bracket 4e-8 → 1e-20 rad)
CONSTANT_EPS = 1e-24  # squared sin ψ / cos ψ amplitude below which a joint is constant in ψ


@kernel
def inside_range(a, lo, hi):
    """Whether angle ``a`` (mod 2π) lies in [lo, hi]."""
    return lo <= a <= hi or lo + ((a - lo) % TWO_PI) <= hi


@kernel
def _on_arc(pc, ps, cl, sl, ch, sh, width):
    """Whether the direction (pc, ps) ≠ 0 lies on the counter-clockwise arc from the angle of
    (cos, sin) = (cl, sl) to that of (ch, sh), of ``width`` < 2π, ends included. Trig-free: for
    an arc of at most π the direction is left of the start, right of the end and within π/2 of
    one of them (which rules out the antipodes of a zero-width arc); a longer arc is the
    complement of a shorter one."""
    after_start = cl * ps - sl * pc >= 0.0
    before_end = pc * sh - ps * ch >= 0.0
    if width <= math.pi:
        return after_start and before_end and (cl * pc + sl * ps >= 0.0
                                                or ch * pc + sh * ps >= 0.0)
    return after_start or before_end


@kernel
def pseudo(s, c):
    """A trig-free strictly increasing function of atan2(s, c) on (−π, π], onto (−2, 2]
    ("diamond angle")."""
    p = s / (abs(s) + abs(c))
    if c >= 0.0:
        return p
    return 2.0 - p if s >= 0.0 else -2.0 - p


@kernel
def unpseudo(p):
    """The angle in (−π, π] of a diamond angle ``p`` (inverse of :func:`pseudo`)."""
    if p >= -1.0 and p <= 1.0:
        return math.atan2(p, 1.0 - abs(p))
    if p > 1.0:
        q = 2.0 - p
        return math.atan2(q, -(1.0 - q))
    q = -2.0 - p
    return math.atan2(q, -(1.0 + q))


@kernel
def _sort(a, n):
    """In-place insertion sort of a[:n] (n ≤ 10)."""
    for i in range(1, n):
        key = a[i]
        k = i - 1
        while k >= 0 and a[k] > key:
            a[k + 1] = a[k]
            k -= 1
        a[k + 1] = key


@kernel
def _crossings(p, qc, r, gs, gc, g0, want, out, n):
    """Append to ``out`` the roots ψ ∈ (−π, π] of ``p sin ψ + qc cos ψ + r = 0``, as diamond
    angles; if ``want``, only those where ``gs sin ψ + gc cos ψ + g0 > 0``. Returns the new
    count.

    With ρ² = p² + qc² and h = √(ρ² − r²), the roots have (sin ψ, cos ψ) = (−r p ∓ h qc,
    ±h p − r qc) / ρ²; the positive factor 1/ρ² changes neither the diamond angle nor the sign
    test, so it is left out (no division)."""
    rho2 = p * p + qc * qc
    if rho2 < 1e-28:
        return n
    excess = r * r - rho2
    if excess > 0.0:  # |r| > ρ: no root, unless by round-off (a tangency)
        rho = math.sqrt(rho2)
        if abs(r) - rho > 1e-13 * rho:
            return n
        h = 0.0
    else:
        h = math.sqrt(-excess)
    for sgn in (1.0, -1.0):
        s = -r * p - sgn * h * qc
        c = sgn * h * p - r * qc
        if not want or gs * s + gc * c + g0 * rho2 > 0.0:
            out[n] = pseudo(s, c)
            n += 1
    return n


@kernel
def _classify_midpoints(tab, geo, j, sigma, lo, hi, roots, n, out, o):
    """Classify the arcs between the diamond angles ``roots[:n]`` by evaluating θ_j at each
    arc's midpoint, as the joints are computed (:func:`closed_form.exact_joint`: near a
    singularity the tangent formula of θ_j loses the digits that decide a limit); arcs
    (lo, hi) from row ``o`` of ``out``. Returns the count. ``roots[8:15]`` is scratch."""
    q = roots[8:15]
    roots[n] = -2.0
    roots[n + 1] = 2.0
    _sort(roots, n + 2)
    count = 0
    for i in range(n + 1):
        a, b = roots[i], roots[i + 1]
        if b - a <= 0.0:
            continue
        if inside_range(exact_joint(tab, geo, j, sigma, unpseudo(0.5 * (a + b)), q),
                        lo - LIMIT_EPS, hi + LIMIT_EPS):
            if count > 0 and out[2 * (o + count) - 1] >= a:
                out[2 * (o + count) - 1] = b
            else:
                out[2 * (o + count)], out[2 * (o + count) + 1] = a, b
                count += 1
    return count


@kernel
def _constant_inside(tab, geo, j, sigma, lo, hi, roots):
    """Membership of a joint whose angle does not depend on ψ (its equation's sin ψ and cos ψ
    coefficients vanish): decided on the angle itself with the round-off allowance of
    :func:`closed_form.represent`, as the joints are, so a joint held exactly on a limit at
    every ψ (a straight elbow with joints on limits) is feasible, not left to round-off."""
    return inside_range(exact_joint(tab, geo, j, sigma, 0.0, roots[8:15]), lo - LIMIT_EPS,
                        hi + LIMIT_EPS)


@kernel
def joint_intervals(tab, geo, j, sigma, out, o, roots):
    """Feasible ψ intervals of joint ``j`` (0-based, not 3) of the branch with sign ``sigma``
    for its triple, in diamond angles, written as rows (lo, hi) from row ``o`` of the flat
    ``out`` (row r at ``out[2r:2r+2]``). Returns the count.

    Boundaries are where θ_j(ψ) equals a limit, found in closed form: for the cosine type
    ``x(ψ) = cos(limit + φ)`` (Hu 2020 eq. 14; only limits on the branch's half
    ``σ(limit + φ) ∈ (0, π)`` can be met), for the tangent type ``N cos(limit) − D sin(limit)
    = 0`` (eq. 15) with ``σ(N sin(limit) + D cos(limit)) > 0`` (the crossing is at the limit,
    not at its antipode). Each equation is ``a sin ψ + b cos ψ + c = 0`` and its roots come with
    their sine and cosine, so no sampling is involved. Walking the sorted crossings from
    ψ = −π, membership flips at each one (a double root, i.e. a stationary point of eq. 16-17
    touching a limit, flips twice); angles are compared modulo 2π, which absorbs the jump at
    ±π. Near a singularity of the triple, where a tangent-type joint may jump by π without a
    crossing, each arc is classified by evaluating θ_j at its midpoint instead. A triple
    singular at every ψ (:func:`singular_throughout`) has only the combination of its outer
    joints defined: their joint feasible set is :func:`family_arcs`, given with the first
    joint (the last one's is then all of (−π, π]).
    """
    lo, hi = geo[G_LO + j], geo[G_HI + j]
    if hi - lo >= TWO_PI:
        out[2 * o], out[2 * o + 1] = -2.0, 2.0
        return 1
    t = 0 if j < 3 else 1
    k = j - 4 * t
    cl, sl = geo[G_TRIG + 4 * j], geo[G_TRIG + 4 * j + 1]
    ch, sh = geo[G_TRIG + 4 * j + 2], geo[G_TRIG + 4 * j + 3]
    rx = 15 * t
    x0, x1, x2 = tab[rx], tab[rx + 1], tab[rx + 2]
    n = 0
    if k == 1:  # the (cos, sin) pairs are of limit + φ, with sin 0 where it cannot bound
        if sigma * sl > 0.0:
            n = _crossings(x0, x1, x2 - cl, 0.0, 0.0, 0.0, False, roots, n)
        if sigma * sh > 0.0:
            n = _crossings(x0, x1, x2 - ch, 0.0, 0.0, 0.0, False, roots, n)
        xm = min(1.0, max(-1.0, x2 - x1))  # x at ψ = −π
        inside = _on_arc(xm, sigma * math.sqrt(1.0 - xm * xm), cl, sl, ch, sh, hi - lo)
        if n == 0 and x0 * x0 + x1 * x1 < CONSTANT_EPS:
            inside = _constant_inside(tab, geo, j, sigma, lo, hi, roots)
    else:
        rn = rx + 3 + 6 * (k // 2)
        n0, n1, n2 = tab[rn], tab[rn + 1], tab[rn + 2]
        d0, d1, d2 = tab[rn + 3], tab[rn + 4], tab[rn + 5]
        near_singular = math.sqrt(x0 * x0 + x1 * x1) + abs(x2) >= 1.0 - 1e-9
        if near_singular and singular_throughout(tab, t):
            count = family_arcs(tab, geo, t, sigma, out, o, roots)
            if count >= 0:
                if k == 2:  # the pair's feasible set is the first joint's
                    out[2 * o], out[2 * o + 1] = -2.0, 2.0
                    return 1
                return count
        for ca, sa in ((cl, sl), (ch, sh)):
            pa, pb, pc = n0 * ca - d0 * sa, n1 * ca - d1 * sa, n2 * ca - d2 * sa
            # keep crossings where σ (N sin α + D cos α) > 0 (unless near a singularity)
            n = _crossings(pa, pb, pc, sigma * (n0 * sa + d0 * ca), sigma * (n1 * sa + d1 * ca),
                           sigma * (n2 * sa + d2 * ca), not near_singular, roots, n)
        if near_singular:
            return _classify_midpoints(tab, geo, j, sigma, lo, hi, roots, n, out, o)
        inside = _on_arc(sigma * (d2 - d1), sigma * (n2 - n1), cl, sl, ch, sh, hi - lo)
        if n == 0 and n0 * n0 + n1 * n1 + d0 * d0 + d1 * d1 < CONSTANT_EPS:
            inside = _constant_inside(tab, geo, j, sigma, lo, hi, roots)
    _sort(roots, n)
    count = 0
    start = -2.0
    for i in range(n):
        if inside:
            if roots[i] >= start:  # a zero-width arc is a touching point of the limit
                out[2 * (o + count)], out[2 * (o + count) + 1] = start, roots[i]
                count += 1
        else:
            start = roots[i]
        inside = not inside
    if inside and 2.0 > start:
        out[2 * (o + count)], out[2 * (o + count) + 1] = start, 2.0
        count += 1
    return count


@kernel
def singular_throughout(tab, t):
    """Whether triple ``t`` is exactly singular (|sin| of its middle joint below
    SINGULAR_EPS, as :func:`closed_form._triple_at` decides) at every ψ: a bound of
    ``hypot(Na(ψ), Da(ψ))`` over all ψ is below it. This is the stretched arm (straight elbow
    and singular shoulder: S, E, W on axis 1) and the straight elbow with a singular wrist."""
    r = 15 * t + 3
    na = abs(tab[r]) + abs(tab[r + 1]) + abs(tab[r + 2])
    da = abs(tab[r + 3]) + abs(tab[r + 4]) + abs(tab[r + 5])
    return na * na + da * da < SINGULAR_EPS * SINGULAR_EPS


@kernel
def _combined_angle(tab, geo, t, sigma, psi, q):
    """``θ(ψ) = qa + κ qc`` of a singular triple ``t`` at ψ (qa = 0, qc solved from the
    rotation, κ = sign x), with ``q`` 7 floats of scratch; returns (θ, κ)."""
    s, c = math.sin(psi), math.cos(psi)
    x = sinusoid(tab, 5 * t, s, c)
    q[4 * t] = 0.0
    q[4 * t + 1] = math.atan2(0.0, x) - geo[G_PHI_S + t]
    _coupled_last(tab, geo, t, s, c, q)
    kappa = 1.0 if x >= 0.0 else -1.0
    return kappa * q[4 * t + 2], kappa


@kernel
def _put_arc(out, o, count, lo, hi):
    """Append arc [lo, hi] (radians, −π ≤ lo ≤ hi ≤ π) to ``out`` as diamond angles."""
    a = -2.0 if lo <= -math.pi else pseudo(math.sin(lo), math.cos(lo))
    b = 2.0 if hi >= math.pi else pseudo(math.sin(hi), math.cos(hi))
    out[2 * (o + count)], out[2 * (o + count) + 1] = a, b
    return count + 1


@kernel
def family_arcs(tab, geo, t, sigma, out, o, roots):
    """Feasible ψ of the outer joints (a, c) of a triple singular at every ψ
    (:func:`singular_throughout`), in diamond angles from row ``o`` of ``out``; returns the
    count, or −1 if θ(ψ) is not of the expected form (the caller then classifies as usual).

    Only ``θ = qa + κ qc`` is defined, and it turns with ψ at unit rate: the shoulder rotation
    is ``Rot(u, ψ) R_ref`` with u along axis 1 (W on axis 1), the wrist's ``R_w(0)`` turned
    about axis 5 (along the straight forearm), so ``θ(ψ) = θ(0) + εψ``, ε = ±1 (measured from
    θ(0) and θ(π/2)). A ψ is feasible iff θ(ψ) is in ``[la, ha] + κ [lc, hc]`` modulo 2π (then
    :func:`closed_form.family_within_limits` finds the split). ``roots[8:15]`` is scratch."""
    q = roots[8:15]
    theta0, kappa = _combined_angle(tab, geo, t, sigma, 0.0, q)
    theta1, _ = _combined_angle(tab, geo, t, sigma, 0.5 * math.pi, q)
    rate = wrap(theta1 - theta0) / (0.5 * math.pi)
    if abs(abs(rate) - 1.0) > 1e-6:
        return -1
    eps = 1.0 if rate > 0.0 else -1.0
    ja, jc = 4 * t, 4 * t + 2
    la, ha, lc, hc = geo[G_LO + ja], geo[G_HI + ja], geo[G_LO + jc], geo[G_HI + jc]
    a_lo = la + min(kappa * lc, kappa * hc)
    a_hi = ha + max(kappa * lc, kappa * hc)
    if a_hi - a_lo >= TWO_PI:
        out[2 * o], out[2 * o + 1] = -2.0, 2.0
        return 1
    if eps > 0.0:  # θ0 + ψ ∈ [a_lo, a_hi]
        lo, hi = a_lo - theta0, a_hi - theta0
    else:  # θ0 − ψ ∈ [a_lo, a_hi]
        lo, hi = theta0 - a_hi, theta0 - a_lo
    start = wrap(lo)
    end = start + (hi - lo)
    if end <= math.pi:
        return _put_arc(out, o, 0, start, end)
    count = _put_arc(out, o, 0, -math.pi, end - TWO_PI)
    if start < math.pi:
        count = _put_arc(out, o, count, start, math.pi)
    return count


@kernel
def _intersect(buf, a, na, b, nb, c):
    """Intersection of the sorted disjoint interval lists of ``na`` rows from row ``a`` and
    ``nb`` rows from row ``b`` of the flat ``buf``, written from row ``c``; returns its count.

    Two arcs that only touch, or miss each other by at most :data:`NEAR_TOUCH`, meet in one
    point (kept as a zero-width interval): that is the whole feasible set when several joints
    sit exactly on limits, and their boundaries, computed from different equations, agree only
    to round-off. Such a point is only a candidate: :func:`branch_arcs` settles it on the
    joints (:func:`_settle_narrow`) and drops it when no arm angle there is feasible."""
    i = j = count = 0
    while i < na and j < nb:
        lo = max(buf[2 * (a + i)], buf[2 * (b + j)])
        hi = min(buf[2 * (a + i) + 1], buf[2 * (b + j) + 1])
        if hi > lo - NEAR_TOUCH:
            if hi < lo:
                lo = hi = 0.5 * (lo + hi)
            buf[2 * (c + count)], buf[2 * (c + count) + 1] = lo, hi
            count += 1
        if buf[2 * (a + i) + 1] < buf[2 * (b + j) + 1]:
            i += 1
        else:
            j += 1
    return count


@kernel
def branch_arcs(tab, geo, s2, s6, buf, roots):
    """Feasible ψ set of one branch (``tab`` of its elbow sign, s2, s6) in diamond angles:
    intersection over joints 1-3, 5-7; empty if q4 is outside its limits (checked once).

    ``buf``: flat scratch of :data:`BUF_SIZE` floats, ``roots``: of :data:`ROOTS_SIZE`. Returns
    ``(row, count)``: the sorted disjoint arcs are rows ``row … row + count − 1`` of ``buf``
    (row r = ``buf[2r:2r+2]``), within [−2, 2] (−π and π)."""
    if not inside_range(tab[T_Q4], geo[G_LO + 3] - LIMIT_EPS, geo[G_HI + 3] + LIMIT_EPS):
        return 0, 0
    cur, part, nxt = 0, MAX_IV, 2 * MAX_IV  # first rows of three lists in buf
    buf[0], buf[1] = -2.0, 2.0  # diamond angles of −π and π
    ncur = 1
    for j in (0, 1, 2, 4, 5, 6):
        sigma = s2 if j < 3 else s6
        nj = joint_intervals(tab, geo, j, sigma, buf, part, roots)
        ncur = _intersect(buf, cur, ncur, part, nj, nxt)
        if ncur == 0:
            return 0, 0
        cur, nxt = nxt, cur
    for i in range(ncur):
        if buf[2 * (cur + i) + 1] - buf[2 * (cur + i)] < NEAR_TOUCH:
            return cur, _settle_narrow(tab, geo, s2, s6, buf, cur, ncur, roots)
    return cur, ncur


@kernel
def limit_violation(tab, geo, s2, s6, psi, q):
    """The largest signed distance (rad) by which a joint of the branch at ψ lies beyond a
    limit: positive outside, negative (the smallest margin) when every joint is within. The
    joints are those of :func:`closed_form.joints_at` before their representative is chosen
    (no round-off allowance, so the function is V-shaped at a touching point, not flat);
    angles compare modulo 2π. ``q``: 7 floats of scratch."""
    s, c = math.sin(psi), math.cos(psi)
    _triple_at(tab, geo, 0, s2, s, c, q)
    _triple_at(tab, geo, 1, s6, s, c, q)
    q[3] = tab[T_Q4]
    worst = -1e300
    for j in range(7):
        lo, hi = geo[G_LO + j], geo[G_HI + j]
        if hi - lo >= TWO_PI:
            continue
        r = lo + ((q[j] - lo) % TWO_PI)
        if r <= hi:
            v = -min(r - lo, hi - r)
        else:
            v = min(r - hi, lo + TWO_PI - r)
        worst = max(worst, v)
    return worst


@kernel
def settle_point(tab, geo, s2, s6, a, b, q):
    """The arm angle in [a, b] (radians, a narrow bracket) of least :func:`limit_violation`,
    by golden-section search (the violation is the largest of a few monotone functions there),
    and that violation; ``q``: 7 floats of scratch."""
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    x1, x2 = b - g * (b - a), a + g * (b - a)
    f1 = limit_violation(tab, geo, s2, s6, x1, q)
    f2 = limit_violation(tab, geo, s2, s6, x2, q)
    for _ in range(SETTLE_ITERATIONS):
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - g * (b - a)
            f1 = limit_violation(tab, geo, s2, s6, x1, q)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + g * (b - a)
            f2 = limit_violation(tab, geo, s2, s6, x2, q)
    return (x1, f1) if f1 <= f2 else (x2, f2)


@kernel
def _settle_narrow(tab, geo, s2, s6, buf, row, n, roots):
    """Decide the arcs narrower than :data:`NEAR_TOUCH` (touching points and slivers, from
    row ``row`` of the ``n`` arcs in ``buf``) on the joints: an arc whose middle is feasible
    stays; otherwise the arm angle of least limit violation within NEAR_TOUCH of it (golden
    section) replaces it as a point when its joints are within the limits (to SETTLE_EPS),
    else the arc is dropped. Where joints sit exactly on limits the feasible set is one arm
    angle, whose ends come from different equations and agree only to round-off; the joints
    decide. Returns the new count (arcs compacted in place)."""
    q = roots[0:7]  # joint_intervals is done with its scratch
    kept = 0
    for i in range(n):
        lo, hi = buf[2 * (row + i)], buf[2 * (row + i) + 1]
        if hi - lo < NEAR_TOUCH and lo > -2.0 + NEAR_TOUCH and hi < 2.0 - NEAR_TOUCH:
            mid = unpseudo(0.5 * (lo + hi))
            if limit_violation(tab, geo, s2, s6, mid, q) > SETTLE_EPS:
                psi, worst = settle_point(tab, geo, s2, s6, unpseudo(lo - NEAR_TOUCH),
                                          unpseudo(hi + NEAR_TOUCH), q)
                if worst > SETTLE_EPS:
                    continue
                lo = hi = pseudo(math.sin(psi), math.cos(psi))
        buf[2 * (row + kept)], buf[2 * (row + kept) + 1] = lo, hi
        kept += 1
    return kept


@kernel
def radians(p):
    """Angle in [−π, π] of a boundary ``p`` of :func:`branch_arcs` (−2 and 2 are exactly −π
    and π)."""
    if p <= -2.0:
        return -math.pi
    if p >= 2.0:
        return math.pi
    return unpseudo(p)


@kernel
def _feasible_at(tab, geo, s2, s6, psi, q):
    ok, _ = joints_at(tab, geo, s2, s6, psi, q)
    return ok


@kernel
def _inward(tab, geo, s2, s6, bad, good, q):
    """The feasible arm angle nearest ``bad`` (infeasible) on the way to ``good`` (feasible),
    by bisection to round-off (60 halvings)."""
    for _ in range(60):
        mid = 0.5 * (bad + good)
        if mid == bad or mid == good:
            break
        if _feasible_at(tab, geo, s2, s6, mid, q):
            good = mid
        else:
            bad = mid
    return good


@kernel
def branch_intervals(tab, geo, s2, s6, out, buf, roots):
    """:func:`branch_arcs` in radians, each end checked on the joints themselves: writes the
    sorted disjoint intervals to ``out`` (MAX_IV×2) and returns their number.

    Near a singularity of a triple its outer joints turn fast with ψ, and a boundary computed
    from a crossing equation can be off by round-off amplified there (joints 2e-9 rad beyond a
    limit were seen on arcs ending 6e-8 rad from a singular arm angle). An end whose joints
    (:func:`closed_form.joints_at`) are not within the limits is moved inward to the nearest
    arm angle where they are (bisection); an arc whose centre is not feasible either is left
    out. So every ψ reported, ends included, has its joints within the limits. (The solve
    does not need this: it only claims an arm angle whose joints it has checked.)"""
    row, n = branch_arcs(tab, geo, s2, s6, buf, roots)
    q = roots[0:7]  # branch_arcs is done with its scratch
    count = 0
    for i in range(n):
        lo = radians(buf[2 * (row + i)])
        hi = radians(buf[2 * (row + i) + 1])
        ok_lo = _feasible_at(tab, geo, s2, s6, lo, q)
        ok_hi = ok_lo if hi == lo else _feasible_at(tab, geo, s2, s6, hi, q)
        if not (ok_lo and ok_hi):
            mid = 0.5 * (lo + hi)
            if not _feasible_at(tab, geo, s2, s6, mid, q):
                continue
            if not ok_lo:
                lo = _inward(tab, geo, s2, s6, lo, mid, q)
            if not ok_hi:
                hi = _inward(tab, geo, s2, s6, hi, mid, q)
        out[count, 0], out[count, 1] = lo, hi
        count += 1
    return count
