"""``ik-testbed verify DIR``: re-verify every stored row of a run, independently of the run.

Each row's stored target (position + quaternion) and returned q are checked again with a
freshly loaded robot model and the run's tolerance profile; a row whose verdict differs from
the stored ``verified`` is a mismatch. Rows with no target (refusals) are skipped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from testbed.errors import RunDataError, TestbedError
from testbed.results import Results, targets_of
from testbed.verify import TOLERANCES


def _robots_by_name(meta: dict, names: set[str]) -> dict:
    """A fresh model of every robot named in the rows (via the run's config entries)."""
    from testbed.robots import load_robot

    entries = meta.get("config_resolved", {}).get("robots") or sorted(names)
    robots = {}
    for entry in entries:
        try:
            robot = load_robot(entry)
        except TestbedError as exc:
            raise RunDataError(f"robot {entry!r} of the run cannot be loaded here: {exc}") \
                from None
        robots[robot.name] = robot
    missing = names - set(robots)
    if missing:
        raise RunDataError(f"rows name robots {sorted(missing)} the run's config does not list")
    return robots


def reverify(run_dir: str | Path) -> tuple[pd.DataFrame, int]:
    """(mismatching rows with both verdicts and errors, number of rows checked)."""
    from testbed.tasks.common import verify_columns

    results = Results.read(run_dir)
    frame, meta = results.frame, results.meta
    tol_name = (meta.get("tolerance") or {}).get("name", "default")
    tol = TOLERANCES.get(tol_name)
    if tol is None:
        raise RunDataError(f"unknown tolerance profile {tol_name!r} in the run's metadata")
    rows = frame[(frame["index"] >= 0) & frame["qw"].notna()]
    robots = _robots_by_name(meta, set(rows["robot"]))
    out = []
    for name, group in rows.groupby("robot", sort=False):
        robot = robots[name]
        qs = np.array([np.full(robot.nq, np.nan) if v is None else v for v in group["q"]],
                      dtype=np.float64).reshape(len(group), robot.nq)
        cols = verify_columns(robot, targets_of(group), qs, tol)
        fresh = np.asarray(cols["verified"], dtype=bool)
        stored = group["verified"].to_numpy(dtype=bool)
        bad = fresh != stored
        if bad.any():
            part = group.loc[bad, ["robot", "variant", "task", "timing_mode", "repetition",
                                   "index", "verified", "position_error", "rotation_error"]]
            part = part.assign(reverified=fresh[bad],
                               position_error_now=np.asarray(cols["position_error"])[bad],
                               rotation_error_now=np.asarray(cols["rotation_error"])[bad])
            out.append(part)
    mismatches = pd.concat(out) if out else pd.DataFrame()
    return mismatches, len(rows)
