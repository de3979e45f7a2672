"""The notice of the first numba compilation of the arm-angle kernels (and the project's other
kernels): a first compilation takes tens of seconds, so it is announced.

The arm-angle kernels compile in groups, each on the first call that needs it (a command pays
only for what it uses; see :meth:`ArmAngleSolver.warmup`): the **solve** kernels (``solve``
of an exactly S-R-S arm, and the closed-form tools), the **near** solve (``solve`` of a
near-S-R-S arm: the solve kernels and the refinement on the true model), the parallel
**batch** kernels (``solve_batch``) and the **tracking** kernels (``solve_trajectory``,
``tracker``). :func:`compile_notice` says so the
moment numba starts compiling a group's first kernel (numba's ``numba:compile`` event, sent on a
cache miss only: a kernel loaded from the cache is silent), once per group, with the group's
measured compile time; :func:`cold_cache_notice` says so up front for processes that will
compile elsewhere (Dask workers), from numba's cache index of the solve kernels.

This module is not a kernel source (:data:`jit.KERNEL_SOURCES`): editing its text or estimates
does not empty the kernels' cache.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

from solvers.arm_angle.jit import KERNELS

COLD_COMPILE_SECONDS = {"solve": 30, "near": 12, "batch": 8, "tracking": 30}
"""CPU-seconds of each group's first compilation with an empty cache, measured on the 2-core
development machine at a load average of about 7 (``tests/compile_profile.py --groups``;
docs/performance.md, "First run: compilation"): ``solve`` the warm-up of the arm-angle solver
and its baselines on an exactly S-R-S arm (most of a cold ``ik-testbed demo``'s compilation,
about 55 CPU-s in all), ``near`` the first solve of a near-S-R-S arm after it (the
refinement), ``batch`` the first ``solve_batch`` after it (one parallel kernel for every mode),
``tracking`` the first greedy and global ``solve_trajectory`` and tracker step after it.
Compilation is single-threaded: on an idle machine the wall time is about the CPU time, longer
on a loaded one. A group compiled before the solve kernels also compiles the solve kernels it
calls (:data:`SOLVE_FIRST_SECONDS` is said then)."""
SOLVE_FIRST_SECONDS = {"near": 40, "batch": 35, "tracking": 65}
"""CPU-seconds of the near, batch and tracking groups compiled with no solve kernel compiled or
cached (measured as :data:`COLD_COMPILE_SECONDS`)."""
GROUP_NAMES = {"solve": "arm-angle", "batch": "arm-angle batch", "tracking": "arm-angle tracking",
               "near": "arm-angle near-S-R-S"}
"""How the notice names each group."""
BATCH_KERNELS = ("solve_many", "solve_many_near")
NEAR_KERNELS = ("entry_near", "entry_into_near")
"""The solve of a near-S-R-S arm: the solve kernels and the refinement on the true model
(group ``near``; an exactly S-R-S arm's solve never compiles the refinement)."""
TRACKING_MODULES = ("solvers.arm_angle.online", "solvers.arm_angle.tracking",
                    "solvers.arm_angle.planning")
PROJECT_MODULES = ("solvers.", "testbed.")
"""Kernels of these packages are announced (other libraries' numba code is not)."""


def kernel_group(module: str, name: str = "") -> str | None:
    """The group (:data:`COLD_COMPILE_SECONDS`) of an arm-angle kernel ``module.name``; None
    outside :mod:`solvers.arm_angle`."""
    if not module.startswith("solvers.arm_angle"):
        return None
    if module.startswith(TRACKING_MODULES):
        return "tracking"
    if name in BATCH_KERNELS:
        return "batch"
    return "near" if name in NEAR_KERNELS else "solve"


def solve_kernels_ready() -> bool:
    """Whether the solve kernels other groups call are compiled in this process or in the disk
    cache (their search kernel stands for them all)."""
    from solvers.arm_angle import kernels

    search = kernels._search.internal  # the twin that compiled code calls
    return bool(search.overloads) or cached_kernels([search])[0] == 1


def compile_message(module: str, name: str = "", solve_ready: bool = True) -> str:
    """The notice for a compilation that starts with kernel ``name`` of ``module`` (the group's
    estimate; with ``solve_ready`` False, a near, batch or tracking group's estimate includes the
    solve kernels it compiles too)."""
    group = kernel_group(module, name)
    if group is None:
        return f"compiling the numba kernels of {module} once, a few seconds; later runs load " \
               "them from the cache"
    seconds = COLD_COMPILE_SECONDS[group] if solve_ready or group == "solve" else \
        SOLVE_FIRST_SECONDS[group]
    return f"compiling the {GROUP_NAMES[group]} kernels once, about {seconds} s; later runs " \
           "load them from the cache"


@contextmanager
def compile_notice(write: Callable[[str], None]) -> Iterator[None]:
    """Within the block, call ``write(message)`` the moment numba starts compiling a kernel of
    the project (numba's ``numba:compile`` event: a cache miss): once for the project's other
    modules, and once per arm-angle group (:func:`kernel_group` of the outermost kernel being
    compiled, so the solve kernels a tracking kernel compiles inside it are part of its
    notice)."""
    from numba.core import event

    told: set[str] = set()
    depth = [0]

    class _Notice(event.Listener):
        def on_start(self, ev: Any) -> None:
            depth[0] += 1
            if depth[0] > 1:  # compiled inside another kernel: that kernel's group
                return
            func = ev.data["dispatcher"].py_func
            module = getattr(func, "__module__", "") or ""
            if not module.startswith(PROJECT_MODULES):
                return
            name = getattr(func, "__name__", "")
            key = kernel_group(module, name) or "other"
            if key in told:
                return
            told.add(key)
            write(compile_message(module, name, key not in ("batch", "tracking", "near")
                                  or solve_kernels_ready()))

        def on_end(self, ev: Any) -> None:
            depth[0] -= 1

    with event.install_listener("numba:compile", _Notice()):
        yield


def cached_kernels(kernels: Iterable[Any] | None = None) -> tuple[int, int]:
    """(kernels with at least one compiled specialisation in the disk cache, kernels) of the
    registered kernels (default :data:`KERNELS`), read from numba's cache index files."""
    kernels = list(KERNELS if kernels is None else kernels)
    found = 0
    for dispatcher in kernels:
        try:
            found += bool(dispatcher._cache._cache_file._load_index())
        except Exception:  # no index yet, or one numba cannot read: not cached
            pass
    return found, len(kernels)


def cold_cache_notice(write: Callable[[str], None], where: str = "") -> bool:
    """Call ``write`` with the solve kernels' compile notice when the disk cache is cold (the
    solve's entry kernel has no compiled specialisation there: a fresh checkout, or every
    kernel flushed after a source change); returns whether it did."""
    from solvers.arm_angle import kernels

    if cached_kernels([kernels.entry])[0]:
        return False
    text = compile_message("solvers.arm_angle")
    write(text.replace(" once,", f" once{' ' + where if where else ''},", 1))
    return True
