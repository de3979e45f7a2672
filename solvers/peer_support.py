"""Small helpers shared by the wrappers of third-party IK libraries (the ``peers`` extra).

- :func:`chain_urdf_file`: the robot's chain URDF written to a temporary file, for libraries
  that load a URDF from a path only (the file is removed afterwards).
- :func:`quiet_stdout`: silences C/C++ code that prints to file descriptors 1 and 2 while a
  peer is imported or a model loaded (pybullet's banner and importer warnings).
- :func:`check_library_model`: one forward-kinematics comparison at set-up, so that a library
  that read the URDF differently (another joint order, a dropped fixed joint) is refused with the
  reason instead of producing wrong answers.
- :func:`missing_module` / :func:`import_peer`: availability without importing (several peers
  take seconds to import), then the import when a solver is built.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from testbed.errors import SolverError, SolverUnavailableError
from testbed.robots import Robot


@contextlib.contextmanager
def chain_urdf_file(robot: Robot) -> Iterator[Path]:
    """The robot's kinematics-only chain URDF (``robot.chain.urdf``) as a temporary file."""
    with tempfile.TemporaryDirectory(prefix="ik-testbed-") as folder:
        path = Path(folder) / f"{robot.name}_chain.urdf"
        path.write_text(robot.chain.urdf)
        yield path


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Redirect file descriptors 1 and 2 to /dev/null for the duration (C-level prints such
    as pybullet's build banner and URDF importer warnings)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
    finally:
        for fd in saved:
            os.close(fd)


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
        with quiet_stdout():  # pybullet prints its build time on import
            return importlib.import_module(module)
    except ImportError as exc:
        raise SolverUnavailableError(f"package {pip_name} failed to import: {exc}") from exc
