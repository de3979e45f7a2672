"""The ``ik-testbed`` command line (also ``python -m testbed``).

Exit codes: 0 success; 2 bad input (a malformed argument, config key, robot, solver, option,
run directory or output path; a run whose every solver was refused), reported as one line
``ik-testbed: error: ...`` on stderr that names the argument or key and what is expected, with
a "did you mean" hint for a misspelt option, command, robot or solver; 1 an internal error (a
bug, not the user's mistake), reported as a short message with the hint to rerun with
``--debug``, which shows the traceback; 130 interrupted. ``docs/cli_errors.md`` lists the
messages of malformed calls (``tests/test_cli_errors.py`` checks it is current).

Notices (one line each, on stderr, prefixed ``ik-testbed:``) say what a long step is doing:
the one-time compilation of the numba kernels (:mod:`solvers.arm_angle.compile_notice`)
and the start of every command that takes more than a few seconds.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple, NoReturn

import numpy as np

from testbed import __version__
from testbed.errors import RunDataError, SolverError, TestbedError, UsageError
from testbed.suggest import did_you_mean

DESCRIPTION = "The ik-testbed command line: a comparative inverse-kinematics testbed."
MAX_COUNT = 1_000_000
"""Largest count of targets a command accepts (the config bound, testbed.config.MAX_TARGETS)."""


def _count(n: int, noun: str) -> str:
    """``"1 task"``, ``"2 tasks"``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def notice(text: str) -> None:
    """One line on stderr saying what a long step is doing (never on stdout, which carries
    the command's results)."""
    print(f"ik-testbed: {text}", file=sys.stderr, flush=True)


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, unless it has none worth showing (None,
    False, a flag) or the help already says what the default is."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if default is None or default is False or default is argparse.SUPPRESS \
                or isinstance(action, argparse._VersionAction) or "default" in text \
                or not (action.option_strings or action.nargs in ("?", "*")):
            return text
        return f"{text} (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line ``ik-testbed: error: ...`` naming the
    argument (exit code 2), with a "did you mean" hint for a misspelt choice."""

    def error(self, message: str) -> NoReturn:
        print(f"ik-testbed: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        choices = action.choices
        if choices is not None and value not in choices:
            listed = ", ".join(map(repr, choices))
            hint = did_you_mean(str(value), map(str, choices))
            raise argparse.ArgumentError(action, f"invalid choice: {value!r}{hint}; choose "
                                         f"from {listed}")


def _int_in(lo: int, hi: int) -> Callable[[str], int]:
    """argparse type: an integer in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo}, {hi}], got {value}")
        return value
    parse.__name__ = "integer"
    return parse


def _int_list(lo: int, hi: int) -> Callable[[str], tuple[int, ...]]:
    """An argparse type: comma-separated integers in [lo, hi] (at most 16)."""
    one = _int_in(lo, hi)

    def parse(text: str) -> tuple[int, ...]:
        parts = [p for p in text.split(",") if p.strip()]
        if not parts or len(parts) > 16:
            raise argparse.ArgumentTypeError(f"expected 1-16 comma-separated integers, got "
                                             f"{text[:60]!r}")
        return tuple(one(p.strip()) for p in parts)

    parse.__name__ = "integer list"
    return parse


def _float_in(lo: float, hi: float) -> Callable[[str], float]:
    """argparse type: a finite number in (lo, hi]."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text[:40]!r}") from None
        if not (math.isfinite(value) and lo < value <= hi):
            raise argparse.ArgumentTypeError(f"expected a number in ({lo:g}, {hi:g}], got "
                                             f"{text[:40]}")
        return value
    parse.__name__ = "number"
    return parse


_SEED = _int_in(0, 2**63 - 1)


def _writable_dir(path: str | Path, argument: str) -> Path:
    """``path`` as a directory this process can write into (created if missing), or
    :class:`UsageError` naming ``argument``."""
    out = _checked_path(path, argument)
    try:
        exists_as_file = out.exists() and not out.is_dir()
    except (OSError, ValueError):
        exists_as_file = False
    if exists_as_file:
        raise UsageError(f"{argument} {str(out)[:200]}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise UsageError(f"{argument} {str(out)[:200]}: cannot write there ({reason})") from None
    return out


def _checked_path(path: str | Path, argument: str) -> Path:
    """``path`` if no file system would refuse its length (a name of at most 255 bytes, a
    path of at most 4 095), else :class:`UsageError` naming ``argument``."""
    text = str(path)
    longest = max((len(part.encode()) for part in Path(text).parts), default=0)
    if len(text.encode()) > 4095 or longest > 255 or "\0" in text:
        raise UsageError(f"{argument} {text[:60]}... ({len(text)} characters): not a usable "
                         "path (a name may have 255 bytes, a path 4 095)")
    return Path(text)


def _writable_file(path: str | Path, argument: str) -> Path:
    """``path`` as a file path whose directory is writable (and which is not a directory)."""
    out = Path(path)
    if out.is_dir():
        raise UsageError(f"{argument} {str(out)[:200]}: is a directory, expected a file name")
    _writable_dir(out.parent if str(out.parent) else ".", f"{argument} (its directory)")
    return out


def _load_robot(name: str, base: str | None = None, tip: str | None = None) -> Any:
    """The robot ``--robot`` names, cut at ``--base``/``--tip`` (errors name the argument and
    suggest a built-in name)."""
    from testbed.robots import load_robot, robot_names

    try:
        return load_robot(name, base=base, tip=tip)
    except TestbedError as exc:
        shown = name if len(name) <= 60 else f"{name[:40]}... ({len(name)} characters)"
        hint = "" if name.endswith(".urdf") or "/" in name else did_you_mean(name, robot_names())
        which = "--robot" if base is None and tip is None else "--robot/--base/--tip"
        raise UsageError(f"{which}: {str(exc).replace(name, shown)}{hint}") from None


def _make(name: str, robot: Any, argument: str = "--robot", **options: Any) -> Any:
    """``solvers.make``, its refusal naming ``argument``."""
    import solvers

    try:
        return solvers.make(name, robot, **options)
    except TestbedError as exc:
        raise UsageError(f"{argument}: {exc}") from None


def _run_dir(path: str, argument: str = "RUN_DIR") -> Path:
    """A run directory with ``trials.parquet`` and ``metadata.json``."""
    run_dir = Path(path)
    if not run_dir.is_dir():
        raise RunDataError(f"{argument} {path[:200]}: not a directory (a run directory made by "
                           "`ik-testbed run CONFIG`)")
    for name in ("trials.parquet", "metadata.json"):
        if not (run_dir / name).exists():
            raise RunDataError(f"{argument} {path[:200]}: no {name} (run `ik-testbed run "
                               "CONFIG` first)")
    return run_dir


def _run_robot(run_dir: str | Path, robot_id: str) -> Any:
    """The robot ``robot_id`` of a run, rebuilt from the URDF copy the run stored."""
    from testbed.journal import read_metadata
    from testbed.reverify import run_robots

    robots, _ = run_robots(run_dir, read_metadata(Path(run_dir)), {robot_id})
    return robots[robot_id]


def _trial_columns(run_dir: Path, columns: list[str]) -> Any:
    """Some columns of a run's trials (a DataFrame); a damaged or foreign table is a
    :class:`RunDataError`."""
    import pandas as pd

    path = run_dir / "trials.parquet"
    try:
        return pd.read_parquet(path, columns=columns)
    except Exception as exc:  # pyarrow's errors for a damaged or foreign file
        detail = str(exc).replace(str(path), path.name)[:120]  # the path is named once, first
        raise RunDataError(f"{path}: not a trials table of ik-testbed "
                           f"({type(exc).__name__}: {detail})") from None


@contextlib.contextmanager
def _compile_notice() -> Iterator[None]:
    """Announce the one-time numba compilation the moment it starts (in this process)."""
    from solvers.arm_angle.compile_notice import compile_notice

    with compile_notice(notice):
        yield


# ------------------------------------------------------------------ the commands
def _cmd_list(args: argparse.Namespace) -> int:
    import solvers
    from solvers.registry import solver_class
    from testbed.robots.catalog import ENTRIES

    if (args.base or args.tip) and not args.robot:
        raise UsageError("--base/--tip cut the chain of --robot: give --robot too")
    if args.robot:
        from solvers.arm_angle.geometry import srs_summary

        robot = _load_robot(args.robot, args.base, args.tip)
        print(srs_summary(robot))  # S-R-S exactly, near (within what), or not
        return 0
    if args.solver:
        if args.solver not in solvers.registered():
            raise UsageError(f"--solver {args.solver[:60]!r}: not a registered solver"
                             f"{did_you_mean(args.solver, solvers.registered())}; "
                             f"registered: {', '.join(solvers.registered())}")
        names, show_options = [args.solver], True
    else:
        print("robots:")
        for entry in ENTRIES.values():
            print(f"  {entry.name:<16} {entry.description}")
        print("solvers:")
        names, show_options = solvers.registered(), args.options
    missing = solvers.unavailable()
    for name in names:
        if name in missing:
            print(f"  {name:<16} UNAVAILABLE: {missing[name]}")
            continue
        cls = solver_class(name)
        print(f"  {name:<16} {cls.description}")
        if show_options:
            import dataclasses

            for f in dataclasses.fields(cls.Options):
                choices = f.metadata.get("choices")
                extra = f" (one of {', '.join(map(str, choices))})" if choices else ""
                print(f"      {f.name} = {f.default!r}: {f.metadata.get('help', '')}{extra}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """A few targets with every available solver, through the runner's own timed loop and
    verification (:meth:`testbed.tasks.RandomPoses.run`, :func:`testbed.tasks.common.
    verify_columns`)."""
    import solvers
    from testbed.tasks import RandomPoses, RandomPosesSpec, RunContext
    from testbed.tasks.common import failure_reasons, verify_columns
    from testbed.verify import TOLERANCES

    robot = _load_robot(args.robot, args.base, args.tip)
    task = RandomPoses()
    inst = task.build(robot, RandomPosesSpec(kind="random_poses", n=args.n), args.seed)
    ctx = RunContext(TOLERANCES["default"], time_budget=0.05)
    print(f"{args.n} random reachable {robot.name} targets, seed = mid-range configuration; "
          "success verified by Pinocchio FK (1e-5 m, 1e-4 rad) and joint limits; time budget "
          f"{ctx.time_budget} s per solve")
    print(f"{'solver':<16}{'verified':>10}{'median time':>14}  why the others failed")
    for name in solvers.available():
        try:
            solver = solvers.make(name, robot)
        except TestbedError as exc:
            print(f"{name:<16}{'refused':>10}  {exc}")
            continue
        solver.warmup()
        cols = task.run(solver, inst, (0, args.n), ctx)
        verdict = verify_columns(robot, inst.targets, cols["q"], ctx.tolerance)
        over = np.asarray(cols["time_ns"]) > ctx.time_budget * 1e9
        ok = int(np.sum(np.asarray(verdict["verified"]) & ~over))
        why = failure_reasons(cols["status"], cols["message"], cols["claimed_success"],
                              verdict["verified"], verdict["limit_violation"],
                              cols["time_ns"], ctx.time_budget)
        text = ", ".join(f"{count} {reason}" for reason, count in why.items())
        print(f"{name:<16}{ok:>6}/{args.n:<3}{np.median(cols['time_ns']) / 1e3:>11.1f} µs  "
              f"{text or '–'}", flush=True)
    print("(verified: pose within tolerance, joints within limits, within the time budget; "
          "over budget: verified but slower than it)")
    return 0


def _refusals(out: Path) -> tuple[list[str], int]:
    """(one line per refused (robot, variant) of a run directory, rows that are not
    refusals)."""
    frame = _trial_columns(out, ["robot", "variant", "status", "message"])
    refused = frame[frame["status"] == "refused"].drop_duplicates(["robot", "variant"])
    lines = [f"{row.variant} on {row.robot}: {' '.join(str(row.message).split())[:300]}"
             for row in refused.itertuples()]
    return lines, int((frame["status"] != "refused").sum())


def _cmd_run(args: argparse.Namespace) -> int:
    from testbed.config import load_config
    from testbed.runner import RunInterrupted, run_experiment

    if args.repair:
        return _cmd_repair(args)
    if not args.config:
        raise UsageError("give the experiment config (ik-testbed run CONFIG), or --repair DIR")
    if args.dry_run and args.force:
        raise UsageError("--dry-run writes nothing: it takes no --force")
    if args.workers and args.scheduler:
        raise UsageError("--workers and --scheduler exclude each other (--workers starts a "
                         "local cluster, --scheduler uses an existing one)")
    if args.scheduler:
        from testbed.executors import check_scheduler

        check_scheduler(args.scheduler)
    if args.out:
        _checked_path(args.out, "--out")
    config, text, digest = load_config(args.config, check_robots=not (args.base or args.tip))
    if args.base or args.tip:
        from testbed.config import validate_for_robots, with_links

        if not args.robot or len(args.robot) != 1:
            raise UsageError("--base/--tip change the chain of one robot: give exactly one "
                             "--robot of the config with them")
        config = with_links(config, args.robot[0], args.base, args.tip)
        try:
            validate_for_robots(config)
        except TestbedError as exc:
            raise UsageError(f"{args.config}: {exc}") from None
    from testbed.plan import selected

    selected(config, args.robot, args.solver, args.task)  # names checked before any work
    out_path = Path(args.out) if args.out else Path("results") / config.name
    if args.dry_run:
        from testbed.dry_run import dry_run

        print(dry_run(config, out_path, resume=args.resume, workers=args.workers or 0,
                      robots=args.robot, variants=args.solver, tasks=args.task))
        return 0
    out = _writable_dir(out_path, "--out")
    if args.workers or args.scheduler:
        from solvers.arm_angle.compile_notice import cold_cache_notice

        cold_cache_notice(notice, "in each worker")  # the workers compile, not this process
    start = time.perf_counter()
    try:
        run_experiment(config, out, text, digest, progress=not args.no_progress,
                       resume=args.resume, force=args.force, workers=args.workers or 0,
                       scheduler=args.scheduler, robots=args.robot, variants=args.solver,
                       tasks=args.task, worker_timeout=args.worker_timeout)
    except RunInterrupted as exc:
        print(f"ik-testbed: {exc}", file=sys.stderr)
        return 130
    refused, solved = _refusals(out)
    for line in refused:
        notice(f"refused: {line}")
    if refused and not solved:
        raise SolverError(f"every solver of the run was refused "
                          f"({_count(len(refused), 'refusal')}, reasons above); "
                          f"nothing was solved (the refusals are recorded in "
                          f"{out / 'trials.parquet'})")
    print(f"wrote {out / 'trials.parquet'} and {out / 'metadata.json'} "
          f"in {time.perf_counter() - start:.0f} s; next: ik-testbed report {out}")
    return 0


def _cmd_repair(args: argparse.Namespace) -> int:
    """``run --repair DIR``: check every part of a run directory, rebuild its journal and
    metadata (testbed.integrity.repair_run)."""
    from testbed.integrity import describe, repair_run

    if args.config:
        raise UsageError("--repair DIR takes no CONFIG; to repair and continue the run: "
                         "ik-testbed run CONFIG --out DIR --resume")
    state, planned = repair_run(_checked_path(args.repair, "--repair"))
    print(f"repaired {args.repair}: {describe(state, planned)}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from testbed.report import write_report
    from testbed.results import run_metadata, trial_counts

    run_dir = _run_dir(args.run_dir)
    _writable_dir(run_dir, "RUN_DIR")
    run_metadata(run_dir)  # a damaged run is refused (one line) before anything is announced
    rows, variants, tasks = trial_counts(run_dir / "trials.parquet")  # by Arrow batches
    if not rows:
        raise RunDataError(f"{run_dir / 'trials.parquet'}: no trials")
    if args.baseline is not None and args.baseline not in variants:
        raise UsageError(f"--baseline {args.baseline[:60]!r}: not a variant of this run"
                         f"{did_you_mean(args.baseline, variants)}; variants: "
                         f"{', '.join(variants)}")
    notice(f"report of {_count(rows, 'trial')} ({_count(len(variants), 'variant')}, "
           f"{_count(len(tasks), 'task')}): summary tables, then the figures (up "
           "to a few minutes for a large run)")
    start = time.perf_counter()
    path = write_report(run_dir, args.baseline)
    print(f"wrote {path}, {path.with_suffix('.csv')}, {path.with_suffix('.tex')} and figures "
          f"in {time.perf_counter() - start:.0f} s")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from testbed.results import run_metadata
    from testbed.reverify import reverify

    run_dir = _run_dir(args.run_dir)
    run_metadata(run_dir)  # a damaged run is refused (one line) before anything is announced
    rows = len(_trial_columns(run_dir, ["index"]))
    notice(f"re-verifying the {rows} stored rows of {run_dir} with a fresh model")
    notes: list[str] = []
    mismatches, checked = reverify(run_dir, notes)
    for note in notes:
        print(f"note: {note}")
    if mismatches.empty:
        print(f"{checked} rows re-verified from their stored targets and q with a fresh "
              "model: every verdict reproduced")
        return 0
    print(mismatches.to_string(index=False))
    print(f"{len(mismatches)} of {checked} verdicts differ")
    return 1


def _cmd_compare(args: argparse.Namespace) -> int:
    from testbed.compare import compare_runs, print_comparison

    a, b = _run_dir(args.run_a, "DIR_A"), _run_dir(args.run_b, "DIR_B")
    flagged = print_comparison(compare_runs(a, b, args.time_tolerance, args.step_tolerance,
                                            args.alpha))
    return 1 if flagged else 0


def _cmd_config(args: argparse.Namespace) -> int:
    if args.action == "init":
        from testbed.config_template import write_template

        path = write_template(args.path)
        print(f"wrote {path}; edit it, then: ik-testbed run {path}")
        return 0
    if not args.schema:
        raise UsageError("config: give --schema (every config key, as Markdown) or "
                         "init [PATH] (write a commented template config)")
    from testbed.config_docs import config_reference

    print(config_reference(), end="")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from testbed.bench import run_bench

    if args.grid:
        from testbed.scale_bench import run_grid

        run_grid(args.sizes, args.chunks, args.workers, _writable_dir(
            args.out if args.out != "results/bench" else "results/scale", "--out"),
            readers_at=max(args.sizes))
        return 0
    if args.scaling:
        from testbed.scale_bench import run_scaling

        run_scaling(args.workers, args.sweep, args.robot, _writable_dir(
            args.out if args.out != "results/bench" else "results/bench_scaling", "--out"))
        return 0
    if args.stream:
        from testbed.stream_bench import ROBOTS, run_stream_bench

        run_stream_bench(ROBOTS, args.n, _writable_dir(
            args.out if args.out != "results/bench" else "results/bench_stream", "--out"))
        return 0
    if args.hot_path:
        from testbed.hot_path_bench import run_hot_path_bench

        _load_robot(args.robot)
        run_hot_path_bench(args.robot, args.n, _writable_dir(
            args.out if args.out != "results/bench" else "results/bench_hot_path", "--out"))
        return 0
    if args.tracking:
        from testbed.tracking_bench import run_tracking_bench

        run_tracking_bench(("nero", "iiwa14"), _writable_dir(
            args.out if args.out != "results/bench" else "results/bench_tracking", "--out"))
        return 0
    _load_robot(args.robot)
    run_bench(args.robot, args.n, args.batch, _writable_dir(args.out, "--out"),
              overhead=args.overhead)
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from testbed.reproduce import reproduce_hu2020

    out = _writable_dir(args.out, "--out") if args.out else None
    notice("hu2020: the arc experiment of Hu et al. 2020 (run, report, Table 2, Figure 9)")
    reproduce_hu2020(out, progress=not args.no_progress)
    return 0


def _self_motion_sweep(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(robot, target, joints (721, nq)) of ``--self-motion``: ψ swept over [−π, π] for a
    random target of ``--robot`` (seed ``--seed``) on the branch of its sampled joints."""
    from testbed.targets import random_reachable_targets

    if args.run_dir or args.variant or args.task:
        raise UsageError("--self-motion sweeps a random target of --robot: give no RUN_DIR, "
                         "--variant or --task with it")
    robot = _load_robot(args.robot)
    solver = _make("arm_angle", robot)
    targets, qs = random_reachable_targets(robot, 1, seed=args.seed)
    path = solver.self_motion(targets[0], np.linspace(-np.pi, np.pi, 721),
                              solver.branch_of(qs[0]))
    return robot, targets[0], path


def _cmd_simulate(args: argparse.Namespace) -> int:
    from testbed.simulate import render_path, trajectory_path

    if args.self_motion:
        robot, _, path = _self_motion_sweep(args)
        name, title = f"{robot.name}_self_motion", f"{robot.name} null-space sweep (ψ)"
    else:
        if not args.run_dir:
            raise UsageError("give a run directory (RUN_DIR) or --self-motion")
        robot_name, variant, task, path = trajectory_path(_run_dir(args.run_dir), args.variant,
                                                          args.task)
        robot = _run_robot(args.run_dir, robot_name)
        name, title = f"{robot_name}_{task}_{variant}", f"{robot_name} {task} {variant}"
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in name)
    out = _writable_dir(args.out, "--out")
    notice(f"rendering {title} ({len(path)} configurations, renderer {args.renderer}): "
           "the GIF and a contact sheet, up to a minute or two")
    gif, sheet = render_path(robot, path, out, safe, title, renderer=args.renderer)
    print(f"wrote {gif} and {sheet}")
    return 0


def _cmd_export_bag(args: argparse.Namespace) -> int:
    from testbed.bag import export_bag, run_track

    if args.self_motion:
        robot, target, path = _self_motion_sweep(args)
        targets, what = np.repeat(target[None], len(path), axis=0), \
            f"{robot.name} null-space sweep, seed {args.seed}"
    else:
        if not args.run_dir:
            raise UsageError("give a run directory (RUN_DIR) or --self-motion")
        run_dir = _run_dir(args.run_dir)
        robot, path, targets, what = run_track(
            run_dir, args.variant, args.task, lambda rid: _run_robot(run_dir, rid))
    out = _writable_file(args.out, "OUT")
    summary = export_bag(out, robot, path, args.period, targets)
    print(f"wrote {summary.folder} ({what}): {summary.describe()}")
    return 0


def _cmd_ros_node(args: argparse.Namespace) -> int:
    import json

    import solvers
    from testbed.ros_node import run_node

    options = {}
    for item in args.option or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--option {item[:60]!r}: expected KEY=VALUE")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    robot = _load_robot(args.robot)
    try:
        solvers.solver_class(args.solver)
    except TestbedError as exc:
        raise UsageError(f"--solver: {exc}") from None
    _make(args.solver, robot, "--solver/--option", **options)  # refused before ROS starts
    parameters = {key: value for key, value in (
        ("time_budget", args.time_budget), ("target_rate", args.target_rate),
        ("publish_rate", args.publish_rate)) if value is not None}
    run_node(args.robot, args.solver, options, parameters)
    return 0


def _cmd_feasible(args: argparse.Namespace) -> int:
    from testbed.feasible_figure import plot_feasible_arm_angles
    from testbed.targets import random_reachable_targets

    robot = _load_robot(args.robot)
    solver = _make("arm_angle", robot)
    out = _writable_file(args.out, "--out")
    targets, _ = random_reachable_targets(robot, 1, seed=args.seed)
    path = plot_feasible_arm_angles(solver, targets[0], out)
    print(f"wrote {path}")
    return 0


def _cmd_viewer(args: argparse.Namespace) -> int:
    from testbed.viewer import run_viewer

    return run_viewer(args.robot, args.base, args.tip, args.host, args.port, args.results,
                      args.seed)


# ------------------------------------------------------------------ their arguments
def _chain_arguments(parser: argparse.ArgumentParser, which: str = "of --robot") -> None:
    """``--base`` and ``--tip``: the links that cut the robot's chain (a URDF with several
    roots or leaves, e.g. a gripper, needs them)."""
    parser.add_argument("--base", help=f"base link {which} (default: the URDF's root link)")
    parser.add_argument("--tip", help=f"tip link {which} (default: the URDF's only leaf "
                        "link)")


def _args_list(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--options", action="store_true",
                     help="also each solver's options: default, meaning and bounds")
    cmd.add_argument("--robot", help="instead: whether this robot (name or URDF) is S-R-S")
    cmd.add_argument("--solver", help="only this solver, with its options")
    _chain_arguments(cmd)


def _args_demo(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--robot", default="nero", help="built-in robot name or URDF path")
    cmd.add_argument("-n", type=_int_in(1, 10_000), default=20, help="number of targets")
    cmd.add_argument("--seed", type=_SEED, default=0, help="seed of the random targets")
    _chain_arguments(cmd)


def _args_run(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("config", nargs="?", help="experiment config (TOML; keys: docs/configs.md, "
                     "`ik-testbed config --schema`; a template: `ik-testbed config init`)")
    cmd.add_argument("--out", help="output directory (default results/<config name>); a "
                     "non-empty one needs --resume or --force")
    cmd.add_argument("--resume", action="store_true",
                     help="continue an interrupted run in --out: finished shards are kept")
    cmd.add_argument("--force", action="store_true",
                     help="replace the run files already in --out")
    cmd.add_argument("--workers", type=_int_in(1, 1024),
                     help="run shards on a Dask LocalCluster of N single-threaded processes "
                     "(default: serially in this process)")
    cmd.add_argument("--scheduler", help="run shards on an existing Dask cluster (address "
                     "tcp://HOST:PORT or a scheduler file path)")
    cmd.add_argument("--solver", action="append", help="run only this solver or variant "
                     "(repeatable)")
    cmd.add_argument("--robot", action="append", help="run only this robot of the config "
                     "(repeatable)")
    cmd.add_argument("--task", action="append", help="run only this task (repeatable)")
    cmd.add_argument("--no-progress", action="store_true", help="no progress bar")
    cmd.add_argument("--dry-run", action="store_true",
                     help="print the shards, solves per variant and the estimated time (a "
                     "short calibration of each variant); write nothing")
    cmd.add_argument("--repair", metavar="DIR",
                     help="check every part of the run in DIR and rebuild its journal and "
                     "metadata.json from the intact ones (no CONFIG; docs/runs.md)")
    cmd.add_argument("--worker-timeout", type=_float_in(0.0, 86400.0), default=60.0,
                     help="s a Dask run waits with no worker (or no scheduler) before it "
                     "stops with the resume hint")
    _chain_arguments(cmd, "of the one --robot given (it keeps its id)")


def _args_verify(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("run_dir", help="run directory (trials.parquet, metadata.json)")


def _args_compare(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("run_a", help="the reference run directory")
    cmd.add_argument("run_b", help="the run directory compared with it")
    cmd.add_argument("--time-tolerance", type=_float_in(0.0, 100.0), default=0.5,
                     help="relative widening of A's repetition range of median times")
    cmd.add_argument("--step-tolerance", type=_float_in(0.0, 100.0), default=0.05,
                     help="relative growth of the largest trajectory step that is flagged")
    cmd.add_argument("--alpha", type=_float_in(0.0, 0.5), default=1e-3,
                     help="significance level of the verified-%% test (Fisher's exact test)")


def _args_config(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--schema", action="store_true",
                     help="print every key with its type, default, unit and meaning (Markdown)")
    cmd.add_argument("action", nargs="?", choices=["init"], metavar="init",
                     help="init: write a commented template config to PATH (never replaces "
                     "a file)")
    cmd.add_argument("path", nargs="?", default="experiment.toml", metavar="PATH",
                     help="init: the config file to write")


def _args_report(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("run_dir", help="run directory (trials.parquet, metadata.json)")
    cmd.add_argument("--baseline", help="variant for the speed ratios (default: the config's)")


def _args_bench(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--robot", default="nero", help="built-in robot name or URDF path")
    cmd.add_argument("-n", type=_int_in(1, MAX_COUNT), default=10_000,
                     help="random targets per solver")
    cmd.add_argument("--batch", type=_int_in(1, 10_000_000), default=100_000,
                     help="targets in the batch test")
    cmd.add_argument("--out", default="results/bench", help="run directory of the bench")
    cmd.add_argument("--overhead", action="store_true", help="peers: wrapper vs bare library")
    cmd.add_argument("--scaling", action="store_true",
                     help="serial vs --workers: the machine's ceiling, 10⁶ arm_angle solves "
                     "and (--sweep) a config of every solver; wall time and peak RSS")
    cmd.add_argument("--workers", type=_int_in(1, 64), default=2,
                     help="--scaling: Dask workers of the parallel runs")
    cmd.add_argument("--sweep", help="--scaling: also this config, limited to --robot")
    cmd.add_argument("--grid", action="store_true",
                     help="the harness's cost per target across --sizes and --chunks "
                     "(arm_angle on NERO) against its bare solves; peak RSS of run, report "
                     "and verify; --workers against the machine's ceiling")
    cmd.add_argument("--sizes", type=_int_list(1, 10**7), default=(1_000, 10_000, 100_000,
                                                                   1_000_000),
                     help="--grid: targets of the runs, comma-separated")
    cmd.add_argument("--chunks", type=_int_list(1, 10**7), default=(100, 1_000, 10_000,
                                                                    100_000),
                     help="--grid: chunk_size values, comma-separated (the default "
                     "chunk_size is always added)")
    cmd.add_argument("--stream", action="store_true",
                     help="one call per sample of a 1 kHz joint stream: the arm-angle "
                     "tracker, solve and warm-started peers (-n samples per robot)")
    cmd.add_argument("--tracking", action="store_true",
                     help="trajectory tracking: arm_angle's continuity modes vs baselines")
    cmd.add_argument("--hot-path", action="store_true",
                     help="arm_angle's solve, solve_into and kernel per call beside its "
                     "compiled batch (-n targets, both seed policies) and per-call latency")


def _args_reproduce(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("paper", choices=["hu2020"], help="the paper whose comparison to rerun")
    cmd.add_argument("--out", help="output directory (default results/<paper>)")
    cmd.add_argument("--no-progress", action="store_true", help="no progress bar")


def _args_simulate(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("run_dir", nargs="?", help="run directory with trials.parquet")
    cmd.add_argument("--self-motion", action="store_true", help="sweep ψ for a random target")
    cmd.add_argument("--robot", default="nero", help="robot of --self-motion (name or URDF)")
    cmd.add_argument("--seed", type=_SEED, default=0, help="seed of the --self-motion target")
    cmd.add_argument("--variant", help="solver variant of the run to replay (default: first)")
    cmd.add_argument("--task", help="trajectory task of the run to replay (default: first)")
    cmd.add_argument("--out", default="results/simulate", help="output directory of the GIF")
    cmd.add_argument("--renderer", choices=["auto", "mujoco", "matplotlib"], default="auto",
                     help="auto: MuJoCo when it can render here, else matplotlib")


def _args_export_bag(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("run_dir", nargs="?", help="run directory (trials.parquet, metadata.json)")
    cmd.add_argument("out", help="OUT.mcap: writes the rosbag2 folder OUT/ with OUT.mcap")
    cmd.add_argument("--variant", help="solver variant to export (default: first)")
    cmd.add_argument("--task", help="trajectory or self-motion task to export (default: first)")
    cmd.add_argument("--self-motion", action="store_true", help="sweep ψ for a random target")
    cmd.add_argument("--robot", default="nero", help="robot of --self-motion (name or URDF)")
    cmd.add_argument("--seed", type=_SEED, default=0, help="seed of the --self-motion target")
    cmd.add_argument("--period", type=_float_in(0.0, 3600.0), default=0.02,
                     help="s between frames (a 721-frame sweep plays in 14 s)")


def _args_ros_node(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--robot", default="nero", help="built-in robot name or URDF path")
    cmd.add_argument("--solver", default="arm_angle", help="registered solver name")
    cmd.add_argument("--option", action="append", help="solver option KEY=VALUE (repeatable)")
    cmd.add_argument("--target-rate", type=_float_in(0.0, 1e6),
                     help="expected target_pose rate, Hz (default 2); the time budget per "
                          "solve is half its period unless --time-budget is given")
    cmd.add_argument("--time-budget", type=_float_in(0.0, 3600.0),
                     help="seconds per solve (default 0.5 / target rate)")
    cmd.add_argument("--publish-rate", type=float,
                     help="Hz of joint_states between answers (default 10; 0: on answers only)")


def _args_feasible(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--robot", default="nero", help="S-R-S robot (name or URDF)")
    cmd.add_argument("--seed", type=_SEED, default=11, help="seed of the random target")
    cmd.add_argument("--out", default="results/feasible_psi/nero_feasible_psi.png",
                     help="PNG file to write")


def _args_viewer(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--robot", default="nero", help="built-in name or URDF path")
    cmd.add_argument("--base", help="base link (default: the robot's)")
    cmd.add_argument("--tip", help="tip link (default: the robot's)")
    cmd.add_argument("--host", default="127.0.0.1", help="address to listen on")
    cmd.add_argument("--port", type=int, default=8080, help="port (0: any free port)")
    cmd.add_argument("--results", help="results directory to replay (trials.parquet)")
    cmd.add_argument("--seed", type=_SEED, default=11, help="seed of the first target")


class Command(NamedTuple):
    """One subcommand: its name, one-line help, implementation and arguments; ``compiles``:
    it may compile the numba kernels (the compile notice is armed around it)."""

    name: str
    help: str
    run: Callable[[argparse.Namespace], int]
    arguments: Callable[[argparse.ArgumentParser], None]
    compiles: bool = False


COMMANDS: tuple[Command, ...] = (
    Command("list", "list robots and solvers", _cmd_list, _args_list),
    Command("demo", "solve a few NERO targets with every solver", _cmd_demo, _args_demo, True),
    Command("run", "run an experiment config (TOML)", _cmd_run, _args_run, True),
    Command("verify", "re-verify every stored row of a run with a fresh model", _cmd_verify,
            _args_verify, True),
    Command("compare", "differences between two runs, tested and flagged beyond the noise "
            "(exit 1 when flagged)", _cmd_compare, _args_compare),
    Command("config", "the experiment config format: --schema, or init a template",
            _cmd_config, _args_config),
    Command("report", "summary tables and figures of a run directory", _cmd_report,
            _args_report),
    Command("bench", "speed of arm_angle beside the baselines, and batch", _cmd_bench,
            _args_bench, True),
    Command("reproduce", "reproduce a paper's comparison (hu2020)", _cmd_reproduce,
            _args_reproduce, True),
    Command("simulate", "replay a run's trajectory or a null-space sweep (GIF)",
            _cmd_simulate, _args_simulate, True),
    Command("export-bag", "a run's joint path or a null-space sweep as a ROS 2 bag (MCAP) "
            "with the robot, /tf and arm-angle markers (docs/ros.md)", _cmd_export_bag,
            _args_export_bag, True),
    Command("ros-node", "ROS 2 IK node (target_pose, arm_angle → joint_states, "
            "robot_description; docs/ros.md)",
            _cmd_ros_node, _args_ros_node, True),
    Command("feasible-psi", "joints against ψ with the feasible set (figure)", _cmd_feasible,
            _args_feasible, True),
    Command("viewer", "interactive arm-angle viewer in the browser (viser)", _cmd_viewer,
            _args_viewer, True),
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ik-testbed`` (one subparser per :data:`COMMANDS` entry)."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the traceback of an internal error")
    parser = _Parser(prog="ik-testbed", description=DESCRIPTION, parents=[common],
                     formatter_class=_HelpFormatter)
    parser.add_argument("--version", action="version", version=f"ik-testbed {__version__}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    for command in COMMANDS:
        cmd = sub.add_parser(command.name, help=command.help, description=command.help,
                             parents=[common], formatter_class=_HelpFormatter)
        cmd.set_defaults(func=command.run, compiles=command.compiles)
        command.arguments(cmd)
    return parser


def _subparser(parser: argparse.ArgumentParser, name: str | None) -> argparse.ArgumentParser:
    """The subparser of command ``name`` (the top-level parser for None)."""
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
    return sub.choices.get(name, parser) if sub is not None and name else parser


def _parse(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse ``argv``; an unrecognised argument is refused by its command's parser, with the
    closest options of that command suggested."""
    words = list(sys.argv[1:] if argv is None else argv)
    top = _option_strings(parser)
    for word in words:  # an unknown option before the command: say that, not "no command"
        if not word.startswith("-") or word == "--":
            break
        if not any(o.startswith(word.split("=")[0]) for o in top):  # argparse takes prefixes
            _unrecognized(parser, [word])
    args, extra = parser.parse_known_args(words)
    if extra:
        _unrecognized(_subparser(parser, getattr(args, "command", None)), extra)
    return args


def _option_strings(parser: argparse.ArgumentParser) -> list[str]:
    return [s for action in parser._actions for s in action.option_strings]


def _unrecognized(parser: argparse.ArgumentParser, words: list[str]) -> NoReturn:
    """Refuse ``words`` (exit 2), suggesting the closest options of ``parser``."""
    options = _option_strings(parser)
    hints = [did_you_mean(w.split("=")[0], options, cutoff=0.75) for w in words
             if w.startswith("-")]
    parser.error(f"unrecognized arguments: {' '.join(words)}{next((h for h in hints if h), '')}")


def _one_line(text: str, limit: int = 600) -> str:
    """A message on one line, cut to ``limit`` characters."""
    line = " ".join(text.split())
    return line if len(line) <= limit else line[:limit - 3] + "..."


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (module docstring)."""
    try:
        args = _parse(build_parser(), argv)
    except SystemExit as exc:  # a usage error (printed, code 2) or --help (code 0)
        return exc.code if isinstance(exc.code, int) else 2
    debug = getattr(args, "debug", False)
    if args.command == "simulate" and not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "osmesa")  # before anything imports mujoco
    try:
        with _compile_notice() if args.compiles else contextlib.nullcontext():
            return args.func(args)
    except TestbedError as exc:
        if debug:
            raise
        print(f"ik-testbed: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ik-testbed: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not the user's mistake: short message, traceback on request
        if debug:
            raise
        print(f"ik-testbed: internal error: {type(exc).__name__}: {_one_line(str(exc), 300)}; "
              "rerun with --debug for the traceback", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
