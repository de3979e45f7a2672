"""The getting-started guide's Python run example runs as written: the code block is taken from
docs/getting-started.md and executed in a scratch directory whose
``experiments/random_poses.toml`` is the committed config with fewer targets and one repetition
(the example's robots, solvers and workers unchanged)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


GUIDE = ROOT / "docs" / "getting-started.md"
MARKER = "The same from Python:"


def readme_api_example() -> str:
    """The Python block after the guide's "The same from Python:" paragraph."""
    text = GUIDE.read_text()
    assert MARKER in text, f"{GUIDE.name}: no paragraph {MARKER!r}"
    after = text[text.index(MARKER):]
    match = re.search(r"```python\n(.*?)```", after, re.S)
    assert match, f"{GUIDE.name}: no Python block after {MARKER!r}"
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
    exec(compile(code, f"{GUIDE.name} (Python run example)", "exec"), scope)
    results = scope["results"]
    assert set(results.frame["variant"]) == {"arm_angle", "dls[restarts=0]", "dls[restarts=50]"}
    assert set(results.frame["robot"]) == {"nero"}
    assert (tmp_path / "runs" / "rp" / "summary.md").exists()
    assert results.meta["robots"]["nero"]["sha256"]
