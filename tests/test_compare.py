"""``compare`` that can fail: Fisher's exact test of the verified-% change beyond run A's own
repetition spread, the summary's definition of verified (time budget included), targets and
robots checked, exit code 1 when flagged."""

from __future__ import annotations

import json
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

from testbed.cli import main
from testbed.compare import compare_runs, fisher_exact
from testbed.results import Results

CONFIG = """
name = "compare_me"
robots = ["nero"]
seed = SEED
repetitions = 2
time_budget = 5.0
[[solvers]]
name = "arm_angle"
[[solvers]]
name = "pinocchio_dls"
label = "dls"
options = { max_iterations = 30 }
[[tasks]]
kind = "random_poses"
n = 100
[[tasks]]
kind = "trajectory"
name = "circle"
path = "circle"
n = 30
"""


def _run(tmp: Path, name: str, seed: int = 4) -> Path:
    import testbed

    config = tmp / f"{name}.toml"
    config.write_text(textwrap.dedent(CONFIG.replace("SEED", str(seed))))
    testbed.run(config, out=tmp / name)
    return tmp / name


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("compare")
    _run(tmp, "a")
    _run(tmp, "other_targets", seed=5)
    return tmp


def _edited(run: Path, out: Path, edit) -> Path:
    """A copy of ``run`` whose trials ``edit(frame)`` changed (metadata kept; the shard
    journal dropped, since the edited table is one file, not the journal's parts)."""
    shutil.copytree(run, out)
    frame = Results.read(out).frame
    frame = edit(frame.copy()) if edit else frame
    shutil.rmtree(out / "trials.parquet")
    (out / "shards.jsonl").unlink(missing_ok=True)
    Results(frame).write(out / "trials.parquet")
    return out


def _flags(table) -> dict:
    return table.set_index(["variant", "task"])["flags"].to_dict()


def test_fisher_exact_matches_scipy():
    stats = pytest.importorskip("scipy.stats", reason="scipy (the dev extra) checks the test")
    rng = np.random.default_rng(1)
    for _ in range(200):
        n_a, n_b = rng.integers(1, 400, 2)
        k_a, k_b = rng.integers(0, n_a + 1), rng.integers(0, n_b + 1)
        expected = stats.fisher_exact([[k_a, n_a - k_a], [k_b, n_b - k_b]])[1]
        assert fisher_exact(int(k_a), int(n_a), int(k_b), int(n_b)) == \
            pytest.approx(expected, rel=1e-9, abs=1e-300)


def test_the_same_run_twice_flags_nothing(runs, capsys):
    table = compare_runs(runs / "a", runs / "a")
    assert (table["flags"] == "").all() and (table["targets"] == "same").all()
    assert main(["compare", str(runs / "a"), str(runs / "a")]) == 0
    assert "0 of 4 groups flagged" in capsys.readouterr().out


def test_a_twenty_point_drop_between_two_repetition_runs_is_flagged(runs, tmp_path, capsys):
    """20 of the 100 targets fail in both repetitions of B: p ≈ 7e-7, exit 1."""
    def drop(frame):
        rows = (frame["variant"] == "arm_angle") & (frame["task"] == "random_poses") & \
            (frame["index"] < 20)
        frame.loc[rows, "verified"] = False
        return frame

    b = _edited(runs / "a", tmp_path / "b", drop)
    flags = _flags(compare_runs(runs / "a", b))
    assert "verified drop 100.00% → 80.00%" in flags[("arm_angle", "random_poses")]
    assert flags[("dls", "random_poses")] == "" and flags[("arm_angle", "circle")] == ""
    assert main(["compare", str(runs / "a"), str(b)]) == 1
    assert "1 of 4 groups flagged" in capsys.readouterr().out


def test_every_row_unverified_is_flagged(runs, tmp_path):
    def none(frame):
        frame.loc[frame["variant"] == "arm_angle", "verified"] = False
        return frame

    flags = _flags(compare_runs(runs / "a", _edited(runs / "a", tmp_path / "b", none)))
    assert "100.00% → 0.00%" in flags[("arm_angle", "random_poses")]
    assert "verified drop" in flags[("arm_angle", "circle")]


def test_verified_means_what_the_summary_means_time_budget_included(runs, tmp_path):
    """Answers slower than the budget do not count as verified, in compare as in summary."""
    from testbed.report import summarize

    def slow(frame):
        rows = (frame["variant"] == "arm_angle") & (frame["task"] == "random_poses")
        frame.loc[rows, "time_ns"] = 6_000_000_000  # > the 5 s budget
        return frame

    b = _edited(runs / "a", tmp_path / "b", slow)
    table = compare_runs(runs / "a", b, time_tolerance=1e9).set_index(["variant", "task"])
    assert table.loc[("arm_angle", "random_poses"), "verified_b"] == 0.0
    results = Results.read(b)
    summary = summarize(results.frame, results.meta["time_budget_s"], None, results.meta)
    for row in summary.itertuples():
        assert table.loc[(row.variant, row.task), "verified_b"] == pytest.approx(
            row.verified_pct)


def test_a_change_of_targets_is_flagged_loudly(runs, capsys):
    table = compare_runs(runs / "a", runs / "other_targets", time_tolerance=1e9)
    assert table["targets"].str.startswith("DIFFER").all()
    assert table["flags"].str.contains("TARGETS DIFFER").all()
    assert main(["compare", str(runs / "a"), str(runs / "other_targets")]) == 1
    assert "DIFFERENT TARGETS" in capsys.readouterr().out


def test_noise_within_run_a_own_repetition_spread_is_not_flagged(runs, tmp_path):
    """A: repetition 0 at 100 %, repetition 1 at 50 % (a clock-limited solver on a loaded
    host); B at 95 %: significant against A's mean, but within A's own spread of 50 points."""
    def noisy(frame):
        rows = (frame["variant"] == "arm_angle") & (frame["task"] == "random_poses")
        frame.loc[rows & (frame["repetition"] == 1) & (frame["index"] < 50), "verified"] = False
        return frame

    def five(frame):
        rows = (frame["variant"] == "arm_angle") & (frame["task"] == "random_poses")
        frame.loc[rows & (frame["index"] < 5), "verified"] = False
        return frame

    a = _edited(runs / "a", tmp_path / "noisy_a", noisy)
    b = _edited(runs / "a", tmp_path / "b", five)
    row = compare_runs(a, b).set_index(["variant", "task"]).loc[("arm_angle", "random_poses")]
    assert row["p_value"] < 1e-3 and row["spread_a"] == 50.0 and row["flags"] == ""


def test_a_changed_robot_model_is_flagged(runs, tmp_path):
    b = _edited(runs / "a", tmp_path / "b", None)
    meta = json.loads((b / "metadata.json").read_text())
    meta["robots"]["nero"]["sha256"] = "0" * 64
    (b / "metadata.json").write_text(json.dumps(meta))
    table = compare_runs(runs / "a", b)
    assert table["flags"].str.contains("ROBOT DIFFERS").all()
