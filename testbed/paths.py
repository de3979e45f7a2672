"""Task paths: trapezoidal velocity profiles, circles, lines and three-point arcs of poses.

All poses are ``transform_tip_to_base`` (4×4, metres). Orientation is interpolated on SO(3)
along the geodesic ``R0 exp(s log(R0ᵀ R1))`` with the same path parameter s as the position,
as in Hu et al. 2020, Sec. 4 (one trapezoidal profile for position and orientation).
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from testbed.errors import InvalidInputError
from testbed.poses import make_pose

PLANES = {"xy": (0, 1), "yz": (1, 2), "xz": (0, 2)}


def trapezoidal_profile(n: int, acceleration_fraction: float = 0.25) -> NDArray[np.float64]:
    """Path parameter s ∈ [0, 1] at ``n`` equally spaced times of a trapezoidal velocity profile
    that accelerates for the first and decelerates for the last ``acceleration_fraction`` of the
    time (constant acceleration, then constant velocity)."""
    if not 0.0 < acceleration_fraction <= 0.5:
        raise InvalidInputError("acceleration_fraction must be in (0, 0.5]")
    t = np.linspace(0.0, 1.0, n)
    ta = acceleration_fraction
    v = 1.0 / (1.0 - ta)  # peak velocity so that the area is 1
    s = np.where(
        t < ta,
        0.5 * v / ta * t**2,
        np.where(t <= 1.0 - ta, v * (t - 0.5 * ta), 1.0 - 0.5 * v / ta * (1.0 - t) ** 2),
    )
    return np.clip(s, 0.0, 1.0)


def interpolate_rotation(r0: NDArray, r1: NDArray, s: NDArray) -> NDArray[np.float64]:
    """Rotations on the geodesic from ``r0`` to ``r1`` at parameters ``s`` (n,) → (n, 3, 3)."""
    omega = pin.log3(r0.T @ r1)
    return np.stack([r0 @ pin.exp3(si * omega) for si in s])


def circle_path(start: NDArray, radius: float, plane: str, n: int) -> NDArray[np.float64]:
    """``n`` poses on a full circle of ``radius`` in ``plane`` of the base frame centred on the
    start pose's position, the start orientation held; the first pose is centre + radius·e1."""
    a, b = PLANES[plane]
    angles = np.linspace(0.0, 2.0 * np.pi, n)
    poses = np.repeat(start[None], n, axis=0)
    poses[:, a, 3] += radius * np.cos(angles)
    poses[:, b, 3] += radius * np.sin(angles)
    return poses


def line_path(start: NDArray, displacement: NDArray, n: int,
              acceleration_fraction: float = 0.25) -> NDArray[np.float64]:
    """``n`` poses from the start pose along ``displacement`` (m), orientation held."""
    s = trapezoidal_profile(n, acceleration_fraction)
    poses = np.repeat(start[None], n, axis=0)
    poses[:, :3, 3] += s[:, None] * np.asarray(displacement, dtype=np.float64)
    return poses


def arc_path(points: NDArray, r0: NDArray, r1: NDArray, n: int,
             acceleration_fraction: float = 0.25) -> NDArray[np.float64]:
    """``n`` poses on the circular arc through three positions (start, via, end), position and
    orientation (geodesic r0 → r1) driven by one trapezoidal profile."""
    p0, pm, p1 = (np.asarray(p, dtype=np.float64) for p in points)
    # circumcentre of the three points
    u, v = pm - p0, p1 - p0
    w = np.cross(u, v)
    if np.linalg.norm(w) < 1e-12:
        raise InvalidInputError("arc points are collinear")
    centre = p0 + (np.dot(v, v) * np.cross(w, u) + np.dot(u, u) * np.cross(v, w)) \
        / (2.0 * np.dot(w, w))
    e1 = (p0 - centre) / np.linalg.norm(p0 - centre)
    normal = w / np.linalg.norm(w)
    e2 = np.cross(normal, e1)
    radius = np.linalg.norm(p0 - centre)
    end = p1 - centre
    total = np.arctan2(end @ e2, end @ e1) % (2.0 * np.pi)
    s = trapezoidal_profile(n, acceleration_fraction)
    rotations = interpolate_rotation(np.asarray(r0), np.asarray(r1), s)
    return np.stack([
        make_pose(rot, centre + radius * (np.cos(si * total) * e1 + np.sin(si * total) * e2))
        for rot, si in zip(rotations, s)
    ])


def joint_space_path(waypoints: NDArray, max_step: float) -> NDArray[np.float64]:
    """Configurations along the piecewise-linear joint path through ``waypoints`` (k, nq),
    sampled so that no joint moves more than ``max_step`` (rad) between samples; the first
    waypoint is row 0. Targets defined as the FK of such a path have a continuous solution by
    construction, with steps ≤ ``max_step``."""
    points = np.asarray(waypoints, dtype=np.float64)
    rows = [points[:1]]
    for a, b in itertools.pairwise(points):
        count = max(1, int(np.ceil(np.abs(b - a).max() / max_step - 1e-9)))
        s = np.arange(1, count + 1)[:, None] / count
        rows.append(a + s * (b - a))
    return np.vstack(rows)


def random_waypoints(lower: NDArray, upper: NDArray, count: int, margin: float,
                     rng: np.random.Generator) -> NDArray[np.float64]:
    """``count`` configurations drawn uniformly within the limits shrunk by ``margin`` (rad)."""
    lo = np.asarray(lower) + margin
    hi = np.maximum(np.asarray(upper) - margin, lo)
    return rng.uniform(lo, hi, size=(count, len(lo)))
