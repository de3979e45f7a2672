"""Small helpers shared by the wrappers of third-party IK libraries (the ``peers`` extra).

- :func:`chain_urdf_file`: the robot's chain URDF written to a temporary file, for libraries
  that load a URDF from a path only (the file is removed afterwards).
- :func:`captured_setup_output`: what a peer prints (C/C++ code on file descriptors 1 and 2
  included) while it is imported or loads a model (pybullet's build banner and URDF importer
  warnings), captured by the base class's :class:`solvers.base.CapturedOutput` and kept in
  :data:`SETUP_OUTPUT` instead of reaching the terminal. What a peer prints while it solves is
  captured by the base class into ``result.info["stdout"]`` (``captures_stdout = True``).
- :func:`check_library_model`: one forward-kinematics comparison at set-up, so that a library
  that read the URDF differently (another joint order, a dropped fixed joint) is refused with the
  reason instead of producing wrong answers.
- :func:`check_library_limits`: the joint limits a library read must not be wider than the
  robot's, for the peers that hold their answers to their own copy of the limits.
- :func:`missing_module` / :func:`import_peer`: availability without importing (several peers
  take seconds to import), then the import when a solver is built.
- :func:`frames_named_like_tip`, :func:`base_named_world`: robot properties some libraries
  cannot handle, for their ``check_robot`` (a refusal with the reason when the solver is
  built, instead of an error on every solve).
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solvers.base import CapturedOutput
from testbed.errors import SolverError, SolverUnavailableError
from testbed.robots import Robot


@contextlib.contextmanager
def chain_urdf_file(robot: Robot) -> Iterator[Path]:
    """The robot's kinematics-only chain URDF (``robot.chain.urdf``) as a temporary file."""
    with tempfile.TemporaryDirectory(prefix="ik-testbed-") as folder:
        path = Path(folder) / f"{robot.name}_chain.urdf"
        path.write_text(robot.chain.urdf)
        yield path


SETUP_OUTPUT: dict[str, str] = {}
"""What each peer printed while it was imported or loaded a model, by the name given to
:func:`captured_setup_output` (the latest text of each; empty texts are not kept)."""


@contextlib.contextmanager
def captured_setup_output(what: str) -> Iterator[CapturedOutput]:
    """Capture stdout and stderr (file descriptors 1 and 2, :class:`solvers.base.
    CapturedOutput`) while a peer is imported or loads a model; the text is kept in
    ``SETUP_OUTPUT[what]``."""
    capture = CapturedOutput(stderr=True)
    try:
        with capture:
            yield capture
    finally:
        if capture.text:
            SETUP_OUTPUT[what] = capture.text


def check_library_model(name: str, robot: Robot, fk: Callable[[NDArray], NDArray],
                        tolerance: float = 1e-9) -> None:
    """Compare the library's forward kinematics ``fk(q) -> 4×4`` with the robot's at two
    configurations within the limits; raise :class:`SolverError` with the gap if they differ."""
    rng = np.random.default_rng(0)
    for q in (robot.neutral, robot.random_q(rng)):
        gap = float(np.abs(fk(q) - robot.fk(q)).max())
        if not gap <= tolerance:
            raise SolverError(f"{name}: the library's model of {robot.name} differs from the "
                              f"robot's (forward kinematics differ by {gap:.3g} > {tolerance:g}); "
                              f"refusing rather than giving wrong answers")


def check_library_limits(name: str, robot: Robot, lower: ArrayLike, upper: ArrayLike) -> None:
    """Raise :class:`SolverError` unless the joint limits a library read (``lower``,
    ``upper``, rad) lie within the robot's: a library that rejects answers beyond its own copy
    of the limits then never returns one beyond the robot's."""
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    if lower.shape != (robot.nq,) or upper.shape != (robot.nq,):
        raise SolverError(f"{name}: the library read joint limits of shape {lower.shape} for "
                          f"{robot.name}, which has {robot.nq} joints")
    wider = np.flatnonzero((lower < robot.lower) | (upper > robot.upper))
    if len(wider):
        j = int(wider[0])
        raise SolverError(f"{name}: the library's limits of {robot.joint_names[j]} of "
                          f"{robot.name}, [{float(lower[j])!r}, {float(upper[j])!r}], are wider "
                          f"than the robot's [{float(robot.lower[j])!r}, "
                          f"{float(robot.upper[j])!r}]; refusing rather than giving answers "
                          f"beyond them")


def missing_module(pip_name: str, module: str) -> str | None:
    """``skip()`` reason if ``module`` cannot be found, without importing it (some peers take
    seconds to import; they are imported when a solver is built, by :func:`import_peer`)."""
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError) as exc:
        return f"package {pip_name} not importable: {exc}"
    if found:
        return None
    return f"package {pip_name} not installed (pip install 'ik-testbed[peers]')"


def import_peer(pip_name: str, module: str) -> ModuleType:
    """Import a peer library; an import failure is a :class:`SolverUnavailableError`."""
    try:
        with captured_setup_output(f"import {module}"):  # pybullet prints its build time
            return importlib.import_module(module)
    except ImportError as exc:
        raise SolverUnavailableError(f"package {pip_name} failed to import: {exc}") from exc


def frames_named_like_tip(robot: Robot) -> list[str]:
    """Kinds of the Pinocchio frames that share the tip link's name (empty or one entry: the
    name is unique). A URDF whose fixed joint is named like its child link (Sawyer's
    ``right_hand``) gives a JOINT frame and a BODY frame of one name."""
    import pinocchio as pin

    kinds = {pin.FrameType.OP_FRAME: "operational frame", pin.FrameType.JOINT: "joint",
             pin.FrameType.FIXED_JOINT: "fixed joint", pin.FrameType.BODY: "link",
             pin.FrameType.SENSOR: "sensor"}
    return [kinds.get(f.type, str(f.type)) for f in robot.model.frames if f.name == robot.tip]


def check_tip_name_unique(name: str, robot: Robot) -> None:
    """:class:`SolverError` if frames other than the tip link share its name, for libraries
    that look frames up by name only (``name``: the solver)."""
    kinds = frames_named_like_tip(robot)
    if len(kinds) > 1:
        raise SolverError(f"{name} looks frames up by name, and {robot.name} has "
                          f"{len(kinds)} frames named {robot.tip!r} ({', '.join(kinds)}: a "
                          "joint is named like the tip link); rename the joint in the URDF or "
                          "choose another tip link")


def base_named_world(robot: Robot) -> bool:
    """Whether the chain's base link is named ``world`` (several libraries reserve the name
    for their own fixed world body)."""
    return robot.base == "world"
