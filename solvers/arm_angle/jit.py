"""The compile settings shared by every arm-angle kernel, and the guard of their disk cache.

``cache=True`` keeps compiled code between processes (the one-time cost is reported apart).
``error_model="numpy"`` lets division by zero give inf/NaN instead of raising. ``_nrt=False``
compiles without numba's reference-counting runtime: the kernels only read and write arrays
their caller owns and never allocate, and dropping the per-call reference counting of array
arguments (atomic operations) made a solve about 1.7× faster when measured here.

numba keys a cached kernel on its own file's time stamp, yet the compiled code of a kernel also
contains the kernels and constants it uses from the package's other files: after an edit there,
the cache would silently serve the old code. :func:`refresh_stale_cache` runs at import and
makes numba recompile everything when any kernel source changed.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

from numba import njit

KERNEL_SOURCES = ("jit.py", "linalg.py", "closed_form.py", "intervals.py", "kernels.py")


def refresh_stale_cache(directory: Path | None = None) -> bool:
    """Touch every kernel source in ``directory`` (default: this package) when their combined
    digest differs from the one recorded at the last import (``__pycache__/
    kernel_sources.sha256``), so that numba recompiles each cached kernel once. Returns whether
    it did; a read-only install is left alone."""
    here = Path(__file__).resolve().parent if directory is None else Path(directory)
    sources = [here / name for name in KERNEL_SOURCES]
    digest = hashlib.sha256(b"".join(path.read_bytes() for path in sources)).hexdigest()
    marker = here / "__pycache__" / "kernel_sources.sha256"
    try:
        if marker.read_text() == digest:
            return False
    except OSError:
        pass
    try:  # record first: where the record cannot be written, never touch (no repeated rebuilds)
        marker.parent.mkdir(exist_ok=True)
        marker.write_text(digest)
        now = time.time()
        for path in sources:
            os.utime(path, (now, now))
    except OSError:
        return False
    return True


refresh_stale_cache()

kernel = njit(cache=True, error_model="numpy", _nrt=False)
"""Decorator of a compiled kernel (see the module docstring)."""
