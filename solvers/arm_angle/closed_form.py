"""Closed form of the arm-angle parameterisation (numba kernels, ``cache=True``).

Notation (product of exponentials at the zero configuration, all in the base frame):
``T(q) = e^{ξ1 q1} ⋯ e^{ξ7 q7} M0``; ``ω_i`` the unit axis of joint i; ``S`` the shoulder centre
(axes 1-3 meet), ``W0`` the wrist centre at q = 0 (axes 5-7 meet), ``p4`` a point on axis 4.

The arm angle ψ parameterises every shoulder rotation ``R_s = R1 R2 R3`` that puts the wrist
centre on target: ``R_s(ψ) = Rot(u, ψ) R_ref`` (Hu 2020 eq. 2-4; Shimizu 2008 eq. 9), with u the
unit vector from S to W and ``R_ref`` the shoulder rotation of the q3 = 0 solution. Hence
``R_s = A_s sin ψ + B_s cos ψ + C_s`` and the wrist rotation
``R_w = R5 R6 R7 = R4ᵀ R_sᵀ R_t M0_Rᵀ = A_w sin ψ + B_w cos ψ + C_w`` (Hu 2020 eq. 5, 9).

A spherical triple ``R = Ra(qa) Rb(qb) Rc(qc)`` with ``ωa ⊥ ωb ⊥ ωc`` decomposes as
(derived here; Hu 2020 eq. 13 and 15 are the DH special case):

* cosine type, middle joint: ``cos(qb + φ) = ωaᵀ R ωc``, where ``ωc = cos φ ωa + sin φ (ωb × ωa)``;
* tangent type, outer joints: ``qa = atan2(σ ωbᵀ R ωc, σ nᵀ R ωc)`` with ``n = ωb × ωa`` and
  ``qc = atan2(σ ωaᵀ R ωb, −σ ωaᵀ R m)`` with ``m = ωb × ωc``; ``σ = sign sin(qb + φ)``.

Every such quantity ``uᵀ R(ψ) v`` is ``a sin ψ + b cos ψ + c``. The ψ-table of one elbow branch
(``tab``, :data:`TAB_SIZE` floats) holds ten coefficient triples (rows ``x, Na, Da, Nc, Dc`` for
the shoulder then the wrist; row r at ``tab[3r:3r+3]``), q4 (:data:`T_Q4`), and u, R_ref, R4
and the target rotation (:data:`T_U` …), from which the rare singular case rebuilds R(ψ).

Geometry array ``geo`` (float64, filled by ``geometry.py``) carries the constants, the joint
limits and the solver options, so the kernels stay pure functions. Vectors and rotations inside
the kernels are tuples (:mod:`solvers.arm_angle.linalg`).
"""

from __future__ import annotations

import math

from solvers.arm_angle import linalg as la
from solvers.arm_angle.jit import kernel

TWO_PI = 2.0 * math.pi
SINGULAR_EPS = 1e-9  # |sin| of a middle joint below which an answer is flagged singular
COUPLED_EPS = 1e-5  # |sin| below which the last joint of a triple is solved from rotations
LIMIT_EPS = 1e-10  # rad beyond a limit accepted as round-off (the value is clamped): near a
#                    singularity the joints of a configuration exactly on its limits come out
#                    of the closed form ~1e-12 beyond them (errors grow as 1/|sin q_mid|)
REACH_EPS = 1e-12  # |cos θ4'| beyond 1 by at most this is clamped (boundary of the workspace)
STRAIGHT_EPS = 1e-12  # |cos θ4'| within this of 1 is exactly 1: a straight elbow. acos would
# turn the round-off of cos θ4' (1e-16) into θ4' ≈ 1.5e-8 rad, enough to make a singular
# shoulder or wrist of a straight arm look merely near-singular; |SW| changes by < 1e-12 m

# Status codes shared with solver.py.
ST_SOLVED, ST_UNREACHABLE, ST_JOINT_LIMITS, ST_SINGULAR, ST_BAD_INPUT = 0, 1, 2, 3, 4
ST_NOT_CONVERGED = 5  # near-S-R-S: the refined answer does not verify on the true model

# ------------------------------------------------------------------ geometry layout offsets
# geo[0:21]   axes ω1..ω7 (7×3)
# geo[21:42]  points p1..p7 on the axes (7×3)
# geo[42:45]  S, geo[45:48] W0, geo[48:51] W in the tip frame
# geo[51:60]  M0 rotation (row-major), geo[60:63] M0 translation
# geo[63]     φ shoulder, geo[64] φ wrist (middle-joint offsets)
# geo[65]     K, geo[66] 2|s⊥||w⊥|, geo[67] q4 at straight elbow
# geo[68]     reference side (+1 or −1)
# geo[69:76]  lower limits, geo[76:83] upper limits (rad)
# geo[83:87]  options: weight a, weight b, Δψ, danger threshold
# geo[87:115] per joint: cos lo, sin lo, cos hi, sin hi; for the middle joints (2, 6) of the
#             limits shifted by φ (the angle whose cosine is x), with the sine set to exactly 0
#             where the shifted limit is 0 or π (it cannot bound that branch)
# geo[115:117] cos and sin of q4 at straight elbow
# geo[117]    what a solve computes (MODE_* of kernels.py), geo[118] its grid step (rad)
# geo[119:128] M0_Rᵀ ω7, M0_Rᵀ ω6, M0_Rᵀ (ω6 × ω7): the wrist's right-hand vectors in the tip frame
# geo[128:135] per joint 1.0 if it is continuous (any angle is an angle of the joint), else 0.0
# geo[135:142] a reference configuration, geo[142] 1.0 when it is used: at an exact singularity
#             of a triple the outer joints are then chosen nearest to it (tracking), not qa = 0
# geo[143:164] the model's own axes, geo[164:185] points on them (equal to geo[0:42] for an
#             exactly S-R-S model), geo[185] 1.0 when they differ: a near-S-R-S arm, whose
#             answers are refined on them (refine.py)
# geo[186]    slack of cos θ4' beyond ±1 that is still solved (REACH_EPS for an exact model; on
#             a near-S-R-S arm the idealised elbow may fall short of the true reach)
G_AX, G_PT, G_S, G_W0, G_WT, G_RM, G_PM = 0, 21, 42, 45, 48, 51, 60
G_PHI_S, G_PHI_W, G_K, G_RSW, G_Q4S, G_REF = 63, 64, 65, 66, 67, 68
G_LO, G_HI, G_OPT, G_TRIG, G_Q4CS, G_MODE, G_WV, G_CONT = 69, 76, 83, 87, 115, 117, 119, 128
G_NEAR, G_NEAR_ON = 135, 142
G_TAX, G_TPT, G_REFINE = 143, 164, 185
G_REACH = 186  # slack of cos θ4' beyond ±1 still solved: REACH_EPS, or more for near-S-R-S
GEO_SIZE = 187

# ------------------------------------------------------------------ ψ-table layout
T_COEF, T_Q4, T_U, T_RREF, T_ROT4, T_RT = 0, 30, 31, 34, 43, 52
TAB_SIZE = 61


@kernel
def wrap(a):
    """Wrap to (−π, π]; one conditional shift for |a| ≤ 3π (the kernels' case), else a modulo."""
    if -math.pi < a <= math.pi:
        return a
    if math.pi < a <= 3.0 * math.pi:
        return a - TWO_PI
    if -3.0 * math.pi < a <= -math.pi:
        return a + TWO_PI
    return math.pi - ((math.pi - a) % TWO_PI)


# ------------------------------------------------------------------ per-target set-up
@kernel
def wrist_target(geo, target):
    """(w, |w|): w = W − S in the base frame for ``target`` (4×4)."""
    wt = la.vec(geo, G_WT)
    w = (target[0, 0] * wt[0] + target[0, 1] * wt[1] + target[0, 2] * wt[2] + target[0, 3]
         - geo[G_S],
         target[1, 0] * wt[0] + target[1, 1] * wt[1] + target[1, 2] * wt[2] + target[1, 3]
         - geo[G_S + 1],
         target[2, 0] * wt[0] + target[2, 1] * wt[1] + target[2, 2] * wt[2] + target[2, 3]
         - geo[G_S + 2])
    return w, math.sqrt(la.dot(w, w))


@kernel
def elbow_cosine(geo, length):
    """cos θ4' of the elbow for |SW| = ``length`` (θ4' = q4 − q4_straight), Paden-Kahan
    subproblem 3 (Hu 2020 eq. 1 generalised to any elbow geometry)."""
    return (length * length - geo[G_K]) / geo[G_RSW]


@kernel
def reference_rotation(geo, rot4, w):
    """Shoulder rotation ``R_ref = R1(a) R2(b)`` of the q3 = 0 solution that puts the wrist
    centre (elbow rotated by ``rot4``, the rotation of joint 4) on ``w`` (Paden-Kahan
    subproblem 2). Of its two solutions, the reference is the one where ``z = R1(−a) w`` has a
    component of sign ``geo[G_REF]`` (+1 by default) along ``ω2 × ω1``, the direction into which
    a positive q2 tilts axis 1: the arm plane's positive side faces W. A final minimal rotation
    makes ``R_ref v = w`` exact when the q3 = 0 arm cannot reach (then the plane is the nearest
    one)."""
    ax1 = la.vec(geo, G_AX)
    ax2 = la.vec(geo, G_AX + 3)
    p4 = la.vec(geo, G_PT + 9)
    v = la.sub(la.axpy(1.0, la.matvec(rot4, la.sub(la.vec(geo, G_W0), p4)), p4),
               la.vec(geo, G_S))
    alpha, beta = la.dot(ax1, w), la.dot(ax2, v)
    gamma2 = la.dot(v, v) - alpha * alpha - beta * beta
    gamma = geo[G_REF] * math.sqrt(gamma2) if gamma2 > 0.0 else 0.0
    z = la.axpy(alpha, ax1, la.axpy(beta, ax2, la.axpy(gamma, la.cross(ax2, ax1),
                                                        (0.0, 0.0, 0.0))))
    r_ref = la.matmul(la.rotation_between(ax1, z, w), la.rotation_between(ax2, v, z))
    # exactness fix-up: rotate R_ref v onto w (identity when the q3 = 0 solution exists)
    rv = la.matvec(r_ref, v)
    axis = la.cross(rv, w)
    sn = math.sqrt(la.dot(axis, axis))
    if sn > 1e-15 * la.dot(w, w):
        cs = la.dot(rv, w)
        h = math.sqrt(sn * sn + cs * cs)
        unit = (axis[0] / sn, axis[1] / sn, axis[2] / sn)
        r_ref = la.matmul(la.rotation(unit, cs / h, sn / h), r_ref)
    return r_ref


@kernel
def _pair(tab, row, a, b, u):
    """Row ``row`` of the table for ``aᵀ Rot(u, ψ)-part b``: the coefficients of sin ψ, cos ψ
    and 1 in ``aᵀ (sin ψ [u]× + cos ψ (I − u uᵀ) + u uᵀ) b`` (Rodrigues)."""
    au, ub = la.dot(a, u), la.dot(u, b)
    tab[3 * row] = la.dot(a, la.cross(u, b))
    tab[3 * row + 1] = la.dot(a, b) - au * ub
    tab[3 * row + 2] = au * ub


@kernel(inline=True)
def branch_tables(geo, target, sigma4, tab):
    """Fill the ψ-table ``tab`` (:data:`TAB_SIZE`) of elbow branch ``sigma4`` for ``target``
    (:func:`tables_for` without the bent start)."""
    return tables_for(geo, target, sigma4, tab, False)


@kernel
def tables_for(geo, target, sigma4, tab, bent):
    """Fill the ψ-table ``tab`` (:data:`TAB_SIZE`) of elbow branch ``sigma4`` for ``target``.

    A cos θ4' within :data:`STRAIGHT_EPS` of ±1 is taken as exactly ±1 (straight elbow). On a
    near-S-R-S arm (``geo[G_REACH]`` above REACH_EPS) a cos θ4' beyond ±1 by at most that
    slack is solved at its mirror image ``±2 − cos θ4'``: the idealised arm's reach differs
    from the true one's by about the deviation, and the refinement then starts from an elbow
    bent about as much as the target lies beyond the idealised reach (continuous in the
    target). With ``bent`` (the refinement's other starts), a cos θ4' within the slack of ±1
    is solved at ``±(1 − slack)`` instead: a straight elbow is a singularity of the true arm
    that Gauss-Newton may not leave, and a clearly bent start converges to the near-straight
    answer.
    Each row is ``lᵀ R(ψ) v`` for a triple's (left, right) axis pair (l, v) ∈ {(ωa, ωc),
    (ωb, ωc), (n, ωc), (ωa, ωb), −(ωa, m)}. With ``R_s = Rot(u, ψ) R_ref`` the shoulder row is
    ``lᵀ Rot(u, ψ) (R_ref v)``; with ``R_w = R4ᵀ R_sᵀ R_t M0_Rᵀ`` the wrist row is
    ``(R_t M0_Rᵀ v)ᵀ Rot(u, ψ) (R_ref R4 l)``; both are :func:`_pair`. Returns
    ST_UNREACHABLE when |SW| is out of reach, else ST_SOLVED.
    """
    w, length = wrist_target(geo, target)
    c4 = elbow_cosine(geo, length)
    slack = geo[G_REACH]
    if c4 > 1.0 + slack or c4 < -1.0 - slack or length < 1e-12:
        return ST_UNREACHABLE
    if abs(c4) > 1.0 - STRAIGHT_EPS:  # the elbow straight (or folded) to round-off: exactly
        c4 = 1.0 if c4 > 0.0 else -1.0
    if slack > REACH_EPS:  # near-S-R-S
        if bent and abs(c4) > 1.0 - slack:  # a clearly bent start for refine.py
            c4 = 1.0 - slack if c4 > 0.0 else -1.0 + slack
        elif abs(c4) > 1.0:  # beyond the idealised reach: mirrored into it
            c4 = 2.0 - c4 if c4 > 0.0 else -2.0 - c4
    s4 = sigma4 * math.sqrt(max(0.0, 1.0 - c4 * c4))  # sin θ4'
    tab[T_Q4] = geo[G_Q4S] + sigma4 * math.acos(c4)
    cq, sq = geo[G_Q4CS], geo[G_Q4CS + 1]
    rot4 = la.rotation(la.vec(geo, G_AX + 9), cq * c4 - sq * s4, sq * c4 + cq * s4)
    r_ref = reference_rotation(geo, rot4, w)
    u = (w[0] / length, w[1] / length, w[2] / length)
    rt = (target[0, 0], target[0, 1], target[0, 2], target[1, 0], target[1, 1], target[1, 2],
          target[2, 0], target[2, 1], target[2, 2])
    la.put(tab, T_U, u)
    la.put(tab, T_RREF, r_ref)
    la.put(tab, T_ROT4, rot4)
    la.put(tab, T_RT, rt)
    # shoulder: ωa, ωb, ωc = ω1, ω2, ω3
    wa, wb, wc = la.vec(geo, G_AX), la.vec(geo, G_AX + 3), la.vec(geo, G_AX + 6)
    y_c = la.matvec(r_ref, wc)
    _pair(tab, 0, wa, y_c, u)
    _pair(tab, 1, wb, y_c, u)
    _pair(tab, 2, la.cross(wb, wa), y_c, u)
    _pair(tab, 3, wa, la.matvec(r_ref, wb), u)
    m = la.cross(wb, wc)
    _pair(tab, 4, wa, la.matvec(r_ref, (-m[0], -m[1], -m[2])), u)
    # wrist: ωa, ωb, ωc = ω5, ω6, ω7; right vectors R_t (M0_Rᵀ v), left vectors R_ref R4 l
    wa, wb = la.vec(geo, G_AX + 12), la.vec(geo, G_AX + 15)
    r_elbow = la.matmul(r_ref, rot4)
    p_a = la.matvec(r_elbow, wa)
    y_c = la.matvec(rt, la.vec(geo, G_WV))
    _pair(tab, 5, y_c, p_a, u)
    _pair(tab, 6, y_c, la.matvec(r_elbow, wb), u)
    _pair(tab, 7, y_c, la.matvec(r_elbow, la.cross(wb, wa)), u)
    _pair(tab, 8, la.matvec(rt, la.vec(geo, G_WV + 3)), p_a, u)
    m = la.matvec(rt, la.vec(geo, G_WV + 6))
    _pair(tab, 9, (-m[0], -m[1], -m[2]), p_a, u)
    return ST_SOLVED


# ------------------------------------------------------------------ joint evaluation
@kernel
def sinusoid(tab, row, s, c):
    """Row ``row`` of the table at ψ: (a, b, c) · (sin ψ, cos ψ, 1)."""
    return tab[3 * row] * s + tab[3 * row + 1] * c + tab[3 * row + 2]


@kernel
def joint_angle(tab, geo, j, sigma, psi):
    """Angle of joint ``j`` (0-based, not 3) at ψ for the branch sign ``sigma`` of its triple,
    unwrapped representation in (−π, π] shifted by the middle offset. Used for classification."""
    s, c = math.sin(psi), math.cos(psi)
    t = 0 if j < 3 else 1
    k = j - 4 * t
    if k == 1:
        x = min(1.0, max(-1.0, sinusoid(tab, 5 * t, s, c)))
        return sigma * math.acos(x) - geo[G_PHI_S + t]
    if k == 0:
        return math.atan2(sigma * sinusoid(tab, 5 * t + 1, s, c),
                          sigma * sinusoid(tab, 5 * t + 2, s, c))
    return math.atan2(sigma * sinusoid(tab, 5 * t + 3, s, c),
                      sigma * sinusoid(tab, 5 * t + 4, s, c))


@kernel
def exact_joint(tab, geo, j, sigma, psi, q):
    """Angle of joint ``j`` (0-based, not 3) at ψ exactly as :func:`joints_at` computes it
    (its triple by :func:`_triple_at`, hence the exact last joint near a singularity and the
    split within limits at one), before its 2π representative is chosen; ``q``: 7 floats of
    scratch."""
    t = 0 if j < 3 else 1
    _triple_at(tab, geo, t, sigma, math.sin(psi), math.cos(psi), q)
    return q[j]


@kernel
def _coupled_last(tab, geo, t, s, c, q):
    """Last joint of triple ``t`` solved exactly from ``Rc(qc) = Rb(qb)ᵀ Ra(qa)ᵀ R`` (used near
    a singularity of the triple, where the outer joints are nearly coupled); R is rebuilt from
    the table as ``R_s = Rot(u, ψ) R_ref`` or ``R_w = R4ᵀ R_sᵀ R_t M0_Rᵀ``."""
    j0 = 4 * t
    r = la.matmul(la.rotation(la.vec(tab, T_U), c, s), la.mat(tab, T_RREF))
    if t == 1:
        q_tip = la.matmul_t(la.mat(tab, T_RT), la.mat(geo, G_RM))
        r = la.tmatmul(la.mat(tab, T_ROT4), la.tmatmul(r, q_tip))
    wa = la.vec(geo, G_AX + 3 * j0)
    wb = la.vec(geo, G_AX + 3 * j0 + 3)
    wc = la.vec(geo, G_AX + 3 * j0 + 6)
    ra = la.rotation(wa, math.cos(q[j0]), math.sin(q[j0]))
    rb = la.rotation(wb, math.cos(q[j0 + 1]), math.sin(q[j0 + 1]))
    rc = la.tmatmul(la.matmul(ra, rb), r)
    m = la.cross(wb, wc)
    q[j0 + 2] = la.angle_about(wc, m, la.matvec(rc, m))


@kernel
def _triple_at(tab, geo, t, sigma, s, c, q):
    """Joints of triple ``t`` (0 shoulder, 1 wrist) at ψ (``s, c = sin ψ, cos ψ``) into
    q[4t:4t+3]; True if singular.

    The middle joint is ``atan2(σ |sin|, cos)`` with ``|sin| = hypot(Na, Da)``, accurate near
    0 and π where ``acos`` is not. Within ``COUPLED_EPS`` of a singularity the outer joints are
    nearly coupled and ``atan2(σN, σD)`` loses digits, so the last joint is instead solved exactly
    from rotations. At the singularity itself (|sin| < SINGULAR_EPS), where only their
    combination is defined, the documented choice is ``qa = 0``, and the answer is flagged
    singular; when ``geo`` carries a reference configuration (``G_NEAR_ON``, set by the
    tracking kernels) the outer joints are instead those of the family nearest to it: the
    change of their combination split evenly between them. Either choice is then moved along
    the family, by the least amount, until both outer joints are within their limits when
    that is possible (:func:`family_within_limits`).
    """
    j0 = 4 * t
    x = sinusoid(tab, 5 * t, s, c)
    na = sigma * sinusoid(tab, 5 * t + 1, s, c)
    da = sigma * sinusoid(tab, 5 * t + 2, s, c)
    sn = math.sqrt(na * na + da * da)
    q[j0 + 1] = math.atan2(sigma * sn, x) - geo[G_PHI_S + t]
    q[j0] = math.atan2(na, da) if sn >= SINGULAR_EPS else 0.0
    if sn > COUPLED_EPS:
        q[j0 + 2] = math.atan2(sigma * sinusoid(tab, 5 * t + 3, s, c),
                               sigma * sinusoid(tab, 5 * t + 4, s, c))
        return False
    if sn < SINGULAR_EPS and geo[G_NEAR_ON] != 0.0:
        _nearest_in_family(tab, geo, t, s, c, q)
    else:
        _coupled_last(tab, geo, t, s, c, q)
    if sn < SINGULAR_EPS:
        family_within_limits(tab, geo, t, s, c, x, q)
        return True
    return False


SPLIT_MARGIN = 1e-7  # rad: a split moved onto a limit stays this far inside (or half the room)


@kernel
def _family_shift(qa, la, ha, qc, lc, hc, kappa):
    """The shift τ of least |τ| with ``qa + τ`` in [la, ha] and ``qc − κτ`` in [lc, hc] (both
    modulo 2π; a range of 2π or more holds every angle), pulled :data:`SPLIT_MARGIN` inside
    (at most half the room); NaN when there is none. The sets of each joint are unions of
    intervals repeating every 2π, so their intersection does too and the shifts within
    (−3π, 3π) suffice."""
    best = math.nan
    full_a, full_c = ha - la >= TWO_PI, hc - lc >= TWO_PI
    for k in range(-2, 3):
        if full_a and k != 0:
            continue
        a_lo = -1e300 if full_a else la - qa + TWO_PI * k
        a_hi = 1e300 if full_a else ha - qa + TWO_PI * k
        for m in range(-2, 3):
            if full_c and m != 0:
                continue
            if full_c:
                c_lo, c_hi = -1e300, 1e300
            elif kappa > 0.0:
                c_lo, c_hi = qc - hc + TWO_PI * m, qc - lc + TWO_PI * m
            else:
                c_lo, c_hi = lc - qc + TWO_PI * m, hc - qc + TWO_PI * m
            lo, hi = max(a_lo, c_lo), min(a_hi, c_hi)
            if lo > hi:
                continue
            margin = min(SPLIT_MARGIN, 0.5 * (hi - lo))
            tau = min(hi - margin, max(lo + margin, 0.0))
            if not abs(tau) >= abs(best):  # also true while best is NaN
                best = tau
    return best


@kernel
def family_within_limits(tab, geo, t, s, c, x, q):
    """At an exact singularity of triple ``t`` (outer axes aligned, ``x = ±1``) the outer
    joints only meet in ``qa + κ qc`` (κ = sign x: ``Ra(qa) Rb Rc(qc) = Ra(qa + κ qc) Rb``, as
    ``Rb ωc = κ ωa``). If ``q``'s outer joints are not both within their limits, move
    them along that family by the least amount that puts both within (``qa`` shifted, ``qc``
    then solved again exactly from the rotation); unchanged when they are, or when no member of
    the family is."""
    ja, jc = 4 * t, 4 * t + 2
    la, ha, lc, hc = geo[G_LO + ja], geo[G_HI + ja], geo[G_LO + jc], geo[G_HI + jc]
    _, in_a = represent(q[ja], la, ha)
    _, in_c = represent(q[jc], lc, hc)
    if in_a and in_c:
        return
    tau = _family_shift(q[ja], la, ha, q[jc], lc, hc, 1.0 if x >= 0.0 else -1.0)
    if tau == tau:
        q[ja] += tau
        _coupled_last(tab, geo, t, s, c, q)


@kernel
def _nearest_in_family(tab, geo, t, s, c, q):
    """At an exact singularity of triple ``t`` only ``qa ± qc`` is defined: with ``qa`` at the
    reference ``ra``, solve ``qc``; its distance Δ to the reference ``rc`` is then split: ``qa``
    moved by ±Δ/2 (whichever sign brings ``qc`` towards ``rc``), ``qc`` solved again exactly.
    Both outer joints then differ from the reference by |Δ|/2, the least L∞ change."""
    j0 = 4 * t
    ra, rc = geo[G_NEAR + j0], geo[G_NEAR + j0 + 2]
    q[j0] = ra
    _coupled_last(tab, geo, t, s, c, q)
    half = 0.5 * wrap(q[j0 + 2] - rc)
    best_a, best_c, best_d = ra, q[j0 + 2], abs(2.0 * half)
    for sign in (1.0, -1.0):
        q[j0] = ra + sign * half
        _coupled_last(tab, geo, t, s, c, q)
        d = max(abs(sign * half), abs(wrap(q[j0 + 2] - rc)))
        if d < best_d:
            best_a, best_c, best_d = q[j0], q[j0 + 2], d
    q[j0], q[j0 + 2] = best_a, best_c


@kernel
def represent(a, lo, hi):
    """Representative of angle ``a`` (mod 2π) in [lo, hi] if one exists (within LIMIT_EPS of a
    limit counts, clamped onto it), else the one nearest to the range. Returns
    (value, inside)."""
    if lo <= a <= hi:
        return a, True
    r = lo + ((a - lo) % TWO_PI)
    if r <= hi:
        return r, True
    below = r - TWO_PI
    if r - hi <= LIMIT_EPS:  # round-off beyond a limit: the joint is at that limit
        return hi, True
    if lo - below <= LIMIT_EPS:
        return lo, True
    return (r, False) if r - hi < lo - below else (below, False)


@kernel
def joints_at(tab, geo, s2, s6, psi, q):
    """All seven joints at ψ for branch (s2, σ4 of ``tab``, s6) into ``q``, each represented
    within its limits when possible. Returns (all within limits, singular)."""
    s, c = math.sin(psi), math.cos(psi)
    sing = _triple_at(tab, geo, 0, s2, s, c, q)
    sing |= _triple_at(tab, geo, 1, s6, s, c, q)
    q[3] = tab[T_Q4]
    ok = True
    for j in range(7):
        v, inside = represent(q[j], geo[G_LO + j], geo[G_HI + j])
        q[j] = v
        ok &= inside
    return ok, sing


@kernel
def sweep(tab, geo, s2, s6, psis, q_out, ok_out):
    """Joints of one branch at every ψ of ``psis`` (rows of ``q_out``) and whether each row is
    within limits (``ok_out``)."""
    for i in range(psis.shape[0]):
        ok, _ = joints_at(tab, geo, s2, s6, psis[i], q_out[i])
        ok_out[i] = ok


@kernel
def sweep_nearest(tab, geo, s2, s6, psis, q_out, ok_out, work):
    """:func:`sweep` for a path of arm angles (``psis`` in order): at an exact singularity of a
    triple the outer joints are chosen nearest the previous row (the family's reference
    ``G_NEAR``, then moved within the limits), so a sweep through a singular family is
    continuous where the limits allow. ``work``: GEO_SIZE floats (a copy of ``geo``)."""
    for i in range(GEO_SIZE):
        work[i] = geo[i]
    work[G_NEAR_ON] = 0.0
    for i in range(psis.shape[0]):
        ok, _ = joints_at(tab, work, s2, s6, psis[i], q_out[i])
        ok_out[i] = ok
        for j in range(7):
            work[G_NEAR + j] = q_out[i, j]
        work[G_NEAR_ON] = 1.0


# ------------------------------------------------------------------ arm angle of a configuration
@kernel
def forward(geo, q):
    """Tip pose ``e^{ξ1 q1} ⋯ e^{ξ7 q7} M0`` (product of exponentials) as (rotation, position),
    with the shoulder rotation R1 R2 R3 and the elbow rotation R4 met on the way."""
    rot = la.IDENTITY
    pos = (0.0, 0.0, 0.0)
    shoulder = elbow = la.IDENTITY
    for j in range(7):
        point = la.vec(geo, G_PT + 3 * j)
        r = la.rotation(la.vec(geo, G_AX + 3 * j), math.cos(q[j]), math.sin(q[j]))
        # e^{ξ q}: x ↦ R x + (I − R) p, composed on the right of the running transform
        pos = la.axpy(1.0, la.matvec(rot, la.sub(point, la.matvec(r, point))), pos)
        rot = la.matmul(rot, r)
        if j == 2:
            shoulder = rot
        elif j == 3:
            elbow = r
    tip = la.matmul(rot, la.mat(geo, G_RM))
    return tip, la.axpy(1.0, la.matvec(rot, la.vec(geo, G_PM)), pos), shoulder, elbow


@kernel
def configuration_arm_angle(geo, q):
    """(ψ, s2, s4, s6) of configuration ``q``: the arm angle about S→W measured from the
    reference plane (right-hand rule), and the branch signs (+1 at exact singularities)."""
    rot, pos, rs, rot4 = forward(geo, q)
    wt = la.vec(geo, G_WT)
    w = la.sub(la.axpy(1.0, la.matvec(rot, wt), pos), la.vec(geo, G_S))
    length = math.sqrt(la.dot(w, w))
    r_ref = reference_rotation(geo, rot4, w)
    rel = la.matmul_t(rs, r_ref)  # Rot(u, ψ)
    sin_part = 0.5 * ((rel[7] - rel[5]) * w[0] + (rel[2] - rel[6]) * w[1]
                      + (rel[3] - rel[1]) * w[2]) / max(length, 1e-300)
    cos_part = 0.5 * (rel[0] + rel[4] + rel[8] - 1.0)
    psi = math.atan2(sin_part, cos_part)
    s2 = 1.0 if math.sin(q[1] + geo[G_PHI_S]) >= 0.0 else -1.0
    s4 = 1.0 if wrap(q[3] - geo[G_Q4S]) >= 0.0 else -1.0
    s6 = 1.0 if math.sin(q[5] + geo[G_PHI_W]) >= 0.0 else -1.0
    return psi, s2, s4, s6
