"""The shard journal ``DIR/shards.jsonl``: an append-only record of a run, one JSON line each.

Lines, by their ``type``:

* ``run`` (the first): the run's metadata as it was started (:mod:`testbed.runner`: config
  text and hash, run id, robots, versions) — what ``ik-testbed run --repair`` rebuilds a lost
  ``metadata.json`` from;
* ``session``: a session of the run started (a resume adds one), with the host's load;
* ``shard``: a shard's part was saved: its id, rows, bytes, sha256 (:class:`testbed.shards.
  PartRecord`), the run id, seconds, host, set-up times, clock facts and the host's load;
* ``end``: a session ended, with its status, wall time and the host's load.

A shard costs one ``write`` of one line to a file opened with ``O_APPEND``, never a rewrite,
so the bookkeeping of a run is linear in its shards. The part is renamed into place before
its line is written: a crash in between leaves an intact part the journal does not list,
which ``--resume`` checks and adopts (:mod:`testbed.integrity`). Lines are not fsynced one by
one (a lost line is such a part); the journal is fsynced at the end of every session. A
torn last line (a crash inside the write) is ignored when read and cut off before the next
append; any other line that is not JSON is counted in :attr:`Journal.damaged` and skipped.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from testbed.shards import METADATA, PartRecord, disk_error, load_metadata_file

JOURNAL = "shards.jsonl"
MAX_LINE = 1 << 20
"""Largest journal line read (a shard's record is about 1 kB)."""


@dataclass
class JournalContents:
    """What a journal holds: its ``run`` header (None if absent), ``shard`` records by id
    (a later line for the same id wins), sessions and ends in order, and the count of
    damaged lines."""

    header: dict[str, Any] | None = None
    shards: dict[str, dict[str, Any]] = field(default_factory=dict)
    sessions: list[dict[str, Any]] = field(default_factory=list)
    ends: list[dict[str, Any]] = field(default_factory=list)
    damaged: int = 0
    lines: int = 0
    torn_tail: bool = False

    def record(self, shard_id: str) -> PartRecord | None:
        """The :class:`PartRecord` the journal lists for ``shard_id``."""
        line = self.shards.get(shard_id)
        if line is None:
            return None
        try:
            return PartRecord(shard_id, int(line["rows"]), int(line["bytes"]),
                              str(line["sha256"]))
        except (KeyError, TypeError, ValueError):
            return None


def journal_path(run_dir: Path) -> Path:
    """``DIR/shards.jsonl``."""
    return Path(run_dir) / JOURNAL


def read_journal(run_dir: Path) -> JournalContents:
    """The journal's contents (empty if there is none); reads line by line."""
    path = journal_path(run_dir)
    out = JournalContents()
    try:
        handle = open(path, "rb")
    except FileNotFoundError:
        return out
    except OSError:
        out.damaged += 1
        return out
    with handle:
        for raw in iter(lambda: handle.readline(MAX_LINE), b""):
            out.lines += 1
            if not raw.endswith(b"\n"):
                out.torn_tail = True  # a crash inside the last write (or an endless line)
                break
            try:
                line = json.loads(raw)
            except ValueError:
                out.damaged += 1
                continue
            kind = line.get("type") if isinstance(line, dict) else None
            if kind == "run" and isinstance(line.get("meta"), dict):
                out.header = line["meta"]
            elif kind == "shard" and isinstance(line.get("shard"), str):
                out.shards[line["shard"]] = line
            elif kind == "session":
                out.sessions.append(line)
            elif kind == "end":
                out.ends.append(line)
            else:
                out.damaged += 1
    return out


def fold(meta: dict[str, Any], journal: JournalContents) -> dict[str, Any]:
    """``meta`` (``metadata.json``) with the journal's records folded in: ``shards`` (id →
    record), ``setup_seconds`` (robot → variant → s) and ``variants`` (variant → robot →
    clock facts) of every saved shard, and the host-load samples of sessions that ended
    without rewriting ``metadata.json`` (a killed process)."""
    out = dict(meta)
    shards = dict(out.get("shards") or {})
    setup = {k: dict(v) for k, v in (out.get("setup_seconds") or {}).items()}
    variants = {k: dict(v) for k, v in (out.get("variants") or {}).items()}
    for sid, line in journal.shards.items():
        if out.get("run_id") and line.get("run_id") != out["run_id"]:
            continue  # a line of another run cannot name a part of this one
        shards[sid] = {k: v for k, v in line.items() if k != "type"}
        robot = line.get("robot")
        for variant, cost in (line.get("setup_seconds") or {}).items():
            setup.setdefault(robot, {}).setdefault(variant, cost)
        for variant, about in (line.get("variants") or {}).items():
            variants.setdefault(variant, {})[robot] = about
    out.update(shards=shards, setup_seconds=setup, variants=variants)
    return out


def read_metadata(run_dir: Path) -> dict[str, Any]:
    """``metadata.json`` of a run directory ({} if absent) with the journal's records folded
    in (:func:`fold`); :class:`~testbed.errors.RunDataError` if it is unreadable or not a
    run's metadata (:func:`testbed.shards.check_metadata`)."""
    path = Path(run_dir) / METADATA
    if not path.exists():
        return {}
    meta = load_metadata_file(path)
    journal = read_journal(run_dir)
    return fold(meta, journal) if journal.lines else meta


class Journal:
    """The journal of one run, open for appending (a context manager)."""

    def __init__(self, run_dir: Path) -> None:
        self.path = journal_path(run_dir)
        self.fd: int | None = None

    def __enter__(self) -> Journal:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        """Open for appending; a torn last line (a crash inside a write) is cut off first."""
        try:
            if self.path.exists():
                _cut_torn_tail(self.path)
            self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        except OSError as exc:
            raise disk_error(self.path, exc) from None

    def append(self, line: dict[str, Any]) -> None:
        """Write one line (one ``write`` call; :class:`testbed.shards.DiskWriteError` naming
        the journal if the disk refuses)."""
        assert self.fd is not None, "journal not open"
        data = (json.dumps(line, separators=(",", ":"), default=str) + "\n").encode()
        try:
            written = os.write(self.fd, data)
        except OSError as exc:
            raise disk_error(self.path, exc) from None
        if written != len(data):
            raise disk_error(self.path, OSError(28, "short write"))

    def sync(self) -> None:
        """fsync the journal (at the end of a session)."""
        if self.fd is not None:
            try:
                os.fsync(self.fd)
            except OSError as exc:
                raise disk_error(self.path, exc) from None

    def close(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.fsync(self.fd)
            os.close(self.fd)
            self.fd = None


def _cut_torn_tail(path: Path) -> None:
    """Truncate ``path`` after its last newline (an unfinished last line is dropped)."""
    with open(path, "rb+") as handle:
        size = handle.seek(0, os.SEEK_END)
        if size == 0:
            return
        handle.seek(size - 1)
        if handle.read(1) == b"\n":
            return
        position, block = size, 1 << 16
        while position > 0:
            start = max(0, position - block)
            handle.seek(start)
            chunk = handle.read(position - start)
            cut = chunk.rfind(b"\n")
            if cut >= 0:
                handle.truncate(start + cut + 1)
                return
            position = start
        handle.truncate(0)
