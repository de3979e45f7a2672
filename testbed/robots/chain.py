"""Extract the serial chain between two links of a URDF, as a kinematics-only URDF.

The result keeps the links and joints on the path ``base → tip`` (fixed joints included, so tool
transforms survive), drops everything else (meshes, other branches), and gives every link but
the root a small inertia so that simulators which need one (MuJoCo) can load the same text as
Pinocchio and KDL. Every number of the chain is parsed, checked and written back with 17
significant digits (exact round trip); joint axes are written normalised.

**Continuous joints.** A URDF ``continuous`` joint (a revolute joint without position limits)
becomes a ``revolute`` joint with limits ``[−continuous_range, +continuous_range]`` in the chain
URDF, so that Pinocchio, MuJoCo and KDL all see one angle per joint (``nq == nv``). With the
default ``continuous_range = π`` its angles are represented in (−π, π]; any ``<limit>`` the file
gives such a joint is ignored. :attr:`SerialChain.continuous` says which joints were continuous:
the harness (``Robot.limit_violation``, ``testbed.verify``) treats them as never beyond their
limits, since every finite angle is a valid angle of such a joint.

**Validation.** A file that cannot be read as a URDF is refused with a
:class:`~testbed.errors.RobotModelError` naming the joint or link and the reason: empty file,
text that is not UTF-8 (unless the XML declaration names another encoding), malformed XML
(expat's limit on entity amplification included), a root other than ``<robot>``, an unexpanded
xacro file, links or joints without names or with duplicate names, a joint without ``<parent>``
or ``<child>`` or naming an undeclared link, a link with two parent joints, a cycle of joints,
and, on the chain itself, an unsupported joint type, a mimic joint, non-numeric or non-finite
numbers in ``<origin>``, ``<axis>`` or ``<limit>``, an axis of zero length, a missing limit or
``lower > upper``, and more than :data:`MAX_MOVABLE_JOINTS` movable joints. The checks run in
two passes, each listing all its problems in one message: first the structure of the whole file
(names, parents and children, tree, cycles), then every joint of the chain (types and numbers);
reading errors (empty, encoding, XML, root) stop at once. Every check is linear in the size of
the file.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from testbed.errors import RobotModelError

MAX_MOVABLE_JOINTS = 64
"""Most movable (revolute or continuous) joints a chain may have. Pinocchio's model data grows
with the cube of the joint count (200 joints: 0.5 GB; 500 joints: 7.9 GB, issue 12); 64 joints
take about 20 MB (``docs/urdf_errors.md``)."""

_MOVABLE_TYPES = ("revolute", "continuous")
_ALLOWED_JOINT_TYPES = (*_MOVABLE_TYPES, "fixed")
_MAX_LISTED = 12  # problems listed in one message; the rest are counted
_XACRO_NAMESPACES = ("{http://www.ros.org/wiki/xacro}", "{http://ros.org/wiki/xacro}")
_ENCODING = re.compile(rb"""^\s*<\?xml[^>]*\bencoding\s*=\s*["']([A-Za-z0-9._-]+)["']""")


@dataclass(frozen=True)
class SerialChain:
    """A serial chain cut out of a URDF.

    Attributes:
        robot_name: the URDF's robot name.
        base: name of the first link of the chain (the base frame).
        tip: name of the last link (the tip frame).
        joint_names: names of the movable (revolute or continuous) joints from base to tip.
        urdf: kinematics-only URDF text of the chain, rooted at ``base``; continuous joints are
            written as revolute joints limited to ``±continuous_range``.
        continuous: per movable joint, base → tip, whether the file declared it ``continuous``.
        continuous_range: the half-range (rad) given to continuous joints (≥ π).
    """

    robot_name: str
    base: str
    tip: str
    joint_names: tuple[str, ...]
    urdf: str
    continuous: tuple[bool, ...] = ()
    continuous_range: float = math.pi


class _Problems:
    """Collects the problems of one validation pass and raises them together."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.items: list[str] = []

    def add(self, message: str) -> None:
        self.items.append(message)

    def raise_if_any(self) -> None:
        if not self.items:
            return
        listed = self.items[:_MAX_LISTED]
        more = len(self.items) - len(listed)
        count = f"{len(self.items)} problems: " if len(self.items) > 1 else ""
        tail = f"; and {more} more" if more else ""
        raise RobotModelError(f"URDF {self.label}: {count}{'; '.join(listed)}{tail}")


def _fail(label: str, message: str) -> RobotModelError:
    return RobotModelError(f"URDF {label}: {message}")


def _decode(data: bytes, label: str) -> str | bytes:
    """UTF-8 text of the file, or the raw bytes when the XML declaration or a UTF-16 byte-order
    mark names another encoding (expat then decodes them)."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        return data
    declared = _ENCODING.match(data)
    encoding = declared.group(1).decode("ascii").lower() if declared else "utf-8"
    if encoding.replace("_", "-") not in ("utf-8", "utf8"):
        return data
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise _fail(label, f"is not UTF-8 text (byte 0x{data[exc.start]:02X} at line {line}, "
                           f"column {column}); save it as UTF-8 or declare its encoding in "
                           "the XML declaration") from None


def _parse(source: str | Path) -> tuple[ET.Element, str]:
    """The ``<robot>`` element of a URDF path or text, and a label naming it in messages."""
    if isinstance(source, str) and source.lstrip().startswith("<"):
        label, text = "text", source
    else:
        label = str(source)
        try:
            data = Path(source).read_bytes()
        except OSError as exc:
            raise _fail(label, f"cannot be read ({exc.strerror or exc})") from None
        if not data.strip():
            raise _fail(label, "the file is empty")
        text = _decode(data, label)
    if not text.strip():
        raise _fail(label, "the text is empty")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise _fail(label, f"not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise _fail(label, f"the root element is <{root.tag}>, not <robot>")
    if any(el.tag.startswith(_XACRO_NAMESPACES) for el in root.iter()):
        raise _fail(label, "is a xacro file (it has xacro: elements); expand it first, e.g. "
                           "`xacro robot.urdf.xacro > robot.urdf`")
    return root, label


def _numbers(text: str | None, count: int, default: tuple[float, ...] | None,
             what: str, problems: _Problems) -> tuple[float, ...] | None:
    """``count`` finite floats from an attribute value, or ``None`` with a problem recorded."""
    if text is None:
        if default is None:
            problems.add(f"{what} is missing")
        return default
    parts = text.split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != count:
        expected = "a number" if count == 1 else f"{count} numbers"
        problems.add(f"{what} is {text!r}, expected {expected}")
        return None
    if not all(math.isfinite(v) for v in values):
        problems.add(f"{what} is {text!r}: not finite")
        return None
    return values


@dataclass
class _Joint:
    element: ET.Element
    name: str
    parent: str
    child: str


def _tree(root: ET.Element, problems: _Problems) -> tuple[list[str], dict[str, _Joint]]:
    """Link names and the parent joint of each link; structural problems of the whole file."""
    links: list[str] = []
    seen_links: dict[str, int] = {}
    for index, link in enumerate(root.findall("link"), 1):
        name = link.get("name")
        if not name:
            problems.add(f"<link> number {index} has no name")
            continue
        seen_links[name] = seen_links.get(name, 0) + 1
        if seen_links[name] == 1:
            links.append(name)
    for name, count in seen_links.items():
        if count > 1:
            problems.add(f"link name {name!r} is used by {count} links")

    parent_joint: dict[str, _Joint] = {}
    seen_joints: dict[str, int] = {}
    for index, element in enumerate(root.findall("joint"), 1):
        name = element.get("name")
        if not name:
            problems.add(f"<joint> number {index} has no name")
            name = f"<joint number {index}>"
        else:
            seen_joints[name] = seen_joints.get(name, 0) + 1
        ends = {}
        for tag in ("parent", "child"):
            el = element.find(tag)
            link = None if el is None else el.get("link")
            if not link:
                problems.add(f"joint {name!r} has no <{tag} link=\"...\"/>")
            elif link not in seen_links:
                problems.add(f"joint {name!r}: its {tag} link {link!r} is not declared as a "
                             "<link>")
                link = None
            ends[tag] = link
        if ends["parent"] is None or ends["child"] is None:
            continue
        if ends["parent"] == ends["child"]:
            problems.add(f"joint {name!r} connects link {ends['child']!r} to itself")
            continue
        joint = _Joint(element, name, ends["parent"], ends["child"])
        if joint.child in parent_joint:
            problems.add(f"link {joint.child!r} has two parent joints "
                         f"({parent_joint[joint.child].name!r} and {name!r}): the URDF is not a "
                         "tree, so no unique serial chain")
            continue
        parent_joint[joint.child] = joint
    for name, count in seen_joints.items():
        if count > 1:
            problems.add(f"joint name {name!r} is used by {count} joints")
    if not problems.items:
        _find_cycles(links, parent_joint, problems)
    return links, parent_joint


def _find_cycles(links: list[str], parent_joint: dict[str, _Joint], problems: _Problems) -> None:
    """Record every cycle of the parent relation (each link has at most one parent here), in
    one pass: a walk up from each link stops at a link already settled."""
    state: dict[str, int] = {}  # 1 = on the current walk, 2 = settled (leads to a root)
    for start in links:
        walk = []
        link: str | None = start
        while link is not None and state.get(link) is None:
            state[link] = 1
            walk.append(link)
            joint = parent_joint.get(link)
            link = joint.parent if joint is not None else None
        if link is not None and state[link] == 1:  # closed a loop on this walk
            downward = walk[walk.index(link):][::-1]  # each link's parent comes before it
            joints = ", ".join(repr(parent_joint[c].name) for c in downward)
            route = " → ".join(repr(c) for c in [parent_joint[downward[0]].parent, *downward])
            problems.add(f"joints {joints} form a cycle {route}")
        for visited in walk:
            state[visited] = 2


def _fmt(values: tuple[float, ...]) -> str:
    return " ".join(repr(float(v)) for v in values)


def _check_joint(joint: _Joint, problems: _Problems,
                 continuous_range: float) -> tuple[dict[str, dict[str, str]], bool]:
    """Validated attributes of the chain URDF's elements for one joint, and whether it is
    continuous. Problems are recorded, not raised."""
    element, name = joint.element, joint.name
    jtype = element.get("type")
    out: dict[str, dict[str, str]] = {}
    if jtype not in _ALLOWED_JOINT_TYPES:
        kind = "has no type" if jtype is None else f"is {jtype!r}"
        problems.add(f"joint {name!r} {kind}; only revolute, continuous and fixed joints are "
                     "supported")
        return out, False
    if element.find("mimic") is not None and jtype != "fixed":
        problems.add(f"joint {name!r} is a mimic joint; not supported")
    origin = element.find("origin")
    attrib = {} if origin is None else origin.attrib
    xyz = _numbers(attrib.get("xyz"), 3, (0.0, 0.0, 0.0), f"joint {name!r}: origin xyz", problems)
    rpy = _numbers(attrib.get("rpy"), 3, (0.0, 0.0, 0.0), f"joint {name!r}: origin rpy", problems)
    if xyz is not None and rpy is not None:
        out["origin"] = {"xyz": _fmt(xyz), "rpy": _fmt(rpy)}
    if jtype == "fixed":
        return out, False
    axis_el = element.find("axis")
    axis = _numbers(None if axis_el is None else axis_el.get("xyz"), 3, (1.0, 0.0, 0.0),
                    f"joint {name!r}: axis xyz", problems)  # URDF default axis: x
    if axis is not None:
        norm = math.sqrt(sum(v * v for v in axis))
        if norm <= 1e-12:
            problems.add(f"joint {name!r}: axis xyz {axis_el.get('xyz')!r} has zero length")
        else:
            unit = axis if abs(norm - 1.0) <= 1e-15 else tuple(v / norm for v in axis)
            out["axis"] = {"xyz": _fmt(unit)}
    limit = element.find("limit")
    limit_attrib = {} if limit is None else limit.attrib
    extras = {}
    for key in ("effort", "velocity"):  # required by urdfdom, unused by kinematics
        try:
            value = float(limit_attrib.get(key, "1"))
        except ValueError:
            value = 1.0
        extras[key] = repr(value if math.isfinite(value) and value >= 0 else 1.0)
    if jtype == "continuous":
        out["limit"] = {"lower": repr(-continuous_range), "upper": repr(continuous_range),
                        **extras}
        return out, True
    if limit is None:
        problems.add(f"revolute joint {name!r} has no <limit> (lower/upper); declare it "
                     "continuous if it has none")
        return out, False
    bounds = []
    for key in ("lower", "upper"):
        text = limit.get(key)
        if text is None:
            problems.add(f"revolute joint {name!r} has no {key} limit")
            continue
        value = _numbers(text, 1, None, f"joint {name!r}: limit {key}", problems)
        if value is not None:
            bounds.append(value[0])
    if len(bounds) == 2:
        if bounds[0] > bounds[1]:
            problems.add(f"joint {name!r}: lower limit {bounds[0]!r} > upper limit "
                         f"{bounds[1]!r}")
        else:
            out["limit"] = {"lower": repr(bounds[0]), "upper": repr(bounds[1]), **extras}
    return out, False


def extract_chain(
    source: str | Path, base: str | None = None, tip: str | None = None,
    continuous_range: float = math.pi,
) -> SerialChain:
    """Cut the chain ``base → tip`` out of the URDF ``source`` (a path or the XML text).

    ``base`` defaults to the URDF's root link, ``tip`` to its only leaf link. Continuous joints
    become revolute joints limited to ``±continuous_range`` (rad, finite and ≥ π so that every
    angle has a representative; default π: angles in (−π, π]). Raises
    :class:`RobotModelError` with every problem found (see the module docstring): a malformed
    file, a link with several parents, a cycle, an unknown name, ``tip`` not below ``base``, a
    joint on the path that is neither revolute, continuous nor fixed, a mimic joint, bad
    numbers or limits, no movable joint, or more than :data:`MAX_MOVABLE_JOINTS` of them.
    """
    try:
        half_range = float(continuous_range)
    except (TypeError, ValueError):
        half_range = math.nan
    if isinstance(continuous_range, bool) or not (math.isfinite(half_range)
                                                  and half_range >= math.pi):
        raise RobotModelError(f"continuous_range is {continuous_range!r}; expected a finite "
                              f"number ≥ π ({math.pi!r}) so that every angle is represented")
    continuous_range = half_range
    root, label = _parse(source)
    problems = _Problems(label)
    links, parent_joint = _tree(root, problems)
    problems.raise_if_any()

    if base is None:
        roots = [name for name in links if name not in parent_joint]
        if len(roots) != 1:
            raise _fail(label, f"has {len(roots)} root links {roots[:_MAX_LISTED]}; name the "
                               "base link")
        base = roots[0]
    if tip is None:
        has_child = {joint.parent for joint in parent_joint.values()}
        leaves = [name for name in links if name not in has_child]
        if len(leaves) != 1:
            raise _fail(label, f"has several leaf links {leaves[:_MAX_LISTED]}; name the tip "
                               "link")
        tip = leaves[0]
    known = set(links)
    for role, name in (("base", base), ("tip", tip)):
        if name not in known:
            raise _fail(label, f"{role} link {name!r} is not in the URDF; links are "
                               f"{links[:_MAX_LISTED]}{' ...' if len(links) > _MAX_LISTED else ''}")

    path: list[_Joint] = []
    link = tip
    while link != base:  # terminates: no cycles, so each step goes up towards a root
        if link not in parent_joint:
            raise _fail(label, f"tip link {tip!r} is not a descendant of base link {base!r}")
        path.append(parent_joint[link])
        link = parent_joint[link].parent
    path.reverse()
    movable = [j for j in path if j.element.get("type") in _MOVABLE_TYPES]
    if len(movable) > MAX_MOVABLE_JOINTS:
        raise _fail(label, f"the chain {base!r} → {tip!r} has {len(movable)} movable joints; "
                           f"at most {MAX_MOVABLE_JOINTS} are supported")
    if not movable and all(j.element.get("type") in _ALLOWED_JOINT_TYPES for j in path):
        raise _fail(label, f"the chain {base!r} → {tip!r} has no revolute or continuous joint")

    checked = [_check_joint(joint, problems, continuous_range) for joint in path]
    problems.raise_if_any()

    robot_name = root.get("name") or "robot"
    out = ET.Element("robot", name=robot_name)
    for name in [base] + [j.child for j in path]:
        link_el = ET.SubElement(out, "link", name=name)
        if name == base:  # the root is fixed; KDL (TRAC-IK) refuses an inertia on it
            continue
        inertial = ET.SubElement(link_el, "inertial")
        ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(inertial, "mass", value="0.1")
        ET.SubElement(
            inertial, "inertia", ixx="1e-4", ixy="0", ixz="0", iyy="1e-4", iyz="0", izz="1e-4"
        )
    continuous = []
    for joint, (elements, is_continuous) in zip(path, checked):
        jtype = joint.element.get("type")
        if jtype in _MOVABLE_TYPES:
            continuous.append(is_continuous)
        j_el = ET.SubElement(out, "joint", name=joint.name,
                             type="revolute" if jtype in _MOVABLE_TYPES else "fixed")
        ET.SubElement(j_el, "origin", elements["origin"])
        ET.SubElement(j_el, "parent", link=joint.parent)
        ET.SubElement(j_el, "child", link=joint.child)
        for tag in ("axis", "limit"):
            if tag in elements:
                ET.SubElement(j_el, tag, elements[tag])
    ET.indent(out)
    return SerialChain(
        robot_name=robot_name,
        base=base,
        tip=tip,
        joint_names=tuple(j.name for j in movable),
        urdf=ET.tostring(out, encoding="unicode"),
        continuous=tuple(continuous),
        continuous_range=continuous_range,
    )
