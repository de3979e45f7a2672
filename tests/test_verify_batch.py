"""``testbed.verify_batch.verify_rows`` against ``testbed.verify.verify`` row by row."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from testbed import load_robot
from testbed.robots import robot_names
from testbed.verify import TOLERANCES, Tolerance, verify
from testbed.verify_batch import (
    LIMIT_EXCEEDED,
    NO_SOLUTION,
    OK,
    POSE_ERROR,
    Q_MALFORMED,
    TARGET_DEFECT,
    fk_rows,
    main,
    reason_texts,
    verify_rows,
)

from .continuous_arms import path as continuous_path
from .odd_urdf import odd_srs_urdf

WIDE_TWIST = Tolerance("wide_twist", position=np.inf, rotation=np.inf, twist=4.0)
"""A twist bound every rotation angle passes, so that log6 runs on every row (near π too)."""


@pytest.fixture(scope="module")
def odd_robot(tmp_path_factory):
    text, _, _ = odd_srs_urdf()
    path = tmp_path_factory.mktemp("urdf") / "odd_srs.urdf"
    path.write_text(text)
    return load_robot(path, base="odd_base", tip="tool")


ROBOTS = [*robot_names(), "gen3_like", "odd"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request, odd_robot):
    if request.param == "odd":
        return odd_robot
    if request.param == "gen3_like":
        return load_robot(continuous_path("gen3_like"))
    return load_robot(request.param)


def _rotated(pose, axis, angle):
    out = pose.copy()
    out[:3, :3] = pose[:3, :3] @ pin.exp3(np.asarray(axis, dtype=float) * angle)
    return out


def _rows(robot, seed=0):
    """(targets, qs, expected reason code or None where not fixed) covering every branch."""
    rng = np.random.default_rng(seed)
    nq = robot.nq
    q = robot.random_q(rng, 40)
    fk = np.stack([robot.fk(v) for v in q])
    targets, qs, codes = [], [], []

    def add(t, v, code=None):
        targets.append(t)
        qs.append(v)
        codes.append(code)

    for i in range(10):  # exact answers
        add(fk[i], q[i], OK)
    for i, scale in zip(range(10, 20), [1e-9, 1e-8, 1e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 1e-3,
                                        1e-2]):
        add(fk[i], q[i] + rng.normal(scale=scale, size=nq))  # perturbed: either side of tols
    for i in range(20, 25):
        add(fk[i], q[i + 5], POSE_ERROR)  # another configuration's pose
    for i in range(25, 28):  # a tiny translation error alone, a tiny rotation alone
        shifted = fk[i].copy()
        shifted[:3, 3] += rng.normal(scale=3e-6, size=3)
        add(shifted, q[i])
        add(_rotated(fk[i], rng.normal(size=3) / np.sqrt(3), 2e-5), q[i])
    for i in range(28, 31):  # rotations near π (log3's special branch) and exactly π
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        add(_rotated(fk[i], axis, np.pi - 1e-4), q[i], POSE_ERROR)
        add(_rotated(fk[i], axis, np.pi), q[i], POSE_ERROR)
    beyond = robot.upper + 0.05
    add(robot.fk(beyond), beyond,
        OK if robot.continuous.all() else LIMIT_EXCEEDED)
    below = robot.lower - 1e-6
    add(robot.fk(below), below, None)
    wrapped = q[31] + 2 * np.pi * robot.continuous  # continuous joints: any finite angle
    add(robot.fk(wrapped), wrapped, OK)
    add(fk[32], np.full(nq, np.nan), NO_SOLUTION)
    partial = q[32].copy()
    partial[nq // 2] = np.nan
    add(fk[32], partial, Q_MALFORMED)
    infinite = q[32].copy()
    infinite[0] = np.inf
    add(fk[32], infinite, Q_MALFORMED)
    # targets breaking the contract, each with a good, a missing and a malformed answer
    bad = []
    t = fk[33].copy()
    t[1, 2] = np.nan
    bad.append(t)
    t = fk[33].copy()
    t[0, 3] = np.inf
    bad.append(t)
    t = fk[33].copy()
    t[3, 0] = 1e-12
    bad.append(t)
    t = fk[33].copy()
    t[:3, :3] *= 1.001
    bad.append(t)
    t = fk[33].copy()
    t[:3, 0] *= -1.0
    bad.append(t)
    t = fk[33].copy()
    t[2, 3] = 2e9
    bad.append(t)
    t = fk[33].copy()
    t[:3, :3] *= 1e200
    bad.append(t)
    for t in bad:
        add(t, q[33], TARGET_DEFECT)
        add(t, np.full(nq, np.nan), TARGET_DEFECT)
        add(t, partial, TARGET_DEFECT)
    return np.array(targets), np.array(qs), codes


def _numbers(text):
    return [float(w) for w in text.split() if w[0].isdigit() or w in ("inf", "nan")]


def _check_equal(robot, targets, qs, tol):
    columns = verify_rows(robot, targets, qs, tol)
    verdicts = [verify(robot, t, None if np.isnan(v).all() else v, tol)
                for t, v in zip(targets, qs)]
    for key in ("verified", "position_error", "rotation_error", "limit_violation",
                "reason_code"):
        assert columns[key].shape == (len(targets),), key
    assert columns["verified"].tolist() == [v.success for v in verdicts]
    texts = reason_texts(columns, targets, tol)
    for text, verdict, code in zip(texts, verdicts, columns["reason_code"]):
        if code != POSE_ERROR:
            assert text == verdict.reason
        else:  # the numbers of the text agree to the FK's rounding (0 may print as 6.9e-17)
            got, want = _numbers(text), _numbers(verdict.reason)
            name = tol if isinstance(tol, str) else tol.name
            assert text.startswith("pose error ") and verdict.reason.startswith("pose error ")
            assert text.endswith(f"beyond tolerance {name!r}")
            np.testing.assert_allclose(got, want, rtol=5e-3, atol=1e-15)
    for key in ("position_error", "rotation_error", "limit_violation"):
        expected = np.array([getattr(v, key) for v in verdicts])
        got = columns[key]
        finite = np.isfinite(expected)
        assert np.array_equal(np.isfinite(got), finite), key
        assert np.array_equal(got[~finite], expected[~finite], equal_nan=True), key
        np.testing.assert_allclose(got[finite], expected[finite], rtol=1e-12, atol=1e-15,
                                   err_msg=key)
    assert np.array_equal(columns["limit_violation"],
                          [v.limit_violation for v in verdicts])  # same arithmetic: exact
    return columns


@pytest.mark.parametrize("tol", [*TOLERANCES, WIDE_TWIST], ids=lambda t: getattr(t, "name", t))
def test_columns_equal_verify_on_every_row(robot, tol):
    targets, qs, codes = _rows(robot)
    columns = _check_equal(robot, targets, qs, tol)
    if tol == "default":  # the rows meant to hit each branch do
        for i, code in enumerate(codes):
            if code is not None:
                assert columns["reason_code"][i] == code, i
        assert columns["verified"].sum() >= 10


def test_random_rows_equal_verify(robot):
    """Many random rows: answers near their targets at every scale of error."""
    rng = np.random.default_rng(1)
    q = robot.random_q(rng, 300)
    targets = fk_rows(robot, q)
    noisy = q + rng.normal(size=q.shape) * 10.0 ** rng.uniform(-9, -3, (300, 1))
    for tol in ("default", "trac_ik", "loose"):
        columns = _check_equal(robot, targets, noisy, tol)
        if tol != "loose":
            assert 0 < columns["verified"].sum() < 300


def test_fk_rows_matches_pinocchio(robot):
    rng = np.random.default_rng(2)
    q = rng.uniform(-4.0, 4.0, size=(200, robot.nq))
    expected = np.stack([robot.fk(v) for v in q])
    np.testing.assert_allclose(fk_rows(robot, q), expected, rtol=0, atol=1e-14)


def test_answered_mask_and_shapes(nero):
    rng = np.random.default_rng(3)
    q = nero.random_q(rng, 4)
    targets = fk_rows(nero, q)
    columns = verify_rows(nero, targets, q, answered=[True, False, True, False])
    assert columns["reason_code"].tolist() == [OK, NO_SOLUTION, OK, NO_SOLUTION]
    assert columns["limit_violation"][1] == 0.0 and columns["position_error"][1] == np.inf
    empty = verify_rows(nero, np.zeros((0, 4, 4)), np.zeros((0, 7)))
    assert all(v.shape == (0,) for v in empty.values())
    with pytest.raises(ValueError, match="shape"):
        verify_rows(nero, targets, q[:, :6])


def test_benchmark_entry_point(capsys):
    assert main(["ur5", "200"]) == 0
    out = capsys.readouterr().out
    assert "verify_rows" in out and "µs/row" in out


def test_twist_kernel_matches_pinocchio_log6():
    """max |log6(T*⁻¹T)| of the kernel against Pinocchio at rotation angles from 1e-9 to near π
    (NaN, i.e. left to Pinocchio, from π − 1e-3)."""
    from testbed.verify_batch import _twist_max

    rng = np.random.default_rng(4)
    angles = np.concatenate([10.0 ** rng.uniform(-9, 0, 60), rng.uniform(1.0, np.pi, 40),
                             [0.0, np.pi - 2e-3, np.pi - 5e-4]])
    poses, targets, expected = [], [], []
    for angle in angles:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        target = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
        offset = rng.normal(size=3) * 10.0 ** rng.uniform(-8, 0)
        pose = target * pin.SE3(pin.exp3(axis * angle), offset)
        poses.append(pose.homogeneous[:3])
        targets.append(target.homogeneous)
        expected.append(np.abs(pin.log6(target.inverse() * pose).vector).max())
    poses, targets = np.array(poses), np.array(targets)
    rows = np.arange(len(angles), dtype=np.int64)
    theta = np.array([np.linalg.norm(pin.log3(t[:3, :3].T @ p[:3, :3]))
                      for t, p in zip(targets, poses)])
    out = np.empty(len(angles))
    _twist_max(poses, targets, rows, theta, out)
    near_pi = theta >= np.pi - 1e-3
    assert np.isnan(out[near_pi]).all() and near_pi.sum() == 1
    np.testing.assert_allclose(out[~near_pi], np.array(expected)[~near_pi], rtol=1e-11,
                               atol=1e-15)


@pytest.mark.parametrize("tol", ["default", "trac_ik"])
def test_chunked_rows_give_the_same_columns(nero, monkeypatch, tol):
    import testbed.verify_batch as vb

    targets, qs, _ = _rows(nero, seed=5)
    whole = verify_rows(nero, targets, qs, tol)
    monkeypatch.setattr(vb, "CHUNK_ROWS", 7)
    chunked = verify_rows(nero, targets, qs, tol)
    for key, column in whole.items():
        assert np.array_equal(column, chunked[key]), key
    _check_equal(nero, targets, qs, tol)
