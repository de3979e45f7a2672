"""The experiment runner: every (robot, solver variant, task) of a config, timed and verified.

Timing rule: :data:`TIMING_RULE` (also stored in every run's metadata and printed in its
report).

Units of work (*shards*, :mod:`testbed.plan`): (robot, task, timing mode, repetition, chunk of
targets, variant) — an interleaved shard holds every variant. Each shard builds only its own
targets, and each finished shard is one atomic, checksummed part of ``DIR/trials.parquet``
plus one line of the append-only journal ``DIR/shards.jsonl`` (:mod:`testbed.shards`,
:mod:`testbed.journal`), so the bookkeeping is linear in the run and a run interrupted at any
point (SIGINT, SIGKILL, power loss, a full disk, lost workers) keeps every finished shard;
``resume`` checks every part (:mod:`testbed.integrity`) and runs only the others: the rows
equal an uninterrupted run's except the time columns (:data:`testbed.results.TIME_COLUMNS`)
for deterministic solvers. Shards run in this process or as Dask tasks
(:mod:`testbed.executors`: ``workers`` starts a ``LocalCluster`` of single-threaded worker
processes, ``scheduler`` joins an existing cluster).

Every run has an id (:func:`new_run_id`: the config's hash, the output directory and a random
nonce) that every part's footer, every journal line and every Dask key carries.

Every metric comes from the returned q and the robot model (:mod:`testbed.tasks.common`,
:mod:`testbed.metrics`), never from the solver's claim.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import secrets
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_info

from testbed.config import ExperimentConfig
from testbed.errors import RunInterrupted, TestbedError
from testbed.executors import WORKER_TIMEOUT, make_executor
from testbed.journal import Journal, read_journal
from testbed.metadata import host_load, system_metadata
from testbed.plan import (
    Shard,
    chunk_size_of,
    chunk_sizes,
    estimate_seconds,
    format_seconds,
    plan_shards,
    rate_key,
    selected,
    task_seed,
)
from testbed.results import Results
from testbed.robots import Robot
from testbed.robots.identity import RobotIdentityError, robot_record
from testbed.shard_run import (
    RobotSource,
    clock_facts,
    one_thread,
    robot_of,
    robot_sources,
    run_shard,
    run_shard_remote,
    variant_options,
)
from testbed.shards import (
    DiskWriteError,
    RunDirectoryError,
    atomic_write_bytes,
    is_empty_run_dir,
    run_entries,
    run_lock,
    write_metadata,
    write_part,
)
from testbed.staging import Staging, finish_swaps
from testbed.tasks import TaskInstance, task_kind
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

__all__ = [
    "TIMING_RULE",
    "RobotSource",
    "RunInterrupted",
    "Shard",
    "build_task",
    "clock_facts",
    "load_results",
    "plan_shards",
    "robot_sources",
    "run_experiment",
    "run_shard",
    "run_shard_remote",
    "selected",
    "store_robots",
    "task_seed",
    "variant_options",
]


def new_run_id(config_sha256: str, out_dir: Path) -> str:
    """A run's id: 12 hex of the config's sha256, 8 of the output directory's absolute path,
    and a random 12-hex nonce (two runs of one config into one directory differ)."""
    where = hashlib.sha256(str(Path(out_dir).resolve()).encode()).hexdigest()[:8]
    return f"{config_sha256[:12]}-{where}-{secrets.token_hex(6)}"


def store_robots(out_dir: Path, sources: dict[str, RobotSource],
                 previous: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """Copy every robot's URDF into ``DIR/robots/<id>.urdf`` and return their records
    (:func:`testbed.robots.identity.robot_record`). ``previous`` (a resumed run's records):
    a robot whose file or chain differs from what the run was started with is refused
    (:class:`RobotIdentityError` naming it and both sha256), since the run holds rows of it."""
    records = {}
    for rid, source in sources.items():
        robot = robot_of(source)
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
        copy = out_dir / record["copy"]
        if not (copy.is_file() and copy.stat().st_size == len(source.data)
                and copy.read_bytes() == source.data):
            atomic_write_bytes(copy, source.data)
        records[rid] = record
    return records


# ------------------------------------------------------------------ progress and Ctrl-C
class _Progress:
    """The progress bar and its remaining time, from the plan (:func:`testbed.plan.
    estimate_seconds`) and each (robot, variants, task kind)'s measured seconds per solve."""

    def __init__(self, config: ExperimentConfig, todo: list[Shard], show: bool,
                 workers: int) -> None:
        from tqdm import tqdm

        self.kinds = {t: spec.kind for t, spec in enumerate(config.tasks)}
        self.pending = {s.id: s for s in todo}
        self.workers = workers
        self.sums: dict[tuple, list[float]] = {}
        self.bar = tqdm(total=sum(s.solves for s in todo), disable=not show, unit="solve",
                        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} "
                                   "[{elapsed}{postfix}]")

    def rates(self) -> dict[tuple, float]:
        return {k: s / max(n, 1) for k, (s, n) in self.sums.items()}

    def done(self, shard: Shard, seconds: float) -> None:
        key = rate_key(shard, self.kinds[shard.task])
        total = self.sums.setdefault(key, [0.0, 0])
        total[0] += seconds
        total[1] += shard.solves
        self.pending.pop(shard.id, None)
        self.bar.update(shard.solves)
        if self.bar.disable:
            return
        left = estimate_seconds(self.pending.values(), self.kinds, self.rates(), self.workers)
        self.bar.set_postfix_str(f"eta {format_seconds(left)}" if left is not None
                                 else "eta ?")

    def close(self) -> None:
        self.bar.close()


class _Interrupts:
    """SIGINT raises :class:`KeyboardInterrupt` at once — the first Ctrl-C always stops the
    run — except inside :meth:`saving` (a part and its journal line being written), where it
    is held until the save is complete."""

    def __init__(self) -> None:
        self.saving_now = False
        self.pending = False
        self.previous: Any = None

    def __enter__(self) -> _Interrupts:
        try:
            self.previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread: Ctrl-C raises as usual
            self.previous = None
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.saving_now:
            self.pending = True
            return
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def saving(self) -> Any:
        self.saving_now = True
        try:
            yield
        finally:
            self.saving_now = False
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt

    def __exit__(self, *exc: object) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


# ------------------------------------------------------------------ the whole run
def _fresh_meta(config: ExperimentConfig, config_text: str, config_hash: str, run_id: str,
                plan: list[Shard], selection: dict[str, Any], executor: Any) -> dict[str, Any]:
    """The metadata a run starts with (its journal's ``run`` record)."""
    meta = system_metadata()
    skipped_modes = sorted({f"{t.name}: interleaved" for t in config.tasks
                            if "interleaved" in config.timing
                            and not task_kind(t.kind).interleavable})
    meta.update({
        "experiment": config.name, "description": config.description,
        "config": config_text, "config_sha256": config_hash, "run_id": run_id,
        "seed": config.seed, "tolerance": TOLERANCES[config.tolerance].__dict__,
        "time_budget_s": config.time_budget, "repetitions": config.repetitions,
        "resample": config.resample, "timing_modes": config.timing,
        "chunk_size": config.chunk_size, "chunk_sizes": chunk_sizes(config),
        "chunk_size_source": chunk_size_of(config, [])[1], "baseline": config.baseline,
        "config_resolved": json.loads(config.model_dump_json()),
        "config_json": config.model_dump_json(exclude_unset=True),
        "selection": selection, "modes_not_supported": skipped_modes,
        "timing_rule": TIMING_RULE, "threadpools": threadpool_info(),
        "planned_shards": len(plan), "shards_journal": "shards.jsonl",
        "executor": executor.description, "variants": {}, "setup_seconds": {},
        "host_load": [], "wall_seconds": 0.0})
    return meta


def _resume_hint(out_dir: Path) -> str:
    return f"continue with: ik-testbed run CONFIG --out {out_dir} --resume"


def run_experiment(config: ExperimentConfig, out_dir: Path, config_text: str, config_hash: str,
                   progress: bool = True, *, resume: bool = False, force: bool = False,
                   workers: int = 0, scheduler: str | None = None,
                   robots: list[str] | None = None, variants: list[str] | None = None,
                   tasks: list[str] | None = None,
                   on_shard: Callable[[Shard], None] | None = None,
                   worker_timeout: float = WORKER_TIMEOUT,
                   notes: Callable[[str], None] | None = None) -> Path:
    """Run the config's shards into ``out_dir`` (module docstring) and return it.

    An existing non-empty ``out_dir`` is refused (:class:`RunDirectoryError`) unless
    ``resume`` (check the parts there, repair what can be repaired, run the shards that are
    missing; it must hold a run of the same config text) or ``force`` (the new run is written
    into a staging directory and replaces the previous run, figures included, when it ends).
    ``workers`` > 0 runs shards on a Dask ``LocalCluster`` of that many single-threaded
    processes; ``scheduler`` uses an existing Dask cluster; ``worker_timeout`` (s) ends a Dask
    run that has no worker for that long. Ctrl-C stops at once (the shard in flight is
    dropped) and raises :class:`RunInterrupted`; a full disk raises
    :class:`~testbed.shards.DiskWriteError` naming the file; both leave the status
    ``interrupted`` and say how to resume. ``on_shard`` is called after each shard is saved
    (tests use it); ``notes`` receives one line per repair a resume made (default: stderr).
    """
    out_dir = Path(out_dir)
    say = notes or (lambda line: print(f"ik-testbed: {line}", file=sys.stderr))
    if resume and force:
        raise RunDirectoryError("--resume and --force exclude each other")
    if not is_empty_run_dir(out_dir) and not (resume or force):
        raise RunDirectoryError(f"{out_dir} already holds files; use --resume to continue "
                                "the run there, --force to replace it, or another --out")
    plan = plan_shards(config, robots, variants, tasks)
    every_id = {s.id for s in plan_shards(config)}
    executor = make_executor(workers, scheduler, worker_timeout)
    selection = {"robots": robots, "variants": variants, "tasks": tasks}
    sources = robot_sources(config, {s.robot for s in plan})
    executor.open()  # a cluster that cannot start leaves the directory untouched
    try:
        with run_lock(out_dir):
            finish_swaps(out_dir)
            staging = Staging(out_dir) if force and run_entries(out_dir) else None
            target = staging.path if staging else out_dir
            try:
                with (run_lock(target) if staging else contextlib.nullcontext()):
                    return _run_into(config, target, out_dir, config_text, config_hash,
                                     progress, resume, force, plan, every_id, executor,
                                     selection, sources, on_shard, say, staging)
            finally:
                if staging is not None:
                    staging.finish()
    finally:
        executor.close()


def _run_into(config: ExperimentConfig, target: Path, out_dir: Path, config_text: str,
              config_hash: str, progress: bool, resume: bool, force: bool, plan: list[Shard],
              every_id: set[str], executor: Any, selection: dict[str, Any],
              sources: dict[str, RobotSource], on_shard: Callable[[Shard], None] | None,
              say: Callable[[str], None], staging: Any) -> Path:
    """One session of a run into ``target`` (``out_dir`` itself, or the staging directory
    of ``--force``)."""
    from testbed.integrity import inspect_run, rewrite_journal

    run_id = new_run_id(config_hash, out_dir)
    fresh = _fresh_meta(config, config_text, config_hash, run_id, plan, selection, executor)
    if force and staging is None:
        from testbed.shards import clear_run_dir

        clear_run_dir(target)
    done: dict[str, Any] = {}
    if resume and not is_empty_run_dir(target):
        state = inspect_run(target, config_hash, fresh, every_id)
        for line in state.actions:
            say(f"resume: {line}")
        meta = state.meta
        if not meta.get("run_id"):  # a run written before runs had ids
            meta["run_id"] = run_id
        done = state.done
        previous_robots = meta.get("robots")
        if state.rewrite_journal or not (target / "shards.jsonl").exists():
            meta.pop("shards", None)
            state.meta = {**meta, "robots": {**(meta.get("robots") or {})}}
            rewrite_journal(target, state)
        meta = _refresh(meta, fresh)
        meta["resumed"] = int(meta.get("resumed", 0)) + 1
        meta["wall_seconds_previous"] = float(meta.get("wall_seconds") or 0.0)
    else:
        meta = fresh
        previous_robots = None
        meta["wall_seconds_previous"] = 0.0
    run_id = meta["run_id"]
    records = store_robots(target, sources, previous_robots)
    meta["robots"] = {**(meta.get("robots") or {}), **records}
    todo = [s for s in plan if s.id not in done]
    return _session(config, target, out_dir, meta, plan, todo, done, executor, sources,
                    progress, on_shard, run_id, config_hash, bool(resume))


def _refresh(meta: dict[str, Any], fresh: dict[str, Any]) -> dict[str, Any]:
    """A resumed run's metadata with this session's plan, selection and executor."""
    out = {k: v for k, v in meta.items() if k != "shards"}
    for key in ("planned_shards", "selection", "executor", "threadpools", "timing_rule",
                "shards_journal"):
        out[key] = fresh[key]
    for key, value in fresh.items():
        out.setdefault(key, value)
    return out


def _session(config: ExperimentConfig, target: Path, out_dir: Path, meta: dict[str, Any],
             plan: list[Shard], todo: list[Shard], done: dict[str, Any], executor: Any,
             sources: dict[str, RobotSource], progress: bool,
             on_shard: Callable[[Shard], None] | None, run_id: str, config_hash: str,
             resumed: bool) -> Path:
    """Run ``todo`` and keep the journal and ``metadata.json`` (module docstring)."""
    sessions = meta.setdefault("host_load", [])
    sessions.append({"start": host_load()})
    session = len(sessions)
    meta["status"] = "running"
    meta["shards_saved"] = len(done)
    started = time.time()
    saved = dict.fromkeys(done)
    interrupted: BaseException | None = None
    with Journal(target) as journal:
        if not read_journal(target).header:
            journal.append({"type": "run", "meta": {k: v for k, v in meta.items()
                                                    if k != "host_load"}})
        journal.append({"type": "session", "session": session, "start": sessions[-1]["start"],
                        "resumed": resumed})
        write_metadata(target, meta)
        bar = _Progress(config, todo, progress, executor.workers)
        try:
            with _Interrupts() as interrupts, one_thread():
                for shard, result in executor.results(config, todo, sources, run_id,
                                                      config_hash, session):
                    data, record = executor.check(result, shard, run_id, config_hash)
                    info = result["info"]
                    with interrupts.saving():
                        write_part(target, shard.id, data)
                        journal.append({"type": "shard", "shard": shard.id, "run_id": run_id,
                                        "session": session, "robot": shard.robot,
                                        "rows": record.rows, "bytes": record.bytes,
                                        "sha256": record.sha256, **info})
                    saved[shard.id] = None
                    _fold_info(meta, shard, info)
                    bar.done(shard, info["seconds"])
                    if on_shard is not None:
                        on_shard(shard)
        except BaseException as exc:  # the status is written, then re-raised
            interrupted = exc
        finally:
            bar.close()
        end = host_load()
        sessions[-1]["end"] = end
        wall = round(meta["wall_seconds_previous"] + time.time() - started, 1)
        complete = interrupted is None and all(s.id in saved for s in plan)
        status = "complete" if complete else "interrupted"
        meta.update(wall_seconds=wall, status=status, shards_saved=len(saved))
        with contextlib.suppress(DiskWriteError):
            journal.append({"type": "end", "session": session, "status": status, "end": end,
                            "wall_seconds": wall})
            journal.sync()
        try:
            write_metadata(target, meta)
        except DiskWriteError:
            if interrupted is None:
                raise
    if isinstance(interrupted, (KeyboardInterrupt, TestbedError)):
        _raise_interrupted(interrupted, out_dir, len(saved), len(plan))
    if interrupted is not None:
        raise interrupted
    return out_dir


def _fold_info(meta: dict[str, Any], shard: Shard, info: dict[str, Any]) -> None:
    """Set-up times and clock facts of a saved shard, kept for ``metadata.json``'s end."""
    robot_setup = meta["setup_seconds"].setdefault(shard.robot, {})
    for variant, cost in info.get("setup_seconds", {}).items():
        robot_setup.setdefault(variant, cost)
    for variant, about in info.get("variants", {}).items():
        meta["variants"].setdefault(variant, {})[shard.robot] = about


def _raise_interrupted(exc: BaseException, out_dir: Path, saved: int, planned: int) -> None:
    """The error that ends an interrupted session, with the resume hint."""
    kept = f"{saved} of {planned} shards saved in {out_dir}; {_resume_hint(out_dir)}"
    if isinstance(exc, KeyboardInterrupt):
        raise RunInterrupted(f"interrupted: {kept}") from None
    if isinstance(exc, DiskWriteError):
        raise DiskWriteError(f"{exc}; {kept} after freeing space") from None
    raise type(exc)(f"{exc}; {kept}") from None


def load_results(run_dir: str | Path) -> Results:
    """The trials and metadata of a run directory as :class:`~testbed.results.Results`."""
    return Results.read(run_dir)


def build_task(robot: Robot, spec: Any, base_seed: int, repetition: int = 0) -> TaskInstance:
    """Make a configured task concrete for ``robot`` as the runner does (deterministic from
    ``base_seed``; ``repetition`` > 0 only for configs that ``resample``)."""
    return task_kind(spec.kind).build(robot, spec, task_seed(base_seed, robot.name, spec.name,
                                                             repetition))


