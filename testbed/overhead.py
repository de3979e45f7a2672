"""``ik-testbed bench --overhead``: each peer's wrapper against the bare library call.

For every available peer, the wrapper's ``solve(target, seed)`` and the bare library call on the
same target and seed are timed in one process, alternating per target (the order flips every
target, so drift and cache effects fall on both alike), and the ratio of the median times is
printed (goal ≤ 1.3×).

"Bare" is the library's own call with everything that can be built once built once (outside the
timed region: the library's robot, solver or plant) and the inputs already in the library's
format (quaternions, locked chains and seeds prepared untimed). The wrapper's time therefore
includes all it adds: input validation, conversions, choosing among candidates, a claim check
(ikpy: the library's FK, as it gives no success flag; eaik and ik_geo: a compiled FK of the
chosen candidate on the axes the libraries are given), and the ``IKResult``.
For peers whose documented use is a loop of library calls (pybullet's accurate-IK loop, pink's
differential IK iterated to convergence, drake's program built per target), the bare side is
that same loop written directly against the library.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

PEERS = ("trac_ik", "eaik", "ik_geo", "rtb_lm", "rtb_nr", "rtb_gn", "ikpy", "pybullet", "pink",
         "drake")
GOAL = 1.3
SLOW_SOLVE_S = 1e-3
"""Peers slower than this per warm solve get a fifth of the targets (their medians settle
sooner than the run time grows)."""

Prepare = Callable[[np.ndarray, np.ndarray], Any]
Call = Callable[[Any], Any]


def bare_call(name: str, solver: Any) -> tuple[Prepare, Call]:
    """(untimed preparation of the library's inputs, timed bare library call) for a peer."""
    return _BARE[name](solver)


def _trac_ik(solver: Any) -> tuple[Prepare, Call]:
    import pytracik

    from solvers.trac_ik import _quaternion_xyzw

    def prepare(target, seed):
        return (solver._solver, np.clip(seed, solver._lo32, solver._hi32), target[0, 3],
                target[1, 3], target[2, 3], *_quaternion_xyzw(target))

    return prepare, lambda args: pytracik.ik(*args)


def _eaik(solver: Any) -> tuple[Prepare, Call]:
    def prepare(target, seed):
        return solver.library_for(float(seed[solver._locked])), target

    def call(args):
        solution = args[0].calculate_IK(args[1])
        return solution.Q, solution.is_LS

    return prepare, call


def _ik_geo(solver: Any) -> tuple[Prepare, Call]:
    def prepare(target, seed):
        library, home_rotation_t = solver.library_for(float(seed[solver._locked]))
        return library, (target[:3, :3] @ home_rotation_t).T.copy(), target[:3, 3].copy()

    return prepare, lambda args: args[0].get_ik(args[1], args[2])


def _rtb(solver: Any) -> tuple[Prepare, Call]:
    opt, method = solver.options, getattr(solver.ets, solver.method)

    def call(args):
        return method(args[0], q0=args[1], ilimit=opt.ilimit, slimit=opt.slimit, tol=opt.tol,
                      **solver.extra)

    return (lambda target, seed: (target, seed)), call


def _ikpy(solver: Any) -> tuple[Prepare, Call]:
    def prepare(target, seed):
        start = solver._full.copy()
        start[solver._active] = seed
        return target, start

    def call(args):
        return solver.chain.inverse_kinematics_frame(args[0], initial_position=args[1],
                                                     orientation_mode="all")

    return prepare, call


def _pybullet(solver: Any) -> tuple[Prepare, Call]:
    from solvers.pybullet_ik import _angle_between
    from testbed.poses import rotation_to_quat

    p, opt, body, tip, client = solver._p, solver.options, solver._body, solver._tip, \
        solver._client
    joints, limits = solver._joints, solver._limits
    lower, upper = solver.robot.lower.tolist(), solver.robot.upper.tolist()

    def prepare(target, seed):
        w, x, y, z = rotation_to_quat(target[:3, :3])
        return target[:3, 3].tolist(), [float(x), float(y), float(z), float(w)], seed.tolist()

    def call(args):
        position, orientation, q = args
        for _ in range(opt.max_calls):
            rest = {"restPoses": q} if opt.null_space else {}
            answer = p.calculateInverseKinematics(
                body, tip, position, orientation, currentPositions=q,
                maxNumIterations=opt.iterations, residualThreshold=opt.residual_threshold,
                physicsClientId=client, **limits, **rest)
            q = [min(max(v, lo), hi) for v, lo, hi in zip(answer, lower, upper)]
            for joint, value in zip(joints, q):
                p.resetJointState(body, joint, value, physicsClientId=client)
            state = p.getLinkState(body, tip, computeForwardKinematics=True,
                                   physicsClientId=client)
            if np.linalg.norm(np.subtract(state[4], position)) <= opt.position_tolerance and \
                    _angle_between(state[5], orientation) <= opt.rotation_tolerance:
                break
        return q

    return prepare, call


def _pink(solver: Any) -> tuple[Prepare, Call]:
    import pinocchio as pin

    pink, opt, robot, task = solver._pink, solver.options, solver.robot, solver._task

    def call(args):
        target, seed = args
        configuration = pink.Configuration(robot.model, solver._data, seed, copy_data=False)
        task.set_target(target)
        for _ in range(opt.max_iterations):
            err = task.compute_error(configuration)
            if np.linalg.norm(err[:3]) < opt.position_eps and \
                    np.linalg.norm(err[3:]) < opt.rotation_eps:
                break
            try:
                velocity = pink.solve_ik(configuration, [task], opt.dt, solver=opt.qp_solver,
                                         damping=opt.damping, limits=solver._limits,
                                         safety_break=False)
            except solver._no_solution:
                break
            configuration.update(np.clip(configuration.integrate(velocity, opt.dt),
                                         robot.lower, robot.upper))
        return configuration.q

    return (lambda target, seed: (pin.SE3(target), seed)), call


def _drake(solver: Any) -> tuple[Prepare, Call]:
    d = solver._d

    def prepare(target, seed):
        return target[:3, 3].copy(), d.RotationMatrix(target[:3, :3]), seed

    def call(args):
        position, rotation, seed = args
        ik = d.InverseKinematics(solver._plant, solver._context, with_joint_limits=True)
        ik.AddPositionConstraint(solver._tip, solver._zero, solver._world, position, position)
        ik.AddOrientationConstraint(solver._world, rotation, solver._tip, solver._identity, 0.0)
        return solver._snopt.Solve(ik.prog(), seed, solver._solver_options).GetSolution(ik.q())

    return prepare, call


_BARE: dict[str, Callable[[Any], tuple[Prepare, Call]]] = {
    "trac_ik": _trac_ik, "eaik": _eaik, "ik_geo": _ik_geo, "rtb_lm": _rtb, "rtb_nr": _rtb,
    "rtb_gn": _rtb, "ikpy": _ikpy, "pybullet": _pybullet, "pink": _pink, "drake": _drake,
}


def time_pair(solver: Any, prepare: Prepare, call: Call, targets: np.ndarray,
              seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-target times (ns) of ``solver.solve`` and the bare call, alternating their order."""
    wrapper_ns = np.empty(len(targets))
    bare_ns = np.empty(len(targets))
    clock = time.perf_counter_ns
    for i, target in enumerate(targets):
        args = prepare(target, seed)
        for first_wrapper in ((True, False) if i % 2 == 0 else (False, True)):
            if first_wrapper:
                start = clock()
                solver.solve(target, seed)
                wrapper_ns[i] = clock() - start
            else:
                start = clock()
                call(args)
                bare_ns[i] = clock() - start
    return wrapper_ns, bare_ns


def run_overhead(robot_name: str, n: int, out: str | Path | None = None) -> dict[str, dict]:
    """Time every available peer's wrapper against its bare call; print and return the figures
    (also written to ``out/overhead.json`` when ``out`` is given)."""
    import solvers
    from testbed import load_robot, random_reachable_targets

    robot = load_robot(robot_name)
    seed = robot.neutral
    all_targets, _ = random_reachable_targets(robot, n, seed=1)
    rows: dict[str, dict] = {}
    skipped = {}
    print(f"wrapper vs bare library call, {robot_name}, random reachable targets, seed = mid-range"
          f" q, alternating per target (goal ≤ {GOAL}×)")
    print(f"{'peer':<10}{'targets':>8}{'wrapper µs':>12}{'bare µs':>10}{'ratio':>8}  goal")
    for name in PEERS:
        if name not in solvers.available():
            skipped[name] = solvers.unavailable().get(name, "not registered")
            continue
        try:
            solver = solvers.make(name, robot)
        except Exception as exc:  # a peer that refuses the robot is reported, not fatal
            skipped[name] = str(exc)
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prepare, call = bare_call(name, solver)
            solver.warmup()
            call(prepare(all_targets[0], seed))
            lap = []
            for target in all_targets[:3]:
                start = time.perf_counter()
                solver.solve(target, seed)
                lap.append(time.perf_counter() - start)
            slow = float(np.median(lap)) > SLOW_SOLVE_S
            targets = all_targets[: max(20, n // 5)] if slow else all_targets
            wrapper_ns, bare_ns = time_pair(solver, prepare, call, targets, seed)
        wrapper, bare = float(np.median(wrapper_ns)) / 1e3, float(np.median(bare_ns)) / 1e3
        ratio = wrapper / bare
        rows[name] = {"targets": len(targets), "wrapper_median_us": wrapper,
                      "bare_median_us": bare, "ratio": ratio,
                      "ratio_of_means": float(wrapper_ns.mean() / bare_ns.mean())}
        print(f"{name:<10}{len(targets):>8}{wrapper:>12.1f}{bare:>10.1f}{ratio:>8.2f}  "
              f"{'met' if ratio <= GOAL else f'missed by {ratio - GOAL:.3f}×'}")
    for name, reason in skipped.items():
        print(f"{name:<10} skipped: {reason}")
    result = {"robot": robot_name, "goal": GOAL, "peers": rows, "skipped": skipped}
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "overhead.json").write_text(json.dumps(result, indent=2))
    return result
