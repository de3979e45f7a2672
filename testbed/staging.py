"""``--force``: a new run is written into a staging directory and swapped in when it ends.

While the new run works in ``DIR/.staging-<nonce>/``, ``DIR`` still holds the previous run,
whole and readable. When the session ends — complete, interrupted by Ctrl-C, a full disk or
lost workers — :meth:`Staging.finish` replaces the previous run's files
(:func:`testbed.shards.run_entries`: parts, metadata, journal, robot copies, summaries *and
figures*) with the new run's, by renames within ``DIR``:

1. ``.staging-<nonce>/.swap`` is written: the staging directory is complete;
2. the previous run's entries move into ``DIR/.replaced-<nonce>/``;
3. ``.swap`` is rewritten to say so, and the new run's entries move into ``DIR``;
4. both hidden directories are removed.

A process killed before step 1 leaves the previous run as it was (the stale staging directory
is removed by the next run into ``DIR``); killed during steps 2-4, the next run into ``DIR``
(under its lock) completes the swap first (:func:`finish_swaps`). Files of ``DIR`` that are not
a run's (a note, a benchmark's JSON) stay where they are.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from pathlib import Path

from testbed.shards import LOCK, METADATA, atomic_write_text, run_entries

SWAP = ".swap"


class Staging:
    """The staging directory of one ``--force`` run of ``DIR`` (module docstring)."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self.nonce = secrets.token_hex(6)
        self.path = self.run_dir / f".staging-{self.nonce}"
        self.path.mkdir()

    def finish(self) -> None:
        """Swap the staging directory's run in (steps 1-4); a staging directory whose run
        never started (no ``metadata.json``: refused before its first write) is removed and
        the previous run stays."""
        if not self.path.is_dir():
            return
        if not (self.path / METADATA).is_file():  # the new run never started: nothing to swap
            shutil.rmtree(self.path, ignore_errors=True)
            return
        atomic_write_text(self.path / SWAP, "out\n")
        _swap(self.run_dir, self.path)


def _swap(run_dir: Path, staging: Path) -> None:
    """Steps 2-4 (idempotent: a swap cut short is completed by calling it again)."""
    nonce = staging.name.removeprefix(".staging-")
    replaced = run_dir / f".replaced-{nonce}"
    phase = (staging / SWAP).read_text().strip()
    if phase == "out":
        replaced.mkdir(exist_ok=True)
        for entry in run_entries(run_dir):
            os.replace(entry, replaced / entry.name)
        atomic_write_text(staging / SWAP, "in\n")
    for entry in list(staging.iterdir()):
        if entry.name in (SWAP, LOCK):
            continue
        destination = run_dir / entry.name
        if destination.is_dir() and not destination.is_symlink():
            shutil.rmtree(destination)
        os.replace(entry, destination)
    shutil.rmtree(replaced, ignore_errors=True)
    shutil.rmtree(staging, ignore_errors=True)


def finish_swaps(run_dir: Path) -> None:
    """Under ``DIR``'s lock: complete any swap cut short (its staging holds ``.swap``) and
    remove staging directories of runs killed before their end (and their leftovers)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return
    for staging in sorted(run_dir.glob(".staging-*")):
        if (staging / SWAP).is_file():
            _swap(run_dir, staging)
        else:
            shutil.rmtree(staging, ignore_errors=True)
    for replaced in run_dir.glob(".replaced-*"):
        with contextlib.suppress(OSError):
            shutil.rmtree(replaced)
