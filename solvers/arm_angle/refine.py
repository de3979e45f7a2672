"""Refinement of closed-form answers on the model's own axes, for near-S-R-S arms (numba
kernels, ``cache=True``).

A near-S-R-S arm is solved in closed form on the nearest exactly S-R-S geometry
(:mod:`solvers.arm_angle.geometry`); that answer ``q0`` misses the target on the true model by
about the model's deviation from S-R-S. It is refined by damped Gauss-Newton on the true model:

* forward kinematics ``T(q) = e^{ξ1 q1} ⋯ e^{ξ7 q7} M0`` with the model's own twists (axes
  ``geo[G_TAX]``, points ``geo[G_TPT]``, read from Pinocchio at q = 0): the product of
  exponentials, exact for any serial revolute chain (Lynch & Park, *Modern Robotics* 2017,
  eq. 4.14);
* error ``e = (p* − p, log(R* Rᵀ))``, both in the base frame (m, and the rotation's
  axis-angle vector in rad);
* space Jacobian at the tip: column i = ``(ω_i × (p − p_i), ω_i)``, with ω_i and p_i the axis
  and a point of joint i at q (Modern Robotics eq. 5.11, taken at the tip point);
* step ``Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`` (damped least squares, Levenberg-Marquardt style): λ²
  starts at :data:`DAMPING`; a step that does not reduce ``|e|²`` is tried again with λ²
  multiplied by :data:`DAMPING_UP` (at most :data:`RETRIES` tries), and an accepted one
  divides it again. The damping matters near a singularity of the true arm (a straight
  elbow), where the undamped step is huge.

With limits (``limited``), a joint whose step would leave its limits stops on the limit and
drops out of J for the rest of that step (the others are solved again against the remaining
error: an active set), so every iterate stays within the limits; continuous joints are never
clamped. The iteration stops when both errors are at most :data:`STOP`, after
:data:`MAX_STEPS` accepted steps, when no try reduces the error, or when a step reduces |e| by
less than 10 % (:data:`STALL`: converging to a local minimum, such as a straight elbow that
cannot reach, rather than to a solution, where Gauss-Newton converges much faster). An
answer counts as refined only when its position error is at most :data:`CLAIM_POSITION` and
its rotation error at most :data:`CLAIM_ROTATION`: half the default
verification tolerance (``testbed.verify``: 1e-5 m, 1e-4 rad), since the harness recomputes
both with Pinocchio.
"""

from __future__ import annotations

import math

from solvers.arm_angle import linalg as la
from solvers.arm_angle.closed_form import (
    G_CONT,
    G_HI,
    G_LO,
    G_PM,
    G_RM,
    G_TAX,
    G_TPT,
    represent,
)
from solvers.arm_angle.jit import kernel

MAX_STEPS = 20  # accepted steps at most
STOP = 1e-12  # m and rad: both errors at most this end the iteration
DAMPING = 1e-12  # least λ² of J Jᵀ + λ² I (J's entries are O(1): m and dimensionless)
DAMPING_UP = 100.0  # λ² grows by this after a step that does not reduce the error
RETRIES = 8  # tries with growing λ² per step (λ² up to 1e2)
STALL = 0.81  # a step that leaves more than this of |e|² (|e| down by < 10 %) ends the iteration
CLAIM_POSITION, CLAIM_ROTATION = 5e-6, 5e-5  # m, rad: half the default verification tolerance

# scratch layout (``work``, :data:`WORK_SIZE` floats)
W_JAC = 0  # 6×7 Jacobian, row-major (rows: linear x, y, z, angular x, y, z)
W_A = 42  # 6×6 J Jᵀ + λ² I, then its Cholesky factor
W_E = 78  # 6: the error, then the remaining error of an active-set round
W_Y = 84  # 6: (J Jᵀ + λ² I)⁻¹ e
W_DQ = 90  # 7: the step
W_TRY = 97  # 7: the trial configuration
W_LOCK = 104  # 7: 1.0 where a joint is held on a limit in this step
W_E0 = 111  # 6: the error at the current configuration
WORK_SIZE = 117


@kernel
def true_pose(geo, q):
    """Tip pose (rotation 9-tuple, position 3-tuple) of the true model at ``q``."""
    rot = la.IDENTITY
    pos = (0.0, 0.0, 0.0)
    for j in range(7):
        point = la.vec(geo, G_TPT + 3 * j)
        r = la.rotation(la.vec(geo, G_TAX + 3 * j), math.cos(q[j]), math.sin(q[j]))
        pos = la.axpy(1.0, la.matvec(rot, la.sub(point, la.matvec(r, point))), pos)
        rot = la.matmul(rot, r)
    return la.matmul(rot, la.mat(geo, G_RM)), la.axpy(1.0, la.matvec(rot, la.vec(geo, G_PM)), pos)


@kernel
def _jacobian(geo, q, pos, work):
    """Space Jacobian of the true model at the tip point ``pos`` into ``work[W_JAC:]``."""
    rot = la.IDENTITY
    origin = (0.0, 0.0, 0.0)
    for j in range(7):
        axis0 = la.vec(geo, G_TAX + 3 * j)
        point0 = la.vec(geo, G_TPT + 3 * j)
        axis = la.matvec(rot, axis0)
        point = la.axpy(1.0, la.matvec(rot, point0), origin)
        lin = la.cross(axis, la.sub(pos, point))
        for r in range(3):
            work[W_JAC + 7 * r + j] = lin[r]
            work[W_JAC + 7 * (r + 3) + j] = axis[r]
        rj = la.rotation(axis0, math.cos(q[j]), math.sin(q[j]))
        origin = la.axpy(1.0, la.matvec(rot, la.sub(point0, la.matvec(rj, point0))), origin)
        rot = la.matmul(rot, rj)


@kernel
def pose_error(target, rot, pos, e, k):
    """Error ``(p* − p, log(R* Rᵀ))`` into ``e[k:k+6]``; returns (position error (m),
    rotation error (rad))."""
    e[k] = target[0, 3] - pos[0]
    e[k + 1] = target[1, 3] - pos[1]
    e[k + 2] = target[2, 3] - pos[2]
    rt = (target[0, 0], target[0, 1], target[0, 2], target[1, 0], target[1, 1], target[1, 2],
          target[2, 0], target[2, 1], target[2, 2])
    d = la.matmul_t(rt, rot)  # R* Rᵀ
    v = (0.5 * (d[7] - d[5]), 0.5 * (d[2] - d[6]), 0.5 * (d[3] - d[1]))
    sn = math.sqrt(la.dot(v, v))
    theta = math.atan2(sn, 0.5 * (d[0] + d[4] + d[8] - 1.0))
    scale = theta / sn if sn > 1e-12 else 1.0  # θ/sin θ → 1
    e[k + 3], e[k + 4], e[k + 5] = scale * v[0], scale * v[1], scale * v[2]
    return math.sqrt(e[k] * e[k] + e[k + 1] * e[k + 1] + e[k + 2] * e[k + 2]), theta


@kernel
def _solve_free(work, damping):
    """Δq for the free joints (``W_LOCK`` 0) from the remaining error ``W_E``: Cholesky of
    ``J_f J_fᵀ + λ² I`` (6×6, λ² = ``damping``), written to ``W_DQ`` (locked joints
    untouched)."""
    for r in range(6):
        for c in range(r + 1):
            acc = damping if r == c else 0.0
            for j in range(7):
                if work[W_LOCK + j] == 0.0:
                    acc += work[W_JAC + 7 * r + j] * work[W_JAC + 7 * c + j]
            work[W_A + 6 * r + c] = acc
    for r in range(6):  # in-place Cholesky, lower triangle
        for c in range(r + 1):
            acc = work[W_A + 6 * r + c]
            for k in range(c):
                acc -= work[W_A + 6 * r + k] * work[W_A + 6 * c + k]
            if r == c:
                work[W_A + 6 * r + r] = math.sqrt(max(acc, 1e-300))
            else:
                work[W_A + 6 * r + c] = acc / work[W_A + 6 * c + c]
    for r in range(6):  # forward: L z = e
        acc = work[W_E + r]
        for k in range(r):
            acc -= work[W_A + 6 * r + k] * work[W_Y + k]
        work[W_Y + r] = acc / work[W_A + 6 * r + r]
    for r in range(5, -1, -1):  # backward: Lᵀ y = z
        acc = work[W_Y + r]
        for k in range(r + 1, 6):
            acc -= work[W_A + 6 * k + r] * work[W_Y + k]
        work[W_Y + r] = acc / work[W_A + 6 * r + r]
    for j in range(7):
        if work[W_LOCK + j] == 0.0:
            acc = 0.0
            for r in range(6):
                acc += work[W_JAC + 7 * r + j] * work[W_Y + r]
            work[W_DQ + j] = acc


@kernel
def _step(geo, q, limited, damping, work):
    """The damped Gauss-Newton step at ``q`` (Jacobian and error ``W_E0`` already computed)
    into ``W_DQ``; with ``limited`` an active set keeps ``q + Δq`` within the limits."""
    for j in range(7):
        work[W_LOCK + j] = 0.0
    for r in range(6):
        work[W_E + r] = work[W_E0 + r]
    for _ in range(8):
        _solve_free(work, damping)
        if not limited:
            return
        held = False
        for j in range(7):
            if work[W_LOCK + j] != 0.0 or geo[G_CONT + j] != 0.0:
                continue
            lo, hi = geo[G_LO + j], geo[G_HI + j]
            v = q[j] + work[W_DQ + j]
            if lo <= v <= hi:
                continue
            work[W_DQ + j] = (hi if v > hi else lo) - q[j]
            work[W_LOCK + j] = 1.0
            for r in range(6):  # the held joint's part of the step is taken from the error
                work[W_E + r] -= work[W_JAC + 7 * r + j] * work[W_DQ + j]
            held = True
        if not held:
            return


@kernel
def refine(geo, target, q, limited, work):
    """Refine ``q`` in place on the true model (see the module docstring). Returns (refined:
    both errors within the claim thresholds, steps taken, position error (m), rotation error
    (rad)). With ``limited`` every iterate stays within the joint limits; at the end each
    joint is represented within its limits when a 2π shift allows it."""
    rot, pos = true_pose(geo, q)
    perr, rerr = pose_error(target, rot, pos, work, W_E0)
    steps = 0
    damping = DAMPING
    p_t, r_t, pos_t = perr, rerr, pos
    while steps < MAX_STEPS and (perr > STOP or rerr > STOP):
        _jacobian(geo, q, pos, work)
        current = perr * perr + rerr * rerr
        accepted = False
        for _ in range(RETRIES):
            _step(geo, q, limited, damping, work)
            for j in range(7):
                work[W_TRY + j] = q[j] + work[W_DQ + j]
            rot_t, pos_t = true_pose(geo, work[W_TRY:W_TRY + 7])
            p_t, r_t = pose_error(target, rot_t, pos_t, work, W_E)
            if p_t * p_t + r_t * r_t < current:
                accepted = True
                break
            damping *= DAMPING_UP
        if not accepted:
            break
        for j in range(7):
            q[j] = work[W_TRY + j]
        for r in range(6):
            work[W_E0 + r] = work[W_E + r]
        perr, rerr, pos = p_t, r_t, pos_t
        damping = max(DAMPING, damping / DAMPING_UP)
        steps += 1
        if p_t * p_t + r_t * r_t > STALL * current:  # stalled: a local minimum, not a root
            break
    for j in range(7):
        q[j], _ = represent(q[j], geo[G_LO + j], geo[G_HI + j])
    return perr <= CLAIM_POSITION and rerr <= CLAIM_ROTATION, steps, perr, rerr


@kernel
def refine_rows(geo, target, q_rows, limited, ok_out, steps_out, work):
    """:func:`refine` for every row of ``q_rows`` (rows with a NaN are left as they are and
    marked not refined); ``ok_out[i]``: refined, ``steps_out[i]``: steps taken."""
    for i in range(q_rows.shape[0]):
        finite = True
        for j in range(7):
            finite &= q_rows[i, j] == q_rows[i, j]
        if not finite:
            ok_out[i], steps_out[i] = False, 0
            continue
        ok, steps, _, _ = refine(geo, target, q_rows[i], limited, work)
        ok_out[i], steps_out[i] = ok, steps
