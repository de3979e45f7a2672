"""The experiment runner: every (robot, solver variant, task) of a config, timed and verified.

Timing rule: :data:`TIMING_RULE` (also stored in every run's metadata and printed in its
report).

Units of work (*shards*): (robot, task, timing mode, repetition, chunk of targets, variant) —
an interleaved shard holds every variant. Each finished shard is one atomic part of
``DIR/trials.parquet`` (:mod:`testbed.shards`), so a run interrupted at any point (SIGINT,
SIGKILL, power loss) keeps every finished shard, and ``resume`` runs only the others: the rows
equal an uninterrupted run's except the time columns (:data:`testbed.results.TIME_COLUMNS`)
for deterministic solvers. Shards run in this process or as Dask tasks (``workers`` starts a
``LocalCluster`` of single-threaded worker processes, ``scheduler`` joins an existing cluster).

Every metric comes from the returned q and the robot model (:mod:`testbed.tasks.common`,
:mod:`testbed.metrics`), never from the solver's claim.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import signal
import socket
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from threadpoolctl import threadpool_info, threadpool_limits

import solvers
from testbed.config import ExperimentConfig
from testbed.errors import TestbedError
from testbed.metadata import host_load, system_metadata
from testbed.results import SCHEMA, Results, make_table
from testbed.robots import Robot
from testbed.robots.identity import (
    ROBOTS_DIR,
    RobotIdentityError,
    RobotRef,
    load_ref,
    robot_record,
    sha256_hex,
)
from testbed.shards import (
    RunDirectoryError,
    atomic_write_bytes,
    clear_run_dir,
    finished_shards,
    is_empty_run_dir,
    read_metadata,
    run_lock,
    safe_id,
    write_metadata,
    write_shard,
)
from testbed.tasks import RunContext, TaskInstance, task_kind
from testbed.tasks.common import verify_columns
from testbed.verify import TOLERANCES

TIMING_RULE = (
    "the harness times each ``solve`` call alone with ``perf_counter_ns``. In the ``blocked`` "
    "mode each solver variant runs its solves of a shard as one consecutive block after an "
    "untimed warm-up solve (the order of the variants rotates between repetitions); in the "
    "``interleaved`` mode the variants take turns target by target, so each solve starts with "
    "caches holding the other solvers' data. Solves run with Python's garbage collector paused "
    "(as ``timeit`` does), and every answer is verified after the block, so the harness's own "
    "work never runs inside a timed call. The config's ``time_budget`` is passed to every "
    "solver that accepts it. Construction and compilation (JIT) are timed separately "
    "(``setup_seconds`` in the metadata). BLAS and OpenMP run single-threaded."
)
"""How solves are timed (a run's ``metadata.json`` ``timing_rule``)."""


class RunInterrupted(TestbedError):
    """The run was interrupted (SIGINT); finished shards are saved (exit code 130)."""


def task_seed(base: int, robot: str, task: str, repetition: int = 0) -> int:
    """Seed of a task's targets for one robot (and, with ``resample``, one repetition)."""
    words = [base, *map(ord, robot + "/" + task)] + ([repetition] if repetition else [])
    return int(np.random.SeedSequence(words).generate_state(1)[0])


@dataclass(frozen=True)
class Shard:
    """One unit of work (module docstring)."""

    id: str
    robot: str
    """The robot's id, unique within the run (:mod:`testbed.robots.identity`)."""
    task: int
    """Index of the task in ``config.tasks``."""
    mode: str
    repetition: int
    start: int
    stop: int
    variants: tuple[str, ...]
    solves: int
    """Solves in the shard (for progress and ETA)."""


def _shard_id(robot: str, task: str, mode: str, rep: int, start: int, stop: int,
              variant: str | None) -> str:
    chunk = f"{start:07d}-{stop:07d}" if stop >= 0 else "path"
    text = f"{robot}__{task}__{mode}__r{rep}__{chunk}"
    if variant is not None:
        text += f"__{variant}"
    sid = safe_id(text)
    if len(sid) > 180:  # file names stay short: a long variant name is hashed
        sid = sid[:140] + "__" + hashlib.sha256(sid.encode()).hexdigest()[:16]
    return sid


def selected(config: ExperimentConfig, robots: Iterable[str] | None = None,
             variants: Iterable[str] | None = None, tasks: Iterable[str] | None = None,
             arguments: tuple[str, str, str] = ("--robot", "--solver", "--task")
             ) -> tuple[list[str], list[str], list[str]]:
    """The robot ids, variants and task names of ``config`` a run is limited to (all by
    default). A robot may be given by id or as the config names it; a solver by variant, by
    solver name or by its ``label`` (both select all its variants). TestbedError naming the
    argument (``arguments``: how the caller calls them) and an unknown value."""
    refs = config.robot_refs()
    names = {"robot": [r.id for r in refs], "solver": [v for v, _, _ in config.variants()],
             "task": list(dict.fromkeys(t.name for t in config.tasks))}
    chosen = {}
    for key, given, argument in zip(("robot", "solver", "task"), (robots, variants, tasks),
                                    arguments):
        if not given:
            chosen[key] = names[key]
            continue
        given = list(given)
        if key == "solver":  # a solver name or label selects all its variants
            aliases = {v: {v, spec.name, spec.label or spec.name}
                       for spec in config.solvers for v, _ in spec.variants()}
        elif key == "robot":  # an id, or the entry as the config gives it
            aliases = {r.id: {r.id, r.entry, r.path, r.builtin} for r in refs}
        else:
            aliases = {n: {n} for n in names[key]}
        picked = [n for n in names[key] if aliases[n] & set(given)]
        unknown = [g for g in given if not any(g in a for a in aliases.values())]
        if unknown:
            raise TestbedError(f"{argument} {unknown[0]!r}: not in the config; its {key}s: "
                               f"{', '.join(names[key])}")
        chosen[key] = picked
    return chosen["robot"], chosen["solver"], chosen["task"]


def plan_shards(config: ExperimentConfig, robots: list[str] | None = None,
                variants: list[str] | None = None, tasks: list[str] | None = None
                ) -> list[Shard]:
    """Every shard of ``config`` (limited to the given robots, variants, task names), in the
    serial run's order: repetition, robot, task, chunk, timing mode, variant (rotated by the
    repetition), so an interrupted run holds whole repetitions of every robot first. Chunk
    boundaries come from the task's sizes, so planning needs no model."""
    robots, variants, tasks = selected(config, robots, variants, tasks)
    shards = []
    for rep in range(config.repetitions):
        for robot in robots:
            order = variants[rep % len(variants):] + variants[:rep % len(variants)] \
                if variants else []
            for t, spec in enumerate(config.tasks):
                if spec.name not in tasks or robot not in config.task_robots(spec):
                    continue
                plugin = task_kind(spec.kind)
                for span in plugin.chunks(spec, config.chunk_size):
                    per = _solves(spec, span)
                    for mode in config.timing:
                        if mode == "interleaved" and plugin.interleavable:
                            shards.append(Shard(_shard_id(robot, spec.name, mode, rep, *span,
                                                          None), robot, t, mode, rep, *span,
                                                tuple(order), per * len(order)))
                            continue
                        if mode == "interleaved":
                            continue  # the kind has only the blocked mode (noted in metadata)
                        for v in order:
                            shards.append(Shard(_shard_id(robot, spec.name, mode, rep, *span, v),
                                                robot, t, mode, rep, *span, (v,), per))
    return shards


def _solves(spec: Any, span: tuple[int, int]) -> int:
    """Solves of a shard (for progress; a path of unknown length counts its ``n``)."""
    if span[1] < 0:
        return int(getattr(spec, "n", 200))
    return (span[1] - span[0]) * getattr(spec, "n_psi", 1)


# ------------------------------------------------------------------ one shard (any process)
@dataclass(frozen=True)
class RobotSource:
    """A robot of the run as a shard needs it: its ref and the bytes of its URDF file, read
    once when the run starts (and stored in ``DIR/robots/``); they travel to Dask workers with
    each shard, so workers need neither the file nor a shared file system."""

    ref: RobotRef
    data: bytes
    sha256: str

    @property
    def key(self) -> tuple:
        """Everything that makes the robot what it is: id, file content, links, tolerance."""
        return (self.ref.id, self.sha256, self.ref.links(), self.ref.axis_tolerance)


def robot_sources(config: ExperimentConfig, ids: Iterable[str] | None = None
                  ) -> dict[str, RobotSource]:
    """The :class:`RobotSource` of every robot of ``config`` (or of the given ids)."""
    wanted = None if ids is None else set(ids)
    out = {}
    for ref in config.robot_refs():
        if wanted is None or ref.id in wanted:
            data = ref.read_bytes()
            out[ref.id] = RobotSource(ref, data, sha256_hex(data))
    return out


_ROBOTS: dict[tuple, Robot] = {}
_INSTANCES: dict[tuple, TaskInstance] = {}
_SOLVERS: dict[tuple, tuple[Any, float | str]] = {}


def _robot(source: RobotSource) -> Robot:
    if source.key not in _ROBOTS:
        if len(_ROBOTS) > 8:
            _ROBOTS.clear()
        _ROBOTS[source.key] = load_ref(source.ref, source.data)
    return _ROBOTS[source.key]


def _instance(config: ExperimentConfig, source: RobotSource, task: int, rep: int
              ) -> TaskInstance:
    spec = config.tasks[task]
    key = (source.key, spec.model_dump_json(), config.seed, rep if config.resample else 0)
    if key not in _INSTANCES:
        if len(_INSTANCES) > 8:
            _INSTANCES.clear()
        seed = task_seed(config.seed, source.ref.id, spec.name, key[3])
        _INSTANCES[key] = task_kind(spec.kind).build(_robot(source), spec, seed)
    return _INSTANCES[key]


def variant_options(config: ExperimentConfig, robot: Robot, variant: str
                    ) -> tuple[str, dict[str, Any]]:
    """(solver name, options) of ``variant`` for ``robot``: the config's options, plus the
    robot's ``axis_tolerance`` for a solver with that option the variant does not set."""
    name, options = next((s, o) for v, s, o in config.variants() if v == variant)
    if robot.axis_tolerance is not None and "axis_tolerance" not in options:
        from solvers.registry import solver_class

        fields = {f.name for f in dataclasses.fields(solver_class(name).Options)}
        if "axis_tolerance" in fields:
            options = {**options, "axis_tolerance": robot.axis_tolerance}
    return name, options


def _solver(config: ExperimentConfig, source: RobotSource, variant: str
            ) -> tuple[Any, float | str]:
    """(solver or refusal text, set-up seconds); one solver per (robot, variant) per process."""
    robot = _robot(source)
    name, options = variant_options(config, robot, variant)
    key = (source.key, variant, name, json.dumps(options, sort_keys=True, default=str))
    if key not in _SOLVERS:
        start = time.perf_counter()
        try:
            solver = solvers.make(name, robot, **options)
        except TestbedError as exc:
            _SOLVERS[key] = (str(exc), f"refused: {exc}")
            return _SOLVERS[key]
        try:
            solver.warmup()
        except Exception as exc:
            solver.warmup_error = repr(exc)
        _SOLVERS[key] = (solver, time.perf_counter() - start)
    return _SOLVERS[key]


def _refusal(robot: Robot, variant: str, name: str, spec: Any, shard: Shard, reason: str
             ) -> dict[str, Any]:
    return {"robot": [robot.name], "variant": [variant], "solver": [name], "task": [spec.name],
            "task_kind": [spec.kind], "timing_mode": [shard.mode],
            "repetition": [shard.repetition], "index": [-1], "status": ["refused"],
            "claimed_success": [False], "verified": [False], "message": [reason[:2000]]}


def _finish(cols: dict[str, Any], robot: Robot, inst: TaskInstance, span: tuple[int, int],
            variant: str, solver_name: str, spec: Any, shard: Shard, ctx: RunContext
            ) -> pa.Table:
    """Verify a task's columns and add the identifying columns: one shard's table."""
    lo, hi = span
    rows = cols.pop("_targets", None)
    index = np.arange(lo, hi) if rows is None else np.asarray(rows)
    targets = inst.targets[index]
    n = len(index)
    cols.update(verify_columns(robot, targets, cols["q"], ctx.tolerance))
    cols.setdefault("index", index)
    if inst.reachability is not None:
        cols.setdefault("reachability", inst.reachability[index])
    if "time_ns" in cols:
        cols["within_budget"] = np.asarray(cols["time_ns"], dtype=np.int64) <= \
            ctx.time_budget * 1e9
    cols.update(robot=robot.name, variant=variant, solver=solver_name, task=spec.name,
                task_kind=spec.kind, timing_mode=shard.mode, repetition=shard.repetition,
                shard=shard.id, target_seed=inst.target_seed, host=socket.gethostname())
    return make_table(cols, n)


def clock_facts(solver: Any, budget: float) -> dict[str, bool]:
    """Whether ``solver``'s answers depend on the wall clock with the run's ``budget``
    (``clock_limited``: a search that may stop on a clock; ``deterministic``: equal inputs
    give equal answers, :meth:`solvers.base.Solver.is_deterministic`)."""
    try:
        return {"clock_limited": bool(solver.clock_limited(budget)),
                "deterministic": bool(solver.is_deterministic(budget))}
    except Exception:  # a plugin solver without the base class's methods
        return {}


def run_shard(config: ExperimentConfig, shard: Shard, source: RobotSource | None = None
              ) -> tuple[pa.Table, dict[str, Any]]:
    """Run one shard in this process: (its trial table, its info: host, seconds, set-up,
    host load). ``source`` is the shard's robot (default: read from the config's file)."""
    started = time.perf_counter()
    source = source or robot_sources(config, [shard.robot])[shard.robot]
    with threadpool_limits(1):
        robot = _robot(source)
        spec = config.tasks[shard.task]
        plugin = task_kind(spec.kind)
        inst = _instance(config, source, shard.task, shard.repetition)
        span = (shard.start, len(inst.targets) if shard.stop < 0 else shard.stop)
        ctx = RunContext(TOLERANCES[config.tolerance], config.time_budget)
        setup: dict[str, float | str] = {}
        made, tables = [], []
        solver_names = {v: s for v, s, _ in config.variants()}
        for variant in shard.variants:
            solver, cost = _solver(config, source, variant)
            setup[variant] = cost
            if isinstance(solver, str):
                if shard.start == 0:
                    tables.append(make_table(_refusal(robot, variant, solver_names[variant],
                                                      spec, shard, solver), 1))
                continue
            made.append((variant, solver))
        about = {v: clock_facts(solver, config.time_budget) for v, solver in made}
        try:
            if shard.mode == "interleaved" and len(made) > 0:
                per = plugin.run_interleaved(made, inst, span, ctx)
                for variant, solver in made:
                    tables.append(_finish(per[variant], robot, inst, span, variant,
                                          solver.name, spec, shard, ctx))
            else:
                for variant, solver in made:
                    cols = plugin.run(solver, inst, span, ctx)
                    tables.append(_finish(cols, robot, inst, span, variant, solver.name,
                                          spec, shard, ctx))
        except Exception as exc:  # a crash outside solve(): recorded as a refusal, run goes on
            reason = f"error: {exc!r} {traceback.format_exc(-1)}"
            tables = [make_table(_refusal(robot, v, solver_names[v], spec, shard, reason), 1)
                      for v, _ in made]
    table = pa.concat_tables(tables) if tables else SCHEMA.empty_table()
    info = {"rows": table.num_rows, "seconds": round(time.perf_counter() - started, 3),
            "host": socket.gethostname(), "setup_seconds": setup, "variants": about,
            "load": host_load()}
    return table, info


def _run_shard_remote(config_json: str, shard: dict[str, Any], robot: dict[str, Any]
                      ) -> tuple[bytes, dict]:
    """A Dask task: one shard, its table as Arrow IPC bytes (nothing written on the worker);
    ``robot`` carries the robot's ref and URDF bytes (no file is read on the worker)."""
    config = ExperimentConfig.model_validate_json(config_json, context={"remote": True})
    shard_obj = Shard(**{**shard, "variants": tuple(shard["variants"])})
    source = RobotSource(RobotRef(**robot["ref"]), robot["data"], robot["sha256"])
    table, info = run_shard(config, shard_obj, source)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes(), info


# ------------------------------------------------------------------ the whole run
class _Eta:
    """Remaining time from each variant's own measured seconds per solve (variants not yet
    seen are estimated by the slowest seen)."""

    def __init__(self) -> None:
        self.rate: dict[str, list[float]] = {}

    def add(self, shard: Shard, seconds: float) -> None:
        per = seconds / max(shard.solves, 1)
        for v in shard.variants:
            self.rate.setdefault(v, []).append(per)

    def remaining(self, shards: Iterable[Shard], workers: int) -> float | None:
        if not self.rate:
            return None
        rates = {v: float(np.mean(r)) for v, r in self.rate.items()}
        slowest = max(rates.values())
        total = sum(s.solves * np.mean([rates.get(v, slowest) for v in s.variants])
                    for s in shards)
        return total / max(workers, 1)


def _fmt_seconds(s: float) -> str:
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min" if s < 7200 else f"{s / 3600:.1f} h"


def store_robots(out_dir: Path, sources: dict[str, RobotSource],
                 previous: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """Copy every robot's URDF into ``DIR/robots/<id>.urdf`` and return their records
    (:func:`testbed.robots.identity.robot_record`). ``previous`` (a resumed run's records):
    a robot whose file or chain differs from what the run was started with is refused
    (:class:`RobotIdentityError` naming it and both sha256), since the run holds rows of it."""
    records = {}
    for rid, source in sources.items():
        robot = _robot(source)
        record = robot_record(source.ref, robot, source.sha256)
        before = (previous or {}).get(rid)
        if previous is not None and before is not None:
            changed = [k for k in ("sha256", "base", "tip", "axis_tolerance")
                       if before.get(k) != record[k]]
            if changed:
                what = ", ".join(f"{k} {str(before.get(k))[:16]} → {str(record[k])[:16]}"
                                 for k in changed)
                raise RobotIdentityError(
                    f"robot {rid!r} ({source.ref.path}) is not the robot the run in {out_dir} "
                    f"was started with ({what}); restore it, or start again with --force")
        atomic_write_bytes(out_dir / record["copy"], source.data)
        records[rid] = record
    return records


def run_experiment(config: ExperimentConfig, out_dir: Path, config_text: str, config_hash: str,
                   progress: bool = True, *, resume: bool = False, force: bool = False,
                   workers: int = 0, scheduler: str | None = None,
                   robots: list[str] | None = None, variants: list[str] | None = None,
                   tasks: list[str] | None = None,
                   on_shard: Callable[[Shard], None] | None = None) -> Path:
    """Run the config's shards into ``out_dir`` (module docstring) and return it.

    An existing non-empty ``out_dir`` is refused (:class:`RunDirectoryError`) unless
    ``resume`` (skip its finished shards; it must hold a run of the same config text) or
    ``force`` (remove its run files first). ``workers`` > 0 runs shards on a Dask
    ``LocalCluster`` of that many single-threaded processes; ``scheduler`` uses an existing
    Dask cluster. SIGINT stops after the shards in flight and raises :class:`RunInterrupted`.
    ``on_shard`` is called after each shard is saved (tests use it).
    """
    out_dir = Path(out_dir)
    if resume and force:
        raise RunDirectoryError("--resume and --force exclude each other")
    if not is_empty_run_dir(out_dir) and not (resume or force):
        raise RunDirectoryError(f"{out_dir} already holds files; use --resume to continue "
                                "the run there, --force to replace it, or another --out")
    plan = plan_shards(config, robots, variants, tasks)
    with run_lock(out_dir):
        old = read_metadata(out_dir) if resume else {}
        if resume and old and old.get("config_sha256") != config_hash:
            raise RunDirectoryError(f"{out_dir} holds a run of another config (sha256 "
                                    f"{str(old.get('config_sha256'))[:16]}); --resume needs "
                                    "the same config file")
        if resume and not old and not is_empty_run_dir(out_dir):
            raise RunDirectoryError(f"{out_dir}: no metadata.json of a run to resume")
        if force:
            clear_run_dir(out_dir)
            shutil.rmtree(out_dir / ROBOTS_DIR, ignore_errors=True)
        sources = robot_sources(config, {s.robot for s in plan})
        records = store_robots(out_dir, sources, old.get("robots") if resume else None)
        done = finished_shards(out_dir) if resume else set()
        todo = [s for s in plan if s.id not in done]
        meta = old or system_metadata()
        skipped_modes = sorted({f"{t.name}: interleaved" for t in config.tasks
                                if "interleaved" in config.timing
                                and not task_kind(t.kind).interleavable})
        meta.update({
            "experiment": config.name, "description": config.description,
            "config": config_text, "config_sha256": config_hash, "seed": config.seed,
            "tolerance": TOLERANCES[config.tolerance].__dict__,
            "time_budget_s": config.time_budget, "repetitions": config.repetitions,
            "resample": config.resample, "timing_modes": config.timing,
            "chunk_size": config.chunk_size, "baseline": config.baseline,
            "config_resolved": json.loads(config.model_dump_json()),
            "selection": {"robots": robots, "variants": variants, "tasks": tasks},
            "modes_not_supported": skipped_modes, "timing_rule": TIMING_RULE,
            "threadpools": threadpool_info(), "status": "running",
            "planned_shards": [s.id for s in plan],
            "shards": {k: v for k, v in meta.get("shards", {}).items() if k in done},
            "robots": {**meta.get("robots", {}), **records},
        })
        meta.setdefault("variants", {})
        sessions = meta.setdefault("host_load", [])
        sessions.append({"start": host_load()})
        meta.setdefault("setup_seconds", {})
        meta.setdefault("wall_seconds_previous", 0.0)
        if resume and old:
            meta["wall_seconds_previous"] = old.get("wall_seconds", 0.0)
            meta["resumed"] = meta.get("resumed", 0) + 1
        meta["executor"] = (f"dask scheduler {scheduler}" if scheduler else
                            f"dask LocalCluster, {workers} single-threaded workers" if workers
                            else "serial (this process)")
        write_metadata(out_dir, meta)
        started = time.time()

        def saved(shard: Shard, table: pa.Table, info: dict[str, Any]) -> None:
            write_shard(out_dir, shard.id, table)
            meta["shards"][shard.id] = info
            robot_setup = meta["setup_seconds"].setdefault(shard.robot, {})
            for variant, cost in info["setup_seconds"].items():
                robot_setup.setdefault(variant, cost)
            for variant, about in info.get("variants", {}).items():
                meta["variants"].setdefault(variant, {})[shard.robot] = about
            meta["wall_seconds"] = round(meta["wall_seconds_previous"] + time.time() - started,
                                         1)
            write_metadata(out_dir, meta)
            if on_shard is not None:
                on_shard(shard)

        interrupted = _execute(config, todo, sources, saved, progress, workers, scheduler)
        sessions[-1]["end"] = host_load()
        meta["wall_seconds"] = round(meta["wall_seconds_previous"] + time.time() - started, 1)
        meta["status"] = "interrupted" if interrupted else "complete"
        write_metadata(out_dir, meta)
    if interrupted:
        left = len(todo) - sum(1 for s in todo if s.id in meta["shards"])
        raise RunInterrupted(f"interrupted: {len(plan) - left} of {len(plan)} shards saved in "
                             f"{out_dir}; continue with: ik-testbed run CONFIG --out {out_dir} "
                             "--resume")
    return out_dir


class _Stop:
    """SIGINT → a flag checked between shards (the shard in flight is finished and saved)."""

    def __init__(self) -> None:
        self.flag = False
        self.previous: Any = None

    def __enter__(self) -> _Stop:
        try:
            self.previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread: no handler, Ctrl-C raises as usual
            self.previous = None
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.flag:  # a second Ctrl-C: stop at once (KeyboardInterrupt)
            signal.default_int_handler(signum, frame)
        self.flag = True

    def __exit__(self, *exc: object) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def _execute(config: ExperimentConfig, todo: list[Shard], sources: dict[str, RobotSource],
             saved: Callable, progress: bool, workers: int, scheduler: str | None) -> bool:
    """Run ``todo`` serially or on Dask, calling ``saved`` per finished shard; True if
    interrupted."""
    from tqdm import tqdm

    total = sum(s.solves for s in todo)
    bar = tqdm(total=total, disable=not progress, unit="solve",
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
    eta = _Eta()
    pending = list(todo)

    def done(shard: Shard, table: pa.Table, info: dict[str, Any]) -> None:
        saved(shard, table, info)
        eta.add(shard, info["seconds"])
        pending.remove(shard)
        bar.update(shard.solves)
        left = eta.remaining(pending, max(workers, 1))
        bar.set_postfix_str(f"eta {_fmt_seconds(left)}" if left is not None else "eta ?")

    with _Stop() as stop:
        try:
            if workers or scheduler:
                _execute_dask(config, todo, sources, done, bar, stop, workers, scheduler)
            else:
                for shard in todo:
                    if stop.flag:
                        break
                    bar.set_description(f"{shard.robot} "
                                        f"{config.tasks[shard.task].name} "
                                        f"{'+'.join(shard.variants)[:40]}")
                    table, info = run_shard(config, shard, sources[shard.robot])
                    done(shard, table, info)
        finally:
            bar.close()
        return stop.flag


def _execute_dask(config: ExperimentConfig, todo: list[Shard], sources: dict[str, RobotSource],
                  done: Callable, bar: Any, stop: _Stop, workers: int, scheduler: str | None
                  ) -> None:
    """Shards as Dask tasks; the tables come back to this process, which writes them."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - a dependency
        raise TestbedError(f"--workers/--scheduler need dask.distributed ({exc})") from None
    import logging

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=30)
        except OSError as exc:
            raise TestbedError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    else:
        logging.getLogger("distributed").setLevel(logging.WARNING)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.WARNING,
                               env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                                    "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"})
        client = Client(cluster)
    try:
        config_json = config.model_dump_json(exclude_unset=True)
        by_key = {}
        futures = []
        robots = {rid: client.scatter({"ref": asdict(src.ref), "data": src.data,
                                       "sha256": src.sha256})
                  for rid, src in sources.items() if any(s.robot == rid for s in todo)}
        for shard in todo:
            future = client.submit(_run_shard_remote, config_json, asdict(shard),
                                   robots[shard.robot], pure=False, key=f"shard-{shard.id}")
            by_key[future.key] = shard
            futures.append(future)
        queue = as_completed(futures)
        for future in queue:
            shard = by_key[future.key]
            data, info = future.result()
            with pa.ipc.open_stream(data) as reader:
                table = reader.read_all()
            done(shard, table, info)
            if stop.flag:
                for other in futures:
                    if not other.done():
                        other.cancel()
                break
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def load_results(run_dir: str | Path) -> Results:
    """The trials and metadata of a run directory as :class:`~testbed.results.Results`."""
    return Results.read(run_dir)


def build_task(robot: Robot, spec: Any, base_seed: int, repetition: int = 0) -> TaskInstance:
    """Make a configured task concrete for ``robot`` as the runner does (deterministic from
    ``base_seed``; ``repetition`` > 0 only for configs that ``resample``)."""
    return task_kind(spec.kind).build(robot, spec, task_seed(base_seed, robot.name, spec.name,
                                                             repetition))
