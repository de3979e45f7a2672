"""The ``ik-testbed`` command line (also ``python -m testbed``).

Exit codes: 0 success, 2 bad input (unknown robot, solver, option or config key).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence

import numpy as np

from testbed.errors import TestbedError


def _cmd_list(args: argparse.Namespace) -> int:
    import solvers
    from solvers.registry import solver_class
    from testbed.robots.catalog import ENTRIES

    if getattr(args, "robot", None):
        from solvers.arm_angle.geometry import srs_summary
        from testbed import load_robot

        print(srs_summary(load_robot(args.robot)))  # S-R-S exactly, near (within what), or not
        return 0
    print("robots:")
    for entry in ENTRIES.values():
        print(f"  {entry.name:<16} {entry.description}")
    print("solvers:")
    missing = solvers.unavailable()
    for name in solvers.registered():
        if name in missing:
            print(f"  {name:<16} UNAVAILABLE: {missing[name]}")
        else:
            print(f"  {name:<16} {solver_class(name).description}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    import solvers
    from testbed import load_robot, random_reachable_targets, verify

    robot = load_robot(args.robot)
    targets, _ = random_reachable_targets(robot, args.n, seed=args.seed)
    print(f"{args.n} random reachable {robot.name} targets, seed = mid-range configuration; "
          "success verified by Pinocchio FK (1e-5 m, 1e-4 rad) and joint limits")
    print(f"{'solver':<16}{'verified':>10}{'median time':>14}")
    for name in solvers.available():
        try:
            solver = solvers.make(name, robot)
        except TestbedError as exc:
            print(f"{name:<16}{'refused':>10}  {exc}")
            continue
        solver.warmup()
        times, results = [], []
        for target in targets:  # timed back to back; verified after (the runner's rule)
            start = time.perf_counter_ns()
            results.append(solver.solve(target))
            times.append(time.perf_counter_ns() - start)
        ok = sum(verify(robot, t, r.q).success for t, r in zip(targets, results))
        print(f"{name:<16}{ok:>6}/{args.n:<3}{np.median(times) / 1e3:>11.1f} µs")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from testbed.config import load_config
    from testbed.runner import run_experiment

    config, text, digest = load_config(args.config)
    out = Path(args.out) if args.out else Path("results") / config.name
    start = time.perf_counter()
    run_experiment(config, out, text, digest, progress=not args.no_progress)
    print(f"wrote {out / 'trials.parquet'} and {out / 'metadata.json'} "
          f"in {time.perf_counter() - start:.0f} s; next: ik-testbed report {out}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from testbed.report import write_report

    run_dir = Path(args.run_dir)
    if not (run_dir / "trials.parquet").is_file():
        raise TestbedError(f"{run_dir}: no trials.parquet (run `ik-testbed run CONFIG` first)")
    path = write_report(run_dir, args.baseline)
    print(f"wrote {path}, {path.with_suffix('.csv')}, {path.with_suffix('.tex')} and figures")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from testbed.bench import run_bench

    if args.tracking:
        from testbed.tracking_bench import run_tracking_bench

        run_tracking_bench(("nero", "iiwa14"), args.out if args.out != "results/bench"
                           else "results/bench_tracking")
        return 0
    run_bench(args.robot, args.n, args.batch, args.out, overhead=args.overhead)
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from testbed.reproduce import reproduce_hu2020

    reproduce_hu2020(args.out, progress=not args.no_progress)
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from pathlib import Path

    import solvers
    from testbed import load_robot, random_reachable_targets
    from testbed.simulate import render_path, trajectory_path

    if args.self_motion:
        robot = load_robot(args.robot)
        solver = solvers.make("arm_angle", robot)
        targets, qs = random_reachable_targets(robot, 1, seed=args.seed)
        path = solver.self_motion(targets[0], np.linspace(-np.pi, np.pi, 721),
                                  solver.branch_of(qs[0]))
        name, title = f"{robot.name}_self_motion", f"{robot.name} null-space sweep (ψ)"
    else:
        if not args.run_dir:
            raise TestbedError("give a run directory or --self-motion")
        robot_name, variant, task, path = trajectory_path(args.run_dir, args.variant, args.task)
        robot = load_robot(robot_name)
        name, title = f"{robot_name}_{task}_{variant}", f"{robot_name} {task} {variant}"
    out = Path(args.out)
    gif, sheet = render_path(robot, path, out, name.replace("[", "_").replace("]", ""), title,
                             renderer=args.renderer)
    print(f"wrote {gif} and {sheet}")
    return 0


def _cmd_export_bag(args: argparse.Namespace) -> int:
    from testbed import load_robot
    from testbed.bag import export_bag
    from testbed.simulate import trajectory_path

    robot_name, variant, task, path = trajectory_path(args.run_dir, args.variant, args.task)
    robot = load_robot(robot_name)
    folder = export_bag(args.out, list(robot.joint_names), path, args.period, robot.base)
    print(f"wrote {folder} ({robot_name} {task} {variant}, topic /joint_states)")
    return 0


def _cmd_ros_node(args: argparse.Namespace) -> int:
    import json

    from testbed.ros_node import run_node

    options = {}
    for item in args.option or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise TestbedError(f"--option {item!r}: expected KEY=VALUE")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    run_node(args.robot, args.solver, options)
    return 0


def _cmd_feasible(args: argparse.Namespace) -> int:
    import solvers
    from testbed import load_robot, random_reachable_targets
    from testbed.feasible_figure import plot_feasible_arm_angles

    robot = load_robot(args.robot)
    targets, _ = random_reachable_targets(robot, 1, seed=args.seed)
    path = plot_feasible_arm_angles(solvers.make("arm_angle", robot), targets[0], args.out)
    print(f"wrote {path}")
    return 0


def _cmd_viewer(args: argparse.Namespace) -> int:
    from testbed.viewer import run_viewer

    return run_viewer(args.robot, args.base, args.tip, args.host, args.port, args.results,
                      args.seed)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ik-testbed``."""
    parser = argparse.ArgumentParser(prog="ik-testbed", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    listing = sub.add_parser("list", help="list robots and solvers")
    listing.add_argument("--robot", help="instead: whether this robot (name or URDF) is S-R-S")
    listing.set_defaults(func=_cmd_list)
    demo = sub.add_parser("demo", help="solve a few NERO targets with every solver")
    demo.add_argument("--robot", default="nero")
    demo.add_argument("-n", type=int, default=20, help="number of targets")
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_cmd_demo)
    run = sub.add_parser("run", help="run an experiment config (TOML)")
    run.add_argument("config")
    run.add_argument("--out", help="output directory (default results/<config name>)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)
    report = sub.add_parser("report", help="summary tables and figures of a run directory")
    report.add_argument("run_dir")
    report.add_argument("--baseline", help="variant for the speed ratios (default: config's)")
    report.set_defaults(func=_cmd_report)
    bench = sub.add_parser("bench", help="speed of arm_angle beside the baselines, and batch")
    bench.add_argument("--robot", default="nero")
    bench.add_argument("-n", type=int, default=10_000, help="random targets per solver")
    bench.add_argument("--batch", type=int, default=100_000, help="targets in the batch test")
    bench.add_argument("--out", default="results/bench", help="run directory of the bench")
    bench.add_argument("--overhead", action="store_true", help="peers: wrapper vs bare library")
    bench.add_argument("--tracking", action="store_true",
                       help="trajectory tracking: arm_angle's continuity modes vs baselines")
    bench.set_defaults(func=_cmd_bench)
    repro = sub.add_parser("reproduce", help="reproduce a paper's comparison (hu2020)")
    repro.add_argument("paper", choices=["hu2020"])
    repro.add_argument("--out", help="output directory (default results/<paper>)")
    repro.add_argument("--no-progress", action="store_true")
    repro.set_defaults(func=_cmd_reproduce)
    sim = sub.add_parser("simulate", help="replay a run's trajectory or a null-space sweep (GIF)")
    sim.add_argument("run_dir", nargs="?", help="run directory with trials.parquet")
    sim.add_argument("--self-motion", action="store_true", help="sweep ψ for a random target")
    sim.add_argument("--robot", default="nero")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--variant")
    sim.add_argument("--task")
    sim.add_argument("--out", default="results/simulate")
    sim.add_argument("--renderer", choices=["auto", "mujoco", "matplotlib"], default="auto")
    sim.set_defaults(func=_cmd_simulate)
    bag = sub.add_parser("export-bag", help="a run's joint path as a ROS 2 bag (MCAP)")
    bag.add_argument("run_dir")
    bag.add_argument("out", help="OUT.mcap: writes the rosbag2 folder OUT/ with OUT.mcap")
    bag.add_argument("--variant")
    bag.add_argument("--task")
    bag.add_argument("--period", type=float, default=1e-3, help="s between messages")
    bag.set_defaults(func=_cmd_export_bag)
    ros = sub.add_parser("ros-node", help="ROS 2 IK node (target_pose, arm_angle → joint_states)")
    ros.add_argument("--robot", default="nero")
    ros.add_argument("--solver", default="arm_angle")
    ros.add_argument("--option", action="append", help="solver option KEY=VALUE (repeatable)")
    ros.set_defaults(func=_cmd_ros_node)
    feas = sub.add_parser("feasible-psi", help="joints against ψ with the feasible set (figure)")
    feas.add_argument("--robot", default="nero")
    feas.add_argument("--seed", type=int, default=11)
    feas.add_argument("--out", default="results/feasible_psi/nero_feasible_psi.png")
    feas.set_defaults(func=_cmd_feasible)
    view = sub.add_parser("viewer", help="interactive arm-angle viewer in the browser (viser)")
    view.add_argument("--robot", default="nero", help="built-in name or URDF path")
    view.add_argument("--base", help="base link (default: the robot's)")
    view.add_argument("--tip", help="tip link (default: the robot's)")
    view.add_argument("--host", default="127.0.0.1", help="address to listen on")
    view.add_argument("--port", type=int, default=8080, help="port (0: any free port)")
    view.add_argument("--results", help="results directory to replay (trials.parquet)")
    view.add_argument("--seed", type=int, default=11, help="seed of the first target")
    view.set_defaults(func=_cmd_viewer)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = build_parser().parse_args(argv)
    if args.command == "simulate" and not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "osmesa")  # before anything imports mujoco
    try:
        return args.func(args)
    except TestbedError as exc:
        print(f"ik-testbed: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
