"""Runs that survive and scale: shards, resume after SIGKILL, atomic writes, SIGINT, the lock,
refusal of a used directory, Dask workers equal to serial, the trial schema and ``verify``."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from testbed.results import COLUMNS, KEY, TIME_COLUMNS, Results, targets_of

CONFIG = """
name = "survive"
robots = ["nero"]
seed = 5
chunk_size = 10
time_budget = 30.0
[[solvers]]
name = "arm_angle"
[[solvers]]
name = "pinocchio_dls"
label = "dls"
options = { restarts = 2, max_iterations = 60, time_budget = 30.0 }
[[tasks]]
kind = "random_poses"
n = 200
[[tasks]]
kind = "trajectory"
name = "sweep"
path = "random_joints"
waypoint_count = 2
max_step = 0.05
"""
ROOT = Path(__file__).resolve().parents[1]


def _config(tmp_path: Path, text: str = CONFIG) -> Path:
    path = tmp_path / "survive.toml"
    path.write_text(text)
    return path


def _cli(*args: str, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "testbed", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def _comparable(frame: pd.DataFrame) -> pd.DataFrame:
    """Rows sorted by key, without the columns that differ between runs (times, host)."""
    keep = [c.name for c in COLUMNS if c.name not in TIME_COLUMNS]
    out = frame[keep].sort_values(list(KEY)).reset_index(drop=True)
    out["q"] = [None if v is None else tuple(np.round(v, 12)) for v in out["q"]]
    out["seed_q"] = [None if v is None else tuple(v) for v in out["seed_q"]]
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> pd.DataFrame:
    """An uninterrupted serial run of CONFIG."""
    import testbed

    tmp = tmp_path_factory.mktemp("reference")
    return testbed.run(_config(tmp), out=tmp / "run").frame


PAUSED = """
import sys, time
from pathlib import Path
import testbed.runner as runner

marker, release, after = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
real = runner.run_experiment


def paused(*args, **kwargs):
    saved = []

    def on_shard(shard):  # after the shard is saved: say so, then wait to be released
        saved.append(shard.id)
        if len(saved) == after:
            marker.write_text(shard.id)
            deadline = time.monotonic() + 900
            while not release.exists() and time.monotonic() < deadline:
                time.sleep(0.01)

    return real(*args, on_shard=on_shard, **kwargs)


runner.run_experiment = paused
from testbed.cli import main

sys.exit(main(sys.argv[4:]))
"""
"""``ik-testbed ARGS`` that stops after its ``after``-th saved shard until released: a signal
then arrives at a known point of the run, however fast or loaded the machine is."""


def _paused_cli(tmp_path: Path, after: int, *args: str) -> tuple[subprocess.Popen, Path, Path]:
    marker, release = tmp_path / "paused", tmp_path / "release"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", PAUSED, str(marker), str(release),
                             str(after), *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc, marker, release


def _wait_for(path: Path, proc: subprocess.Popen, limit: float = 900) -> None:
    """Wait (at most ``limit`` s, generous) until ``path`` exists; fail if ``proc`` ends."""
    deadline = time.monotonic() + limit
    while not path.exists():
        if proc.poll() is not None:
            pytest.fail(f"run ended early: {proc.communicate()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"{path.name} did not appear within {limit} s")
        time.sleep(0.01)


def test_schema_is_one_typed_table(reference):
    results = Results(reference)
    assert list(reference.columns) == [c.name for c in COLUMNS]
    assert not reference.duplicated(list(KEY)).any()
    rows = reference[reference["index"] >= 0]
    targets = targets_of(rows)
    assert np.all(np.isfinite(targets))  # every row stores its target
    assert set(rows["timing_mode"]) == {"blocked"} and len(results) == len(reference)


def test_sigkill_mid_run_then_resume_equals_uninterrupted(tmp_path, reference):
    config, run_dir = _config(tmp_path), tmp_path / "run"
    proc, paused, _ = _paused_cli(tmp_path, 2, "run", str(config), "--out", str(run_dir),
                                  "--no-progress")
    _wait_for(paused, proc)  # two shards saved, the run stopped inside the third's start
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = pd.read_parquet(run_dir / "trials.parquet")  # what was saved reads as is
    assert len(list((run_dir / "trials.parquet").glob("*.parquet"))) == 2
    assert 0 < len(partial) < len(reference)
    refused = _cli("run", str(config), "--out", str(run_dir), "--no-progress")
    _, err = refused.communicate(timeout=900)
    assert refused.returncode == 2 and "--resume" in err  # a used directory is refused
    resumed = _cli("run", str(config), "--out", str(run_dir), "--no-progress", "--resume")
    _, err = resumed.communicate(timeout=900)
    assert resumed.returncode == 0, err
    frame = pd.read_parquet(run_dir / "trials.parquet")
    pd.testing.assert_frame_equal(_comparable(frame), _comparable(reference))


@pytest.mark.parametrize("crash_at", [1, 2, 3])
def test_sigkill_during_a_write_keeps_the_previous_results(tmp_path, crash_at):
    """A resumed run is killed inside its 1st write (metadata.json), 2nd (a shard's part) or
    3rd (metadata.json again), after the data is written and before the rename: what was on
    disk before still reads, unchanged."""
    import testbed
    from testbed.journal import read_metadata

    run_dir = tmp_path / "run"
    testbed.run(_config(tmp_path), out=run_dir, solvers=["arm_angle"], tasks=["random_poses"])
    before = _comparable(pd.read_parquet(run_dir / "trials.parquet"))
    meta = read_metadata(run_dir)
    child = textwrap.dedent(f"""
        import os, signal
        calls = [0]
        real = os.fsync
        def crash(fd):  # the data is written, not yet renamed into place: die here
            calls[0] += 1
            if calls[0] == {crash_at}:
                os.kill(os.getpid(), signal.SIGKILL)
            real(fd)
        os.fsync = crash
        import testbed
        testbed.run({str(_config(tmp_path))!r}, out={str(run_dir)!r}, resume=True)
    """)
    proc = subprocess.run([sys.executable, "-c", child], cwd=ROOT, capture_output=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=900)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    after = _comparable(pd.read_parquet(run_dir / "trials.parquet"))
    kept = after.merge(before, how="inner")
    assert len(kept) == len(before)  # every previous row is still there, unchanged
    assert read_metadata(run_dir)["shards"].keys() >= meta["shards"].keys()
    leftovers = [p.name for p in run_dir.rglob("*.tmp")]
    assert all(name.startswith(".") for name in leftovers)  # hidden: readers skip them


def test_sigint_saves_finished_shards_and_exits_130(tmp_path):
    config, run_dir = _config(tmp_path), tmp_path / "run"
    proc, paused, release = _paused_cli(tmp_path, 1, "run", str(config), "--out",
                                        str(run_dir), "--no-progress")
    _wait_for(paused, proc)  # one shard saved; Ctrl-C arrives before the next starts
    proc.send_signal(signal.SIGINT)
    release.write_text("")
    _, err = proc.communicate(timeout=900)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    from testbed.journal import read_metadata
    from testbed.shards import finished_shards

    meta = read_metadata(run_dir)
    assert meta["status"] == "interrupted"
    assert set(meta["shards"]) == finished_shards(run_dir) and meta["shards"]


def test_a_locked_directory_is_refused(tmp_path):
    from testbed.shards import run_lock

    config, run_dir = _config(tmp_path), tmp_path / "run"
    with run_lock(run_dir):
        proc = _cli("run", str(config), "--out", str(run_dir), "--no-progress", "--force")
        _, err = proc.communicate(timeout=900)
    assert proc.returncode == 2 and "another run is writing there" in err


def test_two_dask_workers_give_the_serial_rows(tmp_path, reference):
    import testbed

    frame = testbed.run(_config(tmp_path), out=tmp_path / "dask", workers=2).frame
    pd.testing.assert_frame_equal(_comparable(frame), _comparable(reference))
    assert frame["host"].notna().all()


def test_verify_reproduces_every_stored_verdict(tmp_path, reference):
    from testbed.reverify import reverify

    run_dir = tmp_path / "run"
    Results(reference).write(run_dir / "trials.parquet")
    mismatches, checked = reverify(run_dir)
    assert checked == int((reference["index"] >= 0).sum()) and mismatches.empty
    tampered = reference.copy()
    row = tampered.index[tampered["verified"]][0]
    tampered.at[row, "q"] = tampered.at[row, "q"] + 0.01
    Results(tampered).write(run_dir / "trials.parquet")
    mismatches, _ = reverify(run_dir)
    assert len(mismatches) == 1


def test_compare_flags_nothing_between_two_runs_and_flags_a_regression(tmp_path, reference):
    import testbed
    from testbed.compare import compare_runs
    from testbed.shards import write_metadata

    second = testbed.run(_config(tmp_path), out=tmp_path / "run").frame
    run_a = tmp_path / "a"
    Results(reference).write(run_a / "trials.parquet")
    write_metadata(run_a, {"config_sha256": "x"})
    # the second run's own times say how loaded the machine was while it ran, so they are
    # replaced by the reference's, 3 times slower (well within the tolerance): the flags are
    # tested on recorded times, the verdicts and steps on the second run's own answers
    reference_ns = reference.set_index(list(KEY))["time_ns"]
    second["time_ns"] = reference_ns.reindex(pd.MultiIndex.from_frame(second[list(KEY)])) \
        .to_numpy() * 3
    Results(second).write(tmp_path / "b" / "trials.parquet")
    write_metadata(tmp_path / "b", {"config_sha256": "x"})
    table = compare_runs(run_a, tmp_path / "b", time_tolerance=10.0)
    assert len(table) == 4 and (table["flags"] == "").all(), table
    slower = second.copy()  # an injected regression: dls 100× slower, arm_angle fails 20 %
    slower.loc[slower["variant"] == "dls", "time_ns"] *= 100
    fails = slower.index[(slower["variant"] == "arm_angle") & (slower["task"] == "random_poses")]
    slower.loc[fails[: len(fails) // 5], "verified"] = False
    Results(slower).write(tmp_path / "c" / "trials.parquet")
    write_metadata(tmp_path / "c", {"config_sha256": "x"})
    flags = compare_runs(run_a, tmp_path / "c", time_tolerance=10.0).set_index(
        ["variant", "task"])["flags"]
    assert "median time" in flags[("dls", "random_poses")]
    assert "verified" in flags[("arm_angle", "random_poses")]
    assert flags[("arm_angle", "sweep")] == ""


def test_config_reference_is_current():
    from testbed.config_docs import config_reference

    assert (ROOT / "docs" / "configs.md").read_text() == config_reference(), \
        "docs/configs.md is stale: python -m testbed config --schema > docs/configs.md"


@pytest.mark.parametrize("run", ["trajectory_circle", "self_motion"])
def test_verify_reproduces_every_verdict_of_a_committed_result(run):
    """`ik-testbed verify` on a committed run: every stored verdict recomputed from the stored
    target and q with a freshly loaded model."""
    from testbed.cli import main
    from testbed.reverify import reverify

    mismatches, checked = reverify(ROOT / "results" / run)
    assert checked > 100 and mismatches.empty
    assert main(["verify", str(ROOT / "results" / run)]) == 0


def test_a_solver_without_the_budget_keyword_is_told_not_silently_skipped(nero):
    from testbed.tasks.base import budget_kwargs

    class OldStyle:
        def solve(self, target, seed):
            return None

    with pytest.warns(UserWarning, match="takes no time_budget keyword"):
        assert budget_kwargs(OldStyle(), 0.05) == {}
    import solvers

    assert budget_kwargs(solvers.make("pinocchio_dls", nero), 0.05) == {"time_budget": 0.05}
