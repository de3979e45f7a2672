"""Reference answers of the arm-angle ``solve`` for the lean-path tests (not a test module).

:func:`reference_solve` is the Python wrapper of ``ArmAngleSolver.solve`` as it was built on
the dispatcher of ``kernels.entry`` (``kernels.entry_near`` on a near-S-R-S arm) with an
eagerly built ``info`` dict (and the near-S-R-S additions of ``_solve_near_srs``), kept here
verbatim in behaviour so that the lean path can be compared with it bit for bit on the same
compiled kernel. :func:`cases` gives the inputs:
random reachable targets from random seeds, from the shared mid-range seed and from the
default seed, seeds far outside the limits, targets at shoulder, elbow and wrist
singularities, unreachable targets, and inputs that break the contract (with every memory
layout that takes the Python check's copying path). :func:`record` turns an answer (or the
exception raised) into a comparable tuple: ``q`` as bytes, status, iterations, message and
``repr`` of the ``info`` items in order, so floats are compared exactly.

Run as ``python -m tests.solve_reference OUT.pkl`` to store the records of the solver as it is
(used to check a change of the compiled code against the previous commit's answers).
"""

from __future__ import annotations

import pickle
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

import solvers
from solvers.arm_angle import kernels as K
from solvers.base import IKResult, Status
from testbed import load_robot, random_reachable_targets
from testbed.poses import check_joints, check_pose

VENDOR_NERO = Path(__file__).with_name("data") / "nero_description.urdf"

_STATUS = {K.ST_SOLVED: Status.SOLVED, K.ST_UNREACHABLE: Status.UNREACHABLE,
           K.ST_JOINT_LIMITS: Status.JOINT_LIMITS, K.ST_SINGULAR: Status.SOLVED,
           K.ST_NOT_CONVERGED: Status.NOT_CONVERGED}
_MESSAGES = {K.ST_SOLVED: "closed form", K.ST_UNREACHABLE: "wrist centre out of reach",
             K.ST_JOINT_LIMITS: "no branch has a feasible arm angle",
             K.ST_SINGULAR: "closed form at a singular configuration",
             K.ST_NOT_CONVERGED: "closed form of the idealised S-R-S geometry; its refinement "
             "on the true model did not reach the tolerance"}


def reference_solve(solver: Any, target: Any, seed: Any = None) -> IKResult:
    """The answer of ``solver.solve(target, seed)`` by the reference wrapper (module
    docstring); the same exceptions for refused input."""
    nd, f64 = np.ndarray, np.dtype(np.float64)
    if type(target) is not nd or target.dtype is not f64 or target.ndim != 2 \
            or not target.flags.carray:
        target = check_pose(target, "target")
    if seed is None:
        seed = solver._neutral
    elif type(seed) is not nd or seed.dtype is not f64 or seed.ndim != 1 \
            or not seed.flags.carray:
        seed = check_joints(seed, 7, "seed")
    q = np.empty(7)
    entry = K.entry_near if solver.near_srs else K.entry  # a near-S-R-S arm's is refined
    code, psi, s2, s4, s6, switched, feasible, mask = entry(solver._buffer, target, seed, q)
    if code == K.ST_BAD_INPUT:
        check_pose(target, "target")
        check_joints(seed, 7, "seed")
        raise AssertionError("refused by the compiled check, accepted by the Python check")
    if code == K.ST_UNREACHABLE:
        return IKResult(None, Status.UNREACHABLE, 0, _MESSAGES[code])
    details = {"psi": psi, "branch": (s2, s4, s6), "branch_switched": switched == 1,
               "dangerous_joints": mask, "singular": code == K.ST_SINGULAR}
    if switched:
        details["feasible_branches"] = feasible
    result = IKResult(q, _STATUS[code], 0, _MESSAGES[code], details)
    if not solver.near_srs:
        return result
    steps, perr, rerr = solver._buffer[solver._refine_slot].tolist()
    steps = int(steps)
    info = dict(result.info)
    info["refine_steps"] = steps
    info["true_position_error"] = perr
    info["true_rotation_error"] = rerr
    info["geometry"] = solver._geometry_text
    message = result.message
    if result.status is Status.SOLVED:
        message += "; refined on the true model"
    return IKResult(result.q, result.status, steps, message, info)


def record(call: Any, *args: Any) -> tuple:
    """``call(*args)``'s answer as a comparable tuple (module docstring), or the type and
    message of the exception it raised."""
    try:
        result = call(*args)
    except Exception as exc:  # the refusal is part of the behaviour compared
        return ("raised", type(exc).__name__, str(exc))
    q = None if result.q is None else (result.q.dtype.str, result.q.shape, result.q.tobytes())
    return (q, result.status, result.iterations, result.message,
            repr(list(result.info.items())), result.success)


def singular_configurations(robot: Any, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` configurations within the limits with the shoulder, the elbow or the wrist
    middle joint at 0 (singular or straight for the built-in arms), in turn."""
    qs = robot.random_q(rng, n)
    for i in range(n):
        joint = (1, 3, 5)[i % 3]
        if robot.lower[joint] <= 0.0 <= robot.upper[joint]:
            qs[i, joint] = 0.0
    return qs


def cases(robot: Any, n: int, rng_seed: int = 11) -> Iterator[tuple[str, Any, Any]]:
    """(case name, target, seed) inputs of the comparison for ``robot`` (module docstring);
    ``n`` random targets per seed policy."""
    rng = np.random.default_rng(rng_seed)
    targets, _ = random_reachable_targets(robot, n, seed=rng_seed)
    seeds = robot.random_q(rng, n)
    for i in range(n):
        yield "random seed", targets[i], seeds[i]
        yield "shared seed", targets[i], robot.neutral
    for i in range(0, n, 4):
        yield "default seed", targets[i], None
        yield "seed far outside the limits", targets[i], seeds[i] + 2 * np.pi * rng.integers(
            -40, 40, 7)
        yield "seed as a list", targets[i], seeds[i].tolist()
        yield "target as a Fortran array", np.asfortranarray(targets[i]), seeds[i]
    for q in singular_configurations(robot, rng, max(n // 4, 3)):
        target = robot.fk(q)
        yield "singular target", target, q + rng.normal(0.0, 0.05, 7)
        yield "singular target, its own seed", target, q
    for i in range(0, n, 8):
        far = targets[i].copy()
        far[:3, 3] *= 3.0
        yield "unreachable target", far, seeds[i]
    good, seed = targets[0], seeds[0]
    bad = {
        "NaN in the target": (lambda t: t.__setitem__((0, 3), np.nan)),
        "bottom row": (lambda t: t.__setitem__((3, 3), 2.0)),
        "not orthonormal": (lambda t: t.__setitem__((0, 0), t[0, 0] + 1e-6)),
        "far translation": (lambda t: t.__setitem__((1, 3), 1e10)),
    }
    for name, spoil in bad.items():
        target = good.copy()
        spoil(target)
        yield name, target, seed
    reflected = good.copy()
    reflected[:3, 0] *= -1.0
    yield "det −1", reflected, seed
    yield "target 3×3", np.eye(3), seed
    yield "target as a list", good.tolist(), seed
    yield "float32 target", good.astype(np.float32), seed
    readonly = good.copy()
    readonly.flags.writeable = False
    yield "read-only target", readonly, seed
    yield "seed with NaN", good, np.where(np.arange(7) == 2, np.nan, seed)
    yield "seed of 6 joints", good, seed[:6].copy()
    yield "seed too large", good, np.full(7, 2e6)
    yield "seed of strings", good, ["a"] * 7
    yield "seed 2-D", good, seed[None].copy()
    wide = np.zeros((4, 8))
    wide[:, ::2] = good
    yield "target as a strided view", wide[:, ::2], seed
    yield "seed as a strided view", good, np.repeat(seed, 2)[::2]
    yield "both strided, not contiguous", wide[:, ::2], np.repeat(seed, 2)[::2]


def reference_solvers(folder: Path, variant: str = "arm_angle") -> dict[str, Any]:
    """The solvers compared (``variant`` of the arm-angle family): on the built-in S-R-S arms,
    the vendor's NERO URDF and iiwa14 with a shoulder displaced by 0.436 mm (both near-S-R-S;
    the latter written into ``folder``, axis_tolerance 1e-3)."""
    from tests.near_srs_arms import displaced_shoulder_robot

    out = {name: solvers.make(variant, load_robot(name)) for name in ("nero", "iiwa14",
                                                                      "hu2020")}
    out["vendor nero"] = solvers.make(variant, load_robot(VENDOR_NERO))
    out["iiwa14 shoulder 4.36e-4"] = solvers.make(
        variant, displaced_shoulder_robot("iiwa14", 4.36e-4, folder), axis_tolerance=1e-3)
    return out


def all_records(folder: Path, n: int = 200) -> dict[str, list[tuple]]:
    """``{robot or solver: [(case, record of solve)]}`` of the solver as it is."""
    out: dict[str, list[tuple]] = {}
    for name, solver in reference_solvers(folder).items():
        out[name] = [(case, record(solver.solve, t, s))
                     for case, t, s in cases(solver.robot, n)]
    nero = load_robot("nero")
    for variant, count in (("arm_angle_fixed", n), ("arm_angle_grid", 12)):
        solver = solvers.make(variant, nero)
        out[variant] = [(case, record(solver.solve, t, s))
                        for case, t, s in cases(nero, count)]
    return out


if __name__ == "__main__":  # pragma: no cover - a tool
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        records = all_records(Path(tmp))
    Path(sys.argv[1]).write_bytes(pickle.dumps(records))
    print({k: len(v) for k, v in records.items()})
