"""Crash-safe run directories: the run lock, shard parts that can be checked, the metadata
(written atomically by :mod:`testbed.files`).

A run directory ``DIR`` holds

* ``trials.parquet/``: a Parquet dataset, one part ``<shard id>.parquet`` per finished shard.
  A part is written to a hidden temporary file in the same directory, fsynced and renamed,
  so it is either complete or absent. Its Parquet footer names what it is (key
  :data:`PART_KEY`: the run id, the shard id, the config's sha256 and the row count), and its
  data pages carry CRC checksums, so a part can be checked without anything else;
* ``shards.jsonl``: the append-only shard journal (:mod:`testbed.journal`): one line per
  saved part with its row count, byte size and sha256;
* ``metadata.json``: the run's metadata, replaced atomically at the start and end of every
  session (never per shard);
* ``robots/<id>.urdf``: the copy of every robot's URDF file;
* ``.lock``: held (``flock``) by the process running into ``DIR``; the kernel releases it when
  that process ends, also on SIGKILL, so a stale lock never blocks a resume.

Files are created with the permissions the umask gives (``0666 & ~umask``; directories
``0777 & ~umask``), so collaborators in the same group read a run on a shared file system.
Nothing here knows what a shard computes (:mod:`testbed.runner` does).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import re
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed.errors import (  # noqa: F401 (DiskWriteError: still importable from here)
    DiskWriteError,
    RunDataError,
    RunDirectoryError,
    TestbedError,
)
from testbed.files import (  # noqa: F401 (part of this module's face: the run's writes)
    TEMP_SUFFIX,
    atomic_write_bytes,
    atomic_write_text,
    disk_error,
    file_mode,
    file_sha256,
    read_bounded,
)

TRIALS = "trials.parquet"
METADATA = "metadata.json"
LOCK = ".lock"
QUARANTINE = "quarantine"
"""Folder of ``DIR`` that receives parts ``--resume`` or ``--repair`` could not use (damaged,
duplicated or foreign files), kept for inspection instead of being deleted."""
PART_KEY = b"ik_testbed.part"
"""Key of a part's Parquet footer metadata: JSON ``{run_id, shard, config_sha256, rows}``."""
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")
"""Top-level files of these suffixes are a run's figures (``ik-testbed report``); ``--force``
replaces them with the run."""
RUN_FILES = (TRIALS, METADATA, "shards.jsonl", "robots", "summary.md", "summary.csv",
             "summary.tex", QUARANTINE)
"""Entries of a run directory that belong to its run (with the figures): what ``--force``
replaces. Other files (notes, a benchmark's JSON) stay."""


def shard_file(run_dir: Path, shard_id: str) -> Path:
    """The part file of one shard."""
    return Path(run_dir) / TRIALS / f"{shard_id}.parquet"


SHARD_ID = re.compile(r"^[A-Za-z0-9._=\[\],+-]+$")


def safe_id(text: str) -> str:
    """``text`` made a file-name-safe shard id (other characters become ``~XX`` escapes)."""
    return "".join(ch if SHARD_ID.match(ch) else f"~{ord(ch):02x}" for ch in text)


# ------------------------------------------------------------------ parts
@dataclass(frozen=True)
class PartRecord:
    """What the journal records of a saved part: its shard, rows, byte size and sha256."""

    shard: str
    rows: int
    bytes: int
    sha256: str


def encode_part(table: Any, run_id: str, shard_id: str, config_sha256: str
                ) -> tuple[bytes, PartRecord]:
    """A shard's Arrow table as Parquet bytes (zstd, page checksums, the footer key
    :data:`PART_KEY` naming run, shard, config and rows) and its :class:`PartRecord`."""
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    about = {"run_id": run_id, "shard": shard_id, "config_sha256": config_sha256,
             "rows": table.num_rows}
    table = table.replace_schema_metadata({PART_KEY: json.dumps(about).encode()})
    buffer = io.BytesIO()
    strings = [f.name for f in table.schema if pa.types.is_string(f.type)]  # dictionary-coded
    pq.write_table(table, buffer, compression="zstd", write_page_checksum=True,
                   use_dictionary=strings)
    data = buffer.getvalue()
    return data, PartRecord(shard_id, table.num_rows, len(data),
                            hashlib.sha256(data).hexdigest())


def write_part(run_dir: Path, shard_id: str, data: bytes) -> Path:
    """Put a part's bytes (:func:`encode_part`) in place atomically."""
    return atomic_write_bytes(shard_file(run_dir, shard_id), data)


def write_shard(run_dir: Path, shard_id: str, table: Any, run_id: str = "",
                config_sha256: str = "") -> PartRecord:
    """Encode and write one shard's table (:func:`encode_part`, :func:`write_part`)."""
    data, record = encode_part(table, run_id, shard_id, config_sha256)
    write_part(run_dir, shard_id, data)
    return record


def part_identity(path: Path) -> dict[str, Any] | None:
    """The footer's :data:`PART_KEY` record of a part (None: not a readable part of a run of
    this version)."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_metadata(path)
        raw = (meta.metadata or {}).get(PART_KEY)
        about = json.loads(raw) if raw else None
    except Exception:  # pyarrow raises several types for a damaged footer
        return None
    if not isinstance(about, dict) or about.get("rows") != meta.num_rows:
        return None
    return about


def check_listed_part(path: Path, record: PartRecord) -> str | None:
    """None if the part on disk is exactly the one the journal lists (size and sha256), else
    what is wrong with it."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        return f"missing ({exc.strerror})"
    if size != record.bytes:
        return f"{size} bytes, the journal lists {record.bytes}"
    try:
        digest = file_sha256(path)
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    if digest != record.sha256:
        return f"sha256 {digest[:12]} differs from the journal's {record.sha256[:12]}"
    return None


def check_unlisted_part(path: Path, shard_id: str, run_id: str | None,
                        config_sha256: str, schema: Any) -> tuple[PartRecord | None, str]:
    """(record, "") if a part the journal does not list can be adopted — its footer names
    this shard and this run (or, when the run id is unknown, this config), its rows all
    read with every page checksum verified and its schema is ``schema`` (the trial schema,
    :data:`testbed.results.SCHEMA`) — else (None, why not)."""
    import pyarrow.parquet as pq

    about = part_identity(path)
    if about is None:
        return None, "not a readable part of a run (no footer record)"
    if about.get("shard") != shard_id:
        return None, f"holds shard {str(about.get('shard'))[:80]!r}, not {shard_id!r}"
    if run_id is not None and about.get("run_id") != run_id:
        return None, f"belongs to run {str(about.get('run_id'))[:40]!r}, not {run_id!r}"
    if about.get("config_sha256") != config_sha256:
        return None, "belongs to a run of another config"
    try:
        table = pq.read_table(path, page_checksum_verification=True)
    except Exception as exc:  # damaged pages: pyarrow's OSError/ArrowInvalid/...
        return None, f"damaged ({type(exc).__name__}: {str(exc)[:80]})"
    if table.num_rows != about["rows"] or not table.schema.remove_metadata().equals(schema):
        return None, "rows or columns differ from its footer record"
    if table.num_rows and set(table.column("shard").unique().to_pylist()) != {shard_id}:
        return None, "its rows name another shard"
    size = path.stat().st_size
    return PartRecord(shard_id, table.num_rows, size, file_sha256(path)), ""


def part_files(run_dir: Path) -> dict[str, Path]:
    """Shard id → part file of every visible ``*.parquet`` in ``DIR/trials.parquet/``."""
    parts = Path(run_dir) / TRIALS
    if not parts.is_dir():
        return {}
    return {p.name[: -len(".parquet")]: p for p in parts.iterdir()
            if p.name.endswith(".parquet") and not p.name.startswith(".")}


def stale_temporaries(run_dir: Path) -> list[Path]:
    """Hidden temporary files (``.*.tmp``) a killed writer left in ``DIR`` or its parts."""
    out = []
    for folder in (Path(run_dir), Path(run_dir) / TRIALS, Path(run_dir) / "robots"):
        if folder.is_dir():
            out += [p for p in folder.iterdir()
                    if p.name.startswith(".") and p.name.endswith(TEMP_SUFFIX)]
    return out


def quarantine(run_dir: Path, path: Path, why: str) -> Path:
    """Move ``path`` into ``DIR/quarantine/`` (never deleted), returning its new path."""
    folder = Path(run_dir) / QUARANTINE
    folder.mkdir(exist_ok=True)
    target = folder / path.name
    k = 1
    while target.exists():
        target = folder / f"{path.name}.{k}"
        k += 1
    os.replace(path, target)
    with contextlib.suppress(OSError):
        with open(folder / "README.txt", "a") as note:
            note.write(f"{target.name}: {why}\n")
    return target


# ------------------------------------------------------------------ metadata
MAX_METADATA_BYTES = 256 << 20
"""Largest ``metadata.json`` read (a run of 10⁵ shards writes a few MB)."""


def load_metadata_file(path: Path) -> dict[str, Any]:
    """One ``metadata.json``, bounded and checked (:func:`check_metadata`)."""
    try:
        data = read_bounded(path, MAX_METADATA_BYTES, "metadata.json")
        meta = json.loads(data)
    except (TestbedError, ValueError, RecursionError) as exc:
        raise RunDataError(f"{path}: unreadable ({str(exc)[:200]}); rebuild it with "
                           f"ik-testbed run --repair {path.parent}") from None
    check_metadata(meta, path)
    return meta


_META_TYPES: dict[str, tuple[type, ...]] = {
    "config_sha256": (str,), "shards": (dict,), "robots": (dict,), "host_load": (list,),
    "variants": (dict,), "setup_seconds": (dict,), "planned_shards": (list, int),
    "time_budget_s": (int, float), "tolerance": (dict,), "status": (str,), "run_id": (str,),
    "config_resolved": (dict,), "repetitions": (int,), "seed": (int,)}
"""Types of the keys of ``metadata.json`` that readers use (others are free text)."""


def check_metadata(meta: Any, path: Path) -> None:
    """:class:`RunDataError` naming the key unless ``meta`` has the shape of a run's
    metadata: a JSON object with ``config_sha256`` and each known key of its type."""
    fix = f"rebuild it with ik-testbed run --repair {path.parent}"
    if not isinstance(meta, dict):
        raise RunDataError(f"{path}: not a run's metadata (a JSON {type(meta).__name__}, "
                           f"expected an object); {fix}")
    if not isinstance(meta.get("config_sha256"), str):
        raise RunDataError(f"{path}: not a run's metadata (no 'config_sha256'); {fix}")
    for key, types in _META_TYPES.items():
        if key in meta and meta[key] is not None and (not isinstance(meta[key], types)
                                                      or isinstance(meta[key], bool)):
            raise RunDataError(f"{path}: key {key!r} is a {type(meta[key]).__name__}, "
                               f"expected {' or '.join(t.__name__ for t in types)}; {fix}")


def write_metadata(run_dir: Path, meta: dict[str, Any]) -> Path:
    """Replace ``metadata.json`` atomically."""
    return atomic_write_text(Path(run_dir) / METADATA, json.dumps(meta, indent=2, default=str))


def finished_shards(run_dir: Path) -> set[str]:
    """Ids of the shards whose parts exist in ``DIR/trials.parquet/``."""
    return set(part_files(run_dir))


# ------------------------------------------------------------------ the directory
def is_empty_run_dir(run_dir: Path) -> bool:
    """Whether ``run_dir`` is missing or holds nothing (hidden lock files aside)."""
    run_dir = Path(run_dir)
    return not run_dir.exists() or not any(p.name != LOCK for p in run_dir.iterdir())


def run_entries(run_dir: Path) -> list[Path]:
    """The entries of ``run_dir`` that belong to its run (:data:`RUN_FILES` and the
    top-level figures)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return []
    return [p for p in run_dir.iterdir() if p.name in RUN_FILES
            or (p.is_file() and p.suffix in FIGURE_SUFFIXES)]


def clear_run_dir(run_dir: Path) -> None:
    """Remove a previous run's files and figures; files that are not a run's stay."""
    for entry in run_entries(run_dir):
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


@contextlib.contextmanager
def run_lock(run_dir: Path) -> Iterator[None]:
    """Hold ``DIR/.lock`` for the duration (RunDirectoryError if another process holds it)."""
    run_dir = Path(run_dir)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        handle = open(run_dir / LOCK, "a+")
    except OSError as exc:
        raise disk_error(run_dir / LOCK, exc) from None
    try:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise RunDirectoryError(f"{run_dir}: another run is writing there ({holder}); "
                                    "wait for it or use another --out") from None
        with contextlib.suppress(OSError):
            handle.seek(0)
            handle.truncate()
            handle.write(f"pid {os.getpid()} on {os.uname().nodename}\n")
            handle.flush()
        yield
    finally:
        handle.close()
