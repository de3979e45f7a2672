"""Vectorised verification: :func:`verify_rows` gives, for a whole batch of (target, q) rows, the
verdicts :func:`testbed.verify.verify` gives row by row, with the forward kinematics of every
row computed in one compiled (numba) kernel instead of one Pinocchio call per row.

Conventions are those of :mod:`testbed.poses` and :func:`testbed.verify.verify`: targets are
``transform_tip_to_base`` (4×4, metres), ``q`` in radians ordered as ``robot.joint_names``;
position error ``‖p − p*‖`` (m), rotation error the angle of ``R*ᵀR`` in [0, π] (rad), limit
violation as :meth:`testbed.robots.Robot.limit_violation` (rad; continuous joints never violate).

The kernel walks the robot's Pinocchio model itself: every joint's placement in its parent
(``model.jointPlacements``), its axis (``JointModelRX/RY/RZ`` or ``JointModelRevoluteUnaligned``;
the chains of :mod:`testbed.robots.chain` only have revolute joints, continuous ones included,
with ``nq == nv``) and the placement of the tip frame in its joint. It composes the transforms
in Pinocchio's order (``liMi = placement · joint``, ``oMi = oMparent · liMi``, ``oMf = oMi ·
frame``), so it agrees with ``Robot.fk`` to a few ulps (not bitwise: Eigen's products round
differently); the tests hold every column to ``verify`` on every built-in robot.

Run ``python -m testbed.verify_batch [ROBOT] [N]`` for the speed of both on N random rows.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit
from numpy.typing import ArrayLike, NDArray

from testbed.errors import InvalidJointsError, RobotModelError
from testbed.poses import pose_batch, pose_defect, position_error, rotation_error, valid_pose_rows
from testbed.robots import Robot
from testbed.verify import TOLERANCES, Tolerance

# ------------------------------------------------------------------ reason codes
OK = 0
"""Verified: pose within tolerance and joints within limits (reason ``"ok"``)."""
TARGET_DEFECT = 1
"""The target breaks the target contract (reason: the :func:`testbed.poses.check_pose` error)."""
NO_SOLUTION = 2
"""No answer (an all-NaN row of ``qs``, or ``answered`` False): ``"no solution returned"``."""
Q_MALFORMED = 3
"""An answer with a non-finite entry: ``"q is malformed or not finite"``."""
POSE_ERROR = 4
"""Pose error beyond the tolerance (``"pose error ... beyond tolerance ..."``)."""
LIMIT_EXCEEDED = 5
"""Pose within tolerance, a joint beyond its limits (``"joint limit exceeded by ..."``)."""

REASON_NAMES: dict[int, str] = {OK: "ok", TARGET_DEFECT: "target_defect",
                                NO_SOLUTION: "no_solution", Q_MALFORMED: "q_malformed",
                                POSE_ERROR: "pose_error", LIMIT_EXCEEDED: "limit_exceeded"}
"""Short names of the reason codes (for a categorical column)."""

CHUNK_ROWS = 65_536
"""Rows whose tip poses are held at once (a 6 MB buffer, however long the batch)."""

_AXIS_CODES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2,
               "JointModelRevoluteUnaligned": 3}

_jit = njit(cache=True, error_model="numpy", _nrt=False)


# ------------------------------------------------------------------ the chain
@dataclass(frozen=True)
class ChainArrays:
    """A robot's kinematic tree as flat arrays for the kernel (joints 1..njoints−1 of the
    Pinocchio model, index 0 here = Pinocchio joint 1).

    Attributes:
        rot, trans: joint placement in the parent joint's frame, ``(nj, 3, 3)`` and ``(nj, 3)``.
        axis_code: 0, 1, 2 for a revolute joint about x, y, z; 3 for an unaligned axis.
        axis: unit axis of each joint in its own frame, ``(nj, 3)``.
        parent: index (here) of the parent joint, −1 for the base.
        q_index: index in ``q`` of the joint's angle.
        tip_parent: index (here) of the joint carrying the tip frame (−1: the base).
        tip_rot, tip_trans: tip frame placement in that joint's frame.
    """

    rot: NDArray[np.float64]
    trans: NDArray[np.float64]
    axis_code: NDArray[np.int64]
    axis: NDArray[np.float64]
    parent: NDArray[np.int64]
    q_index: NDArray[np.int64]
    tip_parent: int
    tip_rot: NDArray[np.float64]
    tip_trans: NDArray[np.float64]


def chain_arrays(robot: Robot) -> ChainArrays:
    """Extract the kernel's arrays from ``robot.model`` (cached on the robot), or raise
    :class:`RobotModelError` for a joint type the kernel does not implement."""
    cached = getattr(robot, "_verify_batch_chain", None)
    if cached is not None:
        return cached
    model = robot.model
    nj = model.njoints - 1
    rot, trans = np.zeros((nj, 3, 3)), np.zeros((nj, 3))
    axis_code, axis = np.zeros(nj, dtype=np.int64), np.zeros((nj, 3))
    parent, q_index = np.zeros(nj, dtype=np.int64), np.zeros(nj, dtype=np.int64)
    for k in range(nj):
        joint = model.joints[k + 1]
        kind = joint.shortname()
        if kind not in _AXIS_CODES or joint.nq != 1 or joint.nv != 1:
            raise RobotModelError(f"{robot.name}: joint {model.names[k + 1]!r} is a {kind}; "
                                  "batched verification handles revolute joints only")
        code = _AXIS_CODES[kind]
        axis_code[k] = code
        if code == 3:
            axis[k] = np.asarray(joint.extract().axis, dtype=np.float64)
        else:
            axis[k, code] = 1.0
        placement = model.jointPlacements[k + 1]
        rot[k], trans[k] = placement.rotation, placement.translation
        parent[k] = model.parents[k + 1] - 1
        q_index[k] = joint.idx_q
    frame = model.frames[robot.tip_frame_id]
    out = ChainArrays(rot, trans, axis_code, axis, parent, q_index, int(frame.parentJoint) - 1,
                      np.array(frame.placement.rotation, dtype=np.float64),
                      np.array(frame.placement.translation, dtype=np.float64))
    robot._verify_batch_chain = out  # type: ignore[attr-defined]
    return out


# ------------------------------------------------------------------ kernels
@_jit
def _fk_rows(rot, trans, axis_code, axis, parent, q_index, tip_parent, tip_rot, tip_trans,
             qs, rows, work, poses):
    """Tip poses of ``qs[rows[i]]`` into ``poses[i]`` (``(m, 3, 4)``: R | p). ``work`` is a
    ``(nj, 12)`` scratch array of the joints' world placements."""
    nj = rot.shape[0]
    for i in range(rows.shape[0]):
        r = rows[i]
        for k in range(nj):
            angle = qs[r, q_index[k]]
            s, c = math.sin(angle), math.cos(angle)
            # joint motion rotation J (about the joint's own axis)
            code = axis_code[k]
            if code == 0:
                j00, j01, j02 = 1.0, 0.0, 0.0
                j10, j11, j12 = 0.0, c, -s
                j20, j21, j22 = 0.0, s, c
            elif code == 1:
                j00, j01, j02 = c, 0.0, s
                j10, j11, j12 = 0.0, 1.0, 0.0
                j20, j21, j22 = -s, 0.0, c
            elif code == 2:
                j00, j01, j02 = c, -s, 0.0
                j10, j11, j12 = s, c, 0.0
                j20, j21, j22 = 0.0, 0.0, 1.0
            else:  # Rodrigues: c I + s [a]x + (1 − c) a aᵀ
                ax, ay, az = axis[k, 0], axis[k, 1], axis[k, 2]
                t = 1.0 - c
                j00, j01, j02 = c + t * ax * ax, t * ax * ay - s * az, t * ax * az + s * ay
                j10, j11, j12 = t * ax * ay + s * az, c + t * ay * ay, t * ay * az - s * ax
                j20, j21, j22 = t * ax * az - s * ay, t * ay * az + s * ax, c + t * az * az
            # liMi = placement · J (the joint motion has no translation)
            l00 = rot[k, 0, 0] * j00 + rot[k, 0, 1] * j10 + rot[k, 0, 2] * j20
            l01 = rot[k, 0, 0] * j01 + rot[k, 0, 1] * j11 + rot[k, 0, 2] * j21
            l02 = rot[k, 0, 0] * j02 + rot[k, 0, 1] * j12 + rot[k, 0, 2] * j22
            l10 = rot[k, 1, 0] * j00 + rot[k, 1, 1] * j10 + rot[k, 1, 2] * j20
            l11 = rot[k, 1, 0] * j01 + rot[k, 1, 1] * j11 + rot[k, 1, 2] * j21
            l12 = rot[k, 1, 0] * j02 + rot[k, 1, 1] * j12 + rot[k, 1, 2] * j22
            l20 = rot[k, 2, 0] * j00 + rot[k, 2, 1] * j10 + rot[k, 2, 2] * j20
            l21 = rot[k, 2, 0] * j01 + rot[k, 2, 1] * j11 + rot[k, 2, 2] * j21
            l22 = rot[k, 2, 0] * j02 + rot[k, 2, 1] * j12 + rot[k, 2, 2] * j22
            lx, ly, lz = trans[k, 0], trans[k, 1], trans[k, 2]
            w = work[k]
            p = parent[k]
            if p < 0:
                w[0], w[1], w[2] = l00, l01, l02
                w[3], w[4], w[5] = l10, l11, l12
                w[6], w[7], w[8] = l20, l21, l22
                w[9], w[10], w[11] = lx, ly, lz
            else:  # oMi = oMparent · liMi
                o = work[p]
                w[0] = o[0] * l00 + o[1] * l10 + o[2] * l20
                w[1] = o[0] * l01 + o[1] * l11 + o[2] * l21
                w[2] = o[0] * l02 + o[1] * l12 + o[2] * l22
                w[3] = o[3] * l00 + o[4] * l10 + o[5] * l20
                w[4] = o[3] * l01 + o[4] * l11 + o[5] * l21
                w[5] = o[3] * l02 + o[4] * l12 + o[5] * l22
                w[6] = o[6] * l00 + o[7] * l10 + o[8] * l20
                w[7] = o[6] * l01 + o[7] * l11 + o[8] * l21
                w[8] = o[6] * l02 + o[7] * l12 + o[8] * l22
                w[9] = o[0] * lx + o[1] * ly + o[2] * lz + o[9]
                w[10] = o[3] * lx + o[4] * ly + o[5] * lz + o[10]
                w[11] = o[6] * lx + o[7] * ly + o[8] * lz + o[11]
        out = poses[i]
        if tip_parent < 0:
            for a in range(3):
                for b in range(3):
                    out[a, b] = tip_rot[a, b]
                out[a, 3] = tip_trans[a]
        else:  # oMf = oMi · frame placement
            o = work[tip_parent]
            for a in range(3):
                for b in range(3):
                    out[a, b] = o[3 * a] * tip_rot[0, b] + o[3 * a + 1] * tip_rot[1, b] \
                        + o[3 * a + 2] * tip_rot[2, b]
                out[a, 3] = o[3 * a] * tip_trans[0] + o[3 * a + 1] * tip_trans[1] \
                    + o[3 * a + 2] * tip_trans[2] + o[9 + a]


@_jit
def _limit_violation(qs, rows, lower, upper, continuous, out):
    """``out[i]`` = the largest excursion of ``qs[i]`` beyond its limits (≥ 0), for the rows
    where ``rows[i]``; continuous joints never count (:meth:`Robot.limit_violation`)."""
    for i in range(qs.shape[0]):
        if not rows[i]:
            continue
        worst = 0.0
        for j in range(qs.shape[1]):
            if continuous[j]:
                continue
            excess = max(lower[j] - qs[i, j], qs[i, j] - upper[j])
            if excess > worst:
                worst = excess
        out[i] = worst


@_jit
def _pose_errors(poses, targets, rows, perr, rerr):
    """Position error ‖p − p*‖ and rotation error angle(R*ᵀR) of ``poses[i]`` against
    ``targets[rows[i]]``, into ``perr[rows[i]]`` and ``rerr[rows[i]]`` (the arithmetic of
    :func:`testbed.poses.position_error` and :func:`testbed.poses.rotation_angle`)."""
    for i in range(rows.shape[0]):
        r = rows[i]
        pose, t = poses[i], targets[r]
        dx, dy, dz = pose[0, 3] - t[0, 3], pose[1, 3] - t[1, 3], pose[2, 3] - t[2, 3]
        perr[r] = math.sqrt(dx * dx + dy * dy + dz * dz)
        m00 = t[0, 0] * pose[0, 0] + t[1, 0] * pose[1, 0] + t[2, 0] * pose[2, 0]
        m11 = t[0, 1] * pose[0, 1] + t[1, 1] * pose[1, 1] + t[2, 1] * pose[2, 1]
        m22 = t[0, 2] * pose[0, 2] + t[1, 2] * pose[1, 2] + t[2, 2] * pose[2, 2]
        m01 = t[0, 0] * pose[0, 1] + t[1, 0] * pose[1, 1] + t[2, 0] * pose[2, 1]
        m10 = t[0, 1] * pose[0, 0] + t[1, 1] * pose[1, 0] + t[2, 1] * pose[2, 0]
        m02 = t[0, 0] * pose[0, 2] + t[1, 0] * pose[1, 2] + t[2, 0] * pose[2, 2]
        m20 = t[0, 2] * pose[0, 0] + t[1, 2] * pose[1, 0] + t[2, 2] * pose[2, 0]
        m12 = t[0, 1] * pose[0, 2] + t[1, 1] * pose[1, 2] + t[2, 1] * pose[2, 2]
        m21 = t[0, 2] * pose[0, 1] + t[1, 2] * pose[1, 1] + t[2, 2] * pose[2, 1]
        cos = 0.5 * (m00 + m11 + m22 - 1.0)
        sx, sy, sz = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
        rerr[r] = math.atan2(math.sqrt(sx * sx + sy * sy + sz * sz), cos)


@_jit
def _twist_max(poses, targets, rows, rerr, out):
    """max |log6(T*⁻¹ T)_i| of ``poses[i]`` against ``targets[rows[i]]`` into ``out[i]``,
    for rotation angles below π − 1e-3 (``rerr[rows[i]]``; NaN is written otherwise, for the
    caller to compute with Pinocchio). The formulas of Pinocchio's ``log3``/``log6``:
    ω = θ/sin θ · vee(M − Mᵀ)/2, v = α p − ½ ω×p + β (ω·p) ω."""
    for i in range(rows.shape[0]):
        r = rows[i]
        pose, t = poses[i], targets[r]
        theta = rerr[r]
        if not theta < math.pi - 1e-3:
            out[i] = np.nan
            continue
        m01 = t[0, 0] * pose[0, 1] + t[1, 0] * pose[1, 1] + t[2, 0] * pose[2, 1]
        m10 = t[0, 1] * pose[0, 0] + t[1, 1] * pose[1, 0] + t[2, 1] * pose[2, 0]
        m02 = t[0, 0] * pose[0, 2] + t[1, 0] * pose[1, 2] + t[2, 0] * pose[2, 2]
        m20 = t[0, 2] * pose[0, 0] + t[1, 2] * pose[1, 0] + t[2, 2] * pose[2, 0]
        m12 = t[0, 1] * pose[0, 2] + t[1, 1] * pose[1, 2] + t[2, 1] * pose[2, 2]
        m21 = t[0, 2] * pose[0, 1] + t[1, 2] * pose[1, 1] + t[2, 2] * pose[2, 1]
        t2 = theta * theta
        if theta < 1e-4:
            k = 1.0 + t2 / 6.0
            alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
            beta = 1.0 / 12.0 + t2 / 720.0
        else:
            st = math.sin(theta)
            half_cot = 0.5 * theta / math.tan(0.5 * theta)  # θ sinθ / (2(1 − cosθ)), stably
            k = theta / st
            alpha = half_cot
            beta = (1.0 - half_cot) / t2
        wx, wy, wz = k * 0.5 * (m21 - m12), k * 0.5 * (m02 - m20), k * 0.5 * (m10 - m01)
        # p = R*ᵀ (p − p*): the translation of T*⁻¹ T
        dx, dy, dz = pose[0, 3] - t[0, 3], pose[1, 3] - t[1, 3], pose[2, 3] - t[2, 3]
        px = t[0, 0] * dx + t[1, 0] * dy + t[2, 0] * dz
        py = t[0, 1] * dx + t[1, 1] * dy + t[2, 1] * dz
        pz = t[0, 2] * dx + t[1, 2] * dy + t[2, 2] * dz
        wp = wx * px + wy * py + wz * pz
        vx = alpha * px - 0.5 * (wy * pz - wz * py) + beta * wp * wx
        vy = alpha * py - 0.5 * (wz * px - wx * pz) + beta * wp * wy
        vz = alpha * pz - 0.5 * (wx * py - wy * px) + beta * wp * wz
        out[i] = max(abs(vx), abs(vy), abs(vz), abs(wx), abs(wy), abs(wz))


# ------------------------------------------------------------------ public API
def fk_rows(robot: Robot, qs: ArrayLike) -> NDArray[np.float64]:
    """Tip poses ``transform_tip_to_base`` of every row of ``qs`` (``(n, nq)``, finite, rad),
    shape ``(n, 4, 4)``, by the compiled kernel (agrees with ``robot.fk`` to a few ulps)."""
    qv = np.ascontiguousarray(qs, dtype=np.float64)
    if qv.ndim != 2 or qv.shape[1] != robot.nq:
        raise InvalidJointsError(f"{robot.name}: qs must have shape (n, {robot.nq}), got "
                                 f"{qv.shape}")
    poses = np.zeros((qv.shape[0], 4, 4))
    poses[:, 3, 3] = 1.0
    block = np.empty((qv.shape[0], 3, 4))
    chain = chain_arrays(robot)
    _fk_rows(chain.rot, chain.trans, chain.axis_code, chain.axis, chain.parent, chain.q_index,
             chain.tip_parent, chain.tip_rot, chain.tip_trans, qv,
             np.arange(qv.shape[0], dtype=np.int64), np.empty((len(chain.rot), 12)), block)
    poses[:, :3, :] = block
    return poses


def verify_rows(robot: Robot, targets: ArrayLike, qs: ArrayLike,
                tol: Tolerance | str = "default",
                answered: ArrayLike | None = None) -> dict[str, NDArray]:
    """:func:`testbed.verify.verify` of every row ``(targets[i], qs[i])``, as numpy columns.

    Args:
        robot: the robot whose model and limits judge the answers.
        targets: ``(n, 4, 4)`` real array, ``transform_tip_to_base`` (m); rows breaking the
            target contract are never verified (their errors are still reported when finite).
        qs: ``(n, nq)`` answers (rad). A row that is entirely NaN is "no answer" (``q = None``
            for ``verify``); a row with some non-finite entry is a malformed answer.
        tol: a :class:`Tolerance` or the name of one in :data:`testbed.TOLERANCES`.
        answered: optional ``(n,)`` bool, False where there is no answer (overrides the
            all-NaN rule; such rows are then not read).

    Returns:
        ``verified`` (bool), ``position_error`` (m), ``rotation_error`` (rad),
        ``limit_violation`` (rad) and ``reason_code`` (int8, :data:`REASON_NAMES`), each of
        shape ``(n,)``, equal to the fields of ``verify`` row by row (the errors to a few ulps
        of the FK, the rest exactly). :func:`reason_texts` gives ``Verdict.reason`` strings.
    """
    tol = TOLERANCES[tol] if isinstance(tol, str) else tol
    tgt, target_ok = valid_pose_rows(targets, "targets")
    qv = np.asarray(qs, dtype=np.float64)
    n = tgt.shape[0]
    if qv.shape != (n, robot.nq):
        raise InvalidJointsError(f"{robot.name}: qs must have shape ({n}, {robot.nq}), got "
                                 f"{qv.shape}")
    qv = np.ascontiguousarray(qv)
    finite_q = np.isfinite(qv).all(axis=1)
    if answered is None:
        has_answer = ~np.isnan(qv).all(axis=1)
    else:
        has_answer = np.asarray(answered, dtype=np.bool_).reshape(n)
    good_q = has_answer & finite_q
    with np.errstate(invalid="ignore"):
        finite_target = np.isfinite(tgt).all(axis=(1, 2))

    # limit violation: 0 without an answer, inf for a non-finite one (Robot.limit_violation)
    violation = np.zeros(n)
    violation[has_answer & ~finite_q] = np.inf
    _limit_violation(qv, good_q, np.ascontiguousarray(robot.lower),
                     np.ascontiguousarray(robot.upper), np.ascontiguousarray(robot.continuous),
                     violation)

    perr, rerr = np.full(n, np.inf), np.full(n, np.inf)
    rows = np.flatnonzero(good_q & target_ok).astype(np.int64)
    for r in np.flatnonzero(good_q & finite_target & ~target_ok):
        # a finite target breaking the contract (rare): its errors are diagnostics only and
        # may be pure rounding noise (a reflection's "angle"), so take verify's own code path
        pose = robot.fk(qv[r])
        with np.errstate(over="ignore", invalid="ignore"):
            perr[r], rerr[r] = position_error(pose, tgt[r]), rotation_error(pose, tgt[r])
    pose_ok = np.zeros(n, dtype=np.bool_)
    if rows.size:
        chain = chain_arrays(robot)
        work = np.empty((len(chain.rot), 12))
        buffer = np.empty((min(rows.size, CHUNK_ROWS), 3, 4))  # bounded memory
        for start in range(0, rows.size, CHUNK_ROWS):
            chunk = rows[start:start + CHUNK_ROWS]
            poses = buffer[:chunk.size]
            _fk_rows(chain.rot, chain.trans, chain.axis_code, chain.axis, chain.parent,
                     chain.q_index, chain.tip_parent, chain.tip_rot, chain.tip_trans, qv,
                     chunk, work, poses)
            _pose_errors(poses, tgt, chunk, perr, rerr)
            if tol.twist is not None:
                pose_ok[chunk] = _twist_ok(poses, tgt, chunk, rerr, tol.twist)
        if tol.twist is None:
            pose_ok[rows] = (perr[rows] <= tol.position) & (rerr[rows] <= tol.rotation)
    limits_ok = violation <= tol.limits

    code = np.full(n, POSE_ERROR, dtype=np.int8)
    code[pose_ok & ~limits_ok] = LIMIT_EXCEEDED
    code[pose_ok & limits_ok] = OK
    code[has_answer & ~finite_q] = Q_MALFORMED
    code[~has_answer] = NO_SOLUTION
    code[~target_ok] = TARGET_DEFECT
    perr[~good_q], rerr[~good_q] = np.inf, np.inf
    return {"verified": code == OK, "position_error": perr, "rotation_error": rerr,
            "limit_violation": violation, "reason_code": code}


def _twist_ok(poses: NDArray, targets: NDArray, rows: NDArray, rerr: NDArray, bound: float
              ) -> NDArray[np.bool_]:
    """Per row of ``rows``: max |log6(T*⁻¹T)| ≤ ``bound`` (``verify``'s ``trac_ik`` rule).
    Rows whose rotation angle θ alone exceeds √3 · bound fail without the log (‖ω‖∞ ≥ θ/√3);
    rows with θ ≥ π − 1e-3 (where log3 needs Pinocchio's special branch) use ``pin.log6``."""
    ok = np.zeros(rows.size, dtype=np.bool_)
    theta = rerr[rows]
    # exact check only where it can pass (a margin keeps rounding of θ from deciding)
    candidates = np.flatnonzero(theta <= math.sqrt(3.0) * bound * (1.0 + 1e-6) + 1e-300)
    if candidates.size == 0:
        return ok
    worst = np.empty(candidates.size)
    sub_poses = np.ascontiguousarray(poses[candidates])
    _twist_max(sub_poses, targets, rows[candidates], rerr, worst)
    for j in np.flatnonzero(np.isnan(worst)):
        pose = np.eye(4)
        pose[:3, :] = sub_poses[j]
        target = targets[rows[candidates[j]]]
        worst[j] = np.max(np.abs(pin.log6(pin.SE3(target).inverse() * pin.SE3(pose)).vector))
    ok[candidates] = worst <= bound
    return ok


def reason_texts(columns: dict[str, NDArray], targets: ArrayLike,
                 tol: Tolerance | str = "default") -> list[str]:
    """The ``Verdict.reason`` string of every row of :func:`verify_rows`'s ``columns`` (the
    same text ``verify`` gives), computed in Python: call it for the rows you show."""
    tol = TOLERANCES[tol] if isinstance(tol, str) else tol
    tgt = pose_batch(targets, "targets")
    out = []
    for i, code in enumerate(columns["reason_code"].tolist()):
        if code == OK:
            out.append("ok")
        elif code == TARGET_DEFECT:
            out.append(f"target: {pose_defect(tgt[i])}")
        elif code == NO_SOLUTION:
            out.append("no solution returned")
        elif code == Q_MALFORMED:
            out.append("q is malformed or not finite")
        elif code == POSE_ERROR:
            perr, rerr = columns["position_error"][i], columns["rotation_error"][i]
            out.append(f"pose error {perr:.3g} m / {rerr:.3g} rad beyond tolerance "
                       f"{tol.name!r}")
        else:
            out.append(f"joint limit exceeded by {columns['limit_violation'][i]:.3g} rad")
    return out


# ------------------------------------------------------------------ benchmark
def benchmark(robot_name: str = "nero", n: int = 100_000, seed: int = 0,
              tol: str = "default") -> dict[str, float]:
    """µs per row of ``verify`` (row by row) and ``verify_rows`` (one batch) on ``n`` rows:
    a quarter exact answers, a quarter perturbed by 1e-4 rad, a quarter random, an eighth out
    of limits and an eighth without answer. The compile time of the kernels is excluded
    (a warm-up call first). Returns ``{"verify_us": ..., "verify_rows_us": ...,
    "speedup": ...}``."""
    from testbed import load_robot
    from testbed.verify import verify

    robot = load_robot(robot_name)
    rng = np.random.default_rng(seed)
    q_true = robot.random_q(rng, n)
    targets = fk_rows(robot, q_true)
    qs = q_true.copy()
    quarter = n // 4
    qs[quarter:2 * quarter] += rng.normal(scale=1e-4, size=(quarter, robot.nq))
    qs[2 * quarter:3 * quarter] = robot.random_q(rng, quarter)
    eighth = n // 8
    qs[3 * quarter:3 * quarter + eighth] = robot.upper + 0.1
    qs[3 * quarter + eighth:] = np.nan
    verify_rows(robot, targets[:8], qs[:8], tol)  # compile / load the cached kernels
    start = time.perf_counter()
    verify_rows(robot, targets, qs, tol)
    fast = (time.perf_counter() - start) / n * 1e6
    start = time.perf_counter()
    for t, q in zip(targets, qs):
        verify(robot, t, None if np.isnan(q).all() else q, tol)
    slow = (time.perf_counter() - start) / n * 1e6
    return {"verify_us": slow, "verify_rows_us": fast, "speedup": slow / fast}


def main(argv: list[str] | None = None) -> int:
    """``python -m testbed.verify_batch [ROBOT] [N] [TOLERANCE]``: print µs/row of both."""
    args = sys.argv[1:] if argv is None else argv
    robot = args[0] if args else "nero"
    n = int(args[1]) if len(args) > 1 else 100_000
    tol = args[2] if len(args) > 2 else "default"
    result = benchmark(robot, n, tol=tol)
    print(f"{robot}, {n} rows, tolerance {tol!r}: verify {result['verify_us']:.2f} µs/row, "
          f"verify_rows {result['verify_rows_us']:.3f} µs/row ({result['speedup']:.0f}×)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
