"""``.ci/run`` sets up and tests exactly as the README tells a newcomer to."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _fenced_lines(text: str) -> list[str]:
    """The lines inside the Markdown code fences of ``text``."""
    out, inside = [], False
    for line in text.splitlines():
        if line.strip().startswith("```"):
            inside = not inside
        elif inside:
            out.append(line.strip())
    return out


def test_ci_runs_the_readme_set_up_and_test_commands():
    readme = _fenced_lines((ROOT / "README.md").read_text())
    setup = next(line for line in readme if line.startswith("python3 -m venv"))
    tests = next(line for line in readme if re.fullmatch(r"\.venv/bin/python -m pytest", line))
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert setup in ci and tests in ci
    installs = [line for line in ci if "pip install" in line]
    runs = [line for line in ci if "pytest" in line and not line.startswith(("#", "echo"))]
    assert installs == [setup] and runs == [tests], (installs, runs)
