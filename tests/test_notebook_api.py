"""The notebook face of a run: ``Results.summary`` / ``plot`` / ``_repr_html_`` and
``testbed.report(results)`` (a report built in memory, written only by ``.write``); on the
synthetic trials of the report and figure tests, so no solver runs."""

from __future__ import annotations

import re

import matplotlib
import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

import testbed
from testbed.errors import RunDataError, TestbedError
from testbed.figures import FIGURE_KINDS
from testbed.report import Report, summarize, write_report
from testbed.results import Results
from tests.synthetic_trials import synthetic_frame, synthetic_meta


@pytest.fixture(scope="module")
def results() -> Results:
    return Results(synthetic_frame(n=12, steps=10), synthetic_meta())


@pytest.fixture(scope="module")
def report(results) -> Report:
    return testbed.report(results)


def _small_run(run_dir):
    """A run directory (trials.parquet + metadata.json) of the fixture's small frame."""
    import json

    run_dir.mkdir(parents=True)
    Results(synthetic_frame(n=12, steps=10)).write(run_dir / "trials.parquet")
    (run_dir / "metadata.json").write_text(json.dumps(synthetic_meta()))
    return run_dir


def test_summary_is_the_reports_table(results, tmp_path):
    table = results.summary()
    assert table.equals(summarize(results.frame, 0.005, "dls[restarts=0]"))
    keys = ["robot", "variant", "task", "timing_mode"]
    assert not table.duplicated(keys).any()
    assert set(table["variant"]) == set(results.frame["variant"])
    # read back from a run directory: the same table
    again = testbed.load_results(_small_run(tmp_path / "run")).summary()
    pd.testing.assert_frame_equal(again, table)


def test_summary_baseline_and_budget(results):
    by_mink = results.summary(baseline="mink")
    own = by_mink[(by_mink["variant"] == "mink") & by_mink["ratio_vs_baseline"].notna()]
    assert len(own) and np.allclose(own["ratio_vs_baseline"], 1.0)
    # a larger budget charges unverified solves more: their shifted geometric mean grows
    dls = results.summary(time_budget=5.0)
    default = results.summary()
    pick = (default["variant"] == "dls[restarts=0]") & default["sgm_us"].notna()
    assert (dls.loc[pick, "sgm_us"].to_numpy() > default.loc[pick, "sgm_us"].to_numpy()).all()
    with pytest.raises(RunDataError, match="time_budget"):
        Results(results.frame).summary()


@pytest.mark.parametrize("kind", FIGURE_KINDS)
def test_plot_returns_one_figure_outside_pyplot(results, kind):
    import matplotlib.pyplot as plt

    select = {"times": {"task": "random_poses"}, "margins": {"task": "line"},
              "trajectory": {"robot": "nero"}, "self_motion": {"robot": "iiwa14"}}
    open_before = plt.get_fignums()
    backend = matplotlib.get_backend()
    fig = results.plot(kind, **select.get(kind, {}))
    assert isinstance(fig, Figure) and fig.axes
    assert plt.get_fignums() == open_before and matplotlib.get_backend() == backend
    titles = " ".join(t.get_text() for t in fig.texts) + " ".join(a.get_title() for a in fig.axes)
    expected = {"trajectory": "nero", "self_motion": "iiwa14"}.get(kind)
    if expected:
        assert expected in titles


def test_plot_names_the_choices_when_a_selection_is_ambiguous(results):
    with pytest.raises(RunDataError, match=r"several task values \(random_poses, line\).*task="):
        results.plot("times")
    with pytest.raises(RunDataError, match="several robot values"):
        results.plot("trajectory")
    with pytest.raises(RunDataError, match="unknown kind 'histogram'"):
        results.plot("histogram")
    with pytest.raises(RunDataError, match=r"task \['circle'\] not in the selection"):
        results.plot("times", task="circle")
    with pytest.raises(RunDataError, match="no rows of task kind random_poses"):
        results.plot("profile", task="line")


def test_repr_html_shows_each_variant_with_its_verified_share(results):
    page = results._repr_html_()
    assert "synthetic_run" in page and f"{len(results)} rows" in page
    groups = results.frame.groupby(["robot", "variant", "task", "timing_mode"], dropna=False)
    assert page.count("<tr>") >= groups.ngroups
    arm = results.frame[(results.frame["robot"] == "nero")
                        & (results.frame["variant"] == "dls[restarts=0]")
                        & (results.frame["task"] == "random_poses")]
    share = 100 * arm["verified"].fillna(False).astype(bool).mean()
    assert f"{share:.4g}" in page
    assert Results(results.frame.iloc[:0])._repr_html_().startswith("<p><b>Results</b>: 0 rows")


def test_report_is_built_in_memory(report):
    assert isinstance(report, Report)
    assert set(report.tables) == {"Random reachable poses", "Trajectories",
                                  "Self-motion (null-space sweeps)"}
    random = report.tables["Random reachable poses"]
    assert {"verified_pct", "median_us"} <= set(random.columns)
    assert "eaik[lock=seed]" not in set(random["variant"])  # refused: a note, not a row
    assert "refused" in report.markdown
    stems = list(report.figures)
    assert stems and all(isinstance(f, Figure) for f in report.figures.values())
    assert re.findall(r"!\[([^\]]+)\]\(\1\.png\)", report.markdown) == stems
    assert "\\toprule" in report.latex
    assert "<h4>Trajectories</h4>" in report._repr_html_()


def test_report_of_a_run_directory_is_what_the_cli_writes(tmp_path):
    run = _small_run(tmp_path / "run")
    built = testbed.report(run)          # a path works as well as a Results
    markdown = built.markdown            # draws the figures, writes nothing
    assert sorted(p.name for p in run.iterdir()) == ["metadata.json", "trials.parquet"]
    write_report(run)                    # what `ik-testbed report` writes
    assert (run / "summary.md").read_text() == markdown
    assert (run / "summary.tex").read_text() == built.latex
    assert sorted(p.stem for p in run.glob("*.png")) == sorted(built.figures)
    assert sorted(p.stem for p in run.glob("*.svg")) == sorted(built.figures)
    assert pd.read_csv(run / "summary.csv")["variant"].tolist() == \
        built.summary["variant"].tolist()


def test_a_report_writes_the_figures_it_holds(results, tmp_path):
    sweeps = Results(results.frame[results.frame["task_kind"] == "self_motion"], results.meta)
    report = testbed.report(sweeps)
    held = report.figures                # drawn now, then written as they are
    path = report.write(tmp_path / "out")
    assert path.read_text() == report.markdown
    assert sorted(p.stem for p in path.parent.glob("*.png")) == sorted(held)
    assert report.figures is held


def test_report_module_is_callable_and_keeps_its_names(results):
    import testbed.report as module

    assert module is testbed.report and callable(module)
    assert module.summarize is summarize and module.Report is Report
    with pytest.raises(TestbedError, match="time budget"):
        testbed.report(Results(results.frame))


def test_the_notebook_example_runs(tmp_path):
    """``examples/notebook.py`` top to bottom, its temporary files under tmp_path."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "TMPDIR": str(tmp_path), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, "examples/notebook.py"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "several task values (circle, line)" in done.stdout
    written = list(tmp_path.glob("ik-testbed-run-*/run/summary.md"))
    assert len(written) == 1 and "notebook_demo" in written[0].read_text()
    assert {"profile_random_poses.png", "summary.tex"} <= \
        {p.name for p in written[0].parent.iterdir()}
