"""`ik-testbed bench` runs end to end on a small problem (figures are printed, never asserted)."""

import json

from testbed.bench import BENCH_SOLVERS, run_bench


def test_bench_writes_side_by_side_figures(tmp_path, capsys, monkeypatch):
    import testbed.bench as bench

    reported = []  # the report's tables and figures are tested in test_latex / test_figures
    monkeypatch.setattr(bench, "write_report", reported.append)
    result = run_bench("nero", n=20, batch=200, out=tmp_path)
    assert reported == [tmp_path]
    assert set(result["per_solve"]) == set(BENCH_SOLVERS)
    for mode in ("blocked", "interleaved"):
        assert result["per_solve"]["arm_angle"][mode]["verified_pct"] == 100.0
    assert result["batch_targets_per_s"] > 0 and result["batch_targets_per_s_random_seeds"] > 0
    assert json.loads((tmp_path / "bench.json").read_text()) == result
    printed = capsys.readouterr().out
    assert "median ×" in printed and printed.count("solve_batch:") == 2
    assert "interleaved" in printed


def test_tracking_bench_prints_every_mode_and_baseline(tmp_path, monkeypatch, capsys):
    import testbed.tracking_bench as tb

    monkeypatch.setattr(tb, "SAMPLES", 40)
    figures = tb.run_tracking_bench(("nero",), tmp_path)
    rows = figures["robots"]["nero"]["solvers"]
    assert {"arm_angle[greedy]", "arm_angle[global]", "arm_angle[none]",
            "pinocchio_dls"} <= set(rows)
    assert all(r["unverified"] == 0 and r["seconds"] > 0 for r in rows.values())
    assert rows["arm_angle[global]"]["largest_step_rad"] <= 2 * 0.002
    assert "÷ DLS" in capsys.readouterr().out and (tmp_path / "tracking.json").is_file()
