"""Reports of a run: ``summary.md``, ``summary.csv``, ``summary.tex`` and figures.

:func:`build_report` (also ``testbed.report(results)``: the module is callable) makes a
:class:`Report` in memory, with its tables, figures and Markdown; :meth:`Report.write` writes
them; :func:`write_report` does both for a run directory.

Aggregates (per robot × solver variant × task):

* verified success: fraction of solves whose q passes :func:`testbed.verify.verify`;
* false successes: solves the solver claimed solved that fail verification;
* time: median / p95 / p99 of every solve, and the shifted geometric mean (shift 10 µs) with
  every unverified solve charged the time budget (qpbenchmark's rule);
* speed ratio: shifted geometric mean divided by the baseline variant's on the same robot and
  task (below 1 is faster than the baseline);
* margin: median and minimum joint-limit margin of the verified solutions (rad);
* trajectories: max and median per-step joint jump (L∞, rad; a joint's raw difference, wrapped
  only for joints that can turn through ±π), steps above the threshold, jumps the solver
  reported as unavoidable, failures, max elbow displacement per step (mm), max arm-angle change
  per step, and for paths defined in joint space the generating path's largest step and the
  ratio to it; the time of a trajectory row is the whole ``solve_trajectory`` call / n;
* self-motion: feasible ψ fraction, end-effector drift along the sweep, max joint step.

A run directory is read by Arrow batches (:class:`testbed.results.RunTrials`): one pass over
the key and target columns, then each group's rows with only the columns its task kind's
summary reads (:data:`SUMMARY_INPUTS`), and each figure's rows with only the columns it
draws, so memory holds one group or one figure, not the table. The aggregates are computed
by the same code on the same rows in the same order as for a frame held in memory
(:func:`summarize`): every number is identical, medians and percentiles exact.
"""

from __future__ import annotations

import json
import sys
import types
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from testbed.errors import TestbedError
from testbed.group_stats import (
    CLOCK_MARK,
    clock_marks,
    group_target_hash,
    spread_text,
    target_hashes,
    verified_by_repetition,
)
from testbed.metadata import load_warning
from testbed.results import COLUMNS, Results, RunTrials, trim_heap
from testbed.tasks import BUILT_IN, task_kind, task_kinds

SUMMARY_INPUTS: dict[str, tuple[str, ...]] = {
    "random_poses": ("index", "repetition", "status", "claimed_success", "verified",
                     "time_ns", "limit_violation", "margin", "deadline_hit"),
    "trajectory": ("index", "repetition", "status", "claimed_success", "verified", "time_ns",
                   "limit_violation", "margin", "deadline_hit", "reachability", "step_jump",
                   "jump_exceeds", "elbow_step", "psi_step", "claimed_discontinuity",
                   "reference_step"),
    "self_motion": ("index", "repetition", "status", "verified", "time_ns", "deadline_hit",
                    "position_error", "rotation_error", "step_jump"),
}
"""The trial columns the summary of each built-in task kind reads (its
:meth:`~testbed.tasks.base.TaskKind.summarize` and ``verified_counts``, the spread and the
deadline hits): the streaming report (:class:`testbed.results.RunTrials`) reads only these
of a group's rows. A plugin kind may name its own in a ``summary_inputs`` attribute; without
one it gets every column. A kind that asks for a column it did not name gets its group
again with every column."""

GroupLoader = Callable[[Sequence[str] | None], pd.DataFrame]
"""A group's rows with some columns (None: all), for :func:`summarize_groups`."""


def summarize(frame: pd.DataFrame, budget: float, baseline: str | None,
              meta: dict | None = None) -> pd.DataFrame:
    """One row per (robot, variant, task, timing mode): the task kind's aggregates
    (:meth:`testbed.tasks.base.TaskKind.summarize`), refusals as a ``note``, the speed
    ratio to the baseline variant on the same robot, task and timing mode, and per group
    ``clock`` (whether a clock may end the variant's solves: :func:`testbed.group_stats.
    clock_marks`, from ``meta``), ``verified_spread`` (min-max of the repetitions' verified %)
    and ``deadline_hits`` (solves stopped at the time budget). ``frame`` is held in memory;
    :func:`summarize_trials` makes the same table from a run read by batches."""
    keys = ["robot", "variant", "task", "timing_mode"]

    def groups() -> Iterator[tuple[tuple, tuple, str | None, GroupLoader]]:
        for key, group in frame.groupby(keys, sort=False, dropna=False):
            head = (group["task_kind"].iloc[0], group["status"].iloc[0],
                    group["message"].iloc[0])
            yield key, head, None, lambda columns, rows=group: rows

    return summarize_groups(groups(), budget, baseline, meta)


def summarize_trials(trials: RunTrials, budget: float, baseline: str | None,
                     meta: dict | None = None) -> pd.DataFrame:
    """:func:`summarize` of a run read by batches (:class:`~testbed.results.RunTrials`):
    the same table, while only one group's rows are held, with only the columns its task
    kind's summary reads (:data:`SUMMARY_INPUTS`)."""
    def groups() -> Iterator[tuple[tuple, tuple, str | None, GroupLoader]]:
        for g, key in enumerate(trials.keys):
            trim_heap()  # the previous group's pages
            kinds = trials.kinds[g]
            kind = next(iter(kinds)) if len(kinds) == 1 else None

            def load(columns: Sequence[str] | None, g: int = g,
                     kind: str | None = kind) -> pd.DataFrame:
                if columns is not None:
                    return trials.read([g], [*columns, *([] if kind else ["task_kind"])])
                # every column, as Results.read_summary_rows holds them: joint vectors
                # only on trajectory rows
                kinds = trials.kinds[g]
                names = [c.name for c in COLUMNS if c.name != "q" or "trajectory" in kinds]
                frame = trials.read([g], names)
                frame["q"] = [v if k == "trajectory" else None for v, k in
                              zip(frame["q"], frame["task_kind"])] if "q" in frame else None
                return frame[[c.name for c in COLUMNS]]

            yield tuple(_nan(v) for v in key), trials.heads[g], kind, load

    return summarize_groups(groups(), budget, baseline, meta)


def _nan(value: Any) -> Any:
    return np.nan if value is None else value


def summarize_groups(groups: Iterable[tuple[tuple, tuple, str | None, GroupLoader]],
                     budget: float, baseline: str | None, meta: dict | None = None
                     ) -> pd.DataFrame:
    """The table of :func:`summarize` from its groups, one at a time: per group its key
    (robot, variant, task, timing mode), its first row's (task_kind, status, message), its
    task kind when every row has that one (None: not known) and a loader of its rows."""
    clocks = clock_marks(meta or {})
    out = []
    for (robot, variant, task, mode), (kind, status, message), known, load in groups:
        row = {"robot": robot, "variant": variant, "task": task, "timing_mode": mode,
               "kind": kind}
        if status in ("refused", "not_supported"):
            row["note"] = status + ": " + str(message)[:400]
            out.append(row)
            continue
        try:
            plugin = task_kind(kind)
        except TestbedError:
            row["note"] = f"task kind {kind!r} is not installed here"
            out.append(row)
            continue
        inputs = SUMMARY_INPUTS.get(kind) if type(plugin) in BUILT_IN else \
            getattr(plugin, "summary_inputs", None)
        group = load(inputs)
        try:
            aggregates = plugin.summarize(group, budget)
        except KeyError:
            if inputs is None:
                raise
            group = load(None)  # the kind reads a column it does not name: all of them
            aggregates = plugin.summarize(group, budget)
        row.update(aggregates)
        row["clock"] = clocks.get((robot, variant), "?")
        row["verified_spread"] = spread_text(verified_by_repetition(group, budget, known))
        if "deadline_hit" in group:
            row["deadline_hits"] = int(group["deadline_hit"].fillna(False).astype(bool).sum())
        del group
        out.append(row)
    summary = pd.DataFrame(out)
    if baseline and "sgm_us" in summary:
        ref = summary[summary["variant"] == baseline].set_index(
            ["robot", "task", "timing_mode"])["sgm_us"]
        summary["ratio_vs_baseline"] = [
            r.sgm_us / ref.get((r.robot, r.task, r.timing_mode), np.nan)
            if pd.notna(r.sgm_us) else np.nan for r in summary.itertuples()]
    return summary


def _fmt(value) -> str:
    if isinstance(value, (float, np.floating)):
        if np.isnan(value):
            return "–"
        if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
            return f"{value:.2e}"
        return f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"
    return str(value)


def _markdown_table(frame: pd.DataFrame) -> str:
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in frame.iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) for c in cols) + " |")
    return "\n".join(lines)


SUMMARY_GLOSSARY: dict[str, tuple[str, str]] = {
    "n": ("", "solves (self-motion: targets swept)"),
    "claimed_pct": ("%", "solves the solver claimed solved"),
    "verified_pct": ("%", "solves the harness verified (FK within tolerance, limits) within "
                     "the time budget (trajectories: over the targets not known to be "
                     "unreachable)"),
    "false_successes": ("", "claimed solved but not verified (false_pose: pose beyond the "
                        "tolerance; false_limits: beyond a joint limit)"),
    "over_budget": ("", "verified, but slower than the time budget (not counted verified)"),
    "errors": ("", "solves that raised inside the solver"),
    "median_us": ("µs", "median solve time (several repetitions: median of their medians)"),
    "p95_us": ("µs", "95th percentile of solve time"), "p99_us": ("µs", "99th percentile"),
    "spread_us": ("µs", "min-max of the repetitions' median times"),
    "sgm_us": ("µs", "shifted geometric mean of solve time (shift 10 µs), every solve not "
               "verified within the budget charged the budget (qpbenchmark's rule)"),
    "ratio_vs_baseline": ("", "sgm_us / the baseline variant's sgm_us (same robot, task, "
                          "timing mode; < 1 is faster)"),
    "margin_median": ("rad", "median joint-limit margin of verified solutions (distance of "
                      "the closest joint to its nearer limit)"),
    "margin_min": ("rad", "smallest joint-limit margin of verified solutions"),
    "failures": ("", "trajectory samples not verified (unreachable targets not counted)"),
    "jump_max": ("rad", "largest per-step joint jump along the path (L∞)"),
    "reference_jump_max": ("rad", "largest step of the generating joint path (joint-space "
                           "paths: a continuous solution exists with steps this small)"),
    "jump_ratio": ("", "jump_max / reference_jump_max"),
    "jumps_over": ("", "steps larger than the task's jump_threshold"),
    "jumps_reported": ("", "steps the solver itself reported as unavoidable jumps"),
    "elbow_step_max_mm": ("mm", "largest elbow displacement between samples"),
    "psi_step_max": ("rad", "largest arm-angle change between samples (S-R-S robots)"),
    "feasible_pct": ("%", "self-motion: arm angles of the sweep with a solution in limits"),
    "drift_max_m": ("m", "self-motion: largest end-effector position drift along the sweep"),
    "drift_rot_max_rad": ("rad", "self-motion: largest orientation drift along the sweep"),
    "max_step_rad": ("rad", "self-motion: largest joint step between ψ samples"),
    "sweep_us": ("µs", "self-motion: median time of one whole sweep"),
    "timing_mode": ("", "blocked (a variant's solves back to back) or interleaved (variants "
                    "take turns per target)"),
    "clock": ("", "yes: a clock can end the variant's solves with the run's time budget (a "
              "deadline it honours or its own timeout), so its verified % depends on the "
              "host's speed and load (marked ⏱ and † elsewhere); no: it cannot; ?: not recorded"),
    "verified_spread": ("%", "min-max of the repetitions' verified % (several repetitions)"),
    "deadline_hits": ("", "solves the time budget's deadline stopped"),
    "unreachable": ("", "trajectory targets no configuration within the joint limits reaches "
                    "(exact S-R-S geometry), not counted in verified_pct"),
    "unknown": ("", "trajectory targets whose reachability is not known (not an S-R-S robot, "
                "no witness); counted in verified_pct"),
    "verified_all_pct": ("%", "trajectories: verified within the budget over all targets, "
                         "unreachable ones included"),
    "verified_unreachable": ("", "answers verified (within the tolerance) on targets "
                             "classified unreachable: the exact pose lies just beyond reach"),
    "targets_sha256": ("", "hash of the task's targets on the robot (compare checks it)"),
}
"""Meaning and unit of every summary column (written into each summary.md)."""


def _glossary(columns: list[str]) -> list[str]:
    lines = ["## Columns", "", "| column | unit | meaning |", "|---|---|---|"]
    for c in columns:
        if c in SUMMARY_GLOSSARY:
            unit, doc = SUMMARY_GLOSSARY[c]
            lines.append(f"| `{c}` | {unit or '–'} | {doc} |")
    return [*lines, ""]


class Report:
    """A run's report built in memory: its tables, figures and ``summary.md`` text before
    anything is written; :meth:`write` puts them into a directory.

    Made by :func:`build_report` (also ``testbed.report(results)``). Attributes:

    * ``summary``: every aggregate, one row per (robot, variant, task, timing mode)
      (:func:`summarize`; times in µs, margins in rad);
    * ``tables``: the tables of ``summary.md``, one DataFrame per task kind, keyed by the
      kind's title, with the columns shown there (rows of refused variants left out; their
      reasons are in ``summary["note"]``);
    * ``figures``: ``{stem: matplotlib Figure}``, every figure of
      :func:`testbed.figures.iter_figures` (drawn on first access, outside pyplot);
    * ``markdown``: the text of ``summary.md`` (draws the figures, whose names it lists);
    * ``latex``: the text of ``summary.tex``;
    * ``meta``: the run's metadata; ``baseline``: the variant of the speed ratios;
    * ``frame``: the trials (a report of a run directory holds none: it reads the run by
      batches, :class:`~testbed.results.RunTrials`, and loads the frame only if asked).
    """

    def __init__(self, results: Results | RunTrials, baseline: str | None = None,
                 time_budget: float | None = None) -> None:
        self.meta = results.meta
        self._trials = results if isinstance(results, RunTrials) else None
        self._frame = None if self._trials is not None else results.frame
        self.baseline = baseline or self.meta.get("baseline")
        budget = time_budget if time_budget is not None else self.meta.get("time_budget_s")
        if not isinstance(budget, (int, float)) or budget <= 0:
            raise TestbedError("report: no time budget (metadata key 'time_budget_s', s per "
                               "solve); pass time_budget=")
        self.time_budget = float(budget)
        if self._trials is not None:
            self.summary = summarize_trials(self._trials, self.time_budget, self.baseline,
                                            self.meta)
            hashes = self._trials.target_hashes
        else:
            self.summary = summarize(self.frame, self.time_budget, self.baseline, self.meta)
            hashes = target_hashes(self.frame)
        self.summary["targets_sha256"] = [
            group_target_hash(hashes, r, t)
            for r, t in zip(self.summary["robot"], self.summary["task"])]
        self.tables, self._notes, self._shown = _kind_tables(self.summary)
        self._figures: dict[str, Any] | None = None
        self._markdown: str | None = None

    def __repr__(self) -> str:
        return (f"Report({self.meta.get('experiment', '?')!r}: {len(self.summary)} summary "
                f"rows, tables {list(self.tables)})")

    @property
    def frame(self) -> pd.DataFrame:
        """The trials (a report of a run directory reads them by batches and holds none:
        this loads them, as :meth:`Results.read_summary_rows` does, on first access)."""
        if self._frame is None:
            self._frame = Results.read_summary_rows(self._trials.path).frame
        return self._frame

    def _iter_figures(self) -> Iterator[tuple[str, Any]]:
        """Every figure, drawn one at a time (from the rows each needs, for a run read by
        batches: :func:`testbed.figures.iter_trial_figures`)."""
        from testbed.figures import iter_figures, iter_trial_figures

        if self._trials is not None and self._frame is None:
            return iter_trial_figures(self._trials, self.meta)
        return iter_figures(self.frame, self.meta)

    @property
    def figures(self) -> dict[str, Any]:
        """``{stem: Figure}``: every figure of the run, drawn on first access."""
        if self._figures is None:
            self._figures = dict(self._iter_figures())
        return self._figures

    @property
    def markdown(self) -> str:
        """The text of ``summary.md`` (figures referenced as ``STEM.png`` beside it)."""
        if self._markdown is None:
            self._markdown = self._render(list(self.figures))
        return self._markdown

    @property
    def latex(self) -> str:
        """The text of ``summary.tex`` (one booktabs table per task kind)."""
        from testbed.latex import latex_summary

        return _latex(self.summary, self.meta.get("experiment", ""), latex_summary)

    def write(self, run_dir: str | Path) -> Path:
        """Write ``summary.{md,csv,tex}`` and every figure (PNG + SVG) into ``run_dir``
        (created if missing); returns the path of summary.md. Figures not drawn yet are drawn
        and written one at a time, so memory holds one figure, not all. Every file is written
        into a hidden folder of ``run_dir`` first and renamed into place when all are
        written, so each file is whole: the new one, or (a full disk, an error) the previous
        one; :class:`~testbed.shards.DiskWriteError` names the file that could not be
        written."""
        import os
        import secrets
        import shutil

        from testbed.figures import VECTOR_FORMAT, save_figure
        from testbed.shards import disk_error, file_mode

        run_dir = Path(run_dir)
        staging = run_dir / f".report-{secrets.token_hex(6)}"
        current = staging / "summary.csv"
        try:
            staging.mkdir(parents=True)
            self.summary.to_csv(current, index=False)
            current = staging / "summary.tex"
            current.write_text(self.latex)
            drawn = self._figures.items() if self._figures is not None else \
                self._iter_figures()
            stems = []
            for stem, fig in drawn:
                current = staging / f"{stem}.png"
                save_figure(fig, staging, stem, VECTOR_FORMAT)
                stems.append(stem)
                del fig
                trim_heap()
            current = staging / "summary.md"
            current.write_text(self._markdown or self._render(stems))
            mode = file_mode()
            for item in sorted(staging.iterdir()):
                os.chmod(item, mode)
                os.replace(item, run_dir / item.name)
        except OSError as exc:
            raise disk_error(run_dir / current.name, exc) from None
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return run_dir / "summary.md"

    def _repr_html_(self) -> str:
        """The report's tables as HTML (a notebook shows this for a Report)."""
        import html

        parts = [f"<h3>Report: {html.escape(str(self.meta.get('experiment', '')))}</h3>"]
        for title, table in self.tables.items():
            parts.append(f"<h4>{html.escape(title)}</h4>")
            parts.append(table.to_html(index=False, float_format=_fmt, na_rep="–"))
        for line in self._notes:
            parts.append(f"<p>{html.escape(line)}</p>")
        return "\n".join(parts)

    def _render(self, figure_stems: list[str]) -> str:
        """summary.md: header, one table per task kind, continuity side by side, set-up
        times, figures (``STEM.png``), limitations, glossary, resolved config."""
        meta, summary = self.meta, self.summary
        lines = [f"# {meta.get('experiment', '')}", "", meta.get("description", ""), "",
                 "| | |", "|---|---|"] + [f"| {k} | {v} |"
                                          for k, v in _header(meta, self.baseline)]
        lines += _notices(meta, summary)
        lines += ["", f"**Timing rule.** {meta.get('timing_rule', '–')}", "",
                  "Success is verified by the harness (Pinocchio FK of the returned q and the "
                  "joint limits), never taken from the solver. Times are µs; `sgm_us` is the "
                  "shifted geometric mean (shift 10 µs) with failures charged the time budget; "
                  "`ratio_vs_baseline` divides it by the baseline's. Margins are in rad.", ""]
        for title, table in self.tables.items():
            lines += [f"## {title}", "", _markdown_table(table)]
            lines += [f"\n- {note}" for note in self._notes.get(title, [])]
            lines.append("")
        lines += continuity_side_by_side(summary)
        setup = meta.get("setup_seconds", {})
        lines += ["## Set-up time (construction + warm-up/JIT, s, not in the per-solve times)",
                  ""]
        for robot, items in setup.items():
            lines.append(f"- {robot}: " + ", ".join(
                f"{k} {v:.3g}" if isinstance(v, float) else f"{k} ({v[:60]})"
                for k, v in items.items()))
        lines += ["", "## Figures", ""] + [f"![{stem}]({stem}.png)" for stem in figure_stems]
        lines += ["", "## Known limitations", "",
                  "- Times are wall-clock on a shared machine; compare ratios within one run.",
                  "- Python call overhead is part of every solver's time (all solvers are "
                  "called through the same Python interface).",
                  "- In the blocked mode a variant's solves run back to back, so caches and "
                  "branch predictors stay warm; the interleaved mode (variants taking turns per "
                  "target) shows the latency of a solver called among other work, which is "
                  "higher for microsecond solvers. Compare both where the run has both.",
                  "- A false success is a claim the harness did not verify; the cause split "
                  "counts a claim beyond a joint limit under limits, any other under pose.", ""]
        lines += _glossary(self._shown)
        lines += ["## Resolved configuration (every default the run used)", "", "```json",
                  json.dumps(meta.get("config_resolved", {}), indent=1), "```", ""]
        return "\n".join(lines)


def _header(meta: dict, baseline: str | None) -> list[tuple[str, Any]]:
    """(key, value) rows of the summary's header table (absent metadata: "–")."""
    get = meta.get
    tol = get("tolerance") or {}
    header = [
        ("experiment", get("experiment", "–")), ("date (UTC)", get("date_utc", "–")),
        ("git commit", f"{get('git_commit', '–')} (dirty: {get('git_dirty', '–')})"),
        ("config sha256", str(get("config_sha256", "–"))[:16]),
        ("CPU", get("cpu_model", "–")), ("cores", get("cpu_count", "–")),
        ("python", get("python", "–")),
        ("packages", ", ".join(f"{k} {v}" for k, v in get("packages", {}).items() if v)),
        ("tolerance", f"{tol.get('name')}: {tol.get('position')} m, {tol.get('rotation')} rad, "
                      f"limits ±{tol.get('limits')} rad"
                      + (f", twist {tol['twist']}" if tol.get("twist") else "")
         if tol else "–"),
        ("time budget", f"{get('time_budget_s', '–')} s per solve (given to every solver that "
                        "takes a deadline; solves not verified within it are charged it)"),
        ("seed / repetitions", f"{get('seed', '–')} / {get('repetitions', '–')}"
                               + (" (new targets each)" if get("resample") else
                                  " (the same targets)")),
        ("timing modes", ", ".join(get("timing_modes", ["blocked"]))),
        ("executor", get("executor", "serial")),
        ("status", f"{get('status', 'complete')}, {len(get('shards') or {})} of "
                   f"{_count(get('planned_shards')) or '?'} shards"),
        ("wall time", f"{get('wall_seconds', '–')} s"), ("baseline", baseline or "–"),
    ]
    header += robot_lines(meta)
    header += host_lines(meta)
    if get("modes_not_supported"):
        header.append(("modes not run", ", ".join(meta["modes_not_supported"])
                       + " (the task kind has no interleaved mode)"))
    return header


def _count(planned: Any) -> int:
    """Planned shards: a count, or (runs written before the journal) the list of their ids."""
    return planned if isinstance(planned, int) else len(planned or [])


def robot_lines(meta: dict) -> list[tuple[str, str]]:
    """Header rows: each robot of the run with its source, chain and file hash (and a note
    when its original file has changed since the run)."""
    from testbed.robots.identity import changed_note

    out = []
    for rid, record in (meta.get("robots") or {}).items():
        source = record.get("builtin") or record.get("path")
        note = changed_note(record)
        out.append((f"robot {rid}", f"{source}, {record.get('base')} → {record.get('tip')}, "
                    f"{record.get('nq')} joints, sha256 {str(record.get('sha256'))[:12]} "
                    f"(copy: {record.get('copy')})" + (f"; **{note}**" if note else "")))
    return out


def host_lines(meta: dict) -> list[tuple[str, str]]:
    """Header rows: the host's load average and CPU frequencies at the start and end of each
    session of the run (:func:`testbed.metadata.host_load`)."""
    out = []
    for k, session in enumerate(meta.get("host_load") or []):
        parts = []
        for when in ("start", "end"):
            sample = session.get(when)
            if not sample:
                continue
            load = "/".join(f"{v:g}" for v in sample.get("load_avg") or []) or "?"
            mhz = sample.get("cpu_mhz")
            freq = f", {min(mhz)}-{max(mhz)} MHz" if mhz else ""
            parts.append(f"{when} {load} on {sample.get('cpus_usable')} CPUs{freq}")
        name = "host load" + (f" (session {k + 1})" if len(meta["host_load"]) > 1 else "")
        out.append((name, "; ".join(parts) + " (load average 1/5/15 min)"))
    return out


def _latex(summary: pd.DataFrame, experiment: str, render) -> str:
    """``summary.tex`` with clock-limited variants marked † and a note saying so."""
    if "clock" not in summary or not (summary["clock"] == "yes").any():
        return render(summary, experiment)
    marked = summary.assign(variant=[f"{v} †" if c == "yes" else v
                                     for v, c in zip(summary["variant"], summary["clock"])])
    return render(marked, experiment) + ("\\noindent † clock-limited: a clock can end these "
                                         "solvers' solves, so their success rate depends on "
                                         "the host's speed and load.\n")


def _notices(meta: dict, summary: pd.DataFrame) -> list[str]:
    """summary.md's warnings under the header: the host's load, the clock-limited variants and
    the unreachable targets (each only when it applies)."""
    lines: list[str] = []
    warning = load_warning(meta)
    if warning:
        lines += ["", f"**Warning: {warning}.**"]
    clocked = sorted({v for v, c in zip(summary["variant"], summary.get("clock", []))
                      if c == "yes"})
    if clocked:
        lines += ["", f"**Clock-limited** ({CLOCK_MARK}, column `clock`): "
                  f"{', '.join(clocked)} — a clock can end their solves (the time budget as a "
                  "deadline, or the solver's own timeout), so their verified % depends on the "
                  "host's speed and load; `verified_spread` gives its range over the "
                  "repetitions, `deadline_hits` the solves the deadline stopped."]
    if "unreachable" in summary and summary["unreachable"].fillna(0).sum() > 0:
        lines += ["", "**Unreachable targets** (column `unreachable`: no configuration within "
                  "the joint limits reaches them, by the S-R-S geometry) are not counted as "
                  "failures: `verified_pct` is over the other targets, `verified_all_pct` over "
                  "all; `unknown` targets could not be classified and count in both."]
    return lines


def _kind_tables(summary: pd.DataFrame
                 ) -> tuple[dict[str, pd.DataFrame], dict[str, list[str]], list[str]]:
    """Per task kind present (in :func:`testbed.tasks.task_kinds` order): its title → the
    summary rows with the kind's ``summary_columns`` (a ``timing_mode`` column only where it
    varies; refused rows left out, so a table may have no rows), title → note lines of the
    refused rows, and every column shown, in order of first appearance."""
    tables: dict[str, pd.DataFrame] = {}
    notes: dict[str, list[str]] = {}
    shown: list[str] = []
    if "kind" not in summary:
        return tables, notes, shown
    for kind, plugin in task_kinds().items():
        part = summary[summary["kind"] == kind]
        if part.empty:
            continue
        cols = [c for c in plugin.summary_columns if c in part.columns
                and not (c == "timing_mode" and part[c].nunique() < 2)]
        shown += [c for c in cols if c not in shown]
        done = part["note"].isna().to_numpy() if "note" in part else \
            np.ones(len(part), dtype=bool)
        tables[plugin.title] = part.loc[done, cols].reset_index(drop=True)
        notes[plugin.title] = [f"{r['robot']} / {r['variant']} / {r['task']}: {r['note']}"
                               for _, r in part[~done].iterrows()]
    return tables, {k: v for k, v in notes.items() if v}, shown


def build_report(results: Results | RunTrials | str | Path, baseline: str | None = None,
                 time_budget: float | None = None) -> Report:
    """A :class:`Report` of ``results`` (a :class:`~testbed.results.Results` or a run
    directory, read by batches: :class:`~testbed.results.RunTrials`, so that only one group's
    or one figure's rows are held at a time), nothing written. ``baseline``: the variant of
    the speed ratios (default: the config's); ``time_budget`` (s per solve): default the
    run's ``time_budget_s``."""
    if not isinstance(results, (Results, RunTrials)):
        path = Path(results)
        results = Results.read(path) if path.suffix == ".csv" else RunTrials(path)
    return Report(results, baseline, time_budget)


def write_report(run_dir: Path, baseline: str | None = None) -> Path:
    """Write ``summary.{md,csv,tex}`` and the figures into ``run_dir``; returns summary.md."""
    return build_report(Path(run_dir), baseline).write(run_dir)


def continuity_side_by_side(summary: pd.DataFrame) -> list[str]:
    """Markdown lines: per (robot, trajectory) and solver variant, the largest joint step (rad)
    with the failures in brackets, the generating path's largest step where the path was
    defined in joint space, and the time per step (µs)."""
    if "jump_max" not in summary:
        return []
    part = summary[(summary["kind"] == "trajectory") & summary["jump_max"].notna()]
    if part.empty or part["variant"].nunique() < 2:
        return []
    variants = list(dict.fromkeys(part["variant"]))
    clocked = set(part.loc[part.get("clock", pd.Series(dtype=str)) == "yes", "variant"]) \
        if "clock" in part else set()
    head = ["robot", "path", "generating",
            *[f"{v} {CLOCK_MARK}" if v in clocked else v for v in variants]]
    lines = ["## Continuity side by side", "",
             "Largest joint step along the path (rad, L∞), failures in brackets; "
             "`generating`: the largest step of the joint path the targets were made from "
             "(a continuous solution exists with steps that small).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    times = ["", "Time per step (µs, the whole `solve_trajectory` call / n):", "",
             "| " + " | ".join(["robot", "path", *head[3:]]) + " |",
             "|" + "---|" * (len(variants) + 2)]
    for (robot, task), group in part.groupby(["robot", "task"], sort=False):
        by = group.set_index("variant")
        ref = by["reference_jump_max"].max() if "reference_jump_max" in by else np.nan
        cells = [robot, task, _fmt(ref)]
        for v in variants:
            if v not in by.index:
                cells.append("–")
                continue
            failures = int(by.loc[v, "failures"]) if "failures" in by else 0
            cells.append(_fmt(by.loc[v, "jump_max"]) + (f" ({failures})" if failures else ""))
        lines.append("| " + " | ".join(cells) + " |")
        times.append("| " + " | ".join([robot, task] + [
            _fmt(by.loc[v, "median_us"]) if v in by.index else "–" for v in variants]) + " |")
    return lines + times + [""]


class _CallableModule(types.ModuleType):
    """This module's type: calling the module builds a report, so ``testbed.report(results)``
    works while ``testbed.report.summarize`` and the other names stay reachable."""

    def __call__(self, results: Results | str | Path, baseline: str | None = None,
                 time_budget: float | None = None) -> Report:
        return build_report(results, baseline, time_budget)


sys.modules[__name__].__class__ = _CallableModule
