"""The notice of the first numba compilation of the arm-angle kernels (and the project's other
kernels): a first compilation takes minutes, so it is announced.

:func:`compile_notice` says so the moment numba starts compiling one of the project's kernels
(numba's ``numba:compile`` event, sent on a cache miss only: a kernel loaded from the cache is
silent); :func:`cold_cache_notice` says so up front for processes that will compile elsewhere
(Dask workers), from numba's cache index of every registered kernel (:data:`jit.KERNELS`).

This module is not a kernel source (:data:`jit.KERNEL_SOURCES`): editing its text or estimate
does not empty the kernels' cache.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

from solvers.arm_angle.jit import KERNELS

COLD_COMPILE_SECONDS = 200
"""Seconds of the first ``ik-testbed demo`` with an empty cache: 197 CPU-seconds measured by
``tests/compile_profile.py`` on the 2-core development machine (189 of them in numba's
compiler, 96 % arm-angle kernels); compilation is single-threaded, so on an idle machine the
wall time is about the CPU time, and longer on a loaded one."""
PROJECT_MODULES = ("solvers.", "testbed.")
"""Kernels of these packages are announced (other libraries' numba code is not)."""


def compile_message(module: str) -> str:
    """The notice for a compilation that starts in ``module``."""
    if module.startswith("solvers.arm_angle"):
        what = f"the arm-angle kernels once, about {COLD_COMPILE_SECONDS} s"
    else:
        what = f"the numba kernels of {module} once, a few seconds"
    return f"compiling {what}; later runs load them from the cache"


@contextmanager
def compile_notice(write: Callable[[str], None]) -> Iterator[None]:
    """Within the block, call ``write(message)`` once the moment numba starts compiling a
    kernel of the project (numba's ``numba:compile`` event: a cache miss), once more for the
    arm-angle kernels if a kernel of another module compiled first."""
    from numba.core import event

    told = {"any": False, "arm_angle": False}

    class _Notice(event.Listener):
        def on_start(self, ev: Any) -> None:
            module = getattr(ev.data["dispatcher"].py_func, "__module__", "") or ""
            if not module.startswith(PROJECT_MODULES):
                return
            key = "arm_angle" if module.startswith("solvers.arm_angle") else "any"
            if not told[key]:
                told.update({key: True, "any": True})
                write(compile_message(module))

        def on_end(self, ev: Any) -> None:
            pass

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
    """Call ``write`` with the compile notice when the disk cache is cold (fewer than half of
    the registered kernels have a compiled specialisation there: a fresh checkout, or every
    kernel flushed after a source change; a few kernels that no command has used yet do not
    count); returns whether it did."""
    found, total = cached_kernels()
    if 2 * found >= total:
        return False
    text = compile_message("solvers.arm_angle")
    write(text.replace(" once,", f" once{' ' + where if where else ''},", 1))
    return True
