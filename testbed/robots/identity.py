"""Robot identity within a run: every robot of a config gets a unique id, and the run stores
what it was built from.

A config names each robot by a built-in name, a URDF path, or a table (``urdf`` or
``builtin``, with ``name``, ``base``, ``tip``, ``axis_tolerance``). :func:`assign_ids` turns
those entries into :class:`RobotRef` s with ids unique within the run:

1. a ``name`` given in the config is the id;
2. otherwise a built-in robot's id is its name and a URDF file's id is its file stem;
3. automatic ids that collide are told apart: a URDF's id gets its folder's name in front
   (``kuka/robot.urdf`` → ``kuka-robot``), then, if still equal, its tip link behind
   (``robot-right_hand``);
4. ids that still collide, a given name that collides with another id, and one robot listed
   twice (same file, base and tip) are refused, naming both entries.

Ids are file-name safe (letters, digits, ``._-``): they name shards, figures and the copies of
the URDF files a run keeps in ``DIR/robots/<id>.urdf``. The copy, its sha256 and the chain's
links (:func:`robot_record`) are what ``verify``, ``report``, ``compare`` and ``--resume`` read
back (:func:`load_run_robot`), so they work from any directory and notice a changed file.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from testbed.errors import RobotIdentityError, RobotModelError
from testbed.robots.catalog import ENTRIES
from testbed.robots.chain import extract_chain
from testbed.robots.model import Robot

ROBOTS_DIR = "robots"
"""Folder of a run directory holding the copy of every robot's URDF file."""
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True)
class RobotRef:
    """One robot of a run.

    Attributes:
        id: unique within the run (module docstring); the ``robot`` column of its rows.
        entry: how the config names it (a built-in name or the URDF path as written).
        index: position in the config's ``robots`` list.
        builtin: the built-in robot's name, or None for a URDF file.
        path: absolute path of the URDF file (a built-in's catalogue file).
        base, tip: links given in the config (None: the catalogue's, or the file's root and
            only leaf).
        axis_tolerance: S-R-S tolerance given for this robot (None: each solver's default);
            the runner passes it to every solver variant with an ``axis_tolerance`` option
            that the variant does not set itself.
        named: whether ``id`` was given in the config.
    """

    id: str
    entry: str
    index: int
    builtin: str | None
    path: str
    base: str | None = None
    tip: str | None = None
    axis_tolerance: float | None = None
    named: bool = False

    @property
    def label(self) -> str:
        """``robots[i]`` and the entry, for messages."""
        return f"robots[{self.index}] ({self.entry!r})"

    def read_bytes(self) -> bytes:
        """The URDF file's bytes (:class:`RobotModelError` naming the entry if unreadable)."""
        try:
            return Path(self.path).read_bytes()
        except OSError as exc:
            raise RobotModelError(f"{self.label}: cannot read {self.path} "
                                  f"({exc.strerror or exc})") from None

    def links(self) -> tuple[str | None, str | None]:
        """(base, tip) to cut the chain with: the given ones, else a built-in's catalogue
        links (None: the URDF's root and only leaf)."""
        if self.builtin is not None:
            entry = ENTRIES[self.builtin]
            return self.base or entry.base, self.tip or entry.tip
        return self.base, self.tip


def sha256_hex(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def safe_name(text: str) -> str:
    """``text`` as a file-name safe id: runs of other characters become ``_``, at most 100
    characters, starting with a letter or digit."""
    out = _UNSAFE.sub("_", text).strip("._-") or "robot"
    return out[:100]


def _collisions(ids: list[str]) -> dict[str, list[int]]:
    seen: dict[str, list[int]] = {}
    for i, rid in enumerate(ids):
        seen.setdefault(rid, []).append(i)
    return {k: v for k, v in seen.items() if len(v) > 1}


def assign_ids(refs: list[RobotRef]) -> list[RobotRef]:
    """The refs with unique ids (module docstring rules 2-4); :class:`RobotIdentityError`
    naming both entries when two robots cannot be told apart."""
    for a, b in ((a, b) for i, a in enumerate(refs) for b in refs[i + 1:]):
        if (a.builtin, Path(a.path), a.links()) == (b.builtin, Path(b.path), b.links()):
            raise RobotIdentityError(f"{a.label} and {b.label} are the same robot (same file, "
                                     "base and tip) listed twice")
    ids = [r.id for r in refs]
    for step in ("folder", "tip"):
        for where in _collisions(ids).values():
            changed = {i: _told_apart(refs[i], ids[i], step) for i in where
                       if not refs[i].named and not (refs[i].builtin and step == "folder")}
            after = [changed.get(i, ids[i]) for i in where]
            if len(set(after)) > len({ids[i] for i in where}):  # only if it tells them apart
                for i, new in changed.items():
                    ids[i] = new
    clashes = _collisions(ids)
    if clashes:
        rid, where = next(iter(clashes.items()))
        first, second = refs[where[0]], refs[where[1]]
        raise RobotIdentityError(
            f"{first.label} and {second.label} have the same robot id {rid!r}; give one a "
            "name, e.g. { urdf = \"...\", name = \"other\" }")
    return [replace(r, id=i) for r, i in zip(refs, ids)]


def _told_apart(ref: RobotRef, rid: str, step: str) -> str:
    """``rid`` with the file's folder in front (``step`` "folder") or its tip link behind."""
    if step == "folder":
        folder = Path(ref.path).parent.name
        return safe_name(f"{folder}-{rid}") if folder else rid
    return safe_name(f"{rid}-{ref.links()[1] or 'tip'}")


def make_ref(index: int, entry: str, *, builtin: str | None = None, urdf: str | Path | None
             = None, name: str | None = None, base: str | None = None, tip: str | None = None,
             axis_tolerance: float | None = None) -> RobotRef:
    """A :class:`RobotRef` with its automatic id (rule 2; :func:`assign_ids` makes ids
    unique). ``urdf`` must be an absolute path or relative to the working directory."""
    if builtin is not None:
        if builtin not in ENTRIES:
            raise RobotModelError(f"robots[{index}]: unknown built-in robot {builtin!r}; "
                                  f"built-in: {', '.join(ENTRIES)}")
        path = str(ENTRIES[builtin].urdf_path())
        auto = builtin
    else:
        path = str(Path(str(urdf)).expanduser().resolve())
        auto = safe_name(Path(path).stem)
    return RobotRef(id=name or auto, entry=entry, index=index, builtin=builtin, path=path,
                    base=base, tip=tip, axis_tolerance=axis_tolerance, named=name is not None)


def load_ref(ref: RobotRef, data: bytes | None = None,
             continuous_range: float = math.pi) -> Robot:
    """The robot of ``ref`` named by its id, built from ``data`` (the URDF's bytes, e.g. the
    copy a run stored) or, when None, from its file."""
    base, tip = ref.links()
    source: Any = ref.path
    if data is not None:
        source = _text(data, ref)
    chain = extract_chain(source, base, tip, continuous_range)
    robot = Robot(ref.id, chain)
    robot.axis_tolerance = ref.axis_tolerance
    return robot


def _text(data: bytes, ref: RobotRef) -> str:
    """URDF bytes as the XML text :func:`extract_chain` parses."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise RobotModelError(f"{ref.label}: the URDF is not UTF-8 text") from None
    if not text.lstrip().startswith("<"):
        raise RobotModelError(f"{ref.label}: the URDF does not start with an XML element")
    return text


def robot_record(ref: RobotRef, robot: Robot, sha256: str) -> dict[str, Any]:
    """What a run stores about one robot (``metadata.json`` → ``robots`` → id)."""
    return {"id": ref.id, "entry": ref.entry, "builtin": ref.builtin, "path": ref.path,
            "base": robot.base, "tip": robot.tip, "axis_tolerance": ref.axis_tolerance,
            "sha256": sha256, "copy": f"{ROBOTS_DIR}/{ref.id}.urdf", "nq": robot.nq,
            "joint_names": list(robot.joint_names), "urdf_robot_name": robot.chain.robot_name}


def ref_of_record(record: dict[str, Any]) -> RobotRef:
    """The :class:`RobotRef` a stored record describes (its chain's links given explicitly)."""
    return RobotRef(id=record["id"], entry=record.get("entry", record["id"]), index=0,
                    builtin=None, path=record.get("path") or "", base=record.get("base"),
                    tip=record.get("tip"), axis_tolerance=record.get("axis_tolerance"),
                    named=True)


def load_run_robot(run_dir: str | Path, record: dict[str, Any]) -> tuple[Robot, str | None]:
    """(robot, note) of one robot of a run, built from the URDF copy the run stored (checked
    against the stored sha256). ``note`` says whether the original file has changed since the
    run (None when it is unchanged or cannot be read here)."""
    copy = Path(run_dir) / record["copy"]
    try:
        data = copy.read_bytes()
    except OSError as exc:
        raise RobotIdentityError(f"robot {record['id']!r}: the run's copy {copy} cannot be read "
                                 f"({exc.strerror or exc})") from None
    if sha256_hex(data) != record["sha256"]:
        raise RobotIdentityError(f"robot {record['id']!r}: the run's copy {copy} does not match "
                                 f"the sha256 recorded for it ({record['sha256'][:16]}); the "
                                 "run directory was altered")
    robot = load_ref(ref_of_record(record), data)
    return robot, changed_note(record)


def changed_note(record: dict[str, Any]) -> str | None:
    """A sentence if the robot's original file now differs from the run's copy (None if it is
    the same or cannot be read here)."""
    try:
        now = sha256_hex(Path(record.get("path") or "").read_bytes())
    except (OSError, ValueError):
        return None
    if now == record["sha256"]:
        return None
    return (f"robot {record['id']!r}: {record['path']} has changed since the run (sha256 "
            f"{record['sha256'][:12]} → {now[:12]}); the run's own copy was used")
