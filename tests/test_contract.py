"""The input contract: targets and seeds checked before any solver code, the compiled check equal
to the Python one, per-row batches equal to solve for every solver variant, no foreign
exception out of a solver, option bounds, verify's refusal of non-rigid targets, and the one
exception root."""

from __future__ import annotations

import ast
import builtins
import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import solvers
from solvers import Status
from solvers.arm_angle import kernels as K
from solvers.base import BATCH_CODES, BATCH_STATUSES, IKResult, Solver
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import (
    InvalidJointsError,
    InvalidPoseError,
    SolverError,
    TestbedError,
)
from testbed.poses import (
    MAX_JOINT_ABS,
    MAX_TRANSLATION,
    POSE_TOLERANCE,
    check_joints,
    check_pose,
    check_poses,
    make_pose,
    pose_defect,
    rot_x,
    rot_z,
    valid_pose_rows,
)

ROOT = Path(__file__).resolve().parents[1]


def _pose(rotation=None, translation=(0.4, 0.1, 0.5)):
    return make_pose(np.eye(3) if rotation is None else rotation, translation)


def _hostile_targets(robot) -> dict[str, object]:
    """Inputs that break the target contract, by what is wrong."""
    reachable = robot.fk(robot.neutral)
    out = {}
    out["3x3"] = np.eye(3)
    out["4x4x1"] = np.eye(4)[..., None]
    out["complex"] = reachable.astype(complex)
    out["bool"] = np.eye(4, dtype=bool)
    out["strings"] = np.full((4, 4), "1")
    out["dict"] = {"T": reachable.tolist()}
    out["None"] = None
    out["ragged"] = [[1, 0, 0], [0, 1, 0, 0]]
    for label, (i, j, v) in {"NaN": (0, 3, np.nan), "inf": (1, 1, np.inf),
                             "-inf rotation": (2, 0, -np.inf)}.items():
        bad = reachable.copy()
        bad[i, j] = v
        out[label] = bad
    for label, row in {"bottom row [0,0,0,2]": [0, 0, 0, 2.0],
                       "bottom row [0,0,1e-12,1]": [0, 0, 1e-12, 1.0],
                       "bottom row zero": [0, 0, 0, 0.0]}.items():
        bad = reachable.copy()
        bad[3] = row
        out[label] = bad
    for label, factor in {"R*2": 2.0, "R*(1+1e-8)": 1 + 1e-8, "R*0": 0.0}.items():
        bad = reachable.copy()
        bad[:3, :3] *= factor
        out[label] = bad
    sheared = reachable.copy()
    sheared[:3, :3] = sheared[:3, :3] @ np.array([[1, 1e-3, 0], [0, 1, 0], [0, 0, 1.0]])
    out["shear"] = sheared
    reflected = reachable.copy()
    reflected[:3, :3] = reflected[:3, :3] @ np.diag([1.0, 1.0, -1.0])
    out["reflection"] = reflected
    out["overflowing rotation"] = _pose(np.full((3, 3), 1e200))
    out["translation 1e10 m"] = _pose(translation=[0.0, 1e10, 0.0])
    out["translation 1.7e308 m"] = _pose(translation=[1.7e308, -1.7e308, 1.7e308])
    return out


def _variants():
    """(label, solver name, options) of every solver variant available here. None stops on a
    clock (TRAC-IK aside, whose only stopping rule is one): their iteration caps end every
    solve, so a batch row equals ``solve`` on it however loaded the machine is."""
    out = [("arm_angle", "arm_angle", {}), ("arm_angle_fixed", "arm_angle_fixed", {}),
           ("arm_angle_grid", "arm_angle_grid", {}),
           ("pinocchio_dls", "pinocchio_dls", {}),
           ("pinocchio_dls[restarts=3]", "pinocchio_dls", {"restarts": 3}),
           ("mink", "mink", {}), ("trac_ik", "trac_ik", {}),
           ("eaik[lock=seed]", "eaik", {"lock": "seed"}),
           ("eaik[lock=scan]", "eaik", {"lock": "scan", "step": 0.2}),
           ("ik_geo[lock=seed]", "ik_geo", {"lock": "seed"}),
           ("ik_geo[lock=scan]", "ik_geo", {"lock": "scan", "step": 0.2})]
    named = {v[1] for v in out}
    out += [(name, name, {}) for name in solvers.available() if name not in named]
    return [v for v in out if v[1] in solvers.available()]


VARIANTS = _variants()


@pytest.fixture(scope="module", params=VARIANTS, ids=[v[0] for v in VARIANTS])
def variant(request, nero):
    label, name, options = request.param
    return label, solvers.make(name, nero, **options)


# ------------------------------------------------------------------ the pose contract
def test_every_broken_rule_raises_invalid_pose_naming_it(nero):
    expected = {"3x3": "shape", "4x4x1": "shape", "complex": "complex", "bool": "bool",
                "strings": "dtype", "dict": "dict", "None": "NoneType", "ragged": "malformed",
                "NaN": "NaN", "inf": "infinite", "-inf rotation": "infinite",
                "bottom row [0,0,0,2]": "bottom row", "bottom row [0,0,1e-12,1]": "bottom row",
                "bottom row zero": "bottom row", "R*2": "orthonormal",
                "R*(1+1e-8)": "orthonormal", "R*0": "orthonormal", "shear": "orthonormal",
                "reflection": "reflection", "overflowing rotation": "orthonormal",
                "translation 1e10 m": "beyond", "translation 1.7e308 m": "beyond"}
    hostile = _hostile_targets(nero)
    assert set(hostile) == set(expected)
    for label, value in hostile.items():
        with pytest.raises(InvalidPoseError, match=expected[label]) as info:
            check_pose(value, "target")
        assert str(info.value).startswith("target"), label


def test_accepted_targets_come_back_as_one_compiled_layout(nero):
    target = nero.fk(nero.neutral)
    fortran = np.asfortranarray(target)
    readonly = target.copy()
    readonly.setflags(write=False)
    strided = np.zeros((8, 8))
    strided[::2, ::2] = target
    big_endian = target.astype(">f8")
    for value in (target.tolist(), fortran, readonly, strided[::2, ::2], big_endian,
                  np.eye(4, dtype=np.int32), np.eye(4, dtype=np.float32)):
        out = check_pose(value)
        assert out.dtype == np.float64 and out.flags.carray and out.shape == (4, 4)
    assert check_pose(target) is target  # already the compiled layout: no copy


def test_tolerance_is_1e9_on_each_entry_of_rtr_minus_i():
    assert POSE_TOLERANCE == 1e-9
    # R = diag(1 + ε, 1, 1): (RᵀR − I)_00 = 2ε + ε²
    assert pose_defect(_pose(np.diag([1 + 0.45e-9, 1.0, 1.0]))) is None
    assert "orthonormal" in pose_defect(_pose(np.diag([1 + 0.55e-9, 1.0, 1.0])))
    far = _pose(translation=[1e9, -1e9, 1e9])  # rigid, within 1e9 m: valid (and unreachable)
    assert pose_defect(far) is None
    assert "beyond" in pose_defect(_pose(translation=[np.nextafter(1e9, 2e9), 0.0, 0.0]))


def test_kernel_check_equals_the_python_check_on_boundary_cases(nero):
    """The compiled ``bad_input`` and ``testbed.poses`` decide alike, bit for bit, on rotations
    perturbed to straddle the tolerance, bottom rows off by one ulp and seeds around 1e6."""
    assert K.POSE_TOLERANCE == POSE_TOLERANCE and K.MAX_JOINT_ABS == MAX_JOINT_ABS
    assert K.MAX_TRANSLATION == MAX_TRANSLATION
    rng = np.random.default_rng(0)
    targets, _ = random_reachable_targets(nero, 400, seed=2)
    seed = nero.neutral.copy()
    disagreements = rejected = 0
    for k, target in enumerate(targets):
        for scale in (2e-10, 4.5e-10, 5e-10, 5.5e-10, 1e-9):
            t = target.copy()
            t[:3, :3] += rng.normal(size=(3, 3)) * scale
            if k % 5 == 0:
                t[3, rng.integers(4)] = np.nextafter(t[3, 0], 1.0)
            if k % 7 == 0:
                t[rng.integers(3), 3] = rng.choice([-1.0, 1.0]) * np.nextafter(
                    MAX_TRANSLATION, rng.choice([0.0, np.inf]))
            python_bad = pose_defect(t) is not None
            disagreements += python_bad != K.bad_input(t, seed)
            rejected += python_bad
    assert disagreements == 0
    assert 0.2 * 2000 < rejected < 0.9 * 2000  # both sides of the boundary were exercised
    for value, bad in ((MAX_JOINT_ABS, False), (np.nextafter(MAX_JOINT_ABS, np.inf), True),
                       (-MAX_JOINT_ABS, False), (np.nan, True), (np.inf, True)):
        s = seed.copy()
        s[3] = value
        assert K.bad_input(targets[0], s) == bad
        if bad:
            with pytest.raises(InvalidJointsError, match=r"seed\[3\]"):
                check_joints(s, 7)
        else:
            check_joints(s, 7)


def test_seed_contract(nero):
    for value, match in ((np.zeros(6), "expected 7"), ([0.0] * 6 + [np.nan], "NaN"),
                         ([0.0] * 6 + [1e200], "beyond"), ("1234567", "str"),
                         (np.zeros(7, dtype=complex), "complex"), ({"q": 1}, "dict")):
        with pytest.raises(InvalidJointsError, match=match):
            check_joints(value, nero.nq)
    assert check_joints(np.zeros((1, 7)), 7).shape == (7,)


def test_check_poses_names_the_first_bad_index(nero):
    targets, _ = random_reachable_targets(nero, 5, seed=1)
    targets[3, :3, :3] *= 2
    with pytest.raises(InvalidPoseError, match=r"targets\[3\]: rotation block"):
        check_poses(targets)
    with pytest.raises(InvalidPoseError, match=r"targets\[3\]"):
        check_poses(list(targets))
    _, ok = valid_pose_rows(targets)
    assert ok.tolist() == [True, True, True, False, True]


# ------------------------------------------------------------------ solvers keep the contract
def test_every_solver_refuses_every_hostile_target(variant, nero, capfd):
    label, solver = variant
    for what, value in _hostile_targets(nero).items():
        with pytest.raises(InvalidPoseError):
            solver.solve(value)
            pytest.fail(f"{label} accepted {what}")
        with pytest.raises(InvalidPoseError):
            solver.solve_trajectory([nero.fk(nero.neutral), value])
    for seed in (np.zeros(6), np.full(7, np.nan), np.full(7, 1e200), "seed"):
        with pytest.raises(InvalidJointsError):
            solver.solve(nero.fk(nero.neutral), seed)
    assert capfd.readouterr().out == ""


def test_batch_rows_equal_solve_for_every_variant(variant, nero):
    """Valid, unreachable and invalid rows mixed: each valid row is what ``solve`` gives, each
    invalid row has code 4 (invalid input) and NaN joints."""
    label, solver = variant
    targets, qs = random_reachable_targets(nero, 8, seed=21)
    seeds = np.clip(qs + 0.05, nero.lower, nero.upper)
    targets = np.concatenate([targets, [_pose(translation=[3.0, 0, 0]),
                                        _pose(translation=[1e4, 0, 0]), np.eye(4), np.eye(4)]])
    seeds = np.concatenate([seeds, np.tile(nero.neutral, (4, 1))])
    targets[9, 3, 3] = 2.0  # invalid target (bottom row)
    seeds[10, 0] = np.nan  # invalid seed
    targets[3, :3, :3] = targets[3, :3, :3] @ np.diag([1.0, 1.0, -1.0])  # invalid: reflection
    q, status = solver.solve_batch(targets, seeds)
    assert q.shape == (12, 7) and status.shape == (12,) and status.dtype == np.int64
    invalid = [3, 9, 10]
    assert [int(status[i]) for i in invalid] == [BATCH_CODES[Status.INVALID_INPUT]] * 3
    assert np.isnan(q[invalid]).all()
    for i in sorted(set(range(12)) - set(invalid)):
        result = solver.solve(targets[i], seeds[i])
        assert result.status is not Status.ERROR, result.message
        if not solver.is_deterministic():  # TRAC-IK: random restarts until a timeout
            claimed = BATCH_STATUSES[status[i]] is Status.SOLVED
            assert not claimed or verify(nero, targets[i], q[i], solver.tolerance).success
            continue
        assert BATCH_STATUSES[status[i]] is result.status, (label, i)
        if result.q is None:
            assert np.isnan(q[i]).all()
        else:
            np.testing.assert_array_equal(q[i], result.q)
    shared, _ = solver.solve_batch(targets[:3], nero.neutral)  # one seed for every row
    assert shared.shape == (3, 7)
    with pytest.raises(InvalidPoseError):
        solver.solve_batch(np.eye(4))
    with pytest.raises(InvalidJointsError):
        solver.solve_batch(targets, np.zeros((3, 7)))


def test_arm_angle_batch_codes_match_the_base_table():
    assert [BATCH_STATUSES[c] for c in (K.ST_SOLVED, K.ST_UNREACHABLE, K.ST_JOINT_LIMITS,
                                        K.ST_SINGULAR, K.ST_BAD_INPUT)] == [
        Status.SOLVED, Status.UNREACHABLE, Status.JOINT_LIMITS, Status.SINGULAR,
        Status.INVALID_INPUT]


@pytest.mark.parametrize("name", ["arm_angle", "arm_angle_fixed", "arm_angle_grid"])
def test_every_layout_runs_the_same_compiled_code(nero, name):
    solver = solvers.make(name, nero)
    targets, qs = random_reachable_targets(nero, 3, seed=4)
    solver.solve(targets[0], qs[0])
    signatures = len(K.entry.signatures)
    for target, seed in zip(targets, qs):
        reference = solver.solve(target, seed)
        readonly = target.copy()
        readonly.setflags(write=False)
        wide = np.zeros((4, 8))
        wide[:, ::2] = target
        seed_view = np.repeat(seed, 2)[::2]
        seed_readonly = seed.copy()
        seed_readonly.setflags(write=False)
        for t, s in ((np.asfortranarray(target), seed), (readonly, seed), (wide[:, ::2], seed),
                     (target.tolist(), seed_view), (target, seed_readonly),
                     (target, seed[None])):
            result = solver.solve(t, s)
            assert result.status is reference.status
            np.testing.assert_array_equal(result.q, reference.q)
    assert len(K.entry.signatures) == signatures  # no new numba specialisation was compiled


# ------------------------------------------------------------------ no foreign exception
@dataclass(frozen=True)
class _NoOptions:
    pass


class _Raises(Solver):
    name = "raises"
    description = "raises a foreign exception"
    Options = _NoOptions

    def _solve(self, target, seed):
        raise RuntimeError("library says no")


class _Prints(Solver):
    name = "prints"
    description = "writes to file descriptor 1 like a C++ library"
    Options = _NoOptions
    captures_stdout = True

    def _solve(self, target, seed):
        os.write(1, b"NaNs from NLOpt!!\n" * 3)
        print("and from Python")
        return IKResult(None, Status.NOT_CONVERGED, 1, "gave up")


class _BadInit(Solver):
    name = "bad_init"
    description = "its library refuses the robot at construction"
    Options = _NoOptions

    def __init__(self, robot, options=None):
        super().__init__(robot, options)
        raise RuntimeError("unsupported kinematic family")

    def _solve(self, target, seed):  # pragma: no cover - never built
        raise AssertionError


def test_foreign_exception_becomes_an_error_result(nero):
    result = _Raises(nero).solve(nero.fk(nero.neutral))
    assert result.status is Status.ERROR and result.q is None
    assert result.message == "RuntimeError: library says no"
    q, status = _Raises(nero).solve_batch(np.stack([nero.fk(nero.neutral)] * 2))
    assert status.tolist() == [BATCH_CODES[Status.ERROR]] * 2 and np.isnan(q).all()


def test_foreign_exception_at_construction_is_a_refusal(nero):
    with pytest.raises(SolverError, match=r"cannot be built.*unsupported kinematic family"):
        _BadInit(nero)


def test_library_stdout_is_captured_into_info(nero, capfd):
    result = _Prints(nero).solve(nero.fk(nero.neutral))
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == ""
    assert result.info["stdout"].count("NaNs from NLOpt!!") == 3
    assert "and from Python" in result.info["stdout"]


def test_peers_on_robots_they_cannot_handle_refuse_at_construction():
    if "eaik" not in solvers.available():
        pytest.skip("eaik not installed")
    for name in ("panda", "xarm7"):
        with pytest.raises(SolverError, match="decomposition"):
            solvers.make("eaik", load_robot(name))


def test_far_targets_and_large_seeds_are_results_not_exceptions(nero, capfd):
    for _, solver in [(v[0], solvers.make(v[1], nero, **v[2])) for v in VARIANTS]:
        for distance in (1e3, 1e6, MAX_TRANSLATION):
            result = solver.solve(_pose(translation=[distance, 0.0, 0.0]))
            assert result.status is not Status.ERROR, (solver.name, result.message)
            assert not result.success
        result = solver.solve(nero.fk(nero.neutral), np.full(7, 1e5))  # within the seed bound
        assert result.status is not Status.ERROR, (solver.name, result.message)
    assert "NLOpt" not in capfd.readouterr().out


# ------------------------------------------------------------------ options
def _bounded_options():
    for name in solvers.available():
        cls = solvers.solver_class(name)
        for f in dataclasses.fields(cls.Options):
            yield name, cls, f


@pytest.mark.parametrize("name, cls, field", list(_bounded_options()),
                         ids=lambda v: v if isinstance(v, str) else getattr(v, "name", ""))
def test_option_bounds_are_enforced(name, cls, field):
    bounds = field.metadata.get("bounds")
    # a bounded option defaulting to None (unset, e.g. a clock) takes floats
    cast = float if field.default is None else type(field.default)
    if cast is float:
        for bad in (float("nan"), float("inf")):
            with pytest.raises(SolverError, match="finite"):
                cls.parse_options(**{field.name: bad})
    if bounds is None:
        return
    lo, hi = bounds
    for ok in (lo, hi):
        if ok is not None:
            cls.parse_options(**{field.name: cast(ok)})
    for bad in (None if lo is None else (lo - 1 if cast is int else lo * 0.5 - 1e-300),
                None if hi is None else (hi + 1 if cast is int else hi * 2 + 1)):
        if bad is not None:
            with pytest.raises(SolverError, match="out of bounds"):
                cls.parse_options(**{field.name: cast(bad)})


def test_bounds_hold_for_options_built_directly(nero):
    from solvers.arm_angle_baselines import ArmAngleGrid, GridOptions

    with pytest.raises(SolverError, match="step"):
        ArmAngleGrid(nero, GridOptions(step=1e-9))


# ------------------------------------------------------------------ verify
def test_verify_refuses_non_rigid_targets(nero):
    q = nero.neutral
    target = nero.fk(q)
    assert verify(nero, target, q).success
    for label, value in _hostile_targets(nero).items():
        verdict = verify(nero, value, q)
        assert not verdict.success and "target" in verdict.reason, label
    bottom = target.copy()
    bottom[3, 3] = 2.0  # the case: max |FK − T| = 1
    assert "bottom row" in verify(nero, bottom, q).reason
    scaled = target.copy()
    scaled[:3, :3] *= 2.0  # the case: rotation error 6e-11
    assert "orthonormal" in verify(nero, scaled, q).reason


# ------------------------------------------------------------------ the exception root
BUILTIN_EXCEPTIONS = {name for name, value in vars(builtins).items()
                      if isinstance(value, type) and issubclass(value, BaseException)}
ALLOWED = {
    # (file, exception): why it is not bad input
    ("testbed/robots/mujoco_model.py", "RuntimeError"):
        "consistency check of a model built from a validated chain (a bug if it fires)",
    ("testbed/cli.py", "SystemExit"): "argparse's protocol for a usage error (exit code 2)",
    ("testbed/__init__.py", "AttributeError"):
        "the protocol of a module's __getattr__ (PEP 562) for a name it does not have",
    ("testbed/runner.py", "KeyboardInterrupt"):
        "the SIGINT handler's protocol: Ctrl-C becomes Python's own interrupt, deferred while a "
        "shard is being saved",
    ("testbed/viewer/browser.py", "SystemExit"): "a script's exit code (raise SystemExit(main()))",
    ("testbed/viewer/browser.py", "RuntimeError"):
        "the measurement tool's environment check (no system Chromium), not bad input",
}


PYDANTIC_VALIDATORS = {"field_validator", "model_validator"}
"""Validators must raise ValueError for pydantic; load_config turns them into ConfigError."""


def _validator_raises(tree: ast.AST) -> set[int]:
    """Line numbers of raise statements inside pydantic validators."""
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and any(
                isinstance(d, ast.Call) and getattr(d.func, "id", "") in PYDANTIC_VALIDATORS
                for d in node.decorator_list):
            lines |= {n.lineno for n in ast.walk(node) if isinstance(n, ast.Raise)}
    return lines


def test_no_module_raises_a_builtin_exception():
    found = []
    for folder in ("testbed", "solvers"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            tree = ast.parse(path.read_text(), rel)
            in_validators = _validator_raises(tree)
            for node in ast.walk(tree):
                if not isinstance(node, ast.Raise) or node.exc is None or \
                        node.lineno in in_validators:
                    continue
                exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                name = exc.id if isinstance(exc, ast.Name) else None
                if name in BUILTIN_EXCEPTIONS and (rel, name) not in ALLOWED:
                    found.append(f"{rel}:{node.lineno} raises {name}")
    assert not found, "raise a testbed.errors class instead:\n" + "\n".join(found)


def test_public_functions_raise_only_testbed_errors_for_bad_input(nero):
    from testbed import poses
    from testbed.paths import arc_path, trapezoidal_profile

    calls = [
        lambda: load_robot("r" * 300), lambda: load_robot("a\0b"), lambda: load_robot(""),
        lambda: nero.fk("abc"), lambda: nero.fk([1, 2]), lambda: nero.fk({"q": 1}),
        lambda: random_reachable_targets(nero, -1, 0),
        lambda: poses.make_pose(np.eye(2)), lambda: poses.make_pose(None, [1, 2]),
        lambda: poses.quat_to_rotation([1, 0, 0]), lambda: poses.rotation_to_quat("x"),
        lambda: poses.rotation_angle(np.eye(4)), lambda: poses.rotation_error(np.eye(3), 1),
        lambda: trapezoidal_profile(10, 0.9), lambda: arc_path(np.zeros((3, 3)), np.eye(3),
                                                              np.eye(3), 5),
        lambda: solvers.make("nope", nero), lambda: solvers.make("arm_angle", "nero"),
        lambda: solvers.make("pinocchio_dls", nero, max_iterations=1.5),
        lambda: solvers.make("arm_angle", load_robot("panda")),
    ]
    for k, call in enumerate(calls):
        with pytest.raises(TestbedError):
            call()
            pytest.fail(f"call {k} did not raise")


def test_rotations_built_here_meet_the_contract():
    for angle in np.linspace(-np.pi, np.pi, 50):
        check_pose(_pose(rot_x(angle) @ rot_z(2 * angle)))
