"""Check and repair a run directory before it is trusted (``--resume``, ``--repair``).

:func:`inspect_run` looks at every file of ``DIR/trials.parquet/`` and decides, part by part:

* **listed and intact**: the journal lists it with this run's id and the file has exactly the
  recorded size and sha256 — kept;
* **unlisted and intact**: a part the journal does not list (a crash between the part's rename
  and its journal line, or a lost journal) whose footer names this shard and this run (or, when
  the run's id is lost with its metadata, this config), whose pages all pass their checksums
  and whose rows all name this shard — adopted (its record is added to the journal);
* anything else — **damaged** (truncated, empty, flipped bytes, a listed part whose checksum
  differs), **duplicated** (a copy of another shard's part under this name), **foreign** (a
  part of another run or config, a stray file, a name no shard of the config has) — is moved to
  ``DIR/quarantine/`` (never deleted) with the reason in ``quarantine/README.txt``, and its
  shard is run again.

Hidden temporary files a killed writer left (``.*.tmp``) are removed. When ``metadata.json``
is missing or damaged it is rebuilt from the journal's ``run`` line, or — the journal lost too
— from the config given to ``--resume``; the journal is rewritten when it had damaged lines,
no header, or parts to add or drop. The shard counts are recomputed from what is on disk.
What cannot be repaired is refused (:class:`RunDataError` naming it, exit 2).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from testbed.errors import RunDataError, TestbedError
from testbed.journal import JournalContents, journal_path, read_journal
from testbed.shards import (
    METADATA,
    TRIALS,
    PartRecord,
    atomic_write_text,
    check_listed_part,
    check_unlisted_part,
    load_metadata_file,
    part_files,
    quarantine,
    stale_temporaries,
)


@dataclass
class RunState:
    """What :func:`inspect_run` found: the run's metadata (rebuilt if needed), the intact
    parts by shard id, the journal, and one line per repair made."""

    meta: dict[str, Any]
    done: dict[str, PartRecord] = field(default_factory=dict)
    journal: JournalContents = field(default_factory=JournalContents)
    actions: list[str] = field(default_factory=list)
    rewrite_journal: bool = False
    adopted: list[str] = field(default_factory=list)


def _legacy_part_ok(path: Path, shard_id: str) -> bool:
    """A part of a run written before parts carried footer records: every row reads, with
    the trial schema, and names this shard."""
    import pyarrow.parquet as pq

    from testbed.results import SCHEMA

    try:
        table = pq.read_table(path)
    except Exception:
        return False
    if not set(SCHEMA.names) - {"reachability", "deadline_hit"} <= set(table.column_names):
        return False
    return table.num_rows == 0 or set(table.column("shard").unique().to_pylist()) == {shard_id}


def inspect_run(run_dir: Path, config_sha256: str | None = None,
                fallback_meta: dict[str, Any] | None = None,
                valid_ids: set[str] | None = None) -> RunState:
    """Check ``run_dir`` and repair it in place (module docstring). ``config_sha256``: the
    config of a resume (a run of another config is refused); ``fallback_meta``: the metadata
    to start from when neither ``metadata.json`` nor the journal's header can be read (a
    resume's fresh metadata); ``valid_ids``: the ids of every shard of the config (a part of
    another name is foreign; None: not checked)."""
    run_dir = Path(run_dir)
    actions: list[str] = []
    for tmp in stale_temporaries(run_dir):
        try:
            tmp.unlink()
            actions.append(f"removed the stale temporary file {tmp.relative_to(run_dir)}")
        except OSError:
            pass
    journal = read_journal(run_dir)
    meta, rebuilt = _metadata(run_dir, journal, fallback_meta, actions)
    if config_sha256 is not None and meta.get("config_sha256") != config_sha256:
        raise RunDataError(f"{run_dir} holds a run of another config (sha256 "
                           f"{str(meta.get('config_sha256'))[:16]}); --resume needs the same "
                           "config file")
    run_id = meta.get("run_id")
    state = RunState(meta, journal=journal, actions=actions)
    state.rewrite_journal = rebuilt or journal.damaged > 0 or \
        (journal.lines > 0 and journal.header is None)
    if journal.damaged:
        actions.append(f"{journal.damaged} damaged journal line(s) skipped")
    legacy = meta.get("shards") or {}
    trials = run_dir / TRIALS
    if trials.exists() and not trials.is_dir():
        moved = quarantine(run_dir, trials, "trials.parquet was a file, not the run's folder "
                           "of parts")
        actions.append(f"{TRIALS} was a file, not a folder: moved to {moved.relative_to(run_dir)}")
    for sid, path in sorted(part_files(run_dir).items()):
        why = _verdict(path, sid, journal, legacy, run_id, meta, valid_ids, state)
        if why is None:
            continue
        moved = quarantine(run_dir, path, why)
        actions.append(f"{path.relative_to(run_dir)}: {why}; moved to "
                       f"{moved.relative_to(run_dir)} and its shard is run again")
        state.rewrite_journal = state.rewrite_journal or sid in journal.shards
    listed_missing = [sid for sid in journal.shards if sid not in state.done
                      and not (trials / f"{sid}.parquet").exists()]
    if listed_missing:
        actions.append(f"{len(listed_missing)} shard(s) listed in the journal have no part "
                       f"(e.g. {listed_missing[0]}); they are run again")
        state.rewrite_journal = True
    for path in _other_files(run_dir):
        moved = quarantine(run_dir, path, "not a part of the run")
        actions.append(f"{path.relative_to(run_dir)}: not a part of the run; moved to "
                       f"{moved.relative_to(run_dir)}")
    if run_id is None and state.done:  # the run's id was lost: the parts' own
        state.meta["run_id"] = _common_run_id(run_dir, list(state.done))
    if state.adopted:
        actions.append(f"adopted {len(state.adopted)} intact part(s) the journal did not list "
                       f"(e.g. {state.adopted[0]})")
        state.rewrite_journal = True
    return state


def _verdict(path: Path, sid: str, journal: JournalContents, legacy: dict[str, Any],
             run_id: str | None, meta: dict[str, Any], valid_ids: set[str] | None,
             state: RunState) -> str | None:
    """None if the part is kept (recorded in ``state.done``), else why it is not."""
    if valid_ids is not None and sid not in valid_ids:
        return "not a shard of this config"
    line = journal.shards.get(sid)
    record = journal.record(sid)
    if record is not None and (run_id is None or line.get("run_id") == run_id):
        problem = check_listed_part(path, record)
        if problem is None:
            state.done[sid] = record
            return None
        return f"damaged ({problem})"
    if run_id is None and sid in legacy and "sha256" not in legacy[sid]:
        if _legacy_part_ok(path, sid):
            size = path.stat().st_size
            from testbed.shards import file_sha256

            state.done[sid] = PartRecord(sid, int(legacy[sid].get("rows", 0)), size,
                                         file_sha256(path))
            return None
        return "damaged (does not read as a part of this run)"
    from testbed.results import SCHEMA

    record, why = check_unlisted_part(path, sid, run_id, str(meta.get("config_sha256")), SCHEMA)
    if record is None:
        return why
    state.done[sid] = record
    state.adopted.append(sid)
    return None


def _common_run_id(run_dir: Path, shard_ids: list[str]) -> str | None:
    """The run id most of these parts' footers name (None: none names one)."""
    from collections import Counter

    from testbed.shards import part_identity, shard_file

    ids = Counter()
    for sid in shard_ids:
        about = part_identity(shard_file(run_dir, sid)) or {}
        if about.get("run_id"):
            ids[about["run_id"]] += 1
    return ids.most_common(1)[0][0] if ids else None


def _other_files(run_dir: Path) -> list[Path]:
    """Visible files in ``trials.parquet/`` that are not parts (``*.parquet``)."""
    folder = Path(run_dir) / TRIALS
    if not folder.is_dir():
        return []
    return [p for p in folder.iterdir() if not p.name.startswith(".")
            and not (p.name.endswith(".parquet") and p.is_file())]


def _metadata(run_dir: Path, journal: JournalContents, fallback: dict[str, Any] | None,
              actions: list[str]) -> tuple[dict[str, Any], bool]:
    """(the run's metadata, whether it was rebuilt)."""
    path = run_dir / METADATA
    problem = "missing"
    if path.exists() or path.is_symlink():
        try:
            return load_metadata_file(path), False
        except RunDataError as exc:
            problem = f"damaged ({str(exc).split(': ', 1)[-1][:120]})"
    if journal.header is not None:
        actions.append(f"{METADATA} was {problem}: rebuilt from the journal's run record")
        return dict(journal.header), True
    if fallback is not None:
        actions.append(f"{METADATA} was {problem} and the journal has no run record: rebuilt "
                       "from the config given (parts are adopted by the config's sha256)")
        return {k: v for k, v in fallback.items() if k != "run_id"}, True
    raise RunDataError(f"{run_dir}: {METADATA} is {problem} and no journal record describes "
                       "the run; continue it with the config: ik-testbed run CONFIG --out "
                       f"{run_dir} --resume")


def journal_lines(state: RunState) -> list[dict[str, Any]]:
    """The journal of a repaired run: its run record, its sessions and ends, and one shard
    line per intact part (the journal's own record where it had one)."""
    meta = {k: v for k, v in state.meta.items() if k != "shards"}
    lines: list[dict[str, Any]] = [{"type": "run", "meta": meta}]
    lines += state.journal.sessions + state.journal.ends
    run_id = state.meta.get("run_id")
    for sid, record in state.done.items():
        old = state.journal.shards.get(sid) or (state.meta.get("shards") or {}).get(sid) or {}
        line = {**old, "type": "shard", "shard": sid, "rows": record.rows,
                "bytes": record.bytes, "sha256": record.sha256, "run_id": run_id}
        if sid in state.adopted:
            line["adopted"] = True
        lines.append(line)
    return lines


def rewrite_journal(run_dir: Path, state: RunState) -> None:
    """Replace the journal atomically by :func:`journal_lines`."""
    text = "".join(json.dumps(line, separators=(",", ":"), default=str) + "\n"
                   for line in journal_lines(state))
    atomic_write_text(journal_path(run_dir), text)


def repair_run(run_dir: Path) -> tuple[RunState, int]:
    """``ik-testbed run --repair DIR``: check and repair the directory (:func:`inspect_run`),
    rewrite its journal and ``metadata.json``; (state, planned shard count or −1 if the plan
    cannot be recomputed here). The status becomes ``complete`` only if every planned shard
    has an intact part."""
    from testbed.shards import run_lock, write_metadata

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunDataError(f"--repair {str(run_dir)[:200]}: not a directory")
    with run_lock(run_dir):
        plan_ids = _planned_ids(run_dir)
        state = inspect_run(run_dir, valid_ids=plan_ids[0] if plan_ids else None)
        meta = state.meta
        if not meta.get("run_id"):
            raise RunDataError(f"{run_dir}: a run written before runs had ids; --repair "
                               "needs its journal (resume it with its config instead)")
        rewrite_journal(run_dir, state)
        planned = plan_ids[1] if plan_ids else -1
        meta = {k: v for k, v in meta.items() if k != "shards"}
        meta["shards_saved"] = len(state.done)
        if planned >= 0:
            meta["planned_shards"] = planned
            selected = set(plan_ids[2])
            complete = selected <= set(state.done)
            meta["status"] = "complete" if complete else "interrupted"
        write_metadata(run_dir, meta)
        state.meta = meta
        return state, planned


def _planned_ids(run_dir: Path) -> tuple[set[str], int, list[str]] | None:
    """(every shard id of the run's config, the selection's shard count, its ids) from the
    run record, or None if the config cannot be planned here."""
    from testbed.config import ExperimentConfig
    from testbed.plan import plan_shards

    journal = read_journal(run_dir)
    meta = journal.header
    if meta is None:
        try:
            meta = load_metadata_file(Path(run_dir) / METADATA)
        except RunDataError:
            return None
    try:
        config = ExperimentConfig.model_validate_json(meta["config_json"],
                                                      context={"remote": True})
        selection = meta.get("selection") or {}
        every = {s.id for s in plan_shards(config)}
        chosen = [s.id for s in plan_shards(config, selection.get("robots"),
                                            selection.get("variants"),
                                            selection.get("tasks"))]
    except (KeyError, TypeError, ValueError, TestbedError):
        return None
    return every, len(chosen), chosen


def describe(state: RunState, planned: int) -> str:
    """One line: what a repair did and what the run holds now."""
    did = "; ".join(state.actions) if state.actions else "nothing to repair"
    total = f" of {planned}" if planned >= 0 else ""
    return f"{did}; {len(state.done)}{total} shards intact ({state.meta.get('status')})"
