"""Runs that cannot be corrupted: every kind of damage to a run directory is found by
``--resume`` (or ``--repair``) and ends with the rows of an uninterrupted run, readers refuse
a damaged directory with one line, parts name their run and shard, the journal is appended
once per shard, and targets built per shard equal the whole task's."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from testbed.cli import main
from testbed.results import COLUMNS, KEY, TIME_COLUMNS

CONFIG = """
name = "integrity"
robots = ["nero"]
seed = 3
chunk_size = 10
[[solvers]]
name = "arm_angle"
[[tasks]]
kind = "random_poses"
n = 60
[[tasks]]
kind = "trajectory"
name = "sweep"
path = "random_joints"
waypoint_count = 2
max_step = 0.05
"""


def _comparable(frame: pd.DataFrame) -> pd.DataFrame:
    keep = [c.name for c in COLUMNS if c.name not in TIME_COLUMNS]
    out = frame[keep].sort_values(list(KEY)).reset_index(drop=True)
    out["q"] = [None if v is None else tuple(np.round(v, 12)) for v in out["q"]]
    out["seed_q"] = [None if v is None else tuple(v) for v in out["seed_q"]]
    return out


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """(config path, an uninterrupted run directory, its comparable rows)."""
    root = tmp_path_factory.mktemp("integrity")
    config = root / "integrity.toml"
    config.write_text(CONFIG)
    run = root / "run"
    assert main(["run", str(config), "--out", str(run), "--no-progress"]) == 0
    return config, run, _comparable(pd.read_parquet(run / "trials.parquet"))


def _copy(made, tmp_path: Path) -> Path:
    target = tmp_path / "run"
    shutil.copytree(made[1], target)
    return target


def _parts(run: Path) -> list[Path]:
    return sorted((run / "trials.parquet").glob("*.parquet"))


def _resume(config: Path, run: Path, capsys) -> tuple[int, str]:
    code = main(["run", str(config), "--out", str(run), "--resume", "--no-progress"])
    return code, capsys.readouterr().err


def _truncate(run: Path) -> None:
    part = _parts(run)[1]
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])


def _empty(run: Path) -> None:
    _parts(run)[2].write_bytes(b"")


def _flip(run: Path) -> None:
    part = _parts(run)[0]
    data = bytearray(part.read_bytes())
    for k in range(len(data) // 3, len(data) // 3 + 16):
        data[k] ^= 0xFF
    part.write_bytes(bytes(data))


def _stray(run: Path) -> None:
    (run / "trials.parquet" / "notes.txt").write_text("mine")
    (run / "trials.parquet" / "extra.parquet").write_bytes(os.urandom(300))


def _copied_under_another_name(run: Path) -> None:
    parts = _parts(run)
    shutil.copy(parts[0], parts[3])  # shard 3's part replaced by a copy of shard 0's


def _copied_under_a_new_name(run: Path) -> None:
    parts = _parts(run)
    shutil.copy(parts[0], parts[0].with_name("nero__random_poses__blocked__r0__0000060-"
                                             "0000070__arm_angle.parquet"))


def _unlisted(run: Path) -> None:
    """The journal loses a shard's line (a kill between the part's rename and the line)."""
    journal = run / "shards.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    shard_lines = [i for i, line in enumerate(lines) if '"type":"shard"' in line]
    del lines[shard_lines[-1]]
    journal.write_text("".join(lines))


def _torn_journal(run: Path) -> None:
    journal = run / "shards.jsonl"
    journal.write_bytes(journal.read_bytes()[:-40])


def _no_metadata(run: Path) -> None:
    (run / "metadata.json").unlink()


def _metadata_list(run: Path) -> None:
    (run / "metadata.json").write_text("[1, 2, 3]")


def _metadata_shards_5(run: Path) -> None:
    meta = json.loads((run / "metadata.json").read_text())
    meta["shards"] = 5
    (run / "metadata.json").write_text(json.dumps(meta))


def _metadata_no_hash(run: Path) -> None:
    meta = json.loads((run / "metadata.json").read_text())
    del meta["config_sha256"]
    (run / "metadata.json").write_text(json.dumps(meta))


def _no_metadata_no_journal(run: Path) -> None:
    (run / "metadata.json").unlink()
    (run / "shards.jsonl").unlink()


def _stale_temporaries(run: Path) -> None:
    (run / "trials.parquet" / ".nero__x.parquet.abc.tmp").write_bytes(b"half")
    (run / ".metadata.json.xyz.tmp").write_text("{")


def _trials_is_a_file(run: Path) -> None:
    shutil.rmtree(run / "trials.parquet")
    (run / "trials.parquet").write_text("not a folder")


DAMAGE = {"truncated part": _truncate, "0-byte part": _empty, "flipped bytes": _flip,
          "stray files": _stray, "copy under another shard's name": _copied_under_another_name,
          "copy under a new name": _copied_under_a_new_name, "unlisted part": _unlisted,
          "torn journal line": _torn_journal, "no metadata.json": _no_metadata,
          "metadata.json [1,2,3]": _metadata_list, "metadata.json shards=5": _metadata_shards_5,
          "metadata.json without config_sha256": _metadata_no_hash,
          "no metadata.json, no journal": _no_metadata_no_journal,
          "stale temporaries": _stale_temporaries, "trials.parquet is a file": _trials_is_a_file}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_resume_repairs_any_damage_to_the_rows_of_an_uninterrupted_run(made, tmp_path, damage,
                                                                       capsys):
    config, _, reference = made
    run = _copy(made, tmp_path)
    DAMAGE[damage](run)
    code, err = _resume(config, run, capsys)
    assert code == 0, err
    frame = pd.read_parquet(run / "trials.parquet")
    pd.testing.assert_frame_equal(_comparable(frame), reference)
    assert main(["verify", str(run)]) == 0
    assert not list(run.rglob("*.tmp"))
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "complete" and meta["shards_saved"] == meta["planned_shards"]
    if damage not in ("stale temporaries", "torn journal line"):
        assert "resume:" in err  # what was repaired is said, never silent


@pytest.mark.parametrize("damage", ["truncated part", "flipped bytes", "stray files",
                                    "copy under a new name", "unlisted part",
                                    "metadata.json [1,2,3]", "metadata.json shards=5",
                                    "trials.parquet is a file"])
def test_readers_refuse_a_damaged_run_with_one_line(made, tmp_path, damage, capsys):
    run = _copy(made, tmp_path)
    DAMAGE[damage](run)
    for command in ("verify", "report"):
        assert main([command, str(run)]) == 2, command
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("ik-testbed: error:"), err


@pytest.mark.parametrize("damage", ["no metadata.json", "metadata.json [1,2,3]",
                                    "unlisted part", "torn journal line", "flipped bytes"])
def test_repair_rebuilds_the_metadata_without_force(made, tmp_path, damage, capsys):
    run = _copy(made, tmp_path)
    DAMAGE[damage](run)
    assert main(["run", "--repair", str(run)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("repaired") and "shards intact" in out
    meta = json.loads((run / "metadata.json").read_text())
    if damage == "flipped bytes":  # a shard is missing: the run is incomplete, resumable
        assert meta["status"] == "interrupted"
        assert meta["shards_saved"] == meta["planned_shards"] - 1
        assert list((run / "quarantine").glob("*.parquet"))
    else:
        assert meta["status"] == "complete"
        assert main(["verify", str(run)]) == 0


def test_repair_without_metadata_or_journal_says_what_it_needs(made, tmp_path, capsys):
    run = _copy(made, tmp_path)
    _no_metadata_no_journal(run)
    assert main(["run", "--repair", str(run)]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and len(err.strip().splitlines()) == 1


def test_resume_refuses_a_run_of_another_config(made, tmp_path, capsys):
    run = _copy(made, tmp_path)
    other = tmp_path / "other.toml"
    other.write_text(CONFIG.replace("seed = 3", "seed = 4"))
    assert main(["run", str(other), "--out", str(run), "--resume", "--no-progress"]) == 2
    assert "another config" in capsys.readouterr().err


def test_every_part_names_its_run_and_shard_and_the_journal_lists_it(made):
    from testbed.journal import read_journal
    from testbed.shards import part_identity

    _, run, _ = made
    meta = json.loads((run / "metadata.json").read_text())
    journal = read_journal(run)
    assert journal.header["run_id"] == meta["run_id"] and "shards" not in meta
    parts = _parts(run)
    assert len(parts) == len(journal.shards) == meta["planned_shards"] == 7
    for part in parts:
        about = part_identity(part)
        sid = part.name[: -len(".parquet")]
        assert about["run_id"] == meta["run_id"] and about["shard"] == sid
        assert about["config_sha256"] == meta["config_sha256"]
        line = journal.shards[sid]
        assert line["rows"] == about["rows"] and line["bytes"] == part.stat().st_size
    assert meta["run_id"].startswith(meta["config_sha256"][:12])


def test_metadata_is_written_per_session_not_per_shard(tmp_path, monkeypatch):
    """Bookkeeping linear in the run: metadata.json twice per session whatever the shards,
    one journal line per shard."""
    import testbed.runner as runner
    from testbed.config import load_config
    from testbed.journal import read_journal

    writes = []
    real = runner.write_metadata
    monkeypatch.setattr(runner, "write_metadata", lambda d, m: writes.append(1) or real(d, m))
    path = tmp_path / "c.toml"
    path.write_text(CONFIG.replace("chunk_size = 10", "chunk_size = 2"))
    config, text, digest = load_config(path)
    runner.run_experiment(config, tmp_path / "run", text, digest, progress=False)
    journal = read_journal(tmp_path / "run")
    assert len(journal.shards) == 31 and len(writes) == 2
    assert journal.lines == 31 + 3  # run record, session, end


def test_a_result_of_another_run_or_shard_is_refused_before_it_is_written(made):
    from testbed.config import load_config
    from testbed.plan import plan_shards
    from testbed.shard_run import (
        ForeignShardError,
        check_returned,
        robot_sources,
        run_shard_part,
    )

    config, _, _ = made
    cfg, _, digest = load_config(config)
    shards = plan_shards(cfg)
    source = robot_sources(cfg)["nero"]
    result = run_shard_part(cfg, shards[0], source, "run-a", digest)
    check_returned(result, shards[0], "run-a", digest)
    with pytest.raises(ForeignShardError, match="belongs to run"):
        check_returned(result, shards[0], "run-b", digest)
    with pytest.raises(ForeignShardError, match="is shard"):
        check_returned(result, shards[1], "run-a", digest)
    forged = {**result, "shard": shards[1].id}  # relabelled, but its bytes say otherwise
    with pytest.raises(ForeignShardError):
        check_returned(forged, shards[1], "run-a", digest)
    with pytest.raises(ForeignShardError, match="another run, shard or config"):
        check_returned(result, shards[0], "run-a", "another-config")


@pytest.mark.parametrize("policy", ["neutral", "random", "near"])
def test_targets_built_per_shard_equal_the_whole_task(nero, policy):
    """Row by row, bit for bit, for any chunking (random poses; self-motion likewise)."""
    from testbed.tasks import RandomPoses, RandomPosesSpec, SelfMotion, SelfMotionSpec

    kind = RandomPoses()
    spec = RandomPosesSpec(kind="random_poses", n=97, seed_policy=policy)
    whole = kind.build(nero, spec, 1234)
    for size in (1, 10, 33, 97):
        for lo in range(0, 97, size):
            hi = min(lo + size, 97)
            part = kind.build_chunk(nero, spec, 1234, (lo, hi))
            assert part.offset == lo
            assert np.array_equal(part.targets, whole.targets[lo:hi])
            assert np.array_equal(part.seeds, whole.seeds[lo:hi])
    sweep, sweep_spec = SelfMotion(), SelfMotionSpec(kind="self_motion", n=9, n_psi=5)
    full = sweep.build(nero, sweep_spec, 5)
    assert np.array_equal(sweep.build_chunk(nero, sweep_spec, 5, (4, 9)).targets,
                          full.targets[4:9])


def test_random_pose_targets_are_those_of_the_seeded_uniform_draw(nero):
    """The per-shard streams give the targets runs made before them (the committed
    results): the FK of ``default_rng(seed).uniform(lower, upper, (n, nq))``."""
    from testbed.targets import random_reachable_targets
    from testbed.tasks import RandomPoses, RandomPosesSpec

    spec = RandomPosesSpec(kind="random_poses", n=50, seed_policy="random")
    inst = RandomPoses().build_chunk(nero, spec, 77, (20, 50))
    targets, _ = random_reachable_targets(nero, 50, 77)
    assert np.array_equal(inst.targets, targets[20:])
    seeds = np.random.default_rng([77, 1]).uniform(nero.lower, nero.upper, (50, nero.nq))
    assert np.array_equal(inst.seeds, seeds[20:])


def test_files_honour_the_umask(made, tmp_path):
    import subprocess
    import sys

    config, _, _ = made
    root = Path(__file__).resolve().parents[1]
    for mask, mode in ((0o022, 0o644), (0o077, 0o600), (0o002, 0o664)):
        out = tmp_path / f"run{mask:o}"
        code = (f"import os; os.umask({mask}); from testbed.cli import main; "
                f"raise SystemExit(main(['run', {str(config)!r}, '--out', {str(out)!r}, "
                "'--no-progress', '--task', 'random_poses']))")
        subprocess.run([sys.executable, "-c", code], check=True, cwd=root, timeout=600,
                       env={**os.environ, "PYTHONPATH": str(root)})
        files = [p for p in out.rglob("*") if p.is_file() and p.name != ".lock"]
        assert files and {p.stat().st_mode & 0o777 for p in files} == {mode}, mask


def test_force_replaces_the_whole_run_and_keeps_other_files(made, tmp_path, capsys):
    config, _, _ = made
    run = _copy(made, tmp_path)
    assert main(["report", str(run)]) == 0
    figures = sorted(p.name for p in run.glob("*.png"))
    assert figures
    (run / "notes.txt").write_text("mine")
    assert main(["run", str(config), "--out", str(run), "--force", "--no-progress",
                 "--task", "random_poses"]) == 0
    capsys.readouterr()
    assert not list(run.glob("*.png")) and not (run / "summary.md").exists()
    assert (run / "notes.txt").read_text() == "mine"
    assert not list(run.glob(".staging-*")) and not list(run.glob(".replaced-*"))
    frame = pd.read_parquet(run / "trials.parquet")
    assert set(frame["task"]) == {"random_poses"}
    assert main(["verify", str(run)]) == 0


def test_a_forced_run_killed_before_its_end_leaves_the_previous_run(made, tmp_path):
    import signal
    import subprocess
    import sys

    config, _, reference = made
    run = _copy(made, tmp_path)
    root = Path(__file__).resolve().parents[1]
    child = (f"import os, signal, testbed.runner as r\n"
             f"def kill(shard): os.kill(os.getpid(), signal.SIGKILL)\n"
             f"from testbed.config import load_config\n"
             f"c, t, d = load_config({str(config)!r})\n"
             f"r.run_experiment(c, {str(run)!r}, t, d, progress=False, force=True, "
             f"on_shard=kill)\n")
    proc = subprocess.run([sys.executable, "-c", child], cwd=root, timeout=600,
                          env={**os.environ, "PYTHONPATH": str(root)})
    assert proc.returncode == -signal.SIGKILL
    assert list(run.glob(".staging-*"))  # the new run's partial work, beside the old run
    frame = pd.read_parquet(run / "trials.parquet")
    pd.testing.assert_frame_equal(_comparable(frame), reference)
    assert main(["run", str(config), "--out", str(run), "--force", "--no-progress"]) == 0
    assert not list(run.glob(".staging-*"))
    pd.testing.assert_frame_equal(_comparable(pd.read_parquet(run / "trials.parquet")),
                                  reference)


def test_a_full_disk_exits_2_naming_the_file_and_resume_completes(made, tmp_path,
                                                                   monkeypatch, capsys):
    import errno

    import testbed.runner as runner
    from testbed.shards import disk_error

    config, _, reference = made
    run = tmp_path / "run"
    real, calls = runner.write_part, []

    def full(run_dir, shard_id, data):
        calls.append(shard_id)
        if len(calls) == 3:
            raise disk_error(Path(run_dir) / "trials.parquet" / f"{shard_id}.parquet",
                             OSError(errno.ENOSPC, "No space left on device"))
        return real(run_dir, shard_id, data)

    monkeypatch.setattr(runner, "write_part", full)
    assert main(["run", str(config), "--out", str(run), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0] and "--resume" in err[0]
    assert calls[2] in err[0]
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "interrupted" and meta["shards_saved"] == 2
    monkeypatch.setattr(runner, "write_part", real)
    code, err = _resume(config, run, capsys)
    assert code == 0, err
    pd.testing.assert_frame_equal(_comparable(pd.read_parquet(run / "trials.parquet")),
                                  reference)


def test_report_writes_each_file_atomically_on_a_full_disk(made, tmp_path, monkeypatch,
                                                           capsys):
    import errno

    import testbed.figures as figures

    run = _copy(made, tmp_path)
    assert main(["report", str(run)]) == 0
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    real, calls = figures.save_figure, []

    def full(fig, folder, stem, vector="svg"):
        calls.append(stem)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fig, folder, stem, vector)

    monkeypatch.setattr(figures, "save_figure", full)
    assert main(["report", str(run)]) == 2
    err = capsys.readouterr().err
    assert "No space left on device" in err and str(run) in err
    after = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    assert after == before  # every file whole: the previous report's, none half-written
    assert not [p for p in run.iterdir() if p.name.startswith(".report")]
