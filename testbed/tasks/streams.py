"""Seeded random streams that can be cut at any row, so a shard builds only its own targets.

``numpy.random.default_rng(seed).uniform(low, high, size=(n, k))`` draws one 64-bit output of
the PCG64 generator per value, row after row. Row ``i`` is therefore the ``i·k``-th block of
the stream, and :func:`uniform_rows` gives rows ``[lo, hi)`` by advancing a fresh generator
by ``lo·k`` outputs (``PCG64.advance``, O(log lo)) instead of drawing them: its rows equal
the same rows of the whole draw bit for bit, whatever the chunking.

Gaussian draws (``Generator.normal``, a ziggurat with rejection) take a variable number of
outputs per value and cannot be cut this way; :func:`normal_rows` makes each value from two
uniforms of such a stream with the Box-Muller transform,
``z = sqrt(−2 ln(1 − u₁)) · cos(2π u₂)`` (Box & Muller 1958, eq. 1), so row ``i`` again
depends only on ``(seed, i)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _generator(seed: Any, skip: int) -> np.random.Generator:
    """The generator of ``default_rng(seed)``, advanced by ``skip`` 64-bit outputs."""
    bits = np.random.PCG64(seed)
    if skip:
        bits.advance(int(skip))
    return np.random.Generator(bits)


def uniform_rows(seed: Any, low: ArrayLike, high: ArrayLike, lo: int, hi: int
                 ) -> NDArray[np.float64]:
    """Rows ``[lo, hi)`` of ``default_rng(seed).uniform(low, high, size=(n, k))`` for any
    ``n ≥ hi`` (``k = len(low)``), shape ``(hi − lo, k)``."""
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    k = low.shape[0]
    return _generator(seed, lo * k).uniform(low, high, size=(max(hi - lo, 0), k))


def normal_rows(seed: Any, scale: float, k: int, lo: int, hi: int) -> NDArray[np.float64]:
    """Rows ``[lo, hi)`` of ``(n, k)`` independent normal values of standard deviation
    ``scale``: value ``(i, j)`` from uniforms ``2(i·k + j)`` and ``2(i·k + j) + 1`` of
    ``default_rng(seed)``'s stream (module docstring)."""
    u = _generator(seed, 2 * lo * k).random(size=(max(hi - lo, 0), k, 2))
    radius = np.sqrt(-2.0 * np.log1p(-u[..., 0]))
    return scale * radius * np.cos(2.0 * np.pi * u[..., 1])
