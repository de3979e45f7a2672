"""The arm-angle solver: geometry, closed form, inverse map, feasible intervals, optimal ψ."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers import Status
from solvers.arm_angle import BRANCH_LABELS
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import SolverError
from testbed.poses import make_pose, rot_x

from .odd_urdf import AXIS_SIGN, Q_OFFSET, odd_srs_urdf

ROBOTS = ["nero", "iiwa14", "hu2020", "odd"]


@pytest.fixture(scope="module")
def odd_robot(tmp_path_factory):
    text, base, tool = odd_srs_urdf()
    path = tmp_path_factory.mktemp("urdf") / "odd_srs.urdf"
    path.write_text(text)
    robot = load_robot(path, base="odd_base", tip="tool")
    robot.test_base, robot.test_tool = base, tool
    return robot


@pytest.fixture(scope="module", params=ROBOTS)
def solver(request, odd_robot):
    robot = odd_robot if request.param == "odd" else load_robot(request.param)
    return solvers.make("arm_angle", robot)


def pose_error(a, b):
    return max(np.abs(a[:3, 3] - b[:3, 3]).max(), np.abs(a[:3, :3] - b[:3, :3]).max())


def test_odd_urdf_is_the_hu2020_arm_in_other_frames(odd_robot):
    ref = load_robot("hu2020")
    for q in np.random.default_rng(0).uniform(-2, 2, (50, 7)):
        expected = np.linalg.inv(odd_robot.test_base) @ ref.fk(Q_OFFSET + AXIS_SIGN * q) \
            @ odd_robot.test_tool
        assert pose_error(odd_robot.fk(q), expected) < 1e-12


def test_round_trip_every_branch(solver):
    robot = solver.robot
    rng = np.random.default_rng(1)
    targets, _ = random_reachable_targets(robot, 400, seed=2)
    worst = 0.0
    for target in targets:
        for psi in rng.uniform(-np.pi, np.pi, 3):
            solutions = solver.branches(target, psi, labels=True)
            assert [label for label, _ in solutions] == list(BRANCH_LABELS)
            for _, q in solutions:
                worst = max(worst, pose_error(robot.fk(q), target))
    assert worst <= 1e-10


def test_arm_angle_inverse_map(solver):
    robot = solver.robot
    _, qs = random_reachable_targets(robot, 500, seed=3)
    for q in qs:
        psi = solver.arm_angle(q)
        assert -np.pi < psi <= np.pi
        label = solver.branch_of(q)
        solutions = dict(solver.branches(robot.fk(q), psi, labels=True))
        diff = np.angle(np.exp(1j * (solutions[label] - q)))
        assert np.abs(diff).max() <= 1e-8


def test_feasible_intervals_match_dense_sampling(solver):
    """≥ 1e5 ψ samples per target: feasible by closed form + limits ⇔ inside the intervals,
    except within 1e-9 rad of a boundary."""
    robot = solver.robot
    psis = np.linspace(-np.pi, np.pi, 100_001)
    targets, _ = random_reachable_targets(robot, 12, seed=4)
    for target in targets:
        intervals = solver.feasible_intervals(target)
        for label in BRANCH_LABELS:
            _, within = solver.sweep(target, psis, label)
            inside = np.zeros(psis.size, dtype=bool)
            near = np.zeros(psis.size, dtype=bool)
            for lo, hi in intervals[label]:
                assert -np.pi <= lo <= hi <= np.pi  # a zero-width interval is a feasible point
                inside |= (psis >= lo) & (psis <= hi)
                near |= (np.abs(psis - lo) < 1e-9) | (np.abs(psis - hi) < 1e-9)
            assert not np.any((within != inside) & ~near), label
            flat = np.ravel(intervals[label])
            assert np.all(np.diff(flat) >= 0), "sorted and disjoint"


def test_every_random_reachable_target_is_solved(solver):
    robot = solver.robot
    targets, _ = random_reachable_targets(robot, 10_000, seed=5)
    seeds = np.tile(robot.neutral, (len(targets), 1))
    q, status = solver.solve_batch(targets, seeds)
    verified = sum(verify(robot, t, qi).success for t, qi in zip(targets, q))
    assert verified == len(targets)
    assert np.all(status == 0) or np.all(np.isin(status, (0, 3)))


@pytest.mark.parametrize("share", [1.0, 0.5])
def test_targets_with_joints_exactly_at_limits_are_solved(solver, share):
    """q with every joint (or about half of them) exactly on a limit: the feasible set can be
    the single arm angle of q, where boundaries of different joints agree only to round-off."""
    robot = solver.robot
    rng = np.random.default_rng(8)
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    targets = []
    for _ in range(200):
        at_limit = np.where(rng.integers(0, 2, 7) == 1, upper, lower)
        q = np.where(rng.uniform(size=7) < share, at_limit, rng.uniform(lower, upper))
        targets.append(robot.fk(q))
    q_batch, _ = solver.solve_batch(np.array(targets), np.tile(robot.neutral, (200, 1)))
    assert all(verify(robot, t, q).success for t, q in zip(targets, q_batch))


def test_no_false_success_near_a_shoulder_singularity_at_limits(solver):
    """q2 within 1e-7..1e-3 of its singular value (outer joints turn fast with ψ), other joints
    on limits or just beyond: every claimed success must pass the harness's verification."""
    robot = solver.robot
    rng = np.random.default_rng(9)
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    singular = -solver.geometry.phi[0]
    checked = 0
    for _ in range(120):
        q = np.where(rng.uniform(size=7) < 0.6,
                     np.where(rng.integers(0, 2, 7) == 1, upper, lower), rng.uniform(lower, upper))
        q[1] = singular + rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-7, -3)
        if not lower[1] <= q[1] <= upper[1]:
            continue
        q[2] = upper[2] + rng.choice([0.0, 3e-10, 1e-8])
        target = robot.fk(q)
        for seed in (None, np.clip(q, lower, upper)):
            result = solver.solve(target, seed)
            if result.status in (Status.SOLVED, Status.SINGULAR):
                assert verify(robot, target, result.q).success
                checked += 1
    assert checked > 100


def test_solve_matches_batch_and_reports_branch(solver):
    robot = solver.robot
    targets, qs = random_reachable_targets(robot, 50, seed=6)
    q_batch, _ = solver.solve_batch(targets, qs)
    for target, seed, qb in zip(targets, qs, q_batch):
        result = solver.solve(target, seed)
        assert result.status is Status.SOLVED
        np.testing.assert_allclose(result.q, qb, atol=1e-12)
        # the generating q is feasible, so its own branch is kept
        assert result.info["branch"] == solver.branch_of(seed)
        assert not result.info["branch_switched"]


def test_unreachable_target(solver):
    far = make_pose(translation=[5.0, 0.0, 0.0])
    assert solver.solve(far).status is Status.UNREACHABLE
    assert solver.branches(far, 0.0) == []
    assert solver.feasible_intervals(far) == {}


def test_self_motion_holds_the_end_effector(solver):
    robot = solver.robot
    targets, qs = random_reachable_targets(robot, 5, seed=8)
    psis = np.linspace(-np.pi, np.pi, 2001)
    for target, q in zip(targets, qs):
        label = solver.branch_of(q)
        path = solver.self_motion(target, psis, label)
        rows = ~np.isnan(path[:, 0])
        assert rows.any()
        for row in path[rows][::50]:
            assert pose_error(robot.fk(row), target) <= 1e-10
            assert robot.within_limits(row, 1e-12)
        # continuous inside each feasible interval: no 2π jumps (near a wrist singularity a
        # tangent-type joint may legitimately turn fast, so the bound is loose)
        for lo, hi in solver.feasible_intervals(target)[label]:
            seg = path[(psis >= lo) & (psis <= hi)]
            if len(seg) > 1:
                assert np.abs(np.diff(seg, axis=0)).max() < 1.0


def test_trajectory_tracks_without_jumps(solver):
    robot = solver.robot
    _, qs = random_reachable_targets(robot, 3, seed=9)
    for q0 in qs:
        direction = np.random.default_rng(0).normal(size=7)
        path_q = [np.clip(q0 + 0.3 * s * direction / np.linalg.norm(direction),
                          robot.lower, robot.upper) for s in np.linspace(0, 1, 200)]
        targets = [robot.fk(q) for q in path_q]
        results = solver.solve_trajectory(targets, q0)
        answers = np.array([r.q for r in results])
        assert all(verify(robot, t, r.q).success for t, r in zip(targets, results))
        assert np.abs(np.diff(answers, axis=0)).max() < 0.1


def test_panda_is_refused_with_the_joints_that_miss():
    with pytest.raises(SolverError, match=r"panda_joint[567].*misses by"):
        solvers.make("arm_angle", load_robot("panda"))


def test_six_dof_arm_is_refused():
    with pytest.raises(SolverError, match="7-joint"):
        solvers.make("arm_angle", load_robot("ur5"))


def test_hu2020_reference_plane_reproduces_table2_fixed_column():
    """Hu 2020 Table 2, non-optimised column: T1 at ψ = 1 rad (degrees)."""
    solver = solvers.make("arm_angle", load_robot("hu2020"))
    t1 = make_pose(rot_x(np.deg2rad(36.0)), [0.7, 0.2, 0.4])
    paper = np.array([8.69, 85.95, 57.17, 35.39, -26.49, -124.31, -24.39])
    q = dict(solver.branches(t1, 1.0, labels=True))[(1, 1, -1)]
    assert np.abs(np.rad2deg(q) - paper).max() <= 0.01


def test_options_are_validated(nero):
    with pytest.raises(SolverError, match="weight_a"):
        solvers.make("arm_angle", nero, weight=1.0)
    solver = solvers.make("arm_angle", nero, weight_a=2, weight_b=2, delta_psi=1e-3)
    assert solver.options.weight_a == 2.0


def _check_finite_and_exact(solver, target, seed=None):
    result = solver.solve(target, seed)
    assert result.q is not None and np.all(np.isfinite(result.q))
    assert result.status in (Status.SOLVED, Status.SINGULAR)
    assert verify(solver.robot, target, result.q).success
    for q in solver.branches(target, result.info["psi"]):
        assert np.all(np.isfinite(q))
        assert pose_error(solver.robot.fk(q), target) <= 1e-9
    return result


def test_straight_elbow_is_finite_and_exact():
    solver = solvers.make("arm_angle", load_robot("iiwa14"))
    q = np.array([0.3, 0.5, 0.2, 0.0, 0.4, 0.3, 0.1])  # iiwa14: q4 = 0 is the straight elbow
    _check_finite_and_exact(solver, solver.robot.fk(q))


def test_wrist_centre_on_the_first_axis_is_finite_and_exact():
    from scipy.optimize import brentq

    solver = solvers.make("arm_angle", load_robot("iiwa14"))
    robot = solver.robot

    def off_axis(q2):
        q = np.array([0.0, q2, 0.0, 1.0, 0.2, 0.6, 0.1])
        wrist = robot.joint_placements(q)[5][:3, 3]
        return wrist[0]

    q2 = brentq(off_axis, 0.0, 1.0, xtol=1e-15)
    q = np.array([0.0, q2, 0.0, 1.0, 0.2, 0.6, 0.1])
    assert np.hypot(*robot.joint_placements(q)[5][:2, 3]) < 1e-12
    _check_finite_and_exact(solver, robot.fk(q))


def test_wrist_singularity_is_flagged_and_exact():
    # arm_angle_fixed keeps the seed's ψ, so the answer is the singular configuration itself
    solver = solvers.make("arm_angle_fixed", load_robot("iiwa14"))
    q = np.array([0.3, 0.5, 0.2, 1.0, 0.4, 0.0, 0.1])  # iiwa14: q6 = 0 aligns axes 5 and 7
    target = solver.robot.fk(q)
    result = _check_finite_and_exact(solver, target, seed=q)  # from q itself: ψ stays there
    assert result.status is Status.SOLVED and result.info["singular"]  # claimed, flagged
    assert result.q[4] == 0.0  # documented choice: the first joint of the triple is 0


def test_kernel_cache_is_refreshed_when_any_kernel_source_changes(tmp_path):
    import shutil
    from pathlib import Path
    from types import SimpleNamespace

    from solvers.arm_angle import jit

    flushed = []
    fake = [SimpleNamespace(_cache=SimpleNamespace(flush=lambda k=k: flushed.append(k)))
            for k in range(3)]
    package = Path(jit.__file__).parent
    for name in jit.KERNEL_SOURCES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(package / name, tmp_path / name)
    with_kernels = {str(p.relative_to(package)) for p in package.rglob("*.py")
                    if "@kernel" in p.read_text()}
    assert with_kernels <= set(jit.KERNEL_SOURCES)  # every file with kernels is tracked
    assert jit.refresh_stale_cache(tmp_path, fake)  # first import: no record yet
    assert flushed == [0, 1, 2]
    assert not jit.refresh_stale_cache(tmp_path, fake)  # unchanged sources: cache kept
    assert flushed == [0, 1, 2]
    with open(tmp_path / "intervals.py", "a") as source:
        source.write("# edited\n")
    assert jit.refresh_stale_cache(tmp_path, fake)  # one file changed: every kernel flushed
    assert flushed == [0, 1, 2, 0, 1, 2]
    assert len(jit.KERNELS) > 40  # the real kernels are all registered
