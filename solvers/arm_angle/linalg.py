"""Small fixed-size linear algebra for the compiled kernels, on tuples held in registers.

A vector is a 3-tuple, a rotation a 9-tuple in row-major order. Tuples are values in numba, so
these helpers create no arrays and no views; that is what keeps the kernels in the
microsecond range. Rotations are built from a (cosine, sine) pair, so callers that already
know an angle's cosine and sine (most of the closed form) never evaluate a trigonometric
function.
"""

from __future__ import annotations

import math

from solvers.arm_angle.jit import kernel

IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@kernel
def vec(a, i):
    """The 3-vector ``a[i:i+3]`` of a flat array."""
    return (a[i], a[i + 1], a[i + 2])


@kernel
def mat(a, i):
    """The 3×3 matrix ``a[i:i+9]`` (row-major) of a flat array."""
    return (a[i], a[i + 1], a[i + 2], a[i + 3], a[i + 4], a[i + 5], a[i + 6], a[i + 7],
            a[i + 8])


@kernel
def put(a, i, m):
    """Store the tuple ``m`` into ``a[i:i+len(m)]``."""
    for k in range(len(m)):
        a[i + k] = m[k]


@kernel
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@kernel
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel
def axpy(alpha, x, y):
    """``alpha x + y``."""
    return (alpha * x[0] + y[0], alpha * x[1] + y[1], alpha * x[2] + y[2])


@kernel
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@kernel
def matvec(m, v):
    """``m v``."""
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


@kernel
def matmul(a, b):
    """``a b``."""
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
            a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
            a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
            a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
            a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
            a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])


@kernel
def transpose(m):
    """``mᵀ`` (a reordering of the tuple: free once inlined)."""
    return (m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8])


@kernel
def tmatmul(a, b):
    """``aᵀ b``."""
    return matmul(transpose(a), b)


@kernel
def matmul_t(a, b):
    """``a bᵀ``."""
    return matmul(a, transpose(b))


@kernel
def rotation(axis, c, s):
    """Rotation about unit ``axis`` by the angle of cosine ``c`` and sine ``s`` (Rodrigues)."""
    v = 1.0 - c
    x, y, z = axis[0], axis[1], axis[2]
    return (c + x * x * v, x * y * v - z * s, x * z * v + y * s,
            y * x * v + z * s, c + y * y * v, y * z * v - x * s,
            z * x * v - y * s, z * y * v + x * s, c + z * z * v)


@kernel
def rotation_between(axis, a, b):
    """Rotation about unit ``axis`` taking the part of ``a`` ⊥ axis onto the direction of the
    part of ``b`` ⊥ axis (Paden-Kahan subproblem 1): its angle has sine ∝ axis·(a×b) and
    cosine ∝ a·b − (axis·a)(axis·b); the identity when either part vanishes."""
    s = dot(axis, cross(a, b))
    c = dot(a, b) - dot(axis, a) * dot(axis, b)
    h = math.sqrt(s * s + c * c)
    if h == 0.0:
        return IDENTITY
    return rotation(axis, c / h, s / h)


@kernel
def angle_about(axis, a, b):
    """Signed angle about unit ``axis`` from ``a`` to ``b`` (their parts ⊥ axis), in (−π, π]."""
    return math.atan2(dot(axis, cross(a, b)), dot(a, b) - dot(axis, a) * dot(axis, b))
