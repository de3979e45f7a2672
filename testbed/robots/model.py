"""The :class:`Robot`: a serial revolute chain with its Pinocchio model, limits and FK.

Frames: the *base* frame is the chain's first link, the *tip* frame its last link. ``fk(q)``
returns ``transform_tip_to_base`` (4×4, metres). Joint frames are whatever the URDF says; nothing
here assumes a DH convention.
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
        tip_frame_id: Pinocchio frame index of the tip link.
    """

    def __init__(self, name: str, chain: SerialChain) -> None:
        self.name = name
        self.chain = chain
        self.model = pin.buildModelFromXML(chain.urdf)
        self.data = self.model.createData()
        if self.model.nq != self.model.nv or self.model.nq != len(chain.joint_names):
            raise RobotModelError(f"{name}: joint count mismatch while building the model")
        if not self.model.existFrame(chain.tip):
            raise RobotModelError(f"{name}: tip frame {chain.tip!r} missing in the model")
        self.tip_frame_id = self.model.getFrameId(chain.tip)
        self._lower = np.array(self.model.lowerPositionLimit, dtype=np.float64)
        self._upper = np.array(self.model.upperPositionLimit, dtype=np.float64)
        self._lower.setflags(write=False)
        self._upper.setflags(write=False)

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
        """Whether ``lower − tol ≤ q ≤ upper + tol`` for every joint."""
        qv = np.asarray(q, dtype=np.float64)
        return bool(np.all(qv >= self._lower - tol) and np.all(qv <= self._upper + tol))

    def limit_violation(self, q: ArrayLike) -> float:
        """Largest amount (rad, ≥ 0) by which ``q`` leaves its limits."""
        qv = np.asarray(q, dtype=np.float64)
        return float(max(0.0, np.max(self._lower - qv), np.max(qv - self._upper)))

    def random_q(self, rng: np.random.Generator, n: int | None = None) -> NDArray[np.float64]:
        """Configurations drawn uniformly within the limits, shape ``(nq,)`` or ``(n, nq)``."""
        size = (self.nq,) if n is None else (n, self.nq)
        return rng.uniform(self._lower, self._upper, size=size)
