"""The input contract of :mod:`testbed.poses` as one compiled check, for the fast path of
:meth:`solvers.base.Solver.solve`.

:func:`contract_ok` decides exactly as :func:`testbed.poses.check_pose` and
:func:`testbed.poses.check_joints` do on a float64 ``(4, 4)`` target and a float64 ``(nq,)``
seed (rules 1-4 of the target contract, ``|q_i| ≤ MAX_JOINT_ABS`` for every joint), with the
same operations in the same order (each entry of ``RᵀR`` as ``R_0i R_0j + R_1i R_1j + R_2i
R_2j``, the determinant by cofactors of row 0, no fused multiply-add), so it agrees with the
Python check bit for bit. It only says yes or no: on a no, the caller runs the Python check,
which raises the error naming the rule broken. One call costs ~0.3 µs where the Python checks
cost ~10 µs (they were most of a closed-form peer's wrapper time).

Why every rule holds with these comparisons: NaN fails every ``≤`` and ``>`` and ``==``; an
infinite rotation entry makes a diagonal entry of ``RᵀR`` infinite or NaN, which fails ``≤
POSE_TOLERANCE``; an infinite translation entry fails ``≤ MAX_TRANSLATION``; the bottom row is
compared exactly.

The module is imported on the first solve (it compiles, or loads numba's cache, once), so
importing :mod:`solvers` does not import numba.
"""

from __future__ import annotations

from numba import njit
from numpy.typing import NDArray

from testbed.poses import MAX_JOINT_ABS, MAX_TRANSLATION, POSE_TOLERANCE


@njit(cache=True)
def contract_ok(target: NDArray, seed: NDArray) -> bool:  # pragma: no cover - compiled
    """True iff ``target`` (float64 (4, 4)) meets the target contract and ``seed`` (float64,
    1-D) the joint-vector contract of :mod:`testbed.poses` (the shapes are the caller's
    business; the seed's length is not checked here)."""
    if target[3, 0] != 0.0 or target[3, 1] != 0.0 or target[3, 2] != 0.0 or \
            target[3, 3] != 1.0:
        return False
    bound = MAX_TRANSLATION
    if not (abs(target[0, 3]) <= bound and abs(target[1, 3]) <= bound
            and abs(target[2, 3]) <= bound):
        return False
    a, b, c = target[0, 0], target[0, 1], target[0, 2]
    d, e, f = target[1, 0], target[1, 1], target[1, 2]
    g, h, i = target[2, 0], target[2, 1], target[2, 2]
    tol = POSE_TOLERANCE
    if not (abs(a * a + d * d + g * g - 1.0) <= tol and abs(a * b + d * e + g * h) <= tol
            and abs(a * c + d * f + g * i) <= tol and abs(b * b + e * e + h * h - 1.0) <= tol
            and abs(b * c + e * f + h * i) <= tol and abs(c * c + f * f + i * i - 1.0) <= tol):
        return False
    if not a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0.0:
        return False
    for j in range(seed.shape[0]):
        if not abs(seed[j]) <= MAX_JOINT_ABS:
            return False
    return True
