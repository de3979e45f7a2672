"""``ik-testbed bench --overhead``: each peer's wrapper against the bare library call, with a
shared seed and with a new seed per call.

For every available peer, on the same random reachable targets in one process, four calls are
timed per target, in an order that rotates from target to target (so drift and cache effects
fall on all alike): the wrapper's ``solve(target, seed)`` and the bare library call, each with
the shared mid-range seed and with a new random seed within the limits per call (the seed
policies of :mod:`testbed.bench_rules`). For the locked-joint peers (``eaik``, ``ik_geo``) a
fifth call times the library's robot being built for the new seed's locked value and then
called, as a direct user of the library would have to do for a new value. Printed: the median
times, the wrapper ÷ bare ratios (goal ≤ 1.3× with the shared seed), and for the locked-joint
peers the new-seed wrapper ÷ the shared-seed wrapper (goal ≤ 1.5×) and ÷ the bare call (goal
≤ 2×).

"Bare" is the library's own call with everything that can be built once built once (outside the
timed region: the library's robot, solver or plant; for a locked-joint peer the robot for the
seed's locked value, kept apart from the wrapper's cache so that the wrapper pays for its own)
and the inputs already in the library's format (quaternions, locked chains, rotations as
tuples for ik-geo, seeds prepared untimed). The wrapper's time therefore includes all it adds:
input validation, conversions, for a new locked value the library robot, choosing among
candidates, a claim check (ikpy: the library's FK, as it gives no success flag; eaik and
ik_geo: a compiled FK of the chosen candidate on the axes the libraries are given), and the
``IKResult``. For peers whose documented use is a loop of library calls (pybullet's
accurate-IK loop, pink's differential IK iterated to convergence, drake's program built per
target), the bare side is that same loop written directly against the library.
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
"""Peers slower than this per warm solve get a fifth of the targets, at least 10 (their medians
settle sooner than the run time grows)."""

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


def _library_cache(solver: Any) -> Callable[[float], Any]:
    """A locked-joint peer's library robot for a locked value, built untimed and kept apart
    from the solver's own cache (so that the wrapper's first call with a value pays for it)."""
    built: dict[float, Any] = {}

    def library(value: float) -> Any:
        robot = built.get(value)
        if robot is None:
            robot = built[value] = solver._build(value)
        return robot

    return library


def _lock_value(solver: Any, seed: np.ndarray) -> float:
    """The locked value the wrapper uses for ``seed`` (within the joint's limits)."""
    from solvers.locked_joint import lock_value_in_limits

    return lock_value_in_limits(float(seed[solver._locked]), *solver._lock_range)[0]


def _eaik(solver: Any) -> tuple[Prepare, Call]:
    library = _library_cache(solver)

    def prepare(target, seed):
        return library(_lock_value(solver, seed)), target

    def call(args):
        solution = args[0].calculate_IK(args[1])
        return solution.Q, solution.is_LS

    return prepare, call


def _ik_geo_inputs(target: np.ndarray, home_rotation_t: np.ndarray) -> tuple:
    """ik-geo's inputs for ``target``: (R · R_homeᵀ)ᵀ and p as tuples (its fastest input), by
    the wrapper's compiled helper (:func:`solvers.ik_geo_ik.library_frame`)."""
    from solvers.ik_geo_ik import library_frame

    return library_frame(target, home_rotation_t)


def _ik_geo(solver: Any) -> tuple[Prepare, Call]:
    library = _library_cache(solver)

    def prepare(target, seed):
        robot, home_rotation_t = library(_lock_value(solver, seed))
        return (robot, *_ik_geo_inputs(target, home_rotation_t))

    return prepare, lambda args: args[0].get_ik(args[1], args[2])


def build_and_call(name: str, solver: Any) -> tuple[Prepare, Call] | None:
    """For a locked-joint peer, (untimed preparation, timed call) of the library robot built
    for the seed's locked value and then called, as a direct user of the library does for a new
    value (EAIK: its constructor with ``fixed_axes`` on arrays converted once; ik-geo: the
    locked 6R chain, computed by the compiled Rodrigues rotation, its factory, and the target
    in its convention by the compiled helper); None for the other peers."""
    if name == "eaik":
        def call(args):
            solution = solver._build(args[0]).calculate_IK(args[1])
            return solution.Q, solution.is_LS

        return (lambda target, seed: (_lock_value(solver, seed), target)), call
    if name == "ik_geo":
        def call_geo(args):
            robot, home_rotation_t = solver._build(args[0])
            return robot.get_ik(*_ik_geo_inputs(args[1], home_rotation_t))

        return (lambda target, seed: (_lock_value(solver, seed), target)), call_geo
    return None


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


Series = tuple[str, Callable[..., Any], tuple]


def time_series(solver: Any, name: str, targets: np.ndarray, shared: np.ndarray,
                seeds: np.ndarray) -> dict[str, np.ndarray]:
    """Per-target times (ns) of the wrapper and the bare call with the ``shared`` seed and
    with ``seeds[i]`` for target i (and, for a locked-joint peer, of the library built for
    that seed's locked value and called), the calls' order rotating from target to target."""
    prepare, call = bare_call(name, solver)
    build = build_and_call(name, solver)
    solve = solver.solve
    labels = ["wrapper_shared", "bare_shared", "wrapper_random", "bare_random"]
    if build is not None:
        labels.append("build_and_call_random")
    times = {label: np.empty(len(targets)) for label in labels}
    clock = time.perf_counter_ns
    for i, target in enumerate(targets):
        seed = seeds[i]
        shared_args, seed_args = prepare(target, shared), prepare(target, seed)
        calls: list[Series] = [
            ("wrapper_shared", solve, (target, shared)), ("bare_shared", call, (shared_args,)),
            ("wrapper_random", solve, (target, seed)), ("bare_random", call, (seed_args,))]
        if build is not None:
            calls.append(("build_and_call_random", build[1], (build[0](target, seed),)))
        turn = i % len(calls)
        for label, run, args in calls[turn:] + calls[:turn]:
            start = clock()
            run(*args)
            times[label][i] = clock() - start
    return times


LOCKED_GOALS = {"random_vs_shared": 1.5, "random_vs_bare": 2.0}
"""Goals of the locked-joint peers with a new seed per call: ÷ the same wrapper with the shared
seed, and ÷ the bare library call for that seed (its robot built for the new locked value, then
called: what the library itself needs for a new value). The ratio to the call with the robot
prebuilt is printed beside it."""


def _row(name: str, targets: int, times: dict[str, np.ndarray]) -> dict[str, Any]:
    """The figures of one peer: medians (µs) of every series and the ratios of medians."""
    med = {label: float(np.median(ns)) / 1e3 for label, ns in times.items()}
    row: dict[str, Any] = {
        "targets": targets,
        "wrapper_median_us": med["wrapper_shared"], "bare_median_us": med["bare_shared"],
        "ratio": med["wrapper_shared"] / med["bare_shared"],
        "ratio_of_means": float(times["wrapper_shared"].mean() / times["bare_shared"].mean()),
        "random_seed": {
            "wrapper_median_us": med["wrapper_random"], "bare_median_us": med["bare_random"],
            "ratio": med["wrapper_random"] / med["bare_random"],
            "ratio_of_means": float(times["wrapper_random"].mean()
                                    / times["bare_random"].mean()),
            "vs_shared_seed": med["wrapper_random"] / med["wrapper_shared"]},
        "p95_us": {label: float(np.percentile(ns, 95)) / 1e3 for label, ns in times.items()},
    }
    if "build_and_call_random" in med:
        row["random_seed"]["build_and_call_median_us"] = med["build_and_call_random"]
        row["random_seed"]["vs_build_and_call"] = \
            med["wrapper_random"] / med["build_and_call_random"]
    return row


def _goal_note(name: str, row: dict[str, Any]) -> str:
    """Which goals a peer meets: ≤ GOAL with the shared seed; for the locked-joint peers with a
    new seed per call ≤ 1.5× the shared-seed wrapper and ≤ 2× the library built and called."""
    checks = [("shared", row["ratio"], GOAL)]
    if "vs_build_and_call" in row["random_seed"]:
        checks += [("new÷shared", row["random_seed"]["vs_shared_seed"],
                    LOCKED_GOALS["random_vs_shared"]),
                   ("new÷(build+call)", row["random_seed"]["vs_build_and_call"],
                    LOCKED_GOALS["random_vs_bare"])]
    return ", ".join(f"{label} {'met' if value <= goal else 'missed'} (≤ {goal})"
                     for label, value, goal in checks)


def run_overhead(robot_name: str, n: int, out: str | Path | None = None) -> dict[str, Any]:
    """Time every available peer's wrapper against its bare call, with the shared seed and a
    new seed per call; print and return the figures (also written to ``out/overhead.json``
    when ``out`` is given)."""
    import solvers
    from testbed import load_robot, random_reachable_targets
    from testbed.bench_rules import (
        SEED_POLICIES,
        format_load,
        load_average,
        policy_seeds,
        settings_source,
    )
    from testbed.metadata import system_metadata

    robot = load_robot(robot_name)
    shared = robot.neutral
    all_targets, _ = random_reachable_targets(robot, n, seed=1)
    all_seeds = policy_seeds(robot, n, "random")
    rows: dict[str, dict] = {}
    skipped = {}
    settings = {}
    load_before, metadata = load_average(), system_metadata()
    print(f"wrapper vs bare library call, {robot_name}, {n} random reachable targets; seeds: "
          f"{SEED_POLICIES['shared']} (shared) and {SEED_POLICIES['random']} (new); the calls "
          f"take turns per target; {format_load(load_before)}")
    print(f"{'peer':<10}{'targets':>8}{'shared: wrapper / bare µs':>27}{'ratio':>7}"
          f"{'new: wrapper / bare µs':>24}{'ratio':>7}{'new÷shared':>11}"
          f"{'build+call µs':>15}{'ratio':>7}  goals")
    for name in PEERS:
        if name not in solvers.available():
            skipped[name] = solvers.unavailable().get(name, "not registered")
            continue
        try:
            solver = solvers.make(name, robot)
        except Exception as exc:  # a peer that refuses the robot is reported, not fatal
            skipped[name] = str(exc)
            continue
        settings[name] = settings_source(name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prepare, call = bare_call(name, solver)
            solver.warmup()
            call(prepare(all_targets[0], shared))
            lap = []
            for target in all_targets[:3]:
                start = time.perf_counter()
                solver.solve(target, shared)
                lap.append(time.perf_counter() - start)
            slow = float(np.median(lap)) > SLOW_SOLVE_S
            count = max(10, n // 5) if slow else n
            times = time_series(solver, name, all_targets[:count], shared, all_seeds[:count])
        rows[name] = row = _row(name, count, times)
        new = row["random_seed"]
        built = new.get("build_and_call_median_us")
        built_text = "" if built is None else f"{built:.1f}"
        built_ratio = "" if built is None else f"{new['vs_build_and_call']:.2f}"
        print(f"{name:<10}{count:>8}{row['wrapper_median_us']:>16.1f} / "
              f"{row['bare_median_us']:<8.1f}{row['ratio']:>7.2f}"
              f"{new['wrapper_median_us']:>13.1f} / {new['bare_median_us']:<8.1f}"
              f"{new['ratio']:>7.2f}{new['vs_shared_seed']:>11.2f}"
              f"{built_text:>15}{built_ratio:>7}  {_goal_note(name, row)}")
    for name, reason in skipped.items():
        print(f"{name:<10} skipped: {reason}")
    print("settings (each peer's defaults):")
    for name, text in settings.items():
        print(f"  {name:<10}{text}")
    load_after = load_average()
    print(format_load(load_after))
    result = {"robot": robot_name, "goal": GOAL, "locked_goals": LOCKED_GOALS,
              "seed_policies": SEED_POLICIES, "peers": rows, "skipped": skipped,
              "settings": settings, "load_average": {"before": load_before,
                                                     "after": load_after},
              "metadata": metadata}
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "overhead.json").write_text(json.dumps(result, indent=2))
    return result
