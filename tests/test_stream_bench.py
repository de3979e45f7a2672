"""``ik-testbed bench --stream`` on a short stream: every entry is there, answers verified,
files written (no speed is asserted)."""

from __future__ import annotations

import json

from testbed.stream_bench import run_stream_bench


def test_the_stream_benchmark_writes_its_tables(tmp_path):
    figures = run_stream_bench(("nero",), 40, tmp_path, peers=("pinocchio_dls",))
    (robot,) = figures["robots"]
    entries = robot["entries"]
    assert set(entries) == {"arm_angle tracker.step_into", "arm_angle tracker.step",
                            "arm_angle solve (Hu's rule)", "arm_angle global (whole stream)",
                            "pinocchio_dls tracker (warm start)"}
    for label in ("arm_angle tracker.step_into", "arm_angle tracker.step",
                  "arm_angle global (whole stream)"):
        assert entries[label]["unverified"] == 0
        assert entries[label]["largest_step_rad"] < 2.5 * robot["generating_step_rad"]
    assert entries["arm_angle tracker.step"]["p50_us"] > 0.0
    assert json.loads((tmp_path / "stream.json").read_text())["robots"][0]["samples"] == 40
    assert "p99.9" in (tmp_path / "summary.md").read_text()
