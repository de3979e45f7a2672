"""The compile settings shared by every arm-angle kernel, and the guard of their disk cache.

``cache=True`` keeps compiled code between processes (the one-time cost is reported apart).
``error_model="numpy"`` lets division by zero give inf/NaN instead of raising. ``_nrt=False``
compiles without numba's reference-counting runtime: the kernels only read and write arrays
their caller owns and never allocate, and dropping the per-call reference counting of array
arguments (atomic operations) made a solve about 1.7× faster when measured here.

numba keys a cached kernel on its own file's contents, yet the compiled code of a kernel also
contains the kernels and constants it uses from the package's other files: after an edit there,
the cache would silently serve the old code. Every kernel is therefore registered here, and
:func:`refresh_stale_cache` (run when the package is imported) empties the cache of all of them
when any kernel source changed since the last import.

A first compilation takes minutes, so it is announced: :func:`compile_notice` says so the
moment numba starts compiling one of the project's kernels (a cache miss; a kernel loaded from
the cache is silent), and :func:`cold_cache_notice` says so up front for processes that will
compile elsewhere (Dask workers).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from numba import njit

KERNEL_SOURCES = ("jit.py", "linalg.py", "closed_form.py", "intervals.py", "refine.py",
                  "kernels.py", "tracking.py")
KERNELS: list[Any] = []
"""Every dispatcher made by :func:`kernel` (and :func:`register`)."""

_compile = njit(cache=True, error_model="numpy", _nrt=False)


def kernel(function):
    """Decorator of a compiled kernel (see the module docstring)."""
    return register(_compile(function))


def register(dispatcher):
    """Add a cached dispatcher compiled with other settings to the cache guard."""
    KERNELS.append(dispatcher)
    return dispatcher


def refresh_stale_cache(directory: Path | None = None,
                        kernels: Iterable[Any] | None = None) -> bool:
    """Empty the disk cache of every kernel when the kernel sources in ``directory`` (default:
    this package) differ from those recorded at the last import (``__pycache__/
    kernel_sources.sha256``), so that each kernel is compiled afresh once. Returns whether it
    did; where the record cannot be written (a read-only install, whose sources do not change)
    nothing is done."""
    here = Path(__file__).resolve().parent if directory is None else Path(directory)
    digest = hashlib.sha256(b"".join((here / name).read_bytes()
                                     for name in KERNEL_SOURCES)).hexdigest()
    marker = here / "__pycache__" / "kernel_sources.sha256"
    try:
        if marker.read_text() == digest:
            return False
    except OSError:
        pass
    pending = marker.with_suffix(".tmp")
    try:
        marker.parent.mkdir(exist_ok=True)
        pending.write_text(digest)
        for dispatcher in KERNELS if kernels is None else kernels:
            dispatcher._cache.flush()  # numba's own step in Dispatcher.recompile()
    except OSError:  # keep no record, so that the flush is tried again next time
        pending.unlink(missing_ok=True)
        return False
    os.replace(pending, marker)  # atomic: the record appears only after every flush
    return True


COLD_COMPILE_SECONDS = 150
"""Wall seconds of a first warm-up of the arm-angle solver with an empty cache (every kernel
it warms up, with the harness's compiled verification), on the 2-core development machine at
a load average below 2 (``tests/compile_profile.py``); longer on a loaded machine."""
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
