"""Near-S-R-S test arms: a built-in S-R-S arm with one shoulder axis displaced.

:func:`displaced_shoulder_urdf` takes the URDF of the built-in ``iiwa14`` or ``nero`` and moves
the origin of ``joint2`` by ``offset`` metres along x of its parent link (``link1``, whose z is
axis 1). Axes 2 and 3 still meet, and every later axis moves with them, so axis 1 misses their
meeting point by exactly ``offset``: a shoulder like the one of a real iiwa14 description with
a 0.436 mm offset (issue 12). The files are written to a temporary directory by the tests and
by :mod:`tests.near_srs_table`; nothing is stored.
"""

from __future__ import annotations

import re
from pathlib import Path

from testbed import load_robot
from testbed.robots import Robot
from testbed.robots.catalog import ENTRIES


def displaced_shoulder_urdf(name: str, offset: float) -> str:
    """URDF text of built-in ``name`` with joint 2's origin moved by ``offset`` m along x."""
    text = ENTRIES[name].urdf_path().read_text()
    pattern = re.compile(r'(<joint name="joint2"[^>]*>\s*<origin xyz=")([^"]+)(")')
    match = pattern.search(text)
    if match is None:  # pragma: no cover - the built-in files have this form
        raise ValueError(f"{name}: no joint2 origin found")
    x, y, z = (float(v) for v in match.group(2).split())
    moved = f"{x + offset!r} {y!r} {z!r}"
    return text[:match.start(2)] + moved + text[match.end(2):]


def displaced_shoulder_robot(name: str, offset: float, folder: Path) -> Robot:
    """The arm of :func:`displaced_shoulder_urdf` loaded from a file in ``folder`` (its name
    is ``<name>_shoulder_<offset>``)."""
    path = Path(folder) / f"{name}_shoulder_{offset:g}.urdf"
    path.write_text(displaced_shoulder_urdf(name, offset))
    entry = ENTRIES[name]
    robot = load_robot(path, base=entry.base, tip=entry.tip)
    return robot
