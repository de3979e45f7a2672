"""Robot models: ``load_robot(name_or_urdf_path, base=None, tip=None) -> Robot``.

Built-in names are listed by :func:`robot_names`; any URDF path works too, with ``base`` and
``tip`` link names selecting a serial chain of revolute, continuous (and fixed) joints.
"""

from __future__ import annotations

import math
from pathlib import Path

from testbed.errors import RobotModelError
from testbed.robots.catalog import ENTRIES, RobotEntry, example_robot_data_dir
from testbed.robots.chain import MAX_MOVABLE_JOINTS, SerialChain, extract_chain
from testbed.robots.model import Robot

__all__ = [
    "MAX_MOVABLE_JOINTS",
    "Robot",
    "RobotEntry",
    "SerialChain",
    "example_robot_data_dir",
    "extract_chain",
    "load_robot",
    "robot_names",
]


def robot_names() -> list[str]:
    """Names of the built-in robots."""
    return list(ENTRIES)


def load_robot(name_or_urdf_path: str | Path, base: str | None = None,
               tip: str | None = None, continuous_range: float = math.pi,
               name: str | None = None) -> Robot:
    """Load a built-in robot by name, or the chain ``base → tip`` of a URDF file.

    For a built-in name, ``base`` and ``tip`` override the catalogue's links. For a path, they
    default to the URDF's root and only leaf. Continuous joints become revolute joints limited
    to ``±continuous_range`` (rad, ≥ π): their angles are represented in that range, by default
    (−π, π]; ``Robot.continuous`` marks them, and the limits never bind them (any finite angle
    is valid, see :class:`Robot`). ``name`` names the robot (default: the built-in name or the
    URDF's robot name). Raises :class:`RobotModelError` with the reason (unknown
    name, missing or malformed file, no unique serial chain, unsupported joint type, more than
    :data:`MAX_MOVABLE_JOINTS` movable joints; see :mod:`testbed.robots.chain`).
    """
    key = str(name_or_urdf_path)
    if key in ENTRIES:
        entry = ENTRIES[key]
        chain = extract_chain(entry.urdf_path(), base or entry.base, tip or entry.tip,
                              continuous_range)
        return Robot(name or entry.name, chain)
    path = Path(key).expanduser()
    try:
        is_file = path.is_file()
    except (OSError, ValueError):  # a name too long for a path, an embedded NUL byte
        is_file = False
    if not is_file:
        raise RobotModelError(
            f"unknown robot {key!r}: not a built-in name ({', '.join(ENTRIES)}) nor a URDF file"
        )
    chain = extract_chain(path, base, tip, continuous_range)
    return Robot(name or chain.robot_name, chain)
