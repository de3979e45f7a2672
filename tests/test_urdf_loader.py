"""The URDF loader: every malformed file refused with a one-line reason naming the joint or link,
unusual but valid files loaded, and the vendor's NERO URDF loaded and compared with ``nero``."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from testbed import load_robot
from testbed.errors import RobotModelError
from testbed.poses import position_error, rotation_error
from testbed.robots import MAX_MOVABLE_JOINTS, extract_chain
from tests.malformed_urdfs import CASES, Case, arm, joint, links, long_chain, robot

DATA = Path(__file__).with_name("data")
VENDOR_NERO = DATA / "nero_description.urdf"


def _write(tmp_path: Path, case: Case) -> Path:
    path = tmp_path / f"{case.name}.urdf"
    if isinstance(case.content, bytes):
        path.write_bytes(case.content)
    else:
        path.write_text(case.content, encoding="utf-8")
    return path


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_malformed_urdf_is_refused_with_a_one_line_reason(case, tmp_path):
    path = _write(tmp_path, case)
    with pytest.raises(RobotModelError) as info:
        load_robot(path, case.base, case.tip, **case.options)
    message = str(info.value)
    assert "\n" not in message
    for words in case.expect:
        assert words in message, f"{words!r} missing from: {message}"
    if not case.options:  # a file's problem names the file
        assert str(path) in message


def test_every_problem_of_a_file_is_listed_once():
    text = arm(j1=joint("j1", "base", "l1", limit='<limit lower="nan" upper="1" effort="1" '
                                                  'velocity="1"/>'),
               j2=joint("j2", "l1", "l2", axis="0 0 0", origin='xyz="0 0 x"'))
    with pytest.raises(RobotModelError) as info:
        extract_chain(text)
    message = str(info.value)
    assert message.startswith("URDF text: 3 problems: ")
    assert message.count("joint 'j2'") == 2 and message.count("joint 'j1'") == 1


def test_many_problems_are_counted_not_all_printed():
    body = links("base", *(f"l{i}" for i in range(40))) + "".join(
        joint("j", "base", f"l{i}") for i in range(40))
    with pytest.raises(RobotModelError, match="joint name 'j' is used by 40 joints"):
        extract_chain(robot(body))


def test_cycle_does_not_hang():
    """Run in a child process so that a regression fails after minutes instead of hanging
    (the bound is generous: a loaded machine starts the interpreter slowly)."""
    case = next(c for c in CASES if c.name == "cycle")
    code = ("import sys; from testbed.robots import extract_chain\n"
            "from testbed.errors import RobotModelError\n"
            "from tests.malformed_urdfs import CASES\n"
            "case = next(c for c in CASES if c.name == 'cycle')\n"
            "try:\n    extract_chain(case.content, case.base, case.tip)\n"
            "except RobotModelError as exc:\n    print(exc)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600, cwd=Path(__file__).parents[1], check=True)
    assert "cycle" in out.stdout and case.tip == "c"


def test_long_chain_is_refused_in_bounded_memory():
    text = long_chain(500)
    tracemalloc.start()
    try:
        with pytest.raises(RobotModelError, match="at most 64"):
            extract_chain(text)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20e6  # bytes of Python allocations; loading it took 7.9 GB before the limit


def test_chain_at_the_limit_loads():
    robot_model = load_robot_text(long_chain(MAX_MOVABLE_JOINTS))
    assert robot_model.nq == MAX_MOVABLE_JOINTS


def load_robot_text(text: str, **kwargs):
    from testbed.robots import Robot

    chain = extract_chain(text, **kwargs)
    return Robot(chain.robot_name, chain)


def test_fixed_joint_named_like_its_link_loads():
    """Sawyer's URDF has a fixed joint and a link both named ``right_hand``: Pinocchio then has
    two frames of that name; the tip is the link's BODY frame."""
    text = arm(j3=joint("tip", "l2", "tip", kind="fixed", origin='xyz="0.1 0 0" rpy="0 0 0.5"'))
    model = load_robot_text(text)
    assert model.tip == "tip" and model.nq == 2
    pose = model.fk([0.0, 0.0])
    np.testing.assert_allclose(pose[:3, 3], [0.1, 0.0, 0.2], atol=1e-15)
    revolute_too = arm(j2=joint("l2", "l1", "l2"))  # a movable joint named like a link
    assert load_robot_text(revolute_too).joint_names == ("j1", "l2", "j3")


def test_axis_is_normalised_and_numbers_round_trip():
    text = arm(j1=joint("j1", "base", "l1", axis="0 0 2",
                        origin='xyz="0.1 0.2 0.30000000000000004" rpy="0.1 0.2 0.3"'))
    chain = extract_chain(text)
    assert 'xyz="0.0 0.0 1.0"' in chain.urdf
    assert 'xyz="0.1 0.2 0.30000000000000004" rpy="0.1 0.2 0.3"' in chain.urdf
    scaled, unit = load_robot_text(text), load_robot_text(arm())
    rng = np.random.default_rng(0)
    for q in scaled.random_q(rng, 20):
        moved = scaled.fk(q)
        # only joint 1's origin differs: compare the part after joint 1
        np.testing.assert_allclose(np.linalg.inv(scaled.joint_placements(q)[0]) @ moved,
                                   np.linalg.inv(unit.joint_placements(q)[0]) @ unit.fk(q),
                                   atol=1e-15)


def test_default_axis_is_x_and_missing_origin_is_identity():
    text = robot(links("base", "l1") + '<joint name="j" type="revolute"><parent link="base"/>'
                 '<child link="l1"/><limit lower="-1" upper="1"/></joint>')
    model = load_robot_text(text)  # effort/velocity absent: urdfdom needs them, so they are added
    np.testing.assert_allclose(model.fk([0.5])[:3, :3][1:, 1:],
                               [[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]],
                               atol=1e-15)


def test_other_declared_encoding_and_utf8_bom_are_read(tmp_path):
    latin = tmp_path / "latin.urdf"
    text = arm().replace('<?xml version="1.0"?>', '<?xml version="1.0" encoding="ISO-8859-1"?>')
    latin.write_bytes(text.replace('name="broken"', 'name="bras_\xe9"').encode("latin-1"))
    assert load_robot(latin).name == "bras_\xe9"
    bom = tmp_path / "bom.urdf"
    bom.write_bytes(b"\xef\xbb\xbf" + arm().encode())
    assert load_robot(bom).nq == 3


# ------------------------------------------------------------------ the vendor's NERO URDF
def test_vendor_nero_urdf_fixture_has_its_licence():
    licence = (DATA / "nero_description.LICENSE").read_text()
    assert licence.startswith("MIT License") and "aalicecc" in licence


def test_vendor_nero_urdf_loads_and_matches_builtin_nero():
    """The vendor file differs from the MDH table by its rounded π/2 and π (1.5707963,
    3.1415926, 3.1415926926) and one length (0.27001 m for 0.27 m): FK of ``link7`` agrees to
    1.0e-5 m and 2.2e-7 rad (measured over 100 000 random q: 1.0020e-5 m, 2.2086e-7 rad)."""
    vendor, builtin = load_robot(VENDOR_NERO), load_robot("nero")
    assert (vendor.base, vendor.tip, vendor.nq) == ("world", "link7", 7)
    assert vendor.joint_names == builtin.joint_names and not vendor.continuous.any()
    np.testing.assert_allclose(vendor.upper, [2.70526, 1.74, 2.75, 2.14, 2.75, 0.95, 1.5707963])
    assert np.all(vendor.lower >= builtin.lower) and np.all(vendor.upper <= builtin.upper)
    qs = vendor.random_q(np.random.default_rng(12), 2000)
    pos = np.array([position_error(vendor.fk(q), builtin.fk(q)) for q in qs])
    rot = np.array([rotation_error(vendor.fk(q), builtin.fk(q)) for q in qs])
    assert pos.max() <= 1.03e-5 and rot.max() <= 2.4e-7
    assert pos.min() >= 0.97e-5  # the 10 µm length difference shows at every q


def test_vendor_nero_with_exact_angles_is_the_builtin_nero(tmp_path):
    """Writing the vendor file's angles as exact ±π/2, ±π and its 0.27001 m as 0.27 m gives the
    built-in model to rounding: the loader reads the vendor's frames exactly."""
    def exact(match: re.Match) -> str:
        values = []
        for text in match.group(1).split():
            value = float(text)
            for angle in (math.pi / 2, math.pi):
                if abs(abs(value) - angle) < 1e-6:
                    value = math.copysign(angle, value)
            values.append(repr(value))
        return f'rpy="{" ".join(values)}"'

    text = re.sub(r'rpy="([^"]*)"', exact, VENDOR_NERO.read_text()).replace("-0.27001", "-0.27")
    path = tmp_path / "nero_exact.urdf"
    path.write_text(text)
    exact_model, builtin = load_robot(path), load_robot("nero")
    for q in builtin.random_q(np.random.default_rng(13), 500):
        assert np.abs(exact_model.fk(q) - builtin.fk(q)).max() <= 1e-14
