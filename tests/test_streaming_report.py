"""The report of a run read by Arrow batches (:class:`testbed.results.RunTrials`, what
``ik-testbed report`` and ``testbed.report(DIR)`` use) against the report of the same run held
in memory (:meth:`Results.read_summary_rows`, the former path): every table, number, text and
figure file identical. On synthetic trials split into many parts (no solver runs), with two
timing modes, targets that differ per index, an older runner's part without the later
columns, and batches of a few rows."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import testbed
from testbed.group_stats import TargetHasher, target_hashes
from testbed.results import LATER_COLUMNS, SCHEMA, Results, RunTrials
from tests.synthetic_trials import synthetic_frame, synthetic_meta


def _frame() -> pd.DataFrame:
    """The synthetic trials with an interleaved copy of the random poses, targets that
    differ per index, and ``sample`` null except on self-motion rows (as the runner has
    them)."""
    frame = Results(synthetic_frame(n=30, steps=20)).frame
    frame["px"] = 0.3 + 1e-3 * frame["index"]
    frame["qx"] = 1e-4 * frame["index"] + 1e-5 * frame["sample"]
    frame["qw"] = np.sqrt(1 - frame["qx"] ** 2)
    poses = frame[frame["task_kind"] == "random_poses"]
    again = poses.assign(timing_mode="interleaved", time_ns=(poses["time_ns"] * 1.5).round())
    frame = pd.concat([frame, again], ignore_index=True)
    frame["sample"] = frame["sample"].astype("Int32").where(
        frame["task_kind"] == "self_motion")
    frame["deadline_hit"] = frame["time_ns"] > 1e6
    return frame


def _write_run(run_dir, frame: pd.DataFrame, parts: int = 13, reverse: bool = False,
               seed: int = 1):
    """``frame`` as a run directory of ``parts`` part files (the first without the later
    columns, as an older runner wrote it; ``reverse``: named so that they read last first)."""
    table = pa.Table.from_pandas(frame, schema=SCHEMA, preserve_index=False)
    folder = run_dir / "trials.parquet"
    folder.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    cuts = [0, *sorted(rng.choice(np.arange(1, len(table)), parts - 1, replace=False)),
            len(table)]
    for k, (lo, hi) in enumerate(itertools.pairwise(cuts)):
        part = table.slice(lo, hi - lo)
        if k == 0:
            part = part.drop_columns(list(LATER_COLUMNS))
        name = parts - 1 - k if reverse else k
        pq.write_table(part, folder / f"part{name:03d}.parquet", row_group_size=50)
    (run_dir / "metadata.json").write_text(json.dumps(synthetic_meta()))
    return run_dir


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return _write_run(tmp_path_factory.mktemp("streamed") / "run", _frame())


def _files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_streamed_report_is_the_in_memory_report(run, tmp_path, monkeypatch):
    """``testbed.report(DIR)`` reads the trials by batches, group by group (or figure by
    figure), some columns each time, never the whole table; its tables, text and every file
    it writes equal those of the report of the table held in memory."""
    calls = []
    read = RunTrials.read

    def spy(self, groups, columns, *args, **kwargs):
        groups = list(groups)
        calls.append((sum(self.rows[g] for g in groups), list(columns)))
        return read(self, groups, columns, *args, **kwargs)

    monkeypatch.setattr(RunTrials, "read", spy)
    monkeypatch.setattr(RunTrials.__init__, "__defaults__", (None, 40))  # batches of 40 rows
    streamed = testbed.report(run)
    held = testbed.report(Results.read_summary_rows(run))
    pd.testing.assert_frame_equal(streamed.summary, held.summary)
    assert list(streamed.tables) == list(held.tables)
    for title, table in held.tables.items():
        pd.testing.assert_frame_equal(streamed.tables[title], table)
    assert streamed.latex == held.latex
    written_held = _files(held.write(tmp_path / "held").parent)
    written_streamed = _files(streamed.write(tmp_path / "streamed").parent)
    assert list(written_streamed) == list(written_held)
    assert any(name.endswith(".svg") for name in written_held)
    for name, data in written_held.items():
        assert written_streamed[name] == data, name
    assert streamed.markdown == held.markdown
    assert {"blocked", "interleaved"} <= set(held.summary["timing_mode"])
    whole = len(held.frame)
    assert calls and max(rows for rows, _ in calls) < whole
    assert max(len(columns) for _, columns in calls) <= 16 < len(SCHEMA)
    assert all("q" not in columns or set(columns) >= {"step_jump", "reachability"}
               for _, columns in calls)  # joint vectors only for the path figures
    assert streamed.frame.equals(held.frame)  # loaded on demand, for the notebook


def test_a_groups_rows_are_those_of_the_whole_table(run):
    whole = Results.read_summary_rows(run).frame
    trials = RunTrials(run, batch_rows=5)
    assert len(trials) == len(whole)
    columns = [c for c in whole.columns if c != "q"]
    for g, key in enumerate(trials.keys):
        match = np.ones(len(whole), dtype=bool)
        for column, value in zip(("robot", "variant", "task", "timing_mode"), key):
            match &= whole[column].isna().to_numpy() if value is None else \
                (whole[column] == value).to_numpy()
        rows = whole[match]
        expect = rows.reset_index(drop=True)
        assert trials.rows[g] == len(rows)
        pd.testing.assert_frame_equal(trials.read([g], columns), expect[columns])
        if "trajectory" in trials.kinds[g]:
            got = trials.read([g], ["q"])["q"]
            assert all(np.array_equal(a, b) for a, b in zip(got, expect["q"]))


@pytest.mark.parametrize("reverse", [False, True])
def test_target_hashes_from_batches_equal_the_frames(tmp_path, reverse):
    frame = _frame()
    run = _write_run(tmp_path / "run", frame, reverse=reverse)
    whole = Results.read_summary_rows(run).frame
    trials = RunTrials(run, batch_rows=9)
    assert trials.target_hashes == target_hashes(whole)
    assert len(set(trials.target_hashes.values())) > 1


def test_target_hasher_sorts_what_comes_out_of_order():
    """Keys that come in index order are hashed as they come; a key whose rows come out of
    order is left to its rows (``unordered``), and the hash of those equals the frame's."""
    rng = np.random.default_rng(3)
    n = 40
    frame = pd.DataFrame({"robot": "r", "task": "t", "repetition": 0,
                          "index": np.r_[np.arange(n), np.arange(n)], "sample": np.nan,
                          **{c: rng.normal(size=2 * n) for c in
                             ("px", "py", "pz", "qx", "qy", "qz")}, "qw": 1.0})
    frame.loc[n:, ["px", "py", "pz", "qx", "qy", "qz"]] = \
        frame.loc[:n - 1, ["px", "py", "pz", "qx", "qy", "qz"]].to_numpy()
    columns = ["px", "py", "pz", "qw", "qx", "qy", "qz"]

    def feed(rows, pieces):
        hasher = TargetHasher()
        for at in np.array_split(np.arange(len(rows)), pieces):
            piece = rows.iloc[at]
            hasher.add(piece["robot"].to_numpy(object), piece["task"].to_numpy(object),
                       piece["repetition"].to_numpy(float), piece["index"].to_numpy(),
                       piece["sample"].to_numpy(float), piece[columns].to_numpy(float))
        return hasher

    expect = target_hashes(frame)
    in_order = feed(frame, 7)
    assert not in_order.unordered and in_order.hashes() == expect
    shuffled = frame.iloc[rng.permutation(len(frame))].reset_index(drop=True)
    assert target_hashes(shuffled) == expect
    late = feed(shuffled, 7)
    assert late.unordered == {("r", "t", 0)} and not late.hashes()
    assert feed(shuffled, 1).hashes() == expect  # one piece: sorted in it
