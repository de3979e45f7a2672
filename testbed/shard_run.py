"""One shard, in any process: its robot, its targets (only the shard's own), its solvers, its
timed solves, the verified trial table and the Parquet part it is saved as.

A shard builds only its own targets (:meth:`testbed.tasks.base.TaskKind.build_chunk`), so the
memory of a run is bounded by its shard size and a Dask worker builds nothing but the shards
it runs. Robots and solvers are built once per process and kept (keyed on everything that
makes them what they are). Every metric comes from the returned q and the robot model
(:mod:`testbed.tasks.common`), never from the solver's claim.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import socket
import time
import traceback
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pyarrow as pa

import solvers
from testbed.config import ExperimentConfig
from testbed.errors import TestbedError
from testbed.metadata import host_load
from testbed.plan import Shard, task_seed
from testbed.results import SCHEMA, make_table
from testbed.robots import Robot
from testbed.robots.identity import RobotRef, load_ref, sha256_hex
from testbed.shards import PART_KEY, PartRecord, encode_part
from testbed.tasks import RunContext, TaskInstance, task_kind
from testbed.tasks.common import verify_columns
from testbed.verify import TOLERANCES


@dataclass(frozen=True)
class RobotSource:
    """A robot of the run as a shard needs it: its ref and the bytes of its URDF file, read
    once when the run starts (and stored in ``DIR/robots/``); they travel to Dask workers with
    the shards, so workers need neither the file nor a shared file system."""

    ref: RobotRef
    data: bytes
    sha256: str

    @property
    def key(self) -> tuple:
        """Everything that makes the robot what it is: id, file content, links, tolerance."""
        return (self.ref.id, self.sha256, self.ref.links(), self.ref.axis_tolerance)

    def payload(self) -> dict[str, Any]:
        """The source as plain data (a Dask task's argument)."""
        return {"ref": asdict(self.ref), "data": self.data, "sha256": self.sha256}

    @classmethod
    def from_payload(cls, payload: dict[str, Any]) -> RobotSource:
        return cls(RobotRef(**payload["ref"]), payload["data"], payload["sha256"])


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


class _Cache(OrderedDict):
    """A small least-recently-used cache."""

    def __init__(self, size: int) -> None:
        super().__init__()
        self.size = size

    def get_or(self, key: Any, make: Any) -> Any:
        if key in self:
            self.move_to_end(key)
            return self[key]
        value = self[key] = make()
        while len(self) > self.size:
            self.popitem(last=False)
        return value


_ROBOTS = _Cache(8)
_INSTANCES = _Cache(4)
_SOLVERS: dict[tuple, tuple[Any, float | str]] = {}


def robot_of(source: RobotSource) -> Robot:
    """The robot of ``source``, built once per process."""
    return _ROBOTS.get_or(source.key, lambda: load_ref(source.ref, source.data))


def shard_instance(config: ExperimentConfig, source: RobotSource, shard: Shard
                   ) -> TaskInstance:
    """The targets of ``shard`` (only its chunk, :meth:`TaskKind.build_chunk`); kept for the
    next shards of the same chunk (the other variants of a blocked run)."""
    spec = config.tasks[shard.task]
    rep = shard.repetition if config.resample else 0
    span = (shard.start, shard.stop)
    key = (source.key, spec.model_dump_json(), config.seed, rep, span)

    def make() -> TaskInstance:
        seed = task_seed(config.seed, source.ref.id, spec.name, rep)
        plugin = task_kind(spec.kind)
        if shard.stop < 0:
            return plugin.build(robot_of(source), spec, seed)
        return plugin.build_chunk(robot_of(source), spec, seed, span)

    return _INSTANCES.get_or(key, make)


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


def solver_of(config: ExperimentConfig, source: RobotSource, variant: str
              ) -> tuple[Any, float | str]:
    """(solver or refusal text, set-up seconds); one solver per (robot, variant) per process."""
    robot = robot_of(source)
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
        except Exception as exc:  # a solver that cannot warm up is refused, with the reason
            reason = f"warm-up failed: {type(exc).__name__}: {exc}"
            _SOLVERS[key] = (reason, f"refused: {reason}")
            return _SOLVERS[key]
        _SOLVERS[key] = (solver, time.perf_counter() - start)
    return _SOLVERS[key]


def _refusal(robot: Robot, variant: str, name: str, spec: Any, shard: Shard, reason: str
             ) -> dict[str, Any]:
    return {"robot": [robot.name], "variant": [variant], "solver": [name], "task": [spec.name],
            "task_kind": [spec.kind], "timing_mode": [shard.mode],
            "repetition": [shard.repetition], "index": [-1], "status": ["refused"],
            "claimed_success": [False], "verified": [False], "message": [reason[:2000]],
            "shard": [shard.id]}


def _finish(cols: dict[str, Any], robot: Robot, inst: TaskInstance, span: tuple[int, int],
            variant: str, solver_name: str, spec: Any, shard: Shard, ctx: RunContext
            ) -> pa.Table:
    """Verify a task's columns and add the identifying columns: one shard's table. ``span``
    and the kind's ``index``/``_targets`` index ``inst.targets``; rows get task indices."""
    lo, hi = span
    rows = cols.pop("_targets", None)
    local = np.arange(lo, hi) if rows is None else np.asarray(rows)
    targets = inst.targets[local]
    n = len(local)
    cols.update(verify_columns(robot, targets, cols["q"], ctx.tolerance))
    cols["index"] = np.asarray(cols.get("index", local)) + inst.offset
    if inst.reachability is not None:
        cols.setdefault("reachability", inst.reachability[local])
    if "time_ns" in cols:
        cols["within_budget"] = np.asarray(cols["time_ns"], dtype=np.int64) <= \
            ctx.time_budget * 1e9
    cols.update(robot=robot.name, variant=variant, solver=solver_name, task=spec.name,
                task_kind=spec.kind, timing_mode=shard.mode, repetition=shard.repetition,
                shard=shard.id, target_seed=inst.target_seed, host=_HOST)
    return make_table(cols, n)


_HOST = socket.gethostname()


def clock_facts(solver: Any, budget: float) -> dict[str, bool]:
    """Whether ``solver``'s answers depend on the wall clock with the run's ``budget``
    (``clock_limited``: a search that may stop on a clock; ``deterministic``: equal inputs
    give equal answers, :meth:`solvers.base.Solver.is_deterministic`)."""
    try:
        return {"clock_limited": bool(solver.clock_limited(budget)),
                "deterministic": bool(solver.is_deterministic(budget))}
    except Exception:  # a plugin solver without the base class's methods
        return {}


_THREADS_LIMITED = False


@contextlib.contextmanager
def one_thread() -> Any:
    """BLAS and OpenMP on one thread for the duration (once per process: entering
    ``threadpool_limits`` costs milliseconds, so a run enters it once, not per shard)."""
    global _THREADS_LIMITED
    if _THREADS_LIMITED:
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        _THREADS_LIMITED = True
        try:
            yield
        finally:
            _THREADS_LIMITED = False


def _truncated(inst: TaskInstance, limit: int) -> TaskInstance:
    """The first ``limit`` targets of a whole path (a ``--dry-run`` calibration)."""
    extra = dict(inst.extra)
    if extra.get("reference") is not None:
        extra["reference"] = extra["reference"][:limit]
    reach = None if inst.reachability is None else inst.reachability[:limit]
    return dataclasses.replace(inst, targets=inst.targets[:limit], extra=extra,
                               reachability=reach)


def run_shard(config: ExperimentConfig, shard: Shard, source: RobotSource | None = None,
              limit: int | None = None) -> tuple[pa.Table, dict[str, Any]]:
    """Run one shard in this process: (its trial table, its info: rows, seconds, host, set-up
    seconds, clock facts, host load). ``source`` is the shard's robot (default: read from the
    config's file); ``limit`` solves only the first targets of a path (calibration)."""
    started = time.perf_counter()
    source = source or robot_sources(config, [shard.robot])[shard.robot]
    with one_thread():
        robot = robot_of(source)
        spec = config.tasks[shard.task]
        plugin = task_kind(spec.kind)
        inst = shard_instance(config, source, shard)
        if limit is not None and shard.stop < 0:
            inst = _truncated(inst, limit)
        span = (shard.start - inst.offset, len(inst.targets) if shard.stop < 0
                else shard.stop - inst.offset)
        ctx = RunContext(TOLERANCES[config.tolerance], config.time_budget)
        setup: dict[str, float | str] = {}
        made, tables = [], []
        solver_names = {v: s for v, s, _ in config.variants()}
        for variant in shard.variants:
            solver, cost = solver_of(config, source, variant)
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
    info = {"rows": table.num_rows, "seconds": round(time.perf_counter() - started, 4),
            "host": _HOST, "setup_seconds": setup, "variants": about, "load": host_load()}
    return table, info


def run_shard_part(config: ExperimentConfig, shard: Shard, source: RobotSource, run_id: str,
                   config_sha256: str) -> dict[str, Any]:
    """Run one shard and encode its part: ``{run_id, shard, part (Parquet bytes), record,
    info}`` (what a Dask task returns; the client checks it, :func:`check_returned`)."""
    table, info = run_shard(config, shard, source)
    data, record = encode_part(table, run_id, shard.id, config_sha256)
    return {"run_id": run_id, "shard": shard.id, "part": data, "record": asdict(record),
            "info": info}


def limit_process_threads() -> None:
    """BLAS and OpenMP on one thread for the rest of this process (a Dask worker)."""
    global _THREADS_LIMITED
    if not _THREADS_LIMITED:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
        _THREADS_LIMITED = True


_CONFIGS = _Cache(4)


def run_shard_remote(run_id: str, config_sha256: str, config_json: str,
                     shard: dict[str, Any], robot: dict[str, Any]) -> dict[str, Any]:
    """A Dask task: one shard of run ``run_id`` (:func:`run_shard_part`); nothing is
    written on the worker, and ``robot`` carries the robot's ref and URDF bytes (no file is
    read there)."""
    limit_process_threads()
    config = _CONFIGS.get_or(config_json, lambda: ExperimentConfig.model_validate_json(
        config_json, context={"remote": True}))
    shard_obj = Shard(**{**shard, "variants": tuple(shard["variants"])})
    return run_shard_part(config, shard_obj, RobotSource.from_payload(robot), run_id,
                          config_sha256)


class ForeignShardError(TestbedError):
    """A shard's result came back naming another run or shard (nothing was written)."""


def _refusal_for(shard: Shard) -> Any:
    def refuse(what: str) -> ForeignShardError:
        return ForeignShardError(f"shard {shard.id}: the result that came back {what}; "
                                 "nothing was written (another run on the same scheduler, "
                                 "or a bug)")

    return refuse


def _check_ids(result: dict[str, Any], shard: Shard, run_id: str, refuse: Any
               ) -> tuple[bytes, PartRecord]:
    """The result's part bytes and record after checking the run and shard it names and
    that the record describes this shard's part of that many bytes."""
    if result.get("run_id") != run_id:
        raise refuse(f"belongs to run {str(result.get('run_id'))[:40]!r}, not {run_id!r}")
    if result.get("shard") != shard.id:
        raise refuse(f"is shard {str(result.get('shard'))[:80]!r}")
    data = result["part"]
    record = PartRecord(**result["record"])
    if record.shard != shard.id or record.bytes != len(data):
        raise refuse("does not match its own record")
    return data, record


def _check_rows(cols: pa.Table, rows: int, shard: Shard, refuse: Any) -> None:
    """The rows of a shard's table (columns shard, robot, timing_mode, repetition, variant,
    index at least) name this shard, its robot, mode and repetition, only its variants, and
    only targets of its chunk; ``rows``: the row count its record states."""
    if cols.num_rows != rows:
        raise refuse(f"has {cols.num_rows} rows where its record says {rows}")
    if not rows:
        return
    expected = {"shard": {shard.id}, "robot": {shard.robot}, "timing_mode": {shard.mode},
                "repetition": {shard.repetition}}
    for name, values in expected.items():
        found = set(cols.column(name).unique().to_pylist())
        if found != values:
            raise refuse(f"has rows of {name} {sorted(map(str, found))[:3]}")
    variants = set(cols.column("variant").unique().to_pylist())
    if not variants <= set(shard.variants):
        raise refuse(f"has rows of variants {sorted(variants - set(shard.variants))[:3]}")
    index = cols.column("index").to_numpy()
    chunk = index[index >= 0]
    if shard.stop >= 0 and chunk.size and (chunk.min() < shard.start
                                           or chunk.max() >= shard.stop):
        raise refuse("has targets outside its chunk")


ROW_CHECK_COLUMNS = ("shard", "robot", "timing_mode", "repetition", "variant", "index")
"""Columns of a part whose values :func:`check_returned` and :func:`check_local` check."""


def check_returned(result: dict[str, Any], shard: Shard, run_id: str, config_sha256: str
                   ) -> tuple[bytes, PartRecord]:
    """(part bytes, record) of a shard's result returned by another process (a Dask worker)
    after checking that it is this run's and this shard's: the run id and shard id it names,
    its bytes against its sha256, the part's footer record, and its rows' shard, robot,
    mode, repetition, variants and target indices (read back from the Parquet bytes).
    :class:`ForeignShardError` naming what differs."""
    import pyarrow.parquet as pq

    refuse = _refusal_for(shard)
    data, record = _check_ids(result, shard, run_id, refuse)
    if sha256_hex(data) != record.sha256:
        raise refuse("does not match its own checksum")
    handle = pq.ParquetFile(io.BytesIO(data))
    about = json.loads((handle.schema_arrow.metadata or {}).get(PART_KEY, b"{}"))
    if (about.get("run_id"), about.get("shard"), about.get("config_sha256")) != \
            (run_id, shard.id, config_sha256) or about.get("rows") != record.rows:
        raise refuse("holds a part of another run, shard or config")
    _check_rows(handle.read(columns=list(ROW_CHECK_COLUMNS)), record.rows, shard, refuse)
    return data, record


def run_shard_local(config: ExperimentConfig, shard: Shard, source: RobotSource, run_id: str,
                    config_sha256: str) -> dict[str, Any]:
    """:func:`run_shard_part` for a shard run in the process that saves it: the same result,
    plus the Arrow ``table`` the part was encoded from (for :func:`check_local`)."""
    table, info = run_shard(config, shard, source)
    data, record = encode_part(table, run_id, shard.id, config_sha256)
    return {"run_id": run_id, "shard": shard.id, "part": data, "record": asdict(record),
            "info": info, "table": table}


def check_local(result: dict[str, Any], shard: Shard, run_id: str, config_sha256: str
                ) -> tuple[bytes, PartRecord]:
    """(part bytes, record) of a shard encoded in this process (:func:`run_shard_local`),
    checked as :func:`check_returned` checks a returned one but without decoding the Parquet
    bytes again: the record's sha256 and size are those :func:`testbed.shards.encode_part`
    computed from the very bytes that are written (nothing crossed a process or a network
    since), the footer names this run, shard and config because ``encode_part`` was given
    them, and the rows are checked on the Arrow table the bytes were encoded from. The part
    file is not read back either: ``--resume`` checks every part on disk against its journal
    record (:mod:`testbed.integrity`)."""
    refuse = _refusal_for(shard)
    data, record = _check_ids(result, shard, run_id, refuse)
    table = result["table"]
    _check_rows(table.select(list(ROW_CHECK_COLUMNS)), record.rows, shard, refuse)
    return data, record
