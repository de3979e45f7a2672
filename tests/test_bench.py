"""`ik-testbed bench` runs end to end on a small problem (figures are printed, never asserted):
every solver under the same rules (both seed policies, both timing modes, the same repeats)."""

import json

import numpy as np
import pytest

from testbed.bench import BENCH_SOLVERS, run_bench
from testbed.bench_rules import REPEATS, SEED_POLICIES, policy_seeds, settings_source
from testbed.errors import InvalidInputError


def test_bench_writes_side_by_side_figures(tmp_path, capsys, monkeypatch):
    import testbed.bench as bench

    reports = []  # the run's report (figures: tests/test_figures.py) is asked for, not drawn
    monkeypatch.setattr(bench, "write_report", reports.append)
    result = run_bench("nero", n=20, batch=200, out=tmp_path)
    assert reports == [tmp_path]
    assert set(result["per_solve"]) == set(BENCH_SOLVERS)
    for solver, policies in result["per_solve"].items():
        assert set(policies) == set(SEED_POLICIES), solver  # every solver, both seed policies
        for policy in SEED_POLICIES:
            assert set(policies[policy]) == {"blocked", "interleaved"}, (solver, policy)
    for policy in SEED_POLICIES:
        for mode in ("blocked", "interleaved"):
            arm = result["per_solve"]["arm_angle"][policy][mode]
            assert arm["verified_pct"] == 100.0 and arm["median_vs_arm_angle"] == 1.0
    assert result["batch_targets_per_s"] > 0 and result["batch_targets_per_s_random_seeds"] > 0
    assert set(result["settings"]) == set(BENCH_SOLVERS)
    assert set(result["load_average"]) == {"before", "after"}
    assert json.loads((tmp_path / "bench.json").read_text()) == result
    printed = capsys.readouterr().out
    assert "× arm_angle" in printed and printed.count("solve_batch:") == len(SEED_POLICIES)
    assert "interleaved" in printed and "load average" in printed
    assert all(settings_source(s) in printed for s in BENCH_SOLVERS)


def test_tracking_bench_prints_every_mode_and_baseline(tmp_path, monkeypatch, capsys):
    import testbed.tracking_bench as tb

    monkeypatch.setattr(tb, "SAMPLES", 40)
    figures = tb.run_tracking_bench(("nero",), tmp_path)
    rows = figures["robots"]["nero"]["solvers"]
    assert {"arm_angle[greedy]", "arm_angle[global]", "arm_angle[none]",
            "pinocchio_dls"} <= set(rows)
    assert all(r["unverified"] == 0 and r["seconds"] > 0 for r in rows.values())
    # the same best-of rule for every solver: REPEATS timed calls each, the best reported
    assert all(len(r["repeats_seconds"]) == REPEATS and r["seconds"] == min(r["repeats_seconds"])
               for r in rows.values())
    assert rows["arm_angle[global]"]["largest_step_rad"] <= 2 * 0.002
    printed = capsys.readouterr().out
    assert "÷ DLS" in printed and "load average" in printed
    assert (tmp_path / "tracking.json").is_file()


def test_seed_policies_give_every_solver_the_same_seeds(nero):
    shared = policy_seeds(nero, 5, "shared")
    assert (shared == nero.neutral).all()
    first, again = policy_seeds(nero, 50, "random"), policy_seeds(nero, 50, "random")
    np.testing.assert_array_equal(first, again)
    assert all(nero.within_limits(q, 0.0) for q in first)
    assert len({tuple(q) for q in first}) == 50  # a new seed per call


def test_every_built_in_solver_says_where_its_settings_come_from():
    from solvers.registry import BUILTIN
    from testbed.bench_rules import SETTINGS

    assert set(SETTINGS) == BUILTIN
    assert "its options' defaults" in settings_source("someone_elses_plugin")


def test_an_unknown_seed_policy_is_refused_with_the_choices(nero):
    with pytest.raises(InvalidInputError, match="seed policy must be one of"):
        policy_seeds(nero, 3, "sometimes")


def test_hot_path_bench_prints_solve_beside_the_batch_for_both_seed_policies(tmp_path, capsys,
                                                                              monkeypatch):
    import testbed.hot_path_bench as hp

    monkeypatch.setattr(hp, "BLOCK", 50)
    monkeypatch.setattr(hp, "PASSES", 2)
    monkeypatch.setattr(hp, "STREAM_SAMPLES", 60)
    figures = hp.run_hot_path_bench("nero", 100, tmp_path)
    for policy in SEED_POLICIES:
        table = figures["per_target"][policy]
        assert table["rounds"] == 4 and set(table["entries"]) == set(hp.ENTRIES)
        assert table["entries"]["solve_batch"]["vs_batch"] == 1.0
        assert all(r["median_us"] > 0 and len(r["rounds_us"]) == 4
                   for r in table["entries"].values())
    assert {"solve, random seed per call", "solve, control loop on the 1 kHz stream",
            "solve_into, control loop on the 1 kHz stream"} <= set(figures["latency"])
    assert figures["latency"]["solve, random seed per call"]["calls"] == 100
    assert json.loads((tmp_path / "hot_path.json").read_text())["targets"] == 100
    summary = (tmp_path / "summary.md").read_text()
    printed = capsys.readouterr().out
    for text in (summary, printed):
        assert "solve ÷ batch per target, random seed per call" in text
        assert "p99 ÷ p50" in text and "load average" in text
