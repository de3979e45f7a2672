"""Entry-point plugins: the example package of ``examples/plugin_solver`` installed into a
temporary directory and used through the CLI, and broken plugins that must not break it."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import solvers
from solvers import registry
from testbed import plugins
from testbed.errors import SolverUnavailableError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "plugin_solver"


def _pip_can_build() -> bool:
    """Whether ``pip install --no-build-isolation`` can build the example here: setuptools
    and, before setuptools 70.1 (which has its own bdist_wheel), the ``wheel`` package."""
    if importlib.util.find_spec("setuptools") is None:
        return False
    import setuptools

    major, minor = (int(p) for p in setuptools.__version__.split(".")[:2])
    return (major, minor) >= (70, 1) or importlib.util.find_spec("wheel") is not None


def _dist_info(site: Path, name: str, entry_points: dict[str, str],
               group: str = plugins.SOLVER_GROUP, version: str = "0.1") -> None:
    """A minimal installed distribution: ``<name>.dist-info/METADATA`` and
    ``entry_points.txt`` (all ``importlib.metadata`` needs)."""
    info = site / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = [f"[{group}]"] + [f"{k} = {v}" for k, v in entry_points.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")


def _install_example(site: Path, work: Path) -> str:
    """Install the example package into ``site``: with pip when it can build here (from a copy,
    so the build leaves nothing in the source tree), else by hand (its module and dist-info
    with the same entry point as its pyproject.toml). Returns how."""
    if _pip_can_build():
        source = work / "plugin_solver"
        shutil.copytree(EXAMPLE, source)
        subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps",
                        "--no-build-isolation", "--no-index", "--target", str(site),
                        str(source)], check=True, capture_output=True, text=True)
        return "pip"
    site.mkdir(parents=True, exist_ok=True)
    shutil.copy(EXAMPLE / "my_ik_solver.py", site / "my_ik_solver.py")
    _dist_info(site, "my-ik-solver", {"my_dls": "my_ik_solver:MyDLS"})
    return "by hand"


def _broken_plugins(site: Path) -> None:
    """Four unusable plugins in one package: an import error, an object that is not a Solver
    class, a class whose name differs from its entry point's, a name clash with a built-in."""
    (site / "broken_plugin.py").write_text(textwrap.dedent("""
        import solvers.base

        NOT_A_CLASS = 42


        class Misnamed(solvers.base.Solver):
            name = "something_else"
            description = "a class registered under another name"

            def _solve(self, target, seed):
                raise NotImplementedError
    """))
    _dist_info(site, "broken-plugin", {
        "needs_missing": "module_that_does_not_exist_anywhere:Solver",
        "not_a_solver": "broken_plugin:NOT_A_CLASS",
        "misnamed": "broken_plugin:Misnamed",
        "trac_ik": "broken_plugin:Misnamed",
    })


def _cli(site: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(site)])
    return subprocess.run([sys.executable, "-m", "testbed", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    work = tmp_path_factory.mktemp("plugins")
    site = work / "site"
    how = _install_example(site, work)
    _broken_plugins(site)
    (site / "installed_by.txt").write_text(how)
    return site


def test_example_plugin_is_listed_and_broken_ones_show_their_reason(site, tmp_path):
    done = _cli(site, "list", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    lines = {line.split()[0]: line for line in done.stdout.splitlines()
             if line.startswith("  ")}
    assert "example plugin: damped least squares" in lines["my_dls"]
    assert "UNAVAILABLE" not in lines["my_dls"]
    assert "UNAVAILABLE" in lines["needs_missing"]
    assert "ModuleNotFoundError" in lines["needs_missing"]
    assert "module_that_does_not_exist_anywhere" in lines["needs_missing"]
    assert "broken-plugin 0.1" in lines["needs_missing"]
    assert "not a subclass of solvers.base.Solver" in lines["not_a_solver"]
    assert "'something_else'" in lines["misnamed"] and "'misnamed'" in lines["misnamed"]
    clash = lines["trac_ik@broken-plugin"]
    assert "UNAVAILABLE" in clash and "taken by the built-in solver 'trac_ik'" in clash
    assert "UNAVAILABLE" not in lines["arm_angle"]  # built-ins unaffected
    assert not lines["trac_ik"].startswith("  trac_ik@")
    assert "Traceback" not in done.stderr


def test_example_plugin_solves_through_the_cli(site, tmp_path):
    config = tmp_path / "plugin.toml"
    config.write_text(textwrap.dedent("""
        name = "plugin_check"
        robots = ["nero"]
        seed = 1
        time_budget = 600.0  # no deadline in effect: the counts below must not depend on load

        [[solvers]]
        name = "my_dls"
        options = { max_iterations = 200 }

        [[solvers]]
        name = "pinocchio_dls"

        [[tasks]]
        kind = "random_poses"
        name = "random_poses"
        n = 20
        seed_policy = "neutral"
    """))
    out = tmp_path / "run"
    done = _cli(site, "run", str(config), "--out", str(out), "--no-progress", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    trials = pd.read_parquet(out / "trials.parquet")
    mine = trials[trials["solver"] == "my_dls"]
    assert len(mine) == 20
    # a plain DLS without restarts from the mid-range seed: about 2/3 on nero, as pinocchio_dls
    assert mine["verified"].sum() >= 6
    assert (trials[trials["solver"] == "pinocchio_dls"]["verified"]).sum() >= 6
    assert not (mine["claimed_success"] & ~mine["verified"]).any()  # no false success


def test_a_run_naming_a_broken_plugin_records_the_reason(site, tmp_path):
    """As for a built-in solver whose package is missing: the run goes on, and its rows say
    why the solver was refused."""
    config = tmp_path / "broken.toml"
    config.write_text(textwrap.dedent("""
        name = "broken_check"
        robots = ["ur5"]
        [[solvers]]
        name = "needs_missing"
        [[solvers]]
        name = "pinocchio_dls"
        [[tasks]]
        kind = "random_poses"
        n = 2
    """))
    out = tmp_path / "run"
    done = _cli(site, "run", str(config), "--out", str(out), "--no-progress", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    trials = pd.read_parquet(out / "trials.parquet")
    broken = trials[trials["solver"] == "needs_missing"]
    assert set(broken["status"]) == {"refused"}
    assert all("No module named 'module_that_does_not_exist_anywhere'" in m
               for m in broken["message"])
    others = trials[trials["solver"] == "pinocchio_dls"]
    assert len(others) == 2 and "refused" not in set(others["status"])


def test_load_entry_points_in_process(site, monkeypatch):
    monkeypatch.syspath_prepend(str(site))
    loaded = plugins.load_entry_points(plugins.SOLVER_GROUP)
    assert loaded["my_dls"].__name__ == "MyDLS"
    assert loaded["not_a_solver"] == 42
    assert isinstance(loaded["needs_missing"], str)
    assert "failed to load: ModuleNotFoundError" in loaded["needs_missing"]
    assert plugins.load_entry_points("ik_testbed.no_such_group") == {}
    found = plugins.find_entry_points(plugins.SOLVER_GROUP)
    assert plugins.is_entry_point(found["my_dls"])
    assert found["my_dls"].value == "my_ik_solver:MyDLS"


def test_registry_discovers_plugins_and_keeps_builtins(site, monkeypatch, nero):
    monkeypatch.syspath_prepend(str(site))
    try:
        registry.discover_plugins(refresh=True)
        assert "my_dls" in solvers.available()
        missing = solvers.unavailable()
        assert "not_a_solver" in missing and "misnamed" in missing
        assert registry.solver_class("trac_ik").__module__ == "solvers.trac_ik" or \
            "trac_ik" in missing  # the built-in, whatever its availability here
        assert "trac_ik@broken-plugin" in missing
        solver = solvers.make("my_dls", nero, eps=1e-9)
        rng = np.random.default_rng(0)
        q = nero.random_q(rng)
        result = solver.solve(nero.fk(q), q + 0.05)
        from testbed import verify

        assert result.success and verify(nero, nero.fk(q), result.q).success
        with pytest.raises(SolverUnavailableError, match="module_that_does_not_exist"):
            solvers.make("needs_missing", nero)
    finally:
        monkeypatch.undo()
        registry.discover_plugins(refresh=True)
    assert "my_dls" not in solvers.registered()


def test_duplicate_names_across_packages_are_refused(tmp_path, monkeypatch):
    _dist_info(tmp_path, "first-pkg", {"twin": "os:path"}, group="ik_testbed.test_group")
    _dist_info(tmp_path, "second-pkg", {"twin": "os:sep"}, group="ik_testbed.test_group")
    monkeypatch.syspath_prepend(str(tmp_path))
    loaded = plugins.load_entry_points("ik_testbed.test_group")
    assert isinstance(loaded["twin"], str)
    assert "first-pkg" in loaded["twin"] and "second-pkg" in loaded["twin"]


def test_example_task_kind_plugin_runs_through_the_cli(tmp_path):
    """examples/plugin_task (one module): its kind is accepted by the config, run, verified
    and summarised like a built-in one."""
    import shutil

    site = tmp_path / "site"
    site.mkdir()
    shutil.copy(ROOT / "examples" / "plugin_task" / "grid_poses_task.py", site)
    _dist_info(site, "grid-poses-task", {"grid_poses": "grid_poses_task:GridPoses"},
               group=plugins.TASK_GROUP)
    config = tmp_path / "grid.toml"
    config.write_text(textwrap.dedent("""
        name = "grid_check"
        robots = ["nero"]
        [[solvers]]
        name = "arm_angle"
        [[tasks]]
        kind = "grid_poses"
        steps = 3
    """))
    done = _cli(site, "run", str(config), "--out", str(tmp_path / "run"), "--no-progress",
                cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    frame = pd.read_parquet(tmp_path / "run" / "trials.parquet")
    assert len(frame) == 27 and set(frame["task_kind"]) == {"grid_poses"}
    assert frame["verified"].any() and not (frame["claimed_success"] & ~frame["verified"]).any()
    done = _cli(site, "report", str(tmp_path / "run"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Grid of positions (plugin task kind)" in (tmp_path / "run" / "summary.md").read_text()
    schema = _cli(site, "config", "--schema", cwd=tmp_path)
    assert 'kind = "grid_poses"' in schema.stdout


def test_plugins_load_after_dask_installs_the_metadata_backport(site, monkeypatch, nero):
    """dask.distributed imports importlib_metadata, whose finder then makes
    importlib.metadata return the backport's EntryPoint class (as on a Dask worker): plugin
    solvers still load."""
    import distributed  # noqa: F401 - installs the backport's finder

    monkeypatch.syspath_prepend(str(site))
    try:
        registry.discover_plugins(refresh=True)
        assert "my_dls" in solvers.available()
        assert solvers.make("my_dls", nero).name == "my_dls"
    finally:
        monkeypatch.undo()
        registry.discover_plugins(refresh=True)
