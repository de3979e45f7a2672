"""Fuzz suite of the input contract over every solver (hypothesis).

Hostile targets (wrong shapes and types, complex, NaN/inf, overflowing entries, bottom rows
off, scaled, sheared and reflected rotations, rotations perturbed around the 1e-9 tolerance,
odd memory layouts) and hostile seeds (wrong length, NaN, beyond ±1e6, outside the limits),
mixed with valid reachable and valid unreachable (3 m to 1e9 m away) targets; translations
beyond the contract's 1e9 m bound (up to 1.7e308) are among the hostile ones. For every case:

* no exception other than the contract's (``InvalidPoseError`` / ``InvalidJointsError``) leaves
  ``solve``, and the contract's is raised exactly when the input breaks it;
* no claimed success on an unreachable target, and every claimed success passes the harness's
  verification (FK and limits, the solver's tolerance profile);
* nothing reaches stdout;
* a batch of such cases gives per row what ``solve`` gives.

In CI the examples are derandomised and few (about a minute in all). ``IK_FUZZ_SCALE=100``
multiplies the examples (≥ 100 000 cases, most on arm_angle) with random generation, and
``IK_FUZZ_REPORT=path.json`` writes the counts of every outcome (the README's figures).
"""

from __future__ import annotations

import json
import os
from collections import Counter, defaultdict

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import solvers
from solvers import Status
from solvers.base import BATCH_STATUSES
from testbed import load_robot, verify
from testbed.errors import InvalidJointsError, InvalidPoseError
from testbed.poses import MAX_JOINT_ABS, MAX_TRANSLATION, pose_defect, quat_to_rotation

SCALE = float(os.environ.get("IK_FUZZ_SCALE", "1"))
REPORT = os.environ.get("IK_FUZZ_REPORT")
ROBOT = load_robot("nero")
UNREACHABLE_DISTANCE = 3.0  # m; NERO reaches 0.74 m
EXAMPLES = {"arm_angle": 1500, "arm_angle_fixed": 300, "arm_angle_grid": 100,
            "pinocchio_dls": 80, "mink": 60, "trac_ik": 60, "eaik": 80, "ik_geo": 80}
OTHERS = 30  # examples of every other registered solver (the peers)
OPTIONS = {"pinocchio_dls": {"time_budget": 0.01}, "mink": {"time_budget": 0.01},
           "trac_ik": {"timeout": 0.002}}
COUNTS: dict[str, Counter] = defaultdict(Counter)
VIOLATIONS: dict[str, list[str]] = defaultdict(list)

_settings = dict(deadline=None, database=None, derandomize=SCALE == 1,
                 suppress_health_check=[HealthCheck.function_scoped_fixture,
                                        HealthCheck.too_slow, HealthCheck.data_too_large])

finite = st.floats(allow_nan=False, allow_infinity=False)
unit = st.floats(-1.0, 1.0)
fraction = st.floats(0.0, 1.0)


def _rotation(quat) -> np.ndarray:
    q = np.asarray(quat, dtype=float)
    n = np.linalg.norm(q)
    return quat_to_rotation(q / n if n > 1e-3 else np.array([1.0, 0, 0, 0]))


@st.composite
def reachable(draw) -> np.ndarray:
    u = np.asarray(draw(st.lists(fraction, min_size=7, max_size=7)))
    return ROBOT.fk(ROBOT.lower + u * (ROBOT.upper - ROBOT.lower))


@st.composite
def unreachable(draw) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = _rotation(draw(st.tuples(unit, unit, unit, unit)))
    direction = np.asarray(draw(st.tuples(unit, unit, unit)))
    norm = np.linalg.norm(direction)
    direction = direction / norm if norm > 1e-3 else np.array([1.0, 0, 0])
    distance = 10.0 ** draw(st.floats(np.log10(UNREACHABLE_DISTANCE), np.log10(MAX_TRANSLATION)))
    direction = direction / max(1.0, np.abs(direction).max())  # every |p_i| ≤ the bound
    pose[:3, 3] = direction * distance
    return pose


@st.composite
def non_rigid(draw) -> np.ndarray:
    """A reachable pose spoilt in one of the ways the contract forbids."""
    pose = draw(reachable())
    how = draw(st.sampled_from(["scale", "shear", "reflect", "bottom", "nan", "inf", "huge",
                                "zero", "far"]))
    if how == "scale":
        factor = draw(st.one_of(st.floats(0.0, 0.999), st.floats(1.001, 1e6),
                                st.floats(-10.0, -0.001), st.sampled_from([1 + 1e-8, 1 - 1e-8])))
        pose[:3, :3] *= factor
    elif how == "shear":
        i, j = draw(st.sampled_from([(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]))
        shear = np.eye(3)
        shear[i, j] = draw(st.one_of(st.floats(1e-6, 10.0), st.floats(-10.0, -1e-6)))
        pose[:3, :3] = pose[:3, :3] @ shear
    elif how == "reflect":
        pose[:3, :3] = pose[:3, :3] @ np.diag(draw(st.sampled_from(
            [[1.0, 1.0, -1.0], [-1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]])))
    elif how == "far":  # beyond the translation bound, up to the largest float
        pose[draw(st.integers(0, 2)), 3] = draw(st.sampled_from([-1.0, 1.0])) * draw(
            st.floats(MAX_TRANSLATION, 1.7e308, exclude_min=True))
    elif how == "bottom":
        k = draw(st.integers(0, 3))
        pose[3, k] = draw(finite.filter(lambda v, k=k: v != (1.0 if k == 3 else 0.0)))
    else:
        value = {"nan": np.nan, "inf": draw(st.sampled_from([np.inf, -np.inf])),
                 "huge": draw(st.sampled_from([1e200, -1e308, 1.7e308])), "zero": 0.0}[how]
        i, j = draw(st.integers(0, 2)), draw(st.integers(0, 3 if how in ("nan", "inf") else 2))
        if how == "zero":
            pose[:3, :3] = 0.0
        else:
            pose[i, j] = value
    return pose


@st.composite
def perturbed(draw) -> np.ndarray:
    """A reachable pose with its rotation perturbed by 10^-13..10^-7: on either side of the
    1e-9 tolerance (valid or not, as the contract decides)."""
    pose = draw(reachable())
    noise = np.asarray(draw(st.lists(unit, min_size=9, max_size=9))).reshape(3, 3)
    pose[:3, :3] += noise * 10.0 ** draw(st.floats(-13.0, -7.0))
    return pose


malformed = st.one_of(
    st.none(), st.text(max_size=5), st.dictionaries(st.text(max_size=2), finite, max_size=2),
    st.lists(finite, max_size=20),
    st.builds(lambda n, m: np.zeros((n, m)), st.integers(0, 6), st.integers(0, 6))
    .filter(lambda a: a.shape != (4, 4)),
    st.builds(lambda p: p.astype(complex) + 1j * (p != 0), reachable()),
    st.builds(lambda p: p.astype(complex), reachable()),
    st.builds(lambda p: p.astype(bool), reachable()),
    st.builds(lambda p: [*[list(r) for r in p][:3], [0, 0, 1]], reachable()),
)


@st.composite
def layout(draw, inner) -> object:
    """A valid pose given in another memory layout or container."""
    pose = draw(inner)
    how = draw(st.sampled_from(["fortran", "readonly", "strided", "list", "float32ish",
                                "big-endian"]))
    if how == "fortran":
        return np.asfortranarray(pose)
    if how == "readonly":
        pose.setflags(write=False)
        return pose
    if how == "strided":
        wide = np.zeros((4, 8))
        wide[:, ::2] = pose
        return wide[:, ::2]
    if how == "list":
        return pose.tolist()
    if how == "big-endian":
        return pose.astype(">f8")
    return np.asarray(pose, dtype=np.longdouble)


targets = st.one_of(
    st.tuples(st.just("reachable"), reachable()),
    st.tuples(st.just("unreachable"), unreachable()),
    st.tuples(st.just("non_rigid"), non_rigid()),
    st.tuples(st.just("perturbed"), perturbed()),
    st.tuples(st.just("malformed"), malformed),
    st.tuples(st.just("layout"), layout(st.one_of(reachable(), unreachable()))),
)


@st.composite
def seeds(draw) -> tuple[str, object]:
    how = draw(st.sampled_from(["none", "within", "outside", "beyond", "nan", "length", "type",
                                "view"]))
    inside = ROBOT.lower + np.asarray(draw(st.lists(fraction, min_size=7, max_size=7))) * (
        ROBOT.upper - ROBOT.lower)
    if how == "none":
        return "valid", None
    if how == "within":
        return "valid", inside
    if how == "outside":
        k = draw(st.integers(0, 6))
        inside[k] = draw(st.floats(-MAX_JOINT_ABS, MAX_JOINT_ABS))
        return "valid", inside
    if how == "beyond":
        inside[draw(st.integers(0, 6))] = draw(st.one_of(
            st.floats(MAX_JOINT_ABS, 1e308, exclude_min=True),
            st.floats(-1e308, -MAX_JOINT_ABS, exclude_max=True)))
        return "invalid", inside
    if how == "nan":
        inside[draw(st.integers(0, 6))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        return "invalid", inside
    if how == "length":
        return "invalid", np.zeros(draw(st.integers(0, 14).filter(lambda n: n != 7)))
    if how == "type":
        return "invalid", draw(st.one_of(st.text(max_size=3), st.just({"q": 1}),
                                         st.just(inside.astype(complex))))
    view = np.repeat(inside, 2)[::2]
    return "valid", view


def _solver(name: str):
    return solvers.make(name, ROBOT, **OPTIONS.get(name, {}))


def _expected_valid(kind: str, target: object) -> bool:
    if kind in ("reachable", "unreachable", "layout"):
        return True
    if kind == "perturbed":
        return pose_defect(np.asarray(target)) is None
    return False


def _violation(name: str, what: str, detail: str) -> None:
    """A broken property: fails at once in CI (hypothesis then shrinks it to a minimal case);
    in a scaled run it is counted, its first cases kept, and the test fails at its end, so
    the counts of the whole run are complete."""
    if SCALE == 1:
        pytest.fail(f"{name}: {what}: {detail}")
    COUNTS[name][f"VIOLATION {what}"] += 1
    if len(VIOLATIONS[name]) < 5:
        VIOLATIONS[name].append(f"{what}: {detail}"[:600])


def _check_case(name, solver, kind, target, seed_kind, seed) -> None:
    counts = COUNTS[name]
    counts["cases"] += 1
    valid = _expected_valid(kind, target) and seed_kind == "valid"
    counts[f"target {kind}{'' if _expected_valid(kind, target) else ' (invalid)'}"] += 1
    counts[f"seed {seed_kind}"] += 1
    case = f"{kind} target {np.asarray(target).tolist() if kind != 'malformed' else target!r}, " \
           f"seed {np.asarray(seed).tolist() if isinstance(seed, np.ndarray) else seed!r}"
    try:
        result = solver.solve(target, seed)
    except (InvalidPoseError, InvalidJointsError) as exc:
        counts[f"refused {type(exc).__name__}"] += 1
        if valid:
            _violation(name, "valid input refused", f"{exc}; {case}")
        return
    except Exception as exc:  # a foreign exception (or another TestbedError): the failure sought
        counts["foreign exceptions"] += 1
        _violation(name, "foreign exception", f"{type(exc).__name__}: {exc}; {case}")
        return
    if not valid:
        _violation(name, "invalid input accepted", f"{result.status.value}; {case}")
        return
    counts[f"status {result.status.value}"] += 1
    if result.q is not None:
        q = np.asarray(result.q)
        if not (q.shape == (7,) and np.all(np.isfinite(q))):
            _violation(name, "malformed joints", f"{q!r}; {case}")
            return
    if result.success:
        counts["claimed"] += 1
        counts[f"claimed on {kind}"] += 1
        if kind == "unreachable":
            _violation(name, "claimed success on an unreachable target", case)
            return
        verdict = verify(ROBOT, target, result.q, solver.tolerance)
        if not verdict.success:
            _violation(name, "false success", f"{verdict.reason}; q {result.q.tolist()}; {case}")
            return
        counts["claimed and verified"] += 1


@pytest.mark.parametrize("name", solvers.available())
def test_hostile_inputs(name, capfd):
    solver = _solver(name)

    @settings(max_examples=max(1, int(EXAMPLES.get(name, OTHERS) * SCALE)), **_settings)
    @given(targets, seeds())
    def run(case, seed_case):
        _check_case(name, solver, *case, *seed_case)

    run()
    out = capfd.readouterr().out
    assert out == "", f"{name} printed on stdout: {out[:200]!r}"
    assert not VIOLATIONS[name], "\n".join(VIOLATIONS[name])


@pytest.mark.parametrize("name", ["arm_angle", "arm_angle_fixed", "arm_angle_grid",
                                  "pinocchio_dls"])
def test_hostile_batches_equal_solve(name):
    """Batches of hostile rows (targets of every kind, numeric seeds of every kind): each row's
    status and joints equal ``solve`` on that row; invalid rows have code 4."""
    # deterministic only while the iteration count, not the clock, ends a solve
    solver = solvers.make(name, ROBOT, time_budget=10.0) if name == "pinocchio_dls" else \
        _solver(name)
    numeric = st.one_of(reachable(), unreachable(), non_rigid(), perturbed())
    numeric_seed = seeds().filter(lambda s: s[1] is not None and np.shape(s[1]) == (7,)
                                  and np.asarray(s[1]).dtype.kind == "f")

    @settings(max_examples=max(1, int((40 if name.startswith("arm") else 8) * SCALE)),
              **_settings)
    @given(st.lists(st.tuples(numeric, numeric_seed), min_size=1, max_size=12))
    def run(rows):
        batch = np.stack([t for t, _ in rows])
        seed_rows = np.stack([np.asarray(s) for _, (_, s) in rows])
        q, status = solver.solve_batch(batch, seed_rows)
        COUNTS[f"{name} batch"]["rows"] += len(rows)
        for i, (target, (_, seed)) in enumerate(rows):
            try:
                result = solver.solve(target, seed)
            except (InvalidPoseError, InvalidJointsError):
                assert BATCH_STATUSES[status[i]] is Status.INVALID_INPUT
                assert np.isnan(q[i]).all()
                COUNTS[f"{name} batch"]["invalid rows"] += 1
                continue
            assert BATCH_STATUSES[status[i]] is result.status
            if result.q is None:
                assert np.isnan(q[i]).all()
            else:
                np.testing.assert_array_equal(q[i], result.q)

    run()


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    if REPORT:
        with open(REPORT, "w") as handle:
            json.dump({"scale": SCALE, "counts": {k: dict(v) for k, v in COUNTS.items()},
                       "violations": dict(VIOLATIONS)}, handle, indent=2, sort_keys=True)
