"""The :class:`Robot`: a serial revolute chain with its Pinocchio model, limits and FK.

Frames: the *base* frame is the chain's first link, the *tip* frame its last link. ``fk(q)``
returns ``transform_tip_to_base`` (4×4, metres). Joint frames are whatever the URDF says; nothing
here assumes a DH convention.

Continuous joints (URDF ``continuous``) are revolute joints of the model limited to
``±continuous_range`` (default π: angles represented in (−π, π]); :attr:`Robot.continuous` marks
them. Limits never bind them: :meth:`Robot.limit_violation` and :meth:`Robot.within_limits`
accept any finite angle of a continuous joint, and :meth:`Robot.into_limits` wraps it into its
range (a multiple of 2π, the same pose) where other joints are clipped.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from testbed.errors import InvalidJointsError, RobotModelError
from testbed.robots.chain import SerialChain


class Robot:
    """A serial revolute arm.

    Attributes:
        name: short name (built-in name or the URDF's robot name).
        chain: the :class:`SerialChain` it was built from (its ``urdf`` is kinematics only).
        model, data: Pinocchio model and data of the chain (root = base link).
        tip_frame_id: Pinocchio frame index of the tip link (its BODY frame: a joint may
            share the link's name, e.g. Sawyer's fixed joint ``right_hand``).
        axis_tolerance: the S-R-S tolerance (m, rad) a config gives this robot, or None (each
            solver's own default); see :mod:`testbed.robots.identity`.
    """

    def __init__(self, name: str, chain: SerialChain) -> None:
        self.name = name
        self.chain = chain
        self.axis_tolerance: float | None = None
        try:
            self.model = pin.buildModelFromXML(chain.urdf)
        except (ValueError, RuntimeError) as exc:  # validated before: should not happen
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise RobotModelError(f"{name}: Pinocchio cannot build the chain: {first}") from None
        self.data = self.model.createData()
        if self.model.nq != self.model.nv or self.model.nq != len(chain.joint_names):
            raise RobotModelError(f"{name}: joint count mismatch while building the model")
        if not self.model.existFrame(chain.tip, pin.BODY):
            raise RobotModelError(f"{name}: tip frame {chain.tip!r} missing in the model")
        self.tip_frame_id = self.model.getFrameId(chain.tip, pin.BODY)
        self._lower = np.array(self.model.lowerPositionLimit, dtype=np.float64)
        self._upper = np.array(self.model.upperPositionLimit, dtype=np.float64)
        flags = chain.continuous or (False,) * self.model.nq
        if len(flags) != self.model.nq:
            raise RobotModelError(f"{name}: {len(flags)} continuous flags for {self.model.nq} "
                                  "joints")
        self._continuous = np.array(flags, dtype=np.bool_)
        self._any_continuous = bool(self._continuous.any())
        for array in (self._lower, self._upper, self._continuous):
            array.setflags(write=False)

    # ----------------------------------------------------------------- description
    @property
    def nq(self) -> int:
        """Number of revolute joints."""
        return self.model.nq

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names from base to tip."""
        return self.chain.joint_names

    @property
    def base(self) -> str:
        """Base link name."""
        return self.chain.base

    @property
    def tip(self) -> str:
        """Tip link name."""
        return self.chain.tip

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower joint limits (rad), read-only."""
        return self._lower

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper joint limits (rad), read-only."""
        return self._upper

    @property
    def continuous(self) -> NDArray[np.bool_]:
        """Per joint, base → tip, whether it is a continuous joint (no position limits), shape
        ``(nq,)``, read-only. Its ``lower``/``upper`` are ``∓continuous_range``."""
        return self._continuous

    @property
    def continuous_range(self) -> float:
        """Half-range (rad) in which continuous joints' angles are represented (default π)."""
        return self.chain.continuous_range

    @cached_property
    def neutral(self) -> NDArray[np.float64]:
        """Mid-range configuration ``(lower + upper) / 2``."""
        return 0.5 * (self._lower + self._upper)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, base={self.base!r}, tip={self.tip!r})"

    # ----------------------------------------------------------------- kinematics
    def check_q(self, q: ArrayLike, name: str = "q") -> NDArray[np.float64]:
        """Return ``q`` as a float64 vector of length ``nq`` or raise ``InvalidJointsError``."""
        try:
            arr = np.asarray(q, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidJointsError(f"{name}: expected {self.nq} real joint values, got "
                                     f"{type(q).__name__}") from None
        if arr.shape != (self.nq,):
            raise InvalidJointsError(f"{name}: expected {self.nq} joint values, got shape "
                                     f"{np.shape(q)}")
        if not np.all(np.isfinite(arr)):
            raise InvalidJointsError(f"{name}: contains NaN or infinite values")
        return arr

    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tip pose in the base frame, ``transform_tip_to_base`` (4×4), by Pinocchio."""
        qv = self.check_q(q)
        pin.framesForwardKinematics(self.model, self.data, qv)
        return self.data.oMf[self.tip_frame_id].homogeneous.copy()

    def joint_placements(self, q: ArrayLike) -> NDArray[np.float64]:
        """World (base-frame) placements of every joint frame, shape ``(nq, 4, 4)``.

        Entry ``i`` is the frame of joint ``i + 1`` after its rotation; its translation is a
        point on the joint axis (the elbow point for joint 4 of an S-R-S arm).
        """
        qv = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, qv)
        return np.stack([self.data.oMi[i].homogeneous for i in range(1, self.nq + 1)])

    def within_limits(self, q: ArrayLike, tol: float = 0.0) -> bool:
        """Whether ``lower − tol ≤ q ≤ upper + tol`` for every joint; a continuous joint only
        needs a finite angle."""
        return self.limit_violation(q) <= tol

    def limit_violation(self, q: ArrayLike) -> float:
        """Largest amount (rad, ≥ 0) by which ``q`` leaves its limits; ``inf`` if an entry is
        not finite. A continuous joint is never beyond its limits (any finite angle is valid)."""
        qv = np.asarray(q, dtype=np.float64)
        if not np.all(np.isfinite(qv)):
            return float("inf")
        excess = np.maximum(self._lower - qv, qv - self._upper)
        return float(max(0.0, np.max(np.where(self._continuous, 0.0, excess))))

    def into_limits(self, q: ArrayLike) -> NDArray[np.float64]:
        """``q`` (shape ``(nq,)`` or ``(n, nq)``) with every joint clipped to its limits, except
        continuous joints outside ``±continuous_range``, which are wrapped into (−π, π] (the
        same angle; a solver iterating on them may cross ±π)."""
        if not self._any_continuous:  # the common case, as cheap as np.clip
            return np.clip(q, self._lower, self._upper)
        qv = np.asarray(q, dtype=np.float64)
        clipped = np.clip(qv, self._lower, self._upper)
        wrapped = np.pi - np.mod(np.pi - qv, 2.0 * np.pi)  # in (−π, π]
        outside = (qv < self._lower) | (qv > self._upper)
        return np.where(self._continuous & outside, wrapped, clipped)

    def random_q(self, rng: np.random.Generator, n: int | None = None) -> NDArray[np.float64]:
        """Configurations drawn uniformly within the limits, shape ``(nq,)`` or ``(n, nq)``."""
        size = (self.nq,) if n is None else (n, self.nq)
        return rng.uniform(self._lower, self._upper, size=size)
