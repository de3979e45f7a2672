"""Malformed URDF files, one per defect, with the words their refusal must contain.

Used by ``tests/test_urdf_loader.py`` (each is refused with a one-line ``RobotModelError``) and
by ``tests/urdf_error_table.py`` (which writes ``docs/urdf_errors.md``: message, time, memory).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

_DATA = Path(__file__).with_name("data")

LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'


def joint(name: str, parent: str | None, child: str | None, kind: str = "revolute",
          axis: str = "0 0 1", limit: str = LIMIT, origin: str = 'xyz="0 0 0.1" rpy="0 0 0"',
          extra: str = "") -> str:
    """One ``<joint>`` element; ``None`` leaves out ``<parent>`` or ``<child>``."""
    parts = [f'<joint name="{name}" type="{kind}">', f"<origin {origin}/>"]
    if parent is not None:
        parts.append(f'<parent link="{parent}"/>')
    if child is not None:
        parts.append(f'<child link="{child}"/>')
    if kind != "fixed":
        parts += [f'<axis xyz="{axis}"/>', limit]
    parts += [extra, "</joint>"]
    return "".join(parts)


def links(*names: str) -> str:
    return "".join(f'<link name="{n}"/>' for n in names)


def robot(body: str, name: str = "broken") -> str:
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n{body}\n</robot>\n'


def arm(**changes: str) -> str:
    """A valid 3-joint arm ``base → l1 → l2 → tip``; ``changes`` replaces joints by name."""
    joints = {
        "j1": joint("j1", "base", "l1"),
        "j2": joint("j2", "l1", "l2"),
        "j3": joint("j3", "l2", "tip"),
    }
    joints.update(changes)
    return robot(links("base", "l1", "l2", "tip") + "".join(joints.values()))


def long_chain(n: int) -> str:
    """A valid serial chain of ``n`` revolute joints ``l0 → … → l{n}``."""
    body = links(*(f"l{i}" for i in range(n + 1)))
    body += "".join(joint(f"j{i}", f"l{i}", f"l{i + 1}", origin='xyz="0 0 0.01"')
                    for i in range(n))
    return robot(body, "long")


def entity_bomb() -> str:
    """The "billion laughs" document: ten levels of ten-fold entity expansion."""
    entities = '<!ENTITY e0 "lol">' + "".join(
        f'<!ENTITY e{i} "{f"&e{i - 1};" * 10}">' for i in range(1, 10))
    return (f'<?xml version="1.0"?>\n<!DOCTYPE robot [{entities}]>\n'
            f'<robot name="&e9;">{links("base")}</robot>\n')


@dataclass(frozen=True)
class Case:
    """One malformed file: ``content`` is written to disk (bytes as they are, text as UTF-8)."""

    name: str
    what: str
    content: str | bytes
    expect: tuple[str, ...]  # substrings of the message (case-sensitive)
    base: str | None = None
    tip: str | None = None
    options: dict = field(default_factory=dict)


CASES: tuple[Case, ...] = (
    Case("empty_file", "a file of zero bytes", b"", ("empty",)),
    Case("whitespace_only", "blank lines only", b"\n  \n", ("empty",)),
    Case("not_utf8", "Latin-1 bytes, no encoding declared",
         robot(links("bras_\xe9paule")).encode("latin-1"), ("not UTF-8", "0xE9", "line 3")),
    Case("not_xml", "a tag left open", "<robot name='x'><link name='a'></robot>",
         ("not well-formed XML",)),
    Case("entity_bomb", "10^9-fold entity expansion (billion laughs)", entity_bomb(),
         ("not well-formed XML", "amplification")),
    Case("root_not_robot", "an SDF file", "<sdf version='1.6'><model name='m'/></sdf>",
         ("root element is <sdf>", "not <robot>")),
    Case("xacro_unexpanded", "a xacro file given as URDF",
         '<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro">'
         '<xacro:property name="l" value="0.3"/><link name="a"/></robot>', ("xacro",)),
    Case("link_without_name", "a <link> with no name",
         robot(links("base", "l1") + "<link/>" + joint("j1", "base", "l1")), ("<link> number 3",)),
    Case("duplicate_link", "two links named l1",
         robot(links("base", "l1", "l1") + joint("j1", "base", "l1")), ("link name 'l1'",)),
    Case("duplicate_joint", "two joints named j1",
         robot(links("base", "l1", "l2") + joint("j1", "base", "l1") + joint("j1", "l1", "l2")),
         ("joint name 'j1'",)),
    Case("joint_without_parent_child", "a joint with neither <parent> nor <child>",
         arm(j2=joint("j2", None, None)),
         ("joint 'j2' has no <parent", "joint 'j2' has no <child")),
    Case("undeclared_link", "a joint's child is not a <link>",
         arm(j3=joint("j3", "l2", "tool")), ("child link 'tool' is not declared",)),
    Case("self_loop", "a joint from a link to itself",
         arm(j2=joint("j2", "l1", "l1")), ("connects link 'l1' to itself",)),
    Case("two_parents", "a link with two parent joints",
         arm(j3=joint("j3", "l1", "l2")), ("two parent joints", "'l2'")),
    Case("cycle", "joints b → c and c → b beside a valid arm",
         robot(links("base", "l1", "b", "c") + joint("j1", "base", "l1") + joint("jbc", "b", "c")
               + joint("jcb", "c", "b")),
         ("joints 'jbc', 'jcb' form a cycle 'b' → 'c' → 'b'",), base="base", tip="c"),
    Case("cycle_3", "a 3-link cycle a → b → c → a, no root",
         robot(links("a", "b", "c") + joint("ja", "a", "b") + joint("jb", "b", "c")
               + joint("jc", "c", "a")), ("cycle",)),
    Case("unknown_tip", "tip link not in the file", arm(), ("tip link 'hand' is not in the URDF",),
         tip="hand"),
    Case("tip_not_below_base", "tip is not a descendant of base", arm(),
         ("not a descendant",), base="l2", tip="l1"),
    Case("no_movable_joint", "base and tip joined by fixed joints only",
         robot(links("base", "tool") + joint("f", "base", "tool", kind="fixed")),
         ("no revolute or continuous joint",)),
    Case("prismatic", "a prismatic joint on the chain",
         arm(j2=joint("j2", "l1", "l2", "prismatic")),
         ("'j2' is 'prismatic'",)),
    Case("no_type", "a joint without a type attribute",
         arm(j2=joint("j2", "l1", "l2").replace(' type="revolute"', "")), ("'j2' has no type",)),
    Case("mimic", "a mimic joint", arm(j3=joint("j3", "l2", "tip", extra='<mimic joint="j2"/>')),
         ("mimic",)),
    Case("nan_limit", "lower limit NaN", arm(j2=joint("j2", "l1", "l2", limit=LIMIT.replace(
        'lower="-1"', 'lower="nan"'))), ("'j2': limit lower is 'nan': not finite",)),
    Case("inf_limit", "upper limit 1e999 (infinite)", arm(j2=joint("j2", "l1", "l2", limit=LIMIT
         .replace('upper="1"', 'upper="1e999"'))), ("limit upper is '1e999': not finite",)),
    Case("lower_above_upper", "lower 2 > upper 1", arm(j1=joint("j1", "base", "l1", limit=LIMIT
         .replace('"-1"', '"2"'))), ("'j1': lower limit 2.0 > upper limit 1.0",)),
    Case("missing_limit", "a revolute joint without <limit>",
         arm(j3=joint("j3", "l2", "tip", limit="")), ("'j3' has no <limit>", "continuous")),
    Case("non_numeric_limit", "lower limit 'low'", arm(j3=joint("j3", "l2", "tip", limit=LIMIT
         .replace('"-1"', '"low"'))), ("limit lower is 'low', expected a number",)),
    Case("zero_axis", "axis xyz 0 0 0", arm(j2=joint("j2", "l1", "l2", axis="0 0 0")),
         ("'j2': axis xyz '0 0 0' has zero length",)),
    Case("non_numeric_origin", 'origin xyz "a b c"',
         arm(j1=joint("j1", "base", "l1", origin='xyz="a b c"')),
         ("'j1': origin xyz is 'a b c', expected 3 numbers",)),
    Case("short_rpy", "origin rpy with two numbers",
         arm(j3=joint("j3", "l2", "tip", origin='xyz="0 0 0" rpy="0 1.5"')),
         ("'j3': origin rpy is '0 1.5', expected 3 numbers",)),
    Case("several_problems", "NaN limit, zero axis and lower > upper on three joints",
         arm(j1=joint("j1", "base", "l1", limit=LIMIT.replace('"-1"', '"nan"')),
             j2=joint("j2", "l1", "l2", axis="0 0 0"),
             j3=joint("j3", "l2", "tip", limit=LIMIT.replace('"-1"', '"3"'))),
         ("3 problems", "'j1'", "'j2'", "'j3'")),
    Case("chain_500_joints", "a serial chain of 500 revolute joints", long_chain(500),
         ("500 movable joints", "at most 64")),
    Case("continuous_range_too_small", "continuous_range = 3 (< π) asked for", arm(),
         ("continuous_range is 3.0",), options={"continuous_range": 3.0}),
)


def _sawyer_like() -> str:
    """A fixed joint and its child link share a name, as Sawyer's ``right_hand``."""
    return arm(j3=joint("tip", "l2", "tip", kind="fixed"))


# Valid files that stress the loader; they must load (the table shows their cost too).
ACCEPTED: tuple[Case, ...] = (
    Case("fixed_joint_named_like_link", "fixed joint and tip link both named 'tip' (Sawyer)",
         _sawyer_like(), ()),
    Case("chain_64_joints", "a serial chain of 64 revolute joints (the limit)",
         long_chain(64), ()),
    Case("continuous_joints", "Kinova-Gen3-like arm, joints 1, 3, 5, 7 continuous",
         (_DATA / "gen3_like.urdf").read_text(), ()),
    Case("vendor_nero", "the vendor's NERO URDF (meshes, inertias, rounded angles)",
         (_DATA / "nero_description.urdf").read_text(), ()),
)
