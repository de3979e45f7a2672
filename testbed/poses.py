"""Pose conventions of the whole project, stated once, and the input contract of every solver.

* A pose is a 4×4 homogeneous ``float64`` matrix ``T = [[R, p], [0, 0, 0, 1]]``; a name like
  ``transform_tip_to_base`` says which frame it maps from and to: it maps coordinates in the
  tip frame to coordinates in the base frame (so its translation is the tip origin in the base).
* Lengths are in metres, angles in radians. Joint angles are not wrapped by the harness.
* Quaternions, wherever one appears (CLI, configs, ROS messages), are ordered ``(w, x, y, z)``
  with ``w ≥ 0`` after normalisation.
* Position error: ``‖p − p*‖`` in metres, ``p*`` the target position.
* Rotation error: the angle of ``R*ᵀ R`` in ``[0, π]`` radians, ``R*`` the target rotation.

The target contract (:func:`check_pose`, :func:`check_poses`, :func:`valid_pose_rows`)
-------------------------------------------------------------------------------------
A target is accepted when it is an array of real numbers (integers or floats; not complex,
bool, strings or objects that do not convert) of shape (4, 4) with

1. every entry finite, and every translation entry ``|p_i| ≤ MAX_TRANSLATION`` (1e9 m);
2. the bottom row exactly ``[0, 0, 0, 1]``;
3. ``|(RᵀR − I)_ij| ≤ POSE_TOLERANCE`` (1e-9) for every entry (orthonormal: no scale, no
   shear), each entry of ``RᵀR`` computed as ``R_0i R_0j + R_1i R_1j + R_2i R_2j`` in that order;
4. ``det R > 0`` (a rotation, not a reflection), ``det R`` computed by cofactors of row 0.

A rigid target a kilometre (or a million kilometres) away is valid and simply unreachable; the
bound on the translation only keeps every squared distance a solver forms far from overflow
(|p|² overflows beyond 1.3e154 m, and roboticstoolbox's compiled Gauss-Newton crashes the
process on a target 1.7e308 m away). Anything else raises :class:`InvalidPoseError` saying
which rule failed. The
arm-angle kernels apply the same rules with the same arithmetic
(``solvers.arm_angle.kernels.bad_input``), so the compiled and the Python check agree on every
input. Accepted targets are returned as C-contiguous, aligned, writeable float64 arrays (the
caller's own array when it already is one, otherwise one copy), so every memory layout runs the
same compiled code.

The joint-vector contract (:func:`check_joints`, :func:`valid_joint_rows`)
--------------------------------------------------------------------------
A seed (or any joint vector given to a solver) is an array of real numbers with exactly ``nq``
entries (any shape of that size, e.g. ``(nq,)`` or ``(1, nq)``), every entry finite and
``|q_i| ≤ MAX_JOINT_ABS`` (1e6 rad): larger values are not angles anyone means and make some
peer libraries fail. Seeds are *not* clipped or wrapped by the contract: a seed outside the joint
limits is passed to the solver as given (each solver documents what it does with it; the
numerical ones clip it into the limits). Violations raise :class:`InvalidJointsError`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.errors import InvalidJointsError, InvalidPoseError

Pose = NDArray[np.float64]
"""A 4×4 homogeneous transform (see the module docstring)."""

POSE_TOLERANCE = 1e-9
"""Largest accepted ``|(RᵀR − I)_ij|`` of a target's rotation block (rule 3 above)."""

MAX_JOINT_ABS = 1e6
"""Largest accepted ``|q_i|`` (rad) of a seed or joint vector given to a solver."""

MAX_TRANSLATION = 1e9
"""Largest accepted ``|p_i|`` (m) of a target's translation (rule 1 above)."""

_REAL_KINDS = "fiu"  # float, signed and unsigned integers


def _real_array(value: Any, name: str, what: str) -> NDArray[np.float64]:
    """``value`` as a float64 array (a view when it already is one), or InvalidInputError."""
    error = InvalidPoseError if what == "pose" else InvalidJointsError
    expected = "a 4x4 array of real numbers" if what == "pose" else "an array of joint angles"
    if value is None or isinstance(value, (dict, set, str, bytes)):
        raise error(f"{name}: expected {expected}, got {type(value).__name__}")
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as exc:  # ragged nested lists and the like
        raise error(f"{name}: expected {expected}, got a malformed {type(value).__name__} "
                    f"({str(exc).splitlines()[0][:80]})") from None
    kind = arr.dtype.kind
    if kind == "c":
        raise error(f"{name}: expected real numbers, got complex ({arr.dtype})")
    if kind == "O":
        try:
            arr = arr.astype(np.float64)
        except (ValueError, TypeError):
            raise error(f"{name}: expected {expected}, got entries that are not real numbers"
                        ) from None
    elif kind not in _REAL_KINDS:
        raise error(f"{name}: expected real numbers, got dtype {arr.dtype}")
    if arr.dtype != np.float64 or not arr.dtype.isnative:
        arr = arr.astype(np.float64)
    return arr


def _owned(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    """``arr`` itself if C-contiguous, aligned and writeable (numba's fast array type), else a
    C-contiguous copy."""
    if arr.flags.carray:
        return arr
    return np.array(arr, dtype=np.float64, order="C", copy=True)


def _gram_deviation(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """``max_ij |(RᵀR − I)_ij|`` of rotation blocks ``(..., 3, 3)``, each entry computed as
    ``R_0i R_0j + R_1i R_1j + R_2i R_2j`` (the kernel's order, so both agree bitwise)."""
    worst = np.zeros(rot.shape[:-2])
    for i in range(3):
        for j in range(i, 3):
            g = rot[..., 0, i] * rot[..., 0, j] + rot[..., 1, i] * rot[..., 1, j] \
                + rot[..., 2, i] * rot[..., 2, j]
            if i == j:
                g = g - 1.0
            worst = np.maximum(worst, np.abs(g))
    return worst


def _determinant(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """det of rotation blocks ``(..., 3, 3)`` by cofactors of row 0 (the kernel's formula)."""
    return r[..., 0, 0] * (r[..., 1, 1] * r[..., 2, 2] - r[..., 1, 2] * r[..., 2, 1]) \
        - r[..., 0, 1] * (r[..., 1, 0] * r[..., 2, 2] - r[..., 1, 2] * r[..., 2, 0]) \
        + r[..., 0, 2] * (r[..., 1, 0] * r[..., 2, 1] - r[..., 1, 1] * r[..., 2, 0])


def _scalar_checks(rows: list[list[float]]) -> tuple[float, float]:
    """(max |RᵀR − I|, det R) of one pose given as nested lists, in plain float arithmetic with
    the same operations in the same order as :func:`_gram_deviation` and :func:`_determinant`
    (IEEE-754 doubles either way, so the results are identical; this one is ~5× faster for a
    single pose than numpy on tiny arrays)."""
    (a, b, c, _), (d, e, f, _), (g, h, i, _) = rows[0], rows[1], rows[2]
    cols = ((a, d, g), (b, e, h), (c, f, i))
    worst = 0.0
    for m in range(3):
        x0, x1, x2 = cols[m]
        for n in range(m, 3):
            y0, y1, y2 = cols[n]
            v = x0 * y0 + x1 * y1 + x2 * y2
            if m == n:
                v = v - 1.0
            worst = max(worst, abs(v))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return worst, det


def pose_defect(pose: NDArray[np.float64]) -> str | None:
    """Why a float64 (4, 4) array breaks the target contract (rules 1-4), or None."""
    rows = pose.tolist()
    flat = rows[0] + rows[1] + rows[2] + rows[3]
    if not all(v - v == 0.0 for v in flat):  # NaN and ±inf give NaN
        where = [f"[{k // 4}, {k % 4}]" for k, v in enumerate(flat) if not v - v == 0.0]
        return f"entries {', '.join(where[:4])} are NaN or infinite"
    far = [k for k in range(3) if not abs(rows[k][3]) <= MAX_TRANSLATION]
    if far:
        return (f"translation entry [{far[0]}, 3] = {rows[far[0]][3]:.3g} m is beyond "
                f"±{MAX_TRANSLATION:g} m")
    bottom = rows[3]
    if bottom != [0.0, 0.0, 0.0, 1.0]:
        return (f"bottom row must be exactly [0, 0, 0, 1], got "
                f"[{', '.join(f'{v:.6g}' for v in bottom)}]")
    deviation, det = _scalar_checks(rows)
    if not deviation <= POSE_TOLERANCE:
        if deviation == float("inf"):  # RᵀR overflows: entries far beyond a rotation's
            largest = max(abs(v) for row in rows[:3] for v in row[:3])
            return f"rotation block is not orthonormal: entries up to {largest:.3g}"
        return (f"rotation block is not orthonormal: max |RᵀR − I| = {deviation:.3g} > "
                f"{POSE_TOLERANCE:g} (scaled or sheared)")
    if not det > 0.0:
        return "rotation block is a reflection (det R = -1), not a rotation"
    return None


def check_pose(value: ArrayLike, name: str = "target") -> Pose:
    """The target contract (module docstring): ``value`` as a C-contiguous float64 (4, 4) rigid
    transform, or :class:`InvalidPoseError` naming ``name`` and the rule it breaks."""
    arr = _real_array(value, name, "pose")
    if arr.shape != (4, 4):
        raise InvalidPoseError(f"{name}: expected shape (4, 4), got {arr.shape}")
    defect = pose_defect(arr)
    if defect is not None:
        raise InvalidPoseError(f"{name}: {defect}")
    return _owned(arr)


def pose_batch(values: ArrayLike, name: str = "targets") -> NDArray[np.float64]:
    """A batch of targets as one C-contiguous float64 ``(N, 4, 4)`` array; only the batch as a
    whole is checked (real numbers, that shape), not its rows (see :func:`valid_pose_rows`)."""
    arr = _real_array(values, name, "pose")
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise InvalidPoseError(f"{name}: expected shape (N, 4, 4), got {arr.shape}")
    return _owned(arr)


def valid_pose_rows(values: ArrayLike, name: str = "targets"
                    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """A batch ``(N, 4, 4)`` as one C-contiguous float64 array (:func:`pose_batch`) and, per
    row, whether it meets rules 1-4; a bad row only marks itself."""
    arr = pose_batch(values, name)
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(arr).all(axis=(1, 2)) & \
            (np.abs(arr[:, :3, 3]) <= MAX_TRANSLATION).all(axis=1)
        bottom = (arr[:, 3, 0] == 0.0) & (arr[:, 3, 1] == 0.0) & (arr[:, 3, 2] == 0.0) \
            & (arr[:, 3, 3] == 1.0)
        rot = arr[:, :3, :3]
        ok = finite & bottom & (_gram_deviation(rot) <= POSE_TOLERANCE) & \
            (_determinant(rot) > 0.0)
    return arr, ok


def check_poses(values: ArrayLike, name: str = "targets") -> NDArray[np.float64]:
    """The target contract for a sequence of poses: a C-contiguous float64 ``(N, 4, 4)`` array,
    or :class:`InvalidPoseError` naming the first bad row (``targets[3]: ...``)."""
    if not isinstance(values, np.ndarray):
        try:
            values = [check_pose(v, f"{name}[{i}]") for i, v in enumerate(values)]
        except TypeError:
            raise InvalidPoseError(f"{name}: expected a sequence of 4x4 poses, got "
                                   f"{type(values).__name__}") from None
        return np.array(values, dtype=np.float64).reshape(-1, 4, 4)
    arr, ok = valid_pose_rows(values, name)
    if not ok.all():
        first = int(np.flatnonzero(~ok)[0])
        raise InvalidPoseError(f"{name}[{first}]: {pose_defect(arr[first])}")
    return arr


def check_joints(value: ArrayLike, nq: int, name: str = "seed") -> NDArray[np.float64]:
    """The joint-vector contract (module docstring): ``value`` as a C-contiguous float64 vector
    of ``nq`` entries, each finite with ``|q_i| ≤ MAX_JOINT_ABS``, or :class:`InvalidJointsError`
    naming ``name``."""
    arr = _real_array(value, name, "joints")
    if arr.size != nq:
        raise InvalidJointsError(f"{name}: expected {nq} joint values, got shape {arr.shape}")
    arr = arr.reshape(nq)
    bad = ~(np.abs(arr) <= MAX_JOINT_ABS)  # also true for NaN
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        what = "NaN or infinite" if not np.isfinite(arr[j]) else \
            f"{arr[j]:.3g}, beyond |q| ≤ {MAX_JOINT_ABS:g} rad"
        raise InvalidJointsError(f"{name}[{j}]: {what}")
    return _owned(arr)


def joint_rows(values: ArrayLike, nq: int, count: int, name: str = "seeds"
               ) -> NDArray[np.float64]:
    """Seeds of a batch as one C-contiguous float64 ``(count, nq)`` array, from ``count`` rows or
    one ``(nq,)`` seed for every row; only the shape and type are checked (see
    :func:`valid_joint_rows`)."""
    arr = _real_array(values, name, "joints")
    if arr.shape == (nq,):
        arr = np.broadcast_to(arr, (count, nq))
    if arr.shape != (count, nq):
        raise InvalidJointsError(f"{name}: expected shape ({count}, {nq}) or ({nq},), got "
                                 f"{arr.shape}")
    return _owned(arr)


def valid_joint_rows(values: ArrayLike, nq: int, count: int, name: str = "seeds"
                     ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Seeds of a batch (:func:`joint_rows`) and, per row, whether it meets the joint-vector
    contract."""
    arr = joint_rows(values, nq, count, name)
    with np.errstate(invalid="ignore"):
        ok = (np.abs(arr) <= MAX_JOINT_ABS).all(axis=1)
    return arr, ok


def as_pose(value: ArrayLike, name: str = "pose") -> Pose:
    """:func:`check_pose` under its former name (``name`` defaults to "pose")."""
    return check_pose(value, name)


def _matrix(value: ArrayLike, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    """``value`` as a float64 array of ``shape`` (real numbers; not checked for finiteness)."""
    arr = _real_array(value, name, "pose")
    if arr.shape != shape:
        raise InvalidPoseError(f"{name}: expected shape {shape}, got {arr.shape}")
    return arr


def make_pose(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> Pose:
    """Build a pose from a 3×3 rotation (default identity) and a translation in metres (not
    checked for rigidity: :func:`check_pose` does that)."""
    pose = np.eye(4)
    if rotation is not None:
        pose[:3, :3] = _matrix(rotation, (3, 3), "rotation")
    if translation is not None:
        pose[:3, 3] = _matrix(translation, (3,), "translation")
    return pose


def rotation_angle(rotation: ArrayLike) -> float:
    """Angle in ``[0, π]`` of a rotation matrix, robust near 0 and π."""
    rot = _matrix(rotation, (3, 3), "rotation")
    cos = 0.5 * (np.trace(rot) - 1.0)
    axis_sin = 0.5 * np.array(
        [rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]]
    )
    return float(np.arctan2(np.linalg.norm(axis_sin), cos))


def position_error(pose: ArrayLike, target: ArrayLike) -> float:
    """``‖p − p*‖`` in metres between ``pose`` and ``target``."""
    return float(np.linalg.norm(_matrix(pose, (4, 4), "pose")[:3, 3]
                                - _matrix(target, (4, 4), "target")[:3, 3]))


def rotation_error(pose: ArrayLike, target: ArrayLike) -> float:
    """Angle of ``R*ᵀ R`` in radians between ``pose`` (R) and ``target`` (R*)."""
    return rotation_angle(_matrix(target, (4, 4), "target")[:3, :3].T
                          @ _matrix(pose, (4, 4), "pose")[:3, :3])


def quat_to_rotation(quat_wxyz: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion ordered ``(w, x, y, z)`` (not normalised here)."""
    w, x, y, z = _matrix(quat_wxyz, (4,), "quaternion")
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_to_quat(rotation: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion ``(w, x, y, z)`` with ``w ≥ 0`` of a rotation matrix (Shepperd's method)."""
    r = _matrix(rotation, (3, 3), "rotation")
    trace = np.trace(r)
    if trace > 0.0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s,
                      (r[1, 0] - r[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.empty(4)
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def rot_x(angle: float) -> NDArray[np.float64]:
    """Rotation about x by ``angle`` radians (right-hand rule)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> NDArray[np.float64]:
    """Rotation about y by ``angle`` radians (right-hand rule)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> NDArray[np.float64]:
    """Rotation about z by ``angle`` radians (right-hand rule)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to ``(−π, π]``."""
    a = np.asarray(angle, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
