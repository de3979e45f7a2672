"""The trial schema: one typed table of every solve of a run, and :class:`Results` over it.

Every row is one solve (a random pose, one sample of a trajectory, one ψ of a self-motion
sweep) of one (robot, solver variant, task, timing mode, repetition). :data:`COLUMNS` is the
single place where the columns, their dtypes, units and meaning are written; the runner writes
it, and report, bench, reproduce, compare and verify read it. Columns a task kind does not use
hold nulls (NaN, ``<NA>``), so every shard of a run has the same Arrow schema.

Conventions: lengths in metres, angles in radians, times in nanoseconds (``time_ns``), the
target ``transform_tip_to_base`` stored as position (m) and unit quaternion (w, x, y, z, w ≥ 0),
joint vectors as lists in ``robot.joint_names`` order.

Storage: ``DIR/trials.parquet`` is a Parquet file or a Parquet dataset directory (one part per
shard, :mod:`testbed.shards`); both read with :func:`pandas.read_parquet` and with
:meth:`Results.read`. A ``.csv`` path writes/reads CSV (joint vectors as JSON lists).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
from numpy.typing import ArrayLike, NDArray

from testbed.errors import RunDataError


@dataclass(frozen=True)
class Column:
    """One column of the trial table: its Arrow type, unit and meaning."""

    name: str
    type: pa.DataType
    unit: str
    doc: str


_VEC = pa.list_(pa.float64())

COLUMNS: tuple[Column, ...] = (
    Column("robot", pa.string(), "", "robot id, unique within the run (built-in name, URDF "
           "file stem or the config's name; testbed.robots.identity)"),
    Column("variant", pa.string(), "", "solver variant: label or name, with its grid options"),
    Column("solver", pa.string(), "", "registered solver name"),
    Column("task", pa.string(), "", "task name in the config"),
    Column("task_kind", pa.string(), "", "task kind (random_poses, trajectory, self_motion, ...)"),
    Column("timing_mode", pa.string(), "", "blocked: a variant's solves back to back; "
           "interleaved: the variants take turns per target"),
    Column("repetition", pa.int32(), "", "repetition number, from 0"),
    Column("shard", pa.string(), "", "the shard (unit of work) that produced the row"),
    Column("index", pa.int64(), "", "target index within the task (-1: a refusal row)"),
    Column("sample", pa.int32(), "", "self-motion: ψ sample index within the sweep"),
    Column("target_seed", pa.int64(), "", "seed of the task's target generator (per robot, "
           "task and, with resample, repetition)"),
    Column("px", pa.float64(), "m", "target position x in the base frame"),
    Column("py", pa.float64(), "m", "target position y"),
    Column("pz", pa.float64(), "m", "target position z"),
    Column("qw", pa.float64(), "", "target orientation, unit quaternion w (w ≥ 0)"),
    Column("qx", pa.float64(), "", "target orientation, quaternion x"),
    Column("qy", pa.float64(), "", "target orientation, quaternion y"),
    Column("qz", pa.float64(), "", "target orientation, quaternion z"),
    Column("seed_q", _VEC, "rad", "initial guess given to the solver (trajectories: the start, "
           "on the first row only)"),
    Column("status", pa.string(), "", "status the solver claimed (refused, error, "
           "not_supported: the harness's)"),
    Column("claimed_success", pa.bool_(), "", "the solver claimed success"),
    Column("verified", pa.bool_(), "", "the harness verified the answer: Pinocchio FK within "
           "the tolerance profile and the joint limits"),
    Column("position_error", pa.float64(), "m", "‖p(q) − p*‖ of the returned q (inf: none)"),
    Column("rotation_error", pa.float64(), "rad", "angle of R*ᵀR(q) (inf: none)"),
    Column("limit_violation", pa.float64(), "rad", "largest excursion beyond a joint limit"),
    Column("time_ns", pa.int64(), "ns", "wall time of the solve call (trajectories: the whole "
           "solve_trajectory call / n; self-motion: the sweep / n_psi)"),
    Column("within_budget", pa.bool_(), "", "time_ns ≤ the config's time budget"),
    Column("iterations", pa.int64(), "", "iterations the solver reported (0 if none)"),
    Column("margin", pa.float64(), "rad", "joint-limit margin: min over limited joints of the "
           "distance to the nearer limit"),
    Column("margin_fraction", pa.float64(), "", "the margin as a fraction of that joint's range"),
    Column("q", _VEC, "rad", "returned joint vector (null: none)"),
    Column("step_jump", pa.float64(), "rad", "trajectory: L∞ joint step to this row's q from "
           "the last verified configuration before it (the seed before the first row), null "
           "where this row is not verified (testbed.metrics.verified_steps); self-motion: from "
           "the previous row (testbed.metrics.joint_steps)"),
    Column("elbow_step", pa.float64(), "m", "trajectory: elbow (joint 4 origin) displacement, "
           "by the rule of step_jump"),
    Column("psi", pa.float64(), "rad", "arm angle of q (S-R-S robots), or the swept ψ"),
    Column("psi_step", pa.float64(), "rad", "trajectory: arm-angle change, wrapped to (−π, π]"),
    Column("reference_step", pa.float64(), "rad", "trajectory in joint space: L∞ step of the "
           "generating joint path (the first row's from the start configuration)"),
    Column("jump_exceeds", pa.bool_(), "", "step_jump above the task's jump_threshold"),
    Column("claimed_discontinuity", pa.bool_(), "", "the solver flagged the step as a jump "
           "(arm_angle and every tracker: its step above jump_threshold)"),
    Column("min_step", pa.float64(), "rad", "arm_angle: the smallest possible step from the "
           "previous answer, where it was computed"),
    Column("reachability", pa.string(), "", "the target, known before any solver ran: "
           "reachable (a configuration within the limits reaches it), unreachable (none does: "
           "S-R-S geometry) or unknown (testbed.tasks.reachability)"),
    Column("deadline_hit", pa.bool_(), "", "the solve stopped at the time budget's deadline "
           "(the solver's info['deadline_hit'])"),
    Column("host", pa.string(), "", "host name of the process that ran the shard"),
    Column("message", pa.string(), "", "the solver's message or the harness's reason"),
)
"""Every column of the trial table, in order."""

SCHEMA = pa.schema([pa.field(c.name, c.type) for c in COLUMNS])
"""The Arrow schema of a trial table (every shard has exactly this schema)."""
BY_NAME: dict[str, Column] = {c.name: c for c in COLUMNS}
DICTIONARY_COLUMNS = [c.name for c in COLUMNS if pa.types.is_string(c.type)]
"""Columns written dictionary-encoded (few distinct strings); the float and list columns are
not (dictionary pages of unique floats cost time and space: 3× faster writes without)."""
LATER_COLUMNS = ("reachability", "deadline_hit")
"""Columns added after the first runs were committed; a table without them reads with nulls."""
KEY = ("robot", "variant", "task", "timing_mode", "repetition", "index", "sample")
"""Columns that identify a row (a run holds each key once)."""
TIME_COLUMNS = ("time_ns", "within_budget", "host", "shard", "deadline_hit")
"""Columns that differ between two runs of one config (all others are reproducible for
deterministic solvers)."""


def quaternions(rotations: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternions (w, x, y, z), w ≥ 0, of rotation matrices (n, 3, 3) (Shepperd's
    method: the largest of the four squared components is taken first)."""
    r = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    tr = np.trace(r, axis1=1, axis2=2)
    cand = np.stack([1 + tr, 1 + 2 * r[:, 0, 0] - tr, 1 + 2 * r[:, 1, 1] - tr,
                     1 + 2 * r[:, 2, 2] - tr], axis=1)
    k = np.argmax(cand, axis=1)
    s = np.sqrt(np.maximum(cand[np.arange(len(r)), k], 1e-300)) * 2.0  # = 4 |that component|
    a = r[:, 2, 1] - r[:, 1, 2]
    b = r[:, 0, 2] - r[:, 2, 0]
    c = r[:, 1, 0] - r[:, 0, 1]
    xy, xz, yz = r[:, 0, 1] + r[:, 1, 0], r[:, 0, 2] + r[:, 2, 0], r[:, 1, 2] + r[:, 2, 1]
    q4 = s / 4
    table = np.stack([
        np.stack([q4, a / s, b / s, c / s], axis=1),
        np.stack([a / s, q4, xy / s, xz / s], axis=1),
        np.stack([b / s, xy / s, q4, yz / s], axis=1),
        np.stack([c / s, xz / s, yz / s, q4], axis=1)], axis=1)
    out = table[np.arange(len(r)), k]
    out *= np.where(out[:, :1] < 0, -1.0, 1.0)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def rotations(quats: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (n, 3, 3) of quaternions (n, 4) in (w, x, y, z) order."""
    q = np.asarray(quats, dtype=np.float64).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def target_columns(targets: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """The target columns (px, py, pz, qw, qx, qy, qz) of poses (n, 4, 4)."""
    t = np.asarray(targets, dtype=np.float64).reshape(-1, 4, 4)
    quat = quaternions(t[:, :3, :3])
    return {"px": t[:, 0, 3], "py": t[:, 1, 3], "pz": t[:, 2, 3], "qw": quat[:, 0],
            "qx": quat[:, 1], "qy": quat[:, 2], "qz": quat[:, 3]}


def targets_of(frame: pd.DataFrame) -> NDArray[np.float64]:
    """The stored targets (n, 4, 4) of a trial frame's rows (NaN where none is stored)."""
    out = np.tile(np.eye(4), (len(frame), 1, 1))
    quat = frame[["qw", "qx", "qy", "qz"]].to_numpy(dtype=np.float64)
    ok = np.all(np.isfinite(quat), axis=1)
    out[~ok] = np.nan
    if ok.any():
        out[ok, :3, :3] = rotations(quat[ok])
    out[:, :3, 3] = frame[["px", "py", "pz"]].to_numpy(dtype=np.float64)
    return out


def _arrow_column(col: Column, values: Any, n: int) -> pa.Array:
    """``values`` (None, a scalar, a list or an array of length n) as an Arrow array."""
    if values is None:
        return pa.nulls(n, col.type)
    if col.type == _VEC:
        if isinstance(values, np.ndarray) and values.ndim == 2:
            flat = pa.array(values.reshape(-1), pa.float64())
            offsets = pa.array(np.arange(n + 1, dtype=np.int32) * values.shape[1])
            rows_nan = ~np.all(np.isfinite(values), axis=1) if values.size else np.zeros(n, bool)
            mask = pa.array(rows_nan) if rows_nan.any() else None  # no answer (NaN) → null
            return pa.ListArray.from_arrays(offsets, flat, mask=mask)
        return pa.array([None if v is None else [float(x) for x in v] for v in values], col.type)
    if np.isscalar(values) or isinstance(values, (str, bool)):
        values = [values] * n
    if isinstance(values, np.ndarray) and values.dtype.kind == "f" and pa.types.is_floating(
            col.type):
        return pa.array(values, col.type)
    return pa.array(list(values) if not isinstance(values, np.ndarray) else values, col.type,
                    from_pandas=True)


def make_table(columns: Mapping[str, Any], n: int) -> pa.Table:
    """An Arrow table with exactly :data:`SCHEMA` from column values (missing = null).

    Raises :class:`RunDataError` for an unknown column or a value of the wrong type."""
    unknown = set(columns) - set(BY_NAME)
    if unknown:
        raise RunDataError(f"unknown trial columns {sorted(unknown)}")
    arrays = []
    for col in COLUMNS:
        try:
            arrays.append(_arrow_column(col, columns.get(col.name), n))
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError) as exc:
            raise RunDataError(f"trial column {col.name!r}: {exc}") from None
    return pa.Table.from_arrays(arrays, schema=SCHEMA)


_PLOT_ROWS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "times": (("random_poses", "trajectory"), ("task", "timing_mode")),
    "margins": (("random_poses", "trajectory"), ("task",)),
    "profile": (("random_poses",), ("task", "timing_mode")),
    "profile_ratio": (("random_poses",), ("task", "timing_mode")),
    "budget": (("random_poses",), ("task", "timing_mode")),
    "trajectory": (("trajectory",), ("robot", "task")),
    "self_motion": (("self_motion",), ("robot", "task", "variant")),
}
"""Per figure kind of :meth:`Results.plot`: the task kinds it draws, and the columns that
must hold one value for the selection to be one figure."""


def run_metadata(run_dir: str | Path, checksums: bool = True) -> dict[str, Any]:
    """The metadata of a run directory (:func:`testbed.journal.read_metadata`: checked, the
    journal folded in), after checking that its parts are exactly those its journal lists
    (names, sizes and, with ``checksums``, sha256; :class:`RunDataError` naming the first
    that is not, with the repair command). Runs without a journal (written before it
    existed) are read as they are. Readers that load only some columns need the checksums:
    damage in a column they skip would go unseen."""
    from testbed.journal import read_journal, read_metadata
    from testbed.shards import file_sha256, part_files

    run_dir = Path(run_dir)
    meta = read_metadata(run_dir)
    journal = read_journal(run_dir)
    if not journal.lines:
        return meta
    run_id = meta.get("run_id")
    listed = {sid: line for sid, line in journal.shards.items()
              if run_id is None or line.get("run_id") == run_id}
    fix = f"check and repair it with: ik-testbed run --repair {run_dir}"
    trials = run_dir / "trials.parquet"
    if not trials.is_dir():
        raise RunDataError(f"{trials}: not the run's folder of parts; {fix}")
    on_disk = part_files(run_dir)
    for sid, part in sorted(on_disk.items()):
        line = listed.get(sid)
        if line is None:
            raise RunDataError(f"{part}: a part the run's journal does not list (a stray or "
                               f"copied file, or a shard saved as the run was killed); {fix}")
        try:
            size = part.stat().st_size
        except OSError as exc:
            raise RunDataError(f"{part}: unreadable ({exc.strerror}); {fix}") from None
        if size != line.get("bytes"):
            raise RunDataError(f"{part}: {size} bytes, the journal lists {line.get('bytes')} "
                               f"(damaged); {fix}")
        if checksums and line.get("sha256"):
            try:
                digest = file_sha256(part)
            except OSError as exc:
                raise RunDataError(f"{part}: unreadable ({exc.strerror}); {fix}") from None
            if digest != line["sha256"]:
                raise RunDataError(f"{part}: sha256 {digest[:12]} differs from the journal's "
                                   f"{str(line['sha256'])[:12]} (damaged); {fix}")
    missing = sorted(set(listed) - set(on_disk))
    if missing:
        raise RunDataError(f"{trials / (missing[0] + '.parquet')}: listed in the journal but "
                           f"missing ({len(missing)} parts); {fix}")
    return meta


def read_table(path: str | Path, columns: list[str] | None = None) -> pa.Table:
    """The trial table of a Parquet file or dataset directory (``columns``: only those), as
    :data:`SCHEMA`; :class:`RunDataError` if it is not readable as one."""
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        if path.is_dir():
            return ds.dataset(path, format="parquet", schema=SCHEMA).to_table(columns=columns)
        return pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowInvalid, FileNotFoundError, ValueError) as exc:
        raise RunDataError(f"{path}: not a readable trial table ({str(exc)[:200]})") from None


BATCH_ROWS = 65_536
"""Rows per Arrow batch of the streaming readers (:func:`iter_tables`)."""


def iter_tables(path: str | Path, columns: list[str] | None = None,
                batch_rows: int = BATCH_ROWS) -> Iterator[pa.Table]:
    """The trial table of a Parquet file or dataset directory as tables of at most
    ``batch_rows`` rows (``columns``: only those), part after part and row group after row
    group, so at most one batch is held at a time; :class:`RunDataError` if it is not
    readable as a trial table."""
    for file in part_list(path):
        yield from _file_tables(file, columns, batch_rows)


def trial_counts(path: str | Path) -> tuple[int, list[str], list[str]]:
    """(rows, variants, tasks) of a trial table, read by Arrow batches of those two columns
    (variants and tasks in order of first appearance, nulls left out)."""
    rows, variants, tasks = 0, {}, {}
    for table in iter_tables(path, ["variant", "task"]):
        rows += len(table)
        for name, found in (("variant", variants), ("task", tasks)):
            found.update(dict.fromkeys(v for v in table.column(name).unique().to_pylist()
                                       if v is not None))
    return rows, list(variants), list(tasks)


def part_list(path: str | Path) -> list[Path]:
    """The Parquet files of a trial table, in the order every reader reads them: a dataset
    directory's ``*.parquet`` files sorted by name, or the file itself."""
    path = Path(path)
    return sorted(p for p in path.glob("*.parquet") if p.is_file()) if path.is_dir() \
        else [path]


def _file_tables(file: Path, columns: list[str] | None, batch_rows: int,
                 metadata: list | None = None) -> Iterator[pa.Table]:
    """The tables of at most ``batch_rows`` rows of one Parquet file (``columns``: only
    those, as :data:`SCHEMA` types); ``metadata``: a list that receives the file's
    :class:`pyarrow.parquet.FileMetaData` first."""
    import pyarrow.parquet as pq

    wanted = SCHEMA if columns is None else pa.schema([SCHEMA.field(c) for c in columns])
    try:
        with pq.ParquetFile(file) as part:
            if metadata is not None:
                metadata.append(part.metadata)
            present = set(part.schema_arrow.names)
            for batch in part.iter_batches(batch_size=batch_rows,
                                           columns=[c for c in wanted.names if c in present],
                                           use_threads=False):
                yield _conformed(pa.Table.from_batches([batch]), wanted)
    except (OSError, pa.ArrowInvalid, KeyError, ValueError) as exc:
        raise RunDataError(f"{file}: not a readable trial table "
                           f"({str(exc)[:200]})") from None


def _conformed(table: pa.Table, schema: pa.Schema) -> pa.Table:
    """``table`` with exactly ``schema``'s columns, in order (columns a part of an older run
    lacks, :data:`LATER_COLUMNS`, as nulls)."""
    arrays = [table.column(f.name) if f.name in table.column_names
              else pa.nulls(len(table), f.type) for f in schema]
    return pa.Table.from_arrays(arrays, schema=schema) if table.schema.equals(schema) else \
        pa.Table.from_arrays([a.cast(f.type) for a, f in zip(arrays, schema)], schema=schema)


def vectors(column: pa.ChunkedArray | pa.Array, width: int) -> NDArray[np.float64]:
    """A list column of joint vectors (``q``, ``seed_q``) as an ``(n, width)`` array, NaN rows
    where a row holds no vector; :class:`RunDataError` if a vector has another length."""
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    n = len(column)
    out = np.full((n, width), np.nan)
    present = ~np.asarray(column.is_null().to_numpy(zero_copy_only=False), dtype=bool)
    if not present.any():
        return out
    kept = column.filter(pa.array(present))
    lengths = np.asarray(kept.value_lengths().to_numpy(zero_copy_only=False))
    if (lengths != width).any():
        raise RunDataError(f"a joint vector of {int(lengths[lengths != width][0])} values where "
                           f"the robot has {width} joints")
    out[present] = np.asarray(kept.flatten().to_numpy(zero_copy_only=False),
                              dtype=np.float64).reshape(-1, width)
    return out


def _to_frame(table: pa.Table, self_destruct: bool = False) -> pd.DataFrame:
    frame = table.to_pandas(self_destruct=True, split_blocks=True) if self_destruct \
        else table.to_pandas()
    for name in ("q", "seed_q"):
        if name in frame:  # numpy arrays, not lists of Python floats
            frame[name] = [None if v is None else np.asarray(v, dtype=np.float64)
                           for v in frame[name]]
    return frame


class Results:
    """The trials of a run: a pandas DataFrame with the columns of :data:`COLUMNS`.

    ``Results(frame)`` checks that every schema column is present with a compatible dtype;
    :meth:`read` / :meth:`write` go through Parquet (file or dataset directory) or CSV by
    suffix. ``results.frame`` is the DataFrame; ``results.meta`` the run's metadata when read
    from a run directory.
    """

    def __init__(self, frame: pd.DataFrame, meta: dict[str, Any] | None = None) -> None:
        for name in LATER_COLUMNS:  # runs written before these columns existed: unknown
            if name not in frame.columns:
                frame = frame.assign(**{name: None})
        missing = [c.name for c in COLUMNS if c.name not in frame.columns]
        if missing:
            raise RunDataError(f"trial table lacks columns {missing} (not a trial table of "
                               "this version; rerun the experiment)")
        for col in COLUMNS:
            kind = frame[col.name].dtype.kind
            if pa.types.is_floating(col.type) and kind not in "fiO":
                raise RunDataError(f"trial column {col.name!r}: dtype {frame[col.name].dtype}, "
                                   "expected float")
            if pa.types.is_boolean(col.type) and kind not in "bO":
                raise RunDataError(f"trial column {col.name!r}: dtype {frame[col.name].dtype}, "
                                   "expected bool")
        self.frame = frame
        self.meta = meta or {}

    def __len__(self) -> int:
        return len(self.frame)

    def __repr__(self) -> str:
        groups = self.frame.groupby(["robot", "variant", "task"]).ngroups if len(self) else 0
        return f"Results({len(self)} rows, {groups} (robot, variant, task) groups)"

    def summary(self, baseline: str | None = None,
                time_budget: float | None = None) -> pd.DataFrame:
        """The report's aggregates: one row per (robot, variant, task, timing mode).

        The same table as ``summary.csv`` (:func:`testbed.report.summarize`): verified and
        claimed %, false successes, times in µs (median, p95, p99, shifted geometric mean),
        the speed ratio to ``baseline`` (default: the run's), joint-limit margins in rad, and
        the trajectory and self-motion columns of those task kinds. ``time_budget`` (s per
        solve; default the run's ``time_budget_s``) is what an unverified solve is charged.
        """
        from testbed.report import summarize

        budget = time_budget if time_budget is not None else self.meta.get("time_budget_s")
        if not isinstance(budget, (int, float)) or budget <= 0:
            raise RunDataError("Results.summary: no time budget (metadata key "
                               "'time_budget_s', s per solve); pass time_budget=")
        return summarize(self.frame, float(budget), baseline or self.meta.get("baseline"))

    def plot(self, kind: str, *, task: str | None = None, timing_mode: str | None = None,
             robot: str | Iterable[str] | None = None,
             variant: str | Iterable[str] | None = None) -> Any:
        """One figure of the report as a :class:`matplotlib.figure.Figure` (nothing written).

        ``kind``: one of :data:`testbed.figures.FIGURE_KINDS` — ``times`` and ``margins``
        (box plots, µs and rad), ``profile`` and ``profile_ratio`` (performance profiles in
        time and in the ratio to the best), ``budget`` (verified % within per-solve budgets),
        ``trajectory`` (joint path and per-step jumps), ``self_motion`` (drift against ψ).
        The keywords select rows first; where the selection still holds several figures of
        that kind (several tasks, timing modes, or for trajectories robots), a
        :class:`~testbed.errors.RunDataError` names the choices. The figure is made outside
        pyplot (a notebook's backend and open figures are left alone)."""
        from testbed.figures import FIGURE_KINDS, iter_figures

        if kind not in FIGURE_KINDS:
            raise RunDataError(f"Results.plot: unknown kind {kind!r}; expected one of "
                               f"{', '.join(FIGURE_KINDS)}")
        frame = self.frame
        for column, wanted in (("task", task), ("timing_mode", timing_mode), ("robot", robot),
                               ("variant", variant)):
            if wanted is None:
                continue
            values = [wanted] if isinstance(wanted, str) else list(wanted)
            present = set(frame[column].dropna())
            missing = [v for v in values if v not in present]
            if missing:
                raise RunDataError(f"Results.plot: {column} {missing} not in the selection; "
                                   f"present: {', '.join(sorted(map(str, present))) or '–'}")
            frame = frame[frame[column].isin(values)]
        kinds, keys = _PLOT_ROWS[kind]
        frame = frame[frame["task_kind"].isin(kinds)]
        if frame.empty:
            raise RunDataError(f"Results.plot: no rows of task kind {' or '.join(kinds)} "
                               f"for a {kind!r} figure in this selection")
        for column in keys:
            present = list(dict.fromkeys(frame[column].dropna()))
            if len(present) > 1:
                raise RunDataError(f"Results.plot({kind!r}): the selection has several "
                                   f"{column} values ({', '.join(map(str, present))}); "
                                   f"choose one with {column}=...")
        for _, fig in iter_figures(frame, self.meta, kinds=[kind]):
            return fig
        raise RunDataError(f"Results.plot({kind!r}): nothing to draw in this selection "
                           "(e.g. no verified solution for margins, no solved sweep)")

    def _repr_html_(self) -> str:
        """A notebook's view: the run's identity and, per (robot, variant, task, timing
        mode), rows, verified % and median time (µs); at most 50 groups."""
        import html

        meta = self.meta
        head = f"<b>Results</b>: {len(self)} rows"
        if meta:
            facts = [("experiment", meta.get("experiment")), ("status", meta.get("status")),
                     ("date (UTC)", meta.get("date_utc")),
                     ("git commit", str(meta.get("git_commit", ""))[:12] or None)]
            head += " · " + " · ".join(f"{k} {html.escape(str(v))}" for k, v in facts
                                        if v is not None)
        if not len(self):
            return f"<p>{head}</p>"
        keys = ["robot", "variant", "task", "timing_mode"]
        frame = self.frame.assign(_v=self.frame["verified"].fillna(False).astype(bool),
                                  _t=self.frame["time_ns"].astype(float) / 1e3)
        table = frame.groupby(keys, sort=False, dropna=False).agg(
            rows=("_v", "size"), verified_pct=("_v", "mean"), median_us=("_t", "median"))
        table["verified_pct"] *= 100
        more = len(table) - 50
        body = table.head(50).to_html(float_format=lambda v: f"{v:.4g}", na_rep="–")
        tail = f"<p>… {more} more groups (<code>results.summary()</code>)</p>" if more > 0 \
            else ""
        return f"<p>{head}</p>{body}{tail}"

    @classmethod
    def read(cls, path: str | Path) -> Results:
        """Read a run directory (``DIR/trials.parquet`` + ``metadata.json``, checked against
        the run's journal: :func:`run_metadata`), a Parquet file or dataset directory, or a
        CSV file."""
        path = Path(path)
        meta: dict[str, Any] = {}
        if path.is_dir() and (path / "trials.parquet").exists():
            meta = run_metadata(path)
            path = path / "trials.parquet"
        if path.suffix == ".csv":
            frame = pd.read_csv(path)
            for name in ("q", "seed_q"):
                frame[name] = [None if not isinstance(v, str) else np.asarray(json.loads(v))
                               for v in frame[name]]
            return cls(frame, meta)
        return cls(_to_frame(read_table(path)), meta)

    @classmethod
    def read_summary_rows(cls, path: str | Path) -> Results:
        """:meth:`read` without the joint vectors a summary does not use: ``seed_q`` is null
        on every row and ``q`` on every row but the trajectory rows (the only figures that
        draw joint vectors). The table is read by Arrow batches (:func:`iter_tables`), so
        what is held is the scalar columns: the report's memory, not the whole table's."""
        import pyarrow.compute as pc

        path = Path(path)
        meta: dict[str, Any] = {}
        if path.is_dir() and (path / "trials.parquet").exists():
            meta = run_metadata(path)
            path = path / "trials.parquet"
        if path.suffix == ".csv":
            return cls.read(path)
        tables = []
        for table in iter_tables(path):
            trajectory = pc.equal(table.column("task_kind"), "trajectory")
            q = table.column("q")
            keep = pc.fill_null(trajectory, False)
            if not pc.any(keep).as_py():
                q = pa.nulls(len(table), q.type)
            elif not pc.all(keep).as_py():
                q = pc.if_else(keep, q, pa.scalar(None, q.type))
            table = table.set_column(table.schema.get_field_index("q"), "q", q)
            table = table.set_column(table.schema.get_field_index("seed_q"), "seed_q",
                                     pa.nulls(len(table), q.type))
            tables.append(table)
        if not tables:
            return cls(_to_frame(SCHEMA.empty_table()), meta)
        table = pa.concat_tables(tables)
        del tables
        frame = _to_frame(table, self_destruct=True)
        return cls(frame, meta)

    def write(self, path: str | Path) -> Path:
        """Write to a Parquet file or, for a ``.csv`` suffix, CSV (atomically)."""
        from testbed.shards import atomic_write_bytes

        path = Path(path)
        if path.suffix == ".csv":
            frame = self.frame.copy()
            for name in ("q", "seed_q"):
                frame[name] = [None if v is None else json.dumps([float(x) for x in v])
                               for v in frame[name]]
            atomic_write_bytes(path, frame.to_csv(index=False).encode())
            return path
        import io

        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(self.frame, schema=SCHEMA, preserve_index=False)
        buffer = io.BytesIO()
        pq.write_table(table, buffer, compression="zstd", use_dictionary=DICTIONARY_COLUMNS)
        atomic_write_bytes(path, buffer.getvalue())
        return path


KEY_COLUMNS = ("robot", "variant", "task", "timing_mode")
"""The columns of a group of the report: (robot, variant, task, timing mode)."""
TIMED_KINDS = ("random_poses", "trajectory")
"""Task kinds whose rows have time figures (:mod:`testbed.figures`)."""
_HEAD_COLUMNS = ("task_kind", "status", "message")
_TARGET_VALUES = ["px", "py", "pz", "qw", "qx", "qy", "qz"]
_SCAN_COLUMNS = [*KEY_COLUMNS, "solver", *_HEAD_COLUMNS, "repetition", "index", "sample",
                 "time_ns", *_TARGET_VALUES]
_NULL_SENSITIVE = [c.name for c in COLUMNS
                   if pa.types.is_integer(c.type) or pa.types.is_boolean(c.type)]
"""Columns whose pandas dtype depends on whether the table holds a null in them (integers
become float64, booleans object)."""


def _nan(value: Any) -> Any:
    """A null key or head value as pandas shows it in a group key: NaN."""
    return np.nan if value is None else value


def _ordered_new(found: list, seen: set, values: Iterable) -> None:
    """Append to ``found`` the ``values`` not in ``seen`` yet, in order."""
    for value in values:
        if value not in seen:
            seen.add(value)
            found.append(value)


class RunTrials:
    """A run's trial table read by Arrow batches instead of loaded: the report's source of
    rows for a run directory (:func:`testbed.report.build_report`), so its memory is bounded
    by the rows of one group (or one figure), and only their columns, not by the table.

    Made with one pass over the table that reads the key and target columns only: the
    groups (:data:`KEY_COLUMNS`) in order of first appearance with their first row's
    ``task_kind``, ``status`` and ``message`` and their part files, the solver of every
    variant (the figures' colours), the tasks and timing modes of the rows each figure
    draws, the columns holding a null anywhere, and the targets' hashes
    (:class:`testbed.group_stats.TargetHasher`). :meth:`read` then reads some columns of
    the rows of some groups, from their parts only, as a DataFrame equal to the same rows
    and columns of the whole table read by :meth:`Results.read_summary_rows` (same row
    order and dtypes: an integer column with a null anywhere is float64, a boolean one
    object)."""

    def __init__(self, path: str | Path, meta: dict[str, Any] | None = None,
                 batch_rows: int = BATCH_ROWS) -> None:
        path = Path(path)
        if path.is_dir() and (path / "trials.parquet").exists():
            meta = run_metadata(path) if meta is None else meta
            path = path / "trials.parquet"
        if path.suffix == ".csv":
            raise RunDataError(f"{path}: a CSV trial table is read whole (Results.read)")
        self.path, self.meta, self.batch_rows = path, meta or {}, batch_rows
        self.files = part_list(path)
        self._ids: dict[str, dict[Any, int]] = {c: {} for c in KEY_COLUMNS}
        self._gid: dict[tuple[int, ...], int] = {}
        self.keys: list[tuple[Any, ...]] = []
        """Every group's (robot, variant, task, timing mode), None for a null, in order of
        first appearance."""
        self.heads: list[tuple[Any, Any, Any]] = []
        """Per group: its first row's (task_kind, status, message), NaN for a null."""
        self.rows: list[int] = []
        self.kinds: list[set[Any]] = []
        """Per group: the ``task_kind`` values of its rows (None: a null)."""
        self._files_of: list[set[int]] = []
        self._groups_in: list[set[int]] = [set() for _ in self.files]
        self.solvers: dict[Any, str] = {}
        """variant → the solver of its first row ('' for a null)."""
        self.timed_tasks: list[str] = []
        self.timed_modes: list[str] = []
        self.path_modes: list[str] = []
        self.path_pairs: dict[str | None, list[tuple[str, str]]] = {None: []}
        self.sweeps: list[tuple[str, str, str]] = []
        self._nulls: set[str] = set()
        self._unknown_nulls: set[str] = set()
        with _ReleasedMemory():
            self._scan()

    def __len__(self) -> int:
        return sum(self.rows)

    def _group_ids(self, table: pa.Table) -> np.ndarray:
        """The group number of every row of ``table`` (new groups are added)."""
        n = len(table)
        codes = np.empty((n, len(KEY_COLUMNS)), dtype=np.int64)
        for j, name in enumerate(KEY_COLUMNS):
            encoded = table.column(name).combine_chunks().dictionary_encode()
            ids = self._ids[name]
            lookup = np.array([ids.setdefault(v, len(ids)) for v in
                               encoded.dictionary.to_pylist()] + [ids.setdefault(None, len(ids))],
                              dtype=np.int64)
            at = encoded.indices.fill_null(len(encoded.dictionary))
            codes[:, j] = lookup[np.asarray(at.to_numpy(zero_copy_only=False), dtype=np.int64)]
        if n == 0:
            return np.empty(0, dtype=np.int64)
        unique, first, inverse = np.unique(codes, axis=0, return_index=True,
                                           return_inverse=True)
        gids = np.empty(len(unique), dtype=np.int64)
        names: dict[str, dict[int, Any]] | None = None
        for u in np.argsort(first, kind="stable"):
            code = tuple(int(v) for v in unique[u])
            gid = self._gid.get(code)
            if gid is None:
                if names is None:
                    names = {c: {i: v for v, i in self._ids[c].items()} for c in KEY_COLUMNS}
                gid = self._gid[code] = len(self.keys)
                self.keys.append(tuple(names[c][i] for c, i in zip(KEY_COLUMNS, code)))
                row = int(first[u])
                self.heads.append(tuple(_nan(table.column(c)[row].as_py()) if c in
                                        table.column_names else np.nan
                                        for c in _HEAD_COLUMNS))
                self.rows.append(0)
                self.kinds.append(set())
                self._files_of.append(set())
            gids[u] = gid
        return gids[inverse.reshape(-1)]

    def _scan(self) -> None:
        """The one pass of the constructor (class docstring)."""
        import pyarrow.compute as pc

        from testbed.group_stats import TargetHasher

        hasher = TargetHasher()
        seen: dict[str, set] = {k: set() for k in ("tasks", "modes", "path_modes", "sweeps")}
        pairs_seen: dict[str | None, set] = {None: set()}
        for f, file in enumerate(self.files):
            metadata: list = []
            for table in _file_tables(file, _SCAN_COLUMNS, self.batch_rows, metadata):
                if len(metadata) == 1:
                    self._note_nulls(metadata.pop())
                gid = self._group_ids(table)
                if not len(gid):
                    continue
                present = np.unique(gid)
                self._groups_in[f].update(int(g) for g in present)
                counts = np.bincount(gid, minlength=len(self.keys))
                for g in present:
                    self.rows[g] += int(counts[g])
                    self._files_of[g].add(f)
                kinds = table.column("task_kind").combine_chunks().dictionary_encode()
                names = [*kinds.dictionary.to_pylist(), None]
                at = np.asarray(kinds.indices.fill_null(len(names) - 1)
                                .to_numpy(zero_copy_only=False), dtype=np.int64)
                for code in np.unique(gid * len(names) + at):
                    self.kinds[int(code) // len(names)].add(names[int(code) % len(names)])
                for g in present:
                    variant = self.keys[g][1]
                    if _nan(variant) not in self.solvers:
                        rows = np.flatnonzero(gid == g)
                        solver = table.column("solver")[int(rows[0])].as_py()
                        self.solvers[_nan(variant)] = "" if solver is None else solver
                kind = table.column("task_kind")
                timed = pc.fill_null(pc.and_(pc.is_in(kind, pa.array(TIMED_KINDS)),
                                             pc.is_valid(table.column("time_ns"))), False)
                keys = [self.keys[g] for g in self._ordered(gid, timed)]
                _ordered_new(self.timed_tasks, seen["tasks"],
                             [k[2] for k in keys if k[2] is not None])
                _ordered_new(self.timed_modes, seen["modes"],
                             [k[3] for k in keys if k[3] is not None])
                path = pc.fill_null(pc.equal(kind, "trajectory"), False)
                for g in self._ordered(gid, path):
                    robot, _, task, mode = self.keys[g]
                    _ordered_new(self.path_modes, seen["path_modes"],
                                 [mode] if mode is not None else [])
                    if robot is None or task is None:
                        continue
                    _ordered_new(self.path_pairs[None], pairs_seen[None], [(robot, task)])
                    if mode is not None:
                        _ordered_new(self.path_pairs.setdefault(mode, []),
                                     pairs_seen.setdefault(mode, set()), [(robot, task)])
                sweep = pc.fill_null(pc.and_(pc.equal(kind, "self_motion"),
                                             pc.equal(table.column("status"), "solved")), False)
                _ordered_new(self.sweeps, seen["sweeps"],
                             [(k[0], k[2], k[1]) for k in
                              (self.keys[g] for g in self._ordered(gid, sweep))
                              if None not in (k[0], k[1], k[2])])
                robots = np.array([k[0] for k in self.keys] + [None], dtype=object)
                tasks = np.array([k[2] for k in self.keys] + [None], dtype=object)
                hasher.add(robots[gid], tasks[gid],
                           _floats(table.column("repetition")),
                           np.asarray(table.column("index").fill_null(-1)
                                      .to_numpy(zero_copy_only=False), dtype=np.int64),
                           _floats(table.column("sample")),
                           np.column_stack([_floats(table.column(c)) for c in _TARGET_VALUES]))
        self.target_hashes = hasher.hashes()
        """(robot, task, repetition) → :func:`testbed.group_stats.target_hash`."""
        if hasher.unordered:
            self.target_hashes.update(self._unordered_hashes(hasher.unordered))

    def _ordered(self, gid: np.ndarray, mask: pa.Array) -> list[int]:
        """The groups of the rows where ``mask`` holds, in order of their first such row."""
        hit = np.asarray(mask.to_numpy(zero_copy_only=False), dtype=bool)
        if not hit.any():
            return []
        unique, first = np.unique(gid[hit], return_index=True)
        return [int(unique[i]) for i in np.argsort(first, kind="stable")]

    def _unordered_hashes(self, keys: set[tuple[str, str, int]]
                          ) -> dict[tuple[str, str, int], str]:
        """Target hashes of (robot, task, repetition) keys whose rows must be sorted first
        (:class:`testbed.group_stats.TargetHasher`): read (their target columns only) and
        hashed as :func:`testbed.group_stats.target_hashes` does."""
        from testbed.group_stats import target_hash

        out = {}
        for robot, task, rep in sorted(keys):
            gids = [g for g, k in enumerate(self.keys) if k[0] == robot and k[2] == task]
            frame = self.read(gids, ["index", "sample", "repetition", *_TARGET_VALUES])
            frame = frame[(frame["index"] >= 0) & frame["qw"].notna()
                          & (frame["repetition"] == rep)]
            out[(robot, task, rep)] = target_hash(frame)
        return out

    def _note_nulls(self, metadata: Any) -> None:
        """Columns with a null in a part, from its row groups' statistics (a part without a
        column: null there; a column without statistics: looked at when it is read)."""
        names = set()
        for r in range(metadata.num_row_groups):
            group = metadata.row_group(r)
            for j in range(group.num_columns):
                chunk = group.column(j)
                name = chunk.path_in_schema
                names.add(name)
                if name not in _NULL_SENSITIVE:
                    continue
                stats = chunk.statistics
                if stats is None or not stats.has_null_count:
                    self._unknown_nulls.add(name)
                elif stats.null_count:
                    self._nulls.add(name)
        if metadata.num_rows:
            self._nulls.update(c for c in _NULL_SENSITIVE if c not in names)

    def _has_nulls(self, column: str) -> bool:
        """Whether ``column`` holds a null anywhere in the table."""
        if column in self._unknown_nulls:
            self._unknown_nulls.discard(column)
            for file in self.files:
                for table in _file_tables(file, [column], self.batch_rows):
                    if table.column(column).null_count:
                        self._nulls.add(column)
                        break
                if column in self._nulls:
                    break
        return column in self._nulls

    def groups_where(self, robot: Any = ..., variant: Any = ..., task: Any = ...,
                     timing_mode: Any = ...) -> list[int]:
        """The groups whose key has the given values (``...``: any)."""
        want = (robot, variant, task, timing_mode)
        return [g for g, key in enumerate(self.keys)
                if all(w is ... or w == k for w, k in zip(want, key))]

    def read(self, groups: Iterable[int], columns: list[str],
             where: Any = None) -> pd.DataFrame:
        """``columns`` of the rows of ``groups`` (and, with ``where``, a function of a batch
        to a boolean mask, only the rows where it holds), in the table's row order, read
        from the parts that hold them only, as :meth:`Results.read_summary_rows` would
        show them (class docstring; ``q`` as numpy arrays, ``seed_q`` null)."""
        with _ReleasedMemory():
            return self._read(groups, columns, where)

    def _read(self, groups: Iterable[int], columns: list[str],
              where: Any = None) -> pd.DataFrame:
        """:meth:`read`, inside :class:`_ReleasedMemory`."""
        wanted = set(groups)
        files = sorted({f for g in wanted for f in self._files_of[g]})
        columns = list(dict.fromkeys(columns))
        need = list(dict.fromkeys([*columns, *KEY_COLUMNS, *_FILTER_COLUMNS]))
        convert = {name: self._converter(name) for name in columns}
        text = [n for n in columns if pa.types.is_string(SCHEMA.field(n).type)]
        chunks: dict[str, list] = {name: [] for name in text}
        # the other columns go straight into arrays of the groups' row count: each batch's
        # Arrow buffers are released before the next is decoded
        upper = sum(self.rows[g] for g in wanted)
        arrays: dict[str, np.ndarray] = {}
        filled = 0
        for f in files:
            whole = self._groups_in[f] <= wanted
            plain = whole and where is None
            for table in _file_tables(self.files[f], columns if plain else need,
                                      self.batch_rows):
                if not plain:
                    mask = np.isin(self._group_ids(table), list(wanted)) if not whole else \
                        np.ones(len(table), dtype=bool)
                    if where is not None:
                        mask &= np.asarray(where(table).to_numpy(zero_copy_only=False),
                                           dtype=bool)
                    table = table.filter(pa.array(mask))
                n = len(table)
                if not n:
                    continue
                for name in columns:
                    piece = convert[name](table.column(name))
                    if name in chunks:
                        chunks[name].append(piece)
                        continue
                    if name not in arrays:
                        arrays[name] = np.empty(upper, dtype=piece.dtype)
                    elif arrays[name].dtype != piece.dtype:
                        arrays[name] = arrays[name].astype(np.result_type(arrays[name],
                                                                          piece))
                    arrays[name][filled:filled + n] = piece
                filled += n
                del table, piece
        data: dict[str, Any] = {}
        for name in columns:
            field = SCHEMA.field(name)
            if name in chunks:
                parts, chunks[name] = chunks[name], []
                data[name] = pa.chunked_array(parts, type=field.type).to_pandas()
                del parts
            elif name not in arrays:
                data[name] = convert[name](pa.array([], type=field.type))
            else:
                data[name] = arrays.pop(name)[:filled] if filled == upper else \
                    arrays.pop(name)[:filled].copy()
        frame = pd.DataFrame(data, columns=columns, copy=False)
        del data
        return frame

    def _converter(self, name: str) -> Any:
        """A function of one batch's column ``name`` to the values its pandas column holds
        when the whole table is converted (:func:`_to_frame`)."""
        field = SCHEMA.field(name)
        if name in ("q", "seed_q"):
            if name == "seed_q":
                return lambda column: np.full(len(column), None, dtype=object)
            return lambda column: np.array(
                [None if v is None else np.asarray(v, dtype=np.float64)
                 for v in column.to_pandas()] + [None], dtype=object)[:-1]
        if pa.types.is_string(field.type):
            return lambda column: column.combine_chunks() \
                if isinstance(column, pa.ChunkedArray) else column
        nulls = name in _NULL_SENSITIVE and self._has_nulls(name)
        if pa.types.is_integer(field.type) and nulls:
            return lambda column: np.asarray(column.cast(pa.float64())
                                             .to_numpy(zero_copy_only=False))
        if pa.types.is_boolean(field.type) and nulls:
            return lambda column: np.asarray(column.to_numpy(zero_copy_only=False)
                                             ).astype(object)
        return lambda column: np.asarray(column.to_numpy(zero_copy_only=False))


_FILTER_COLUMNS = ("task_kind", "status", "time_ns")
"""Columns the ``where`` masks of the report's reads look at (:meth:`RunTrials.read`)."""


class _ReleasedMemory:
    """A block whose Arrow buffers come from the C library's allocator (freed pages go back
    to the system, where Arrow's default pool keeps them for reuse) and after which the C
    heap is trimmed (glibc's ``malloc_trim``, where there is one): a reader's peak is then
    what it holds, not what earlier batches left behind."""

    def __enter__(self) -> None:
        self.pool = pa.default_memory_pool()
        pa.set_memory_pool(pa.system_memory_pool())

    def __exit__(self, *exc: object) -> None:
        pa.set_memory_pool(self.pool)
        trim_heap()


def trim_heap() -> None:
    """Return the free pages of the C heap to the system (glibc's ``malloc_trim``; a no-op
    elsewhere): the streaming readers call it between groups and figures, so that the pages
    one left free do not add to the next one's peak."""
    global _TRIM
    if _TRIM is None:
        import ctypes
        import ctypes.util

        try:
            _TRIM = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _TRIM = False
    if _TRIM:
        _TRIM(0)


_TRIM: Any = None


def _floats(column: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """A numeric column as float64, NaN for nulls."""
    return np.asarray(column.cast(pa.float64()).to_numpy(zero_copy_only=False),
                      dtype=np.float64)
