"""Every command and code block of README.md is tested.

The README's fenced blocks are extracted and each command is classified (:func:`how`):

* ``run``: executed as written (``.venv/bin/`` is this interpreter's directory), its output
  checked: the demo, ``list``, ``verify`` of a committed run, and the Python blocks (run
  together, in order, in a fresh interpreter);
* ``parse``: too long or never-ending to run here, so the argument list is parsed by the CLI's
  own parser, the files it reads must exist and a config is loaded and validated for its
  robots exactly as ``ik-testbed run`` does before starting; the reason is stated per command;
* ``ci``: the set-up and test commands, which must be exactly the ones ``.ci/run`` executes on
  every CI run (installing again, or running pytest inside pytest, would test nothing more);
* ``docs``: the site build, which ``tests/test_docs.py`` runs into a temporary directory.

A command the classification does not know fails the test, so a new README command must be
given a check here.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
BIN = Path(sys.executable).parent
MAX_LINES = 150

SETUP = 'python3 -m venv .venv && .venv/bin/pip install -e ".[dev,peers,ros]"'
TEST = ".venv/bin/python -m pytest"

PARSE_ONLY = {
    "run": "the full random_poses config runs every solver on 10 000 targets per robot, in "
           "both timing modes, three times: over an hour with two workers",
    "report": "it reads the run directory the `run` command above writes; the same "
              "write_report runs on real run directories in tests/test_notebook_api.py and "
              "tests/test_experiments.py",
    "viewer": "a server that runs until Ctrl+C; tests/test_viewer.py starts it and drives it "
              "in headless Chromium",
}
"""ik-testbed subcommands the README shows that are parsed, not run, and why."""


def fenced_blocks(text: str) -> list[tuple[str, str]]:
    """(language, code) of every fenced block of a Markdown text."""
    return re.findall(r"^```(\w*)\n(.*?)^```", text, flags=re.M | re.S)


def shell_commands(text: str) -> list[str]:
    """Every command line of the ``bash`` blocks, without trailing comments."""
    commands = []
    for lang, code in fenced_blocks(text):
        if lang != "bash":
            continue
        for line in code.splitlines():
            command = re.sub(r"\s+#.*$", "", line).strip()
            if command and not command.startswith("#"):
                commands.append(command)
    return commands


def how(command: str) -> tuple[str, str]:
    """(mode, reason) of a README shell command (module docstring)."""
    if command in (SETUP, TEST):
        return "ci", "executed verbatim by .ci/run"
    words = shlex.split(command)
    if words[0] == ".venv/bin/mkdocs" and words[1:3] == ["build", "--strict"]:
        return "docs", "tests/test_docs.py builds the site with --strict into tmp_path"
    if words[0] == ".venv/bin/ik-testbed":
        sub = words[1]
        if sub in PARSE_ONLY:
            return "parse", PARSE_ONLY[sub]
        if sub in ("demo", "list", "verify"):
            return "run", "cheap: seconds with the compiled kernels in numba's cache"
    return "unknown", "not classified: add a check for it in tests/test_readme.py"


def _cli(words: list[str]) -> list[str]:
    return [str(BIN / words[0].removeprefix(".venv/bin/")), *words[1:]]


def _run(argv: list[str], tmp_path: Path, **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "TMPDIR": str(tmp_path), "MPLBACKEND": "Agg"}
    return subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=1800, **kwargs)


TEXT = README.read_text()
COMMANDS = shell_commands(TEXT)


def test_readme_is_short_and_has_its_commands():
    assert len(TEXT.splitlines()) <= MAX_LINES
    assert COMMANDS[:2] == [SETUP, ".venv/bin/ik-testbed demo"]  # the two set-up commands
    assert TEST in COMMANDS
    languages = {lang for lang, _ in fenced_blocks(TEXT)}
    assert languages <= {"bash", "python"}, f"blocks of {languages - {'bash', 'python'}}"


def test_every_command_is_classified():
    unknown = [c for c in COMMANDS if how(c)[0] == "unknown"]
    assert not unknown, f"README commands without a check: {unknown}"


def test_setup_and_test_commands_are_what_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert SETUP in ci and TEST in ci
    assert ci[-1].strip() == TEST  # the test command is CI's verdict
    extras = re.findall(r"^(\w+) = \[", (ROOT / "pyproject.toml").read_text(), flags=re.M)
    assert {"dev", "peers", "ros"} <= set(extras)


@pytest.mark.parametrize("command", [c for c in COMMANDS if how(c)[0] == "parse"])
def test_long_commands_parse_and_their_inputs_exist(command):
    from testbed.cli import build_parser

    words = shlex.split(command)[1:]
    args = build_parser().parse_args(words)  # SystemExit(2) on an unknown option
    if args.command == "run":
        from testbed.config import load_config, validate_for_robots

        cfg, _, _ = load_config(ROOT / args.config)
        validate_for_robots(cfg)
        assert args.out and args.workers
    if args.command == "viewer":
        from testbed.robots import robot_names

        assert args.robot in robot_names()
    if args.command == "report":  # the directory the README's run command writes
        run = next(shlex.split(c) for c in COMMANDS if how(c)[0] == "parse"
                   and shlex.split(c)[1] == "run")
        assert args.run_dir == run[run.index("--out") + 1]


@pytest.mark.parametrize("command", [c for c in COMMANDS if how(c)[0] == "run"])
def test_cheap_commands_run(command, tmp_path):
    words = shlex.split(command)
    done = _run(_cli(words), tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    out = done.stdout
    if words[1] == "demo":  # the closed form verifies every one of its answers
        assert re.search(r"^arm_angle\s+20/20", out, flags=re.M), out
    elif words[1:] == ["list"]:
        assert "arm_angle" in out and "nero" in out
    elif words[1:3] == ["list", "--robot"]:
        assert "S-R-S exactly" in out, out
    elif words[1] == "verify":
        assert "every verdict reproduced" in out, out


def test_python_blocks_run_in_order(tmp_path):
    code = "\n".join(code for lang, code in fenced_blocks(TEXT) if lang == "python")
    done = _run([sys.executable, "-c", code], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    assert lines[0].startswith("Status.SOLVED True"), lines[0]  # DLS answer, harness-verified
    assert lines[1].startswith("{(1, 1, 1):") and lines[1].count("):") == 8  # 8 branches
    assert any("jump_max" in line for line in lines)


def test_readme_links_and_images_exist():
    targets = re.findall(r"\]\(([^)#\s]+)\)", TEXT)
    assert targets
    missing = [t for t in targets if "://" not in t and not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"
