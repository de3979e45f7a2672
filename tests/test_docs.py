"""The documentation site: ``mkdocs build --strict`` passes (warnings are errors), every
results directory becomes a generated page, the hook's pieces do what they say, and the
hand-written pages describe the software without history words."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
MKDOCS = Path(sys.executable).parent / "mkdocs"
GENERATED_ELSEWHERE = {"configs.md", "cli_errors.md", "urdf_errors.md"}
"""Pages written by generators outside this site (their text is theirs)."""


def _hook():
    spec = importlib.util.spec_from_file_location("site_hook", DOCS / "hooks" / "site.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    if not MKDOCS.exists():
        pytest.fail(f"{MKDOCS} is missing: install the dev extra (pip install -e '.[dev]')")
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run([str(MKDOCS), "build", "--strict", "--site-dir", str(out)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-4000:]
    return out


def test_strict_build_passes_and_lists_every_page(site):
    assert (site / "index.html").exists()
    for page in ("getting-started", "concepts/arm-angle", "guide/notebooks", "developers",
                 "reference/results", "plugins", "urdf_errors", "cli_errors", "configs"):
        assert (site / page / "index.html").exists(), page
    index = (site / "index.html").read_text()
    assert "Measured results" in index and "API reference" in index


def test_every_results_directory_has_a_generated_page(site):
    names = [p.name for p in (ROOT / "results").iterdir() if p.is_dir()]
    overview = (site / "results" / "index.html").read_text()
    for name in names:
        page = site / "results" / name / "index.html"
        assert page.exists(), name
        assert f'href="{name}/"' in overview
    random = (site / "results" / "random_poses" / "index.html").read_text()
    summary = (ROOT / "results" / "random_poses" / "summary.md").read_text()
    row = next(line for line in summary.splitlines() if line.startswith("| nero | arm_angle"))
    for cell in row.strip("|").split("|")[4:8]:  # the numbers come from the committed file
        assert cell.strip() in random
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", summary):
        assert (site / "results" / "random_poses" / image).exists(), image


def test_api_reference_is_generated_without_sphinx_roles(site):
    html = (site / "reference" / "results" / "index.html").read_text()
    for member in ("Results.summary", "Results.plot", "COLUMNS"):
        assert f'id="testbed.results.{member}"' in html, member
    assert "The report&#39;s aggregates" in html or "The report's aggregates" in html
    assert ":class:" not in html and ":func:" not in html


def test_json_results_are_rendered_as_tables(tmp_path):
    hook = _hook()
    run = tmp_path / "results" / "bench_x"
    run.mkdir(parents=True)
    (run / "speed.json").write_text(json.dumps(
        {"robot": "nero", "peers": {"a": {"median_us": 1.23456, "ratio": 2.0},
                                    "b": {"median_us": 7.0, "ratio": 0.5}}}))
    (run / "figure.png").write_bytes(b"\x89PNG")
    pages = hook.result_pages(tmp_path / "results")
    markdown, images = pages["results/bench_x/index.md"]
    assert "| robot | nero |" in markdown
    assert "| | median_us | ratio |" in markdown and "| a | 1.235 | 2 |" in markdown
    assert "![figure](figure.png)" in markdown and images == [run / "figure.png"]
    assert "[bench_x](bench_x/index.md)" in pages["results/index.md"][0]


def test_missing_optional_pages_leave_the_nav(tmp_path):
    hook = _hook()
    (tmp_path / "runs.md").write_text("# Runs")
    nav = [{"Home": "index.md"},
           {"Guide": [{"Runs": "runs.md"}, {"ROS 2": "ros.md"}, "continuity.md"]}]
    assert hook._prune(nav, tmp_path) == [{"Home": "index.md"}, {"Guide": [{"Runs": "runs.md"}]}]


def test_sphinx_roles_become_code():
    hook = _hook()
    html = ("see :func:<code>check_pose</code> and :class:<code>~testbed.config.ExperimentConfig"
            "</code> or :mod:<code>testbed.poses</code>")
    assert hook.sphinx_roles_to_code(html) == ("see <code>check_pose</code> and "
                                               "<code>ExperimentConfig</code> or "
                                               "<code>testbed.poses</code>")


HISTORY = re.compile(r"before this change|this session|previous session|\bissue \d+|"
                     r"\bcommit [0-9a-f]{7,40}\b|\bat commit\b|(?<!\.)\bnow\b(?!\()", re.I)


@pytest.mark.parametrize("page", sorted(
    str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")
    if p.name not in GENERATED_ELSEWHERE and p.parent.name != "hooks"))
def test_pages_have_no_history_words(page):
    text = (DOCS / page).read_text()
    found = HISTORY.findall(text)
    assert not found, f"{page}: {found}"
