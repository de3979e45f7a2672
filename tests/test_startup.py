"""Start-up: what ``import solvers`` loads, the lazy ``testbed`` package face, every module
under ``python -OO``, and the notice of the first numba compilation.

Imports are checked in fresh interpreters (``sys.modules`` of a child process), since this
process has long imported everything.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.import_graph import module_files

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("pandas", "pyarrow", "matplotlib", "dask", "distributed")
"""The harness's analysis and cluster libraries: a solver user must not pay for them."""


def _child(code: str, *flags: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *flags, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def _loaded_after(statement: str) -> list[str]:
    code = (f"import json, sys\n{statement}\n"
            f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    proc = _child(code)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.mark.parametrize("statement", [
    "import solvers",
    "import solvers; solvers.available()",
    "import solvers, testbed; solvers.make('pinocchio_dls', testbed.load_robot('nero'))",
    "import testbed; testbed.verify; testbed.random_reachable_targets",
])
def test_solvers_do_not_import_the_harness_libraries(statement):
    assert _loaded_after(statement) == []


def test_the_harness_names_still_load_on_use():
    assert set(_loaded_after("import testbed; testbed.Results")) >= {"pandas", "pyarrow"}


def test_the_package_face_resolves_every_public_name():
    code = """
import testbed.verify  # the submodule first: the public name must stay the function
import testbed, inspect
assert inspect.isfunction(testbed.verify), testbed.verify
for name in testbed.__all__:
    assert getattr(testbed, name) is not None, name
assert set(testbed.__all__) == set(testbed._LAZY) | testbed._SUBMODULES
assert set(testbed.__all__) <= set(dir(testbed))
try:
    testbed.no_such_name
except AttributeError as exc:
    assert "no_such_name" in str(exc)
else:
    raise SystemExit("no AttributeError")
from testbed import Results, run, verify
print("ok")
"""
    proc = _child(code)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def _modules() -> list[str]:
    """Every module of ``testbed/`` and ``solvers/`` but ``testbed.__main__`` (which runs the
    command line: :func:`test_the_command_line_runs_under_python_OO`)."""
    return [name for name in module_files() if not name.endswith(".__main__")]


def test_every_module_imports_under_python_OO():
    """``-OO`` strips docstrings: no module may need its own at import."""
    code = ("import importlib, sys\nfailed = []\n"
            f"for name in {_modules()!r}:\n"
            "    try:\n        importlib.import_module(name)\n"
            "    except Exception as exc:\n"
            "        failed.append(f'{name}: {type(exc).__name__}: {exc}')\n"
            "print('\\n'.join(failed))\nsys.exit(1 if failed else 0)\n")
    proc = _child(code, "-OO")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_command_line_runs_under_python_OO():
    for argv, out in ((["--version"], "ik-testbed "), (["--help"], "usage: ik-testbed"),
                      (["run", "--help"], "usage: ik-testbed run")):
        proc = subprocess.run([sys.executable, "-OO", "-m", "testbed", *argv], cwd=ROOT,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0 and proc.stdout.startswith(out), proc.stderr


# ------------------------------------------------------------------ the compile notice
def _fresh_kernel(module: str):
    """A new numba dispatcher whose function claims to live in ``module`` (never cached)."""
    from numba import njit

    def twice(x):
        return 2.0 * x

    twice.__module__ = module
    return njit(cache=False)(twice)


def test_the_notice_comes_the_moment_a_project_kernel_compiles():
    from solvers.arm_angle.compile_notice import COLD_COMPILE_SECONDS, compile_notice

    said = []
    kernel = _fresh_kernel("solvers.arm_angle.probe")
    other = _fresh_kernel("solvers.arm_angle.probe2")
    with compile_notice(said.append):
        assert said == []
        assert kernel(1.5) == 3.0
        assert said == [f"compiling the arm-angle kernels once, about "
                        f"{COLD_COMPILE_SECONDS['solve']} s; later runs load them from the cache"]
        other(1.0)
        kernel(1.0)
    assert len(said) == 1  # once per process block, whatever compiles next


def test_other_modules_are_named_and_foreign_numba_code_is_silent():
    from solvers.arm_angle.compile_notice import compile_notice

    said = []
    with compile_notice(said.append):
        _fresh_kernel("some_other_library.kernels")(1.0)
        assert said == []
        _fresh_kernel("testbed.verify_probe")(1.0)
        _fresh_kernel("solvers.arm_angle.probe3")(1.0)
    assert said[0].startswith("compiling the numba kernels of testbed.verify_probe once")
    assert said[1].startswith("compiling the arm-angle kernels once")
    said.clear()
    _fresh_kernel("solvers.arm_angle.probe4")(1.0)  # outside the block: nothing is said
    assert said == []


def test_each_arm_angle_group_is_announced_once_by_its_outermost_kernel():
    """A tracking kernel that compiles a solve kernel inside it is announced as tracking only;
    the solve group is announced when one of its own kernels is the outermost compile."""
    from numba import njit

    from solvers.arm_angle import compile_notice as notice

    inner = _fresh_kernel("solvers.arm_angle.probe_inner")

    def outer(x):
        return inner(x) + 1.0

    outer.__module__ = "solvers.arm_angle.online"
    said = []
    with notice.compile_notice(said.append):
        assert njit(cache=False)(outer)(1.0) == 3.0
        _fresh_kernel("solvers.arm_angle.tracking")(1.0)  # the same group: said already
        _fresh_kernel("solvers.arm_angle.probe5")(1.0)
    assert len(said) == 2, said
    assert said[0].startswith("compiling the arm-angle tracking kernels once, about")
    assert said[1].startswith("compiling the arm-angle kernels once, about")
    assert notice.kernel_group("solvers.arm_angle.kernels", "solve_many") == "batch"
    assert notice.kernel_group("solvers.arm_angle.kernels", "entry") == "solve"
    assert notice.kernel_group("testbed.verify_batch", "_fk_rows") is None


def test_a_cold_cache_is_seen_before_anything_compiles():
    """The up-front check (for Dask workers, which compile in their own processes): a kernel
    that was never compiled has nothing in the cache; an already compiled one has."""
    from numba import njit

    from solvers.arm_angle import compile_notice as notice
    from solvers.arm_angle import kernels
    from solvers.arm_angle.jit import KERNELS

    def thrice(x):
        return 3.0 * x

    fresh = njit(cache=False)(thrice)
    assert notice.cached_kernels([fresh]) == (0, 1)
    found, total = notice.cached_kernels()
    assert total == len(KERNELS) > 0 and 0 <= found <= total
    said = []
    cold = notice.cached_kernels([kernels.entry]) == (0, 1)
    assert notice.cold_cache_notice(said.append, "in each worker") == cold
    if said:
        assert said[0].startswith("compiling the arm-angle kernels once in each worker, about")


def test_an_empty_cache_directory_is_seen_as_cold(tmp_path):
    code = ("from solvers.arm_angle import compile_notice as n\n"
            "print(n.cached_kernels()[0], n.cold_cache_notice(print, 'in each worker'))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=600,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    assert proc.returncode == 0, proc.stderr
    notice, counts = proc.stdout.strip().splitlines()
    assert counts == "0 True"
    assert notice.startswith("compiling the arm-angle kernels once in each worker, about")


def test_demo_says_it_compiles_before_it_does(monkeypatch, capsys):
    """The command line arms the notice around a command that compiles: here a solver whose
    warm-up compiles a new project kernel stands in for the arm-angle solver's first run."""
    import solvers
    from solvers import IKResult, Status
    from testbed.cli import main

    kernel = _fresh_kernel("solvers.arm_angle.probe_demo")

    class Compiling(solvers.Solver):
        name = "compiling_probe"
        description = "test double: its warm-up compiles a kernel"

        def warmup(self):
            kernel(1.0)

        def _solve(self, target, seed):
            return IKResult(None, Status.NOT_CONVERGED, 0, "probe")

    solvers.register("compiling_probe", Compiling)
    monkeypatch.setattr(solvers, "available", lambda: ["compiling_probe"])
    try:
        assert main(["demo", "-n", "2"]) == 0
    finally:
        solvers.unregister("compiling_probe")
    captured = capsys.readouterr()
    assert captured.err.startswith("ik-testbed: compiling the arm-angle kernels once, about")
    assert "compiling_probe" in captured.out and "compiling" not in captured.out.split("\n")[0]
