"""A MuJoCo model of a :class:`~testbed.robots.Robot`, compiled from the same chain URDF as its
Pinocchio model, so both give the same forward kinematics (checked by the tests)."""

from __future__ import annotations

import mujoco

from testbed.robots.model import Robot

_COMPILER_TAG = (
    '<mujoco><compiler discardvisual="true" fusestatic="false" balanceinertia="true"/></mujoco>'
)


def mujoco_model(robot: Robot) -> mujoco.MjModel:
    """Compile the robot's kinematic chain in MuJoCo; the tip link is a body of the same name.

    Joints keep their URDF names and limits (radians); the base link is welded to the world.
    Continuous joints keep their range ``±continuous_range`` but are marked unlimited
    (``jnt_limited = 0``), so that limit constraints (mink's ``ConfigurationLimit``) leave them
    free to cross ±π.
    """
    urdf = robot.chain.urdf
    head, sep, tail = urdf.partition(">")  # after the opening <robot ...> tag
    model = mujoco.MjModel.from_xml_string(head + sep + _COMPILER_TAG + tail)
    if model.nq != robot.nq:
        raise RuntimeError(f"{robot.name}: MuJoCo model has nq={model.nq}, expected {robot.nq}")
    for name, continuous in zip(robot.joint_names, robot.continuous):
        if continuous:
            model.jnt_limited[model.joint(name).id] = 0
    return model
