"""``ik-testbed verify DIR``: re-verify every stored row of a run, independently of the run.

Each row's stored target (position + quaternion) and returned q are checked again with a
freshly loaded robot model and the run's tolerance profile; a row whose verdict differs from
the stored ``verified`` is a mismatch. Rows with no target (refusals) are skipped. A run's
robots are rebuilt from the URDF copies it stored (:func:`run_robots`), so this works from
any directory and against a file that has changed since.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from testbed.errors import RunDataError, TestbedError
from testbed.results import targets_of
from testbed.verify import TOLERANCES


def run_robots(run_dir: str | Path, meta: dict, names: set[str]
               ) -> tuple[dict[str, Any], list[str]]:
    """(a fresh model of every robot named in the rows, notes). A run that stored its robots
    (``metadata.json`` → ``robots``, :func:`testbed.robots.identity.robot_record`) is read from
    its own URDF copies, so it re-verifies from any directory; a note says when an original
    file has changed since the run. Older runs load the config's robot entries here."""
    from testbed.robots import load_robot
    from testbed.robots.identity import load_run_robot

    robots, notes = {}, []
    records = meta.get("robots") or {}
    for rid, record in records.items():
        try:
            robot, note = load_run_robot(run_dir, record)
        except TestbedError as exc:
            raise RunDataError(str(exc)) from None
        robots[rid] = robot
        if note:
            notes.append(note)
    if not records:
        entries = meta.get("config_resolved", {}).get("robots") or sorted(names)
        for entry in entries:
            try:
                robot = load_robot(entry)
            except TestbedError as exc:
                raise RunDataError(f"robot {entry!r} of the run cannot be loaded here: {exc} "
                                   "(the run predates stored robot copies)") from None
            robots[robot.name] = robot
    missing = names - set(robots)
    if missing:
        raise RunDataError(f"rows name robots {sorted(missing)} the run's metadata does not "
                           "list")
    return robots, notes


_COLUMNS = ["robot", "variant", "task", "timing_mode", "repetition", "index", "verified",
            "position_error", "rotation_error", "px", "py", "pz", "qw", "qx", "qy", "qz", "q"]
"""The columns re-verification reads (no other column is loaded)."""


def reverify(run_dir: str | Path, notes: list[str] | None = None) -> tuple[pd.DataFrame, int]:
    """(mismatching rows with both verdicts and errors, number of rows checked); ``notes``
    (a list) receives a sentence per robot whose original file changed since the run.

    The trial table is read by Arrow batches (:func:`testbed.results.iter_tables`, only the
    columns of :data:`_COLUMNS`), so the memory held is one batch's, however long the run."""
    from testbed.results import iter_tables, run_metadata, vectors
    from testbed.tasks.common import verify_columns

    run_dir = Path(run_dir)
    if run_dir.is_dir() and (run_dir / "trials.parquet").exists():
        meta, trials = run_metadata(run_dir), run_dir / "trials.parquet"
    else:  # a bare table: nothing to re-verify against but the built-in robots
        meta, trials = {}, run_dir
    tol_name = (meta.get("tolerance") or {}).get("name", "default")
    tol = TOLERANCES.get(tol_name)
    if tol is None:
        raise RunDataError(f"unknown tolerance profile {tol_name!r} in the run's metadata")
    robots: dict[str, Any] | None = None
    out = []
    checked = 0
    for table in iter_tables(trials, _COLUMNS):
        frame = table.drop_columns(["q"]).to_pandas()
        keep = ((frame["index"] >= 0) & frame["qw"].notna()).to_numpy()
        if not keep.any():
            continue
        frame = frame[keep]
        q_column = table.column("q").filter(pa.array(keep))
        names = set(frame["robot"])
        if robots is None or names - set(robots):
            robots, found = run_robots(run_dir, meta, names | set(robots or {}))
            if notes is not None:
                notes.extend(n for n in found if n not in notes)
        checked += len(frame)
        for name in dict.fromkeys(frame["robot"]):
            mask = (frame["robot"] == name).to_numpy()
            group = frame[mask]
            robot = robots[name]
            qs = vectors(q_column.filter(pa.array(mask)), robot.nq)
            cols = verify_columns(robot, targets_of(group), qs, tol)
            fresh = np.asarray(cols["verified"], dtype=bool)
            stored = group["verified"].to_numpy(dtype=bool)
            bad = fresh != stored
            if bad.any():
                part = group.loc[bad, ["robot", "variant", "task", "timing_mode",
                                       "repetition", "index", "verified", "position_error",
                                       "rotation_error"]]
                part = part.assign(reverified=fresh[bad],
                                   position_error_now=np.asarray(cols["position_error"])[bad],
                                   rotation_error_now=np.asarray(cols["rotation_error"])[bad])
                out.append(part)
    mismatches = pd.concat(out) if out else pd.DataFrame()
    return mismatches, checked
