"""Crash-safe run directories: atomic writes, the run lock, shard parts.

A run directory ``DIR`` holds

* ``trials.parquet/``: a Parquet dataset, one part ``<shard id>.parquet`` per finished shard
  (written to a temporary file in the same directory, fsynced, renamed: a part is either
  complete or absent, so the directory always reads with :func:`pandas.read_parquet`);
* ``metadata.json``: the run's metadata and the list of finished shards, replaced atomically
  after every shard;
* ``.lock``: held (``flock``) by the process running into ``DIR``; the kernel releases it when
  that process ends, also on SIGKILL, so a stale lock never blocks a resume.

Nothing here knows what a shard computes (:mod:`testbed.runner` does).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from testbed.errors import RunDataError, TestbedError

TRIALS = "trials.parquet"
METADATA = "metadata.json"
LOCK = ".lock"
RUN_FILES = (TRIALS, METADATA, LOCK)


class RunDirectoryError(TestbedError, ValueError):
    """The run directory cannot be used as asked (exists without ``--resume``/``--force``,
    belongs to another config, or is locked by another run)."""


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file beside it, fsync, rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def shard_file(run_dir: Path, shard_id: str) -> Path:
    """The part file of one shard."""
    return Path(run_dir) / TRIALS / f"{shard_id}.parquet"


SHARD_ID = re.compile(r"^[A-Za-z0-9._=\[\],+-]+$")


def safe_id(text: str) -> str:
    """``text`` made a file-name-safe shard id (other characters become ``~XX`` escapes)."""
    return "".join(ch if SHARD_ID.match(ch) else f"~{ord(ch):02x}" for ch in text)


def write_shard(run_dir: Path, shard_id: str, table: Any) -> Path:
    """Write one shard's Arrow table as a part of the dataset, atomically."""
    import io

    import pyarrow.parquet as pq

    from testbed.results import DICTIONARY_COLUMNS

    buffer = io.BytesIO()
    pq.write_table(table, buffer, compression="zstd", use_dictionary=[
        c for c in DICTIONARY_COLUMNS if c in table.column_names])
    return atomic_write_bytes(shard_file(run_dir, shard_id), buffer.getvalue())


def finished_shards(run_dir: Path) -> set[str]:
    """Ids of the shards whose parts exist (complete by construction)."""
    parts = Path(run_dir) / TRIALS
    if not parts.is_dir():
        return set()
    return {p.name[: -len(".parquet")] for p in parts.glob("*.parquet")}


def read_metadata(run_dir: Path) -> dict[str, Any]:
    """``metadata.json`` of a run directory ({} if absent); RunDataError if unreadable."""
    path = Path(run_dir) / METADATA
    if not path.exists():
        return {}
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RunDataError(f"{path}: unreadable ({exc})") from None


def write_metadata(run_dir: Path, meta: dict[str, Any]) -> Path:
    """Replace ``metadata.json`` atomically."""
    return atomic_write_text(Path(run_dir) / METADATA, json.dumps(meta, indent=2, default=str))


def is_empty_run_dir(run_dir: Path) -> bool:
    """Whether ``run_dir`` is missing or holds nothing (hidden lock files aside)."""
    run_dir = Path(run_dir)
    return not run_dir.exists() or not any(p.name != LOCK for p in run_dir.iterdir())


def clear_run_dir(run_dir: Path) -> None:
    """Remove a previous run's files (``--force``); files that are not a run's stay."""
    run_dir = Path(run_dir)
    target = run_dir / TRIALS
    if target.is_dir():
        shutil.rmtree(target)
    elif target.exists():
        target.unlink()
    for name in (METADATA, "summary.md", "summary.csv", "summary.tex"):
        with contextlib.suppress(FileNotFoundError):
            (run_dir / name).unlink()


@contextlib.contextmanager
def run_lock(run_dir: Path) -> Iterator[None]:
    """Hold ``DIR/.lock`` for the duration (RunDirectoryError if another process holds it)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    handle = open(run_dir / LOCK, "a+")
    try:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise RunDirectoryError(f"{run_dir}: another run is writing there ({holder}); "
                                    "wait for it or use another --out") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {os.uname().nodename}\n")
        handle.flush()
        yield
    finally:
        handle.close()
