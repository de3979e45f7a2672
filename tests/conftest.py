"""Shared fixtures (robots are loaded once per session), and the guard that the suite leaves
the checkout as it found it: ``git status --porcelain`` is recorded when the session starts and
compared when it ends; any difference (a test wrote into a tracked file, or left a file in the
checkout) fails the session, naming the files."""

from __future__ import annotations

import ctypes.util
import hashlib
import os
import subprocess
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# MuJoCo picks its GL backend at import: headless renders need OSMesa (when it is installed)
if not os.environ.get("DISPLAY") and ctypes.util.find_library("OSMesa"):
    os.environ.setdefault("MUJOCO_GL", "osmesa")

import pytest
from hypothesis import HealthCheck, settings

from testbed import load_robot

# hypothesis's time checks (a 200 ms deadline per example, the too_slow health check) measure
# the machine's load, not the code: off for every property test here
settings.register_profile("testbed", deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("testbed")


@pytest.fixture(scope="session")
def nero():
    return load_robot("nero")


@pytest.fixture(scope="session", params=["nero", "iiwa14", "hu2020"])
def srs_robot(request):
    return load_robot(request.param)


ROOT = Path(__file__).resolve().parents[1]


def _git_status() -> list[str] | None:
    """``git status --porcelain`` of the checkout and a digest of its tracked changes (so an
    edit to a file that was already modified counts too), or None outside a git work tree."""
    try:
        status = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT,
                                capture_output=True, text=True, timeout=120)
        diff = subprocess.run(["git", "diff", "HEAD", "--binary"], cwd=ROOT,
                              capture_output=True, timeout=120)
    except (OSError, subprocess.SubprocessError):
        return None
    if status.returncode != 0 or diff.returncode != 0:
        return None
    digest = hashlib.sha256(diff.stdout).hexdigest()[:16]
    return [*status.stdout.splitlines(), f"(tracked changes: git diff HEAD sha256 {digest})"]


def pytest_sessionstart(session):
    session.config.stash[_STATUS] = _git_status()


def pytest_sessionfinish(session, exitstatus):
    before = session.config.stash.get(_STATUS, None)
    if before is None:
        return
    after = _git_status() or []
    changed = sorted(set(after) ^ set(before))
    if changed:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        text = ("the tests changed the checkout (git status --porcelain, before vs after): "
                + "; ".join(changed))
        if reporter is not None:
            reporter.write_line(f"ERROR: {text}", red=True, bold=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


_STATUS = pytest.StashKey[list]()
