"""The compile settings shared by every arm-angle kernel.

``cache=True`` keeps compiled code between processes (the one-time cost is reported apart).
``error_model="numpy"`` lets division by zero give inf/NaN instead of raising. ``_nrt=False``
compiles without numba's reference-counting runtime: the kernels only read and write arrays
their caller owns and never allocate, and dropping the per-call reference counting of array
arguments (atomic operations) made a solve about 1.7× faster when measured here.
"""

from __future__ import annotations

from numba import njit

kernel = njit(cache=True, error_model="numpy", _nrt=False)
"""Decorator of a compiled kernel (see the module docstring)."""
