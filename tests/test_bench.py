"""`ik-testbed bench` runs end to end on a small problem (figures are printed, never asserted)."""

import json

from testbed.bench import BENCH_SOLVERS, run_bench


def test_bench_writes_side_by_side_figures(tmp_path, capsys):
    result = run_bench("nero", n=20, batch=200, out=tmp_path)
    assert set(result["per_solve"]) == set(BENCH_SOLVERS)
    assert result["per_solve"]["arm_angle"]["verified_pct"] == 100.0
    assert result["batch_targets_per_s"] > 0 and result["batch_targets_per_s_random_seeds"] > 0
    assert json.loads((tmp_path / "bench.json").read_text()) == result
    printed = capsys.readouterr().out
    assert "median ×" in printed and printed.count("solve_batch:") == 2
