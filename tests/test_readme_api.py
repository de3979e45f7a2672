"""The README's Python API example runs as written: the code block is taken from README.md and
executed in a scratch directory whose ``experiments/random_poses.toml`` is the committed config
with fewer targets and one repetition (the example's robots, solvers and workers unchanged)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_api_example() -> str:
    """The Python block after the README's "**Python API**" paragraph."""
    text = (ROOT / "README.md").read_text()
    after = text[text.index("**Python API**"):]
    match = re.search(r"```python\n(.*?)```", after, re.S)
    assert match, "README.md: no Python block after **Python API**"
    return match.group(1)


def test_the_readme_python_api_example_runs_as_written(tmp_path, monkeypatch):
    code = readme_api_example()
    config = (ROOT / "experiments" / "random_poses.toml").read_text()
    small = re.sub(r"(?m)^n = \d+$", "n = 6", config)
    small = re.sub(r"(?m)^repetitions = \d+$", "repetitions = 1", small)
    assert small != config
    (tmp_path / "experiments").mkdir()
    (tmp_path / "experiments" / "random_poses.toml").write_text(small)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(code, "README.md (Python API)", "exec"), scope)
    results = scope["results"]
    assert set(results.frame["variant"]) == {"arm_angle", "dls[restarts=0]", "dls[restarts=50]"}
    assert set(results.frame["robot"]) == {"nero"}
    assert (tmp_path / "runs" / "rp" / "summary.md").exists()
    assert results.meta["robots"]["nero"]["sha256"]
