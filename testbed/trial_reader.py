"""A run's trial table read by Arrow batches (:class:`RunTrials`) for the report: one pass
over the key and target columns, then each group's (or figure's) rows from its own parts with
only the columns asked for, so a reader's memory is bounded by one group, not the table
(analysis layer: it uses the report's target hashes, :mod:`testbed.group_stats`; the schema
is :mod:`testbed.results`').
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from testbed.errors import RunDataError
from testbed.results import (
    BATCH_ROWS,
    COLUMNS,
    SCHEMA,
    _file_tables,
    part_list,
    run_metadata,
)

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
