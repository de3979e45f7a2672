"""Continuous joints: how they are loaded, limited (never), verified, wrapped, and solved.

Fixtures (``tests/continuous_arms.py``): ``srs7_continuous_wrist`` (iiwa14, joint 7
continuous, exactly S-R-S) and ``gen3_like`` (Kinova-Gen3-like, joints 1, 3, 5, 7 continuous,
not S-R-S).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import solvers
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import SolverError
from testbed.robots.mujoco_model import mujoco_model
from tests.continuous_arms import ARMS, base_transform, path, urdf_text
from tests.test_robots import dh_fk

# (solver, robot) pairs known to fail, with the reason; shown as xfail, never hidden.
KNOWN_FAILURES: dict[tuple[str, str], str] = {}
MIN_VERIFIED = {"arm_angle_fixed": 15}  # it keeps the seed's arm angle (as in the conformance)


@pytest.fixture(scope="module", params=list(ARMS))
def arm(request):
    return load_robot(path(request.param))


@pytest.mark.parametrize("name", list(ARMS))
def test_fixture_files_are_generated(name):
    assert path(name).read_text() == urdf_text(name)


def test_interface(arm):
    table, continuous, _ = ARMS[arm.name]
    expected = np.array([i + 1 in continuous for i in range(7)])
    assert arm.continuous.dtype == np.bool_ and arm.continuous.shape == (arm.nq,)
    np.testing.assert_array_equal(arm.continuous, expected)
    assert arm.chain.continuous == tuple(expected.tolist())
    with pytest.raises(ValueError):
        arm.continuous[0] = not arm.continuous[0]  # read-only
    assert arm.model.nq == arm.model.nv == 7  # one angle per joint, no (cos, sin) pair
    np.testing.assert_array_equal(arm.lower[expected], -math.pi)
    np.testing.assert_array_equal(arm.upper[expected], math.pi)
    np.testing.assert_allclose(arm.upper[~expected], np.array(table.upper)[~expected])
    assert arm.continuous_range == math.pi
    assert 'type="continuous"' not in arm.chain.urdf


def test_builtin_robots_have_no_continuous_joint():
    for name in ("nero", "iiwa14", "hu2020", "panda"):
        robot = load_robot(name)
        assert not robot.continuous.any() and robot.continuous.shape == (robot.nq,)


def test_continuous_range_option():
    wide = load_robot(path("gen3_like"), continuous_range=2 * math.pi)
    np.testing.assert_array_equal(wide.upper[wide.continuous], 2 * math.pi)
    np.testing.assert_array_equal(wide.lower[wide.continuous], -2 * math.pi)
    assert wide.continuous_range == 2 * math.pi


def test_fk_matches_direct_dh_beyond_pi(arm):
    """FK of the loaded chain against a direct DH product, continuous angles up to ±3π."""
    table = ARMS[arm.name][0]
    rng = np.random.default_rng(21)
    qs = arm.random_q(rng, 300)
    qs[:, arm.continuous] = rng.uniform(-3 * math.pi, 3 * math.pi,
                                        (300, int(arm.continuous.sum())))
    base = base_transform(arm.name)
    for q in qs:
        assert np.abs(arm.fk(q) - base @ dh_fk(table, q)).max() <= 1e-12


def test_continuous_joint_is_never_beyond_its_limits(arm):
    q = arm.neutral.copy()
    j = int(np.flatnonzero(arm.continuous)[0])
    q[j] = 10.0  # outside ±π, a valid angle of a continuous joint
    assert arm.limit_violation(q) == 0.0 and arm.within_limits(q)
    target = arm.fk(q)
    assert verify(arm, target, q).success
    limited = int(np.flatnonzero(~arm.continuous)[0])
    q[limited] = arm.upper[limited] + 0.25
    assert arm.limit_violation(q) == pytest.approx(0.25) and not arm.within_limits(q)
    assert not verify(arm, arm.fk(q), q).success
    q[j] = np.inf
    assert arm.limit_violation(q) == np.inf and not arm.within_limits(q, tol=1.0)


def test_into_limits_wraps_continuous_and_clips_the_rest(arm):
    rng = np.random.default_rng(22)
    qs = rng.uniform(-9.0, 9.0, (200, arm.nq))
    out = arm.into_limits(qs)
    cont = arm.continuous
    assert np.all(out[:, cont] > -math.pi) and np.all(out[:, cont] <= math.pi)
    np.testing.assert_array_equal(out[:, ~cont], np.clip(qs, arm.lower, arm.upper)[:, ~cont])
    turns = (qs[:, cont] - out[:, cont]) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)  # whole turns only
    inside = arm.random_q(rng, 50)
    np.testing.assert_array_equal(arm.into_limits(inside), inside)  # in range: untouched
    for q, wrapped in zip(qs[:20], out[:20]):
        q_limited = np.where(cont, q, wrapped)  # same pose as the clipped configuration
        np.testing.assert_allclose(arm.fk(wrapped), arm.fk(q_limited), atol=1e-12)


def test_into_limits_without_continuous_joint_is_clip(nero):
    q = np.linspace(-4, 4, 7)
    np.testing.assert_array_equal(nero.into_limits(q), np.clip(q, nero.lower, nero.upper))


def test_mujoco_model_leaves_continuous_joints_unlimited(arm):
    model = mujoco_model(arm)
    np.testing.assert_array_equal(model.jnt_limited, (~arm.continuous).astype(np.uint8))
    data = mujoco.MjData(model)
    body = model.body(arm.tip).id
    rng = np.random.default_rng(23)
    for q in rng.uniform(-6.0, 6.0, (50, arm.nq)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.xpos[body], arm.fk(q)[:3, 3], atol=1e-12)


# ------------------------------------------------------------------------- every solver
def _make(name, robot):
    # no clock: what a solver finds must not depend on the machine's load (iteration caps)
    options = {"pinocchio_dls": {"restarts": 20}, "trac_ik": {"timeout": 2.0}}.get(name, {})
    return solvers.make(name, robot, **options)


@pytest.mark.parametrize("solver_name", solvers.available())
def test_every_solver_solves_or_refuses_clearly(solver_name, arm):
    """Each available solver either refuses the arm in ``check_robot`` with a one-line reason
    naming it, or verifies ≥ 27 of 30 near-seeded reachable targets with no false success. A
    continuous joint alone is no reason to refuse: the S-R-S arm must be accepted by all."""
    known = KNOWN_FAILURES.get((solver_name, arm.name))
    try:
        solver = _make(solver_name, arm)
    except SolverError as exc:
        message = str(exc)
        assert arm.name in message and "\n" not in message
        assert arm.name != "srs7_continuous_wrist", f"refused an S-R-S arm: {message}"
        return
    targets, qs = random_reachable_targets(arm, 30, seed=24)
    verified = 0
    for target, q_true in zip(targets, qs):
        result = solver.solve(target, arm.into_limits(q_true + 0.1))
        verdict = verify(arm, target, result.q, solver.tolerance)
        verified += verdict.success
        if result.success:
            assert verdict.success, f"claimed success not verified: {verdict.reason}"
    if known and verified < 27:
        pytest.xfail(f"{verified}/30 verified: {known}")
    assert verified >= MIN_VERIFIED.get(solver_name, 27)


@pytest.mark.parametrize("solver_name", ["pinocchio_dls", "mink"])
def test_numerical_solvers_cross_pi_on_a_continuous_joint(solver_name):
    """Target with q7 = 3.0, seed identical but q7 = −3.0: 0.28 rad away across ±π. Wrapping
    (not clamping) lets the iteration cross, so the answer stays near the seed."""
    robot = load_robot(path("srs7_continuous_wrist"))
    solver = solvers.make(solver_name, robot)
    rng = np.random.default_rng(25)
    for q_true in 0.5 * robot.random_q(rng, 10):  # away from the other joints' limits
        q_true[6] = 3.0
        seed = q_true.copy()
        seed[6] = -3.0
        result = solver.solve(robot.fk(q_true), seed)
        assert verify(robot, robot.fk(q_true), result.q).success
        step = np.angle(np.exp(1j * (result.q - seed)))  # per joint, wrapped to (−π, π]
        assert np.abs(step).max() < 0.5
        assert -math.pi < result.q[6] <= math.pi and result.iterations <= 20
