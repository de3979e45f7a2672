"""Declared layouts of the kernels' flat float64 buffers: each buffer is described once as
named fields with their sizes (in floats), in order, and its offsets are derived from them, so
two fields can never overlap and a field added in the middle moves the ones after it.

The kernels need the offsets as plain module-level ints (numba freezes them as constants), so
a module unpacks them once, in field order, beside its layout::

    TRACKER = Layout("tracker", ("PREV", 7), ("PREV2", 7), ...)
    K_PREV, K_PREV2, ... = TRACKER.offsets
    K_SIZE = TRACKER.size

and ``tests/test_layouts.py`` checks that every such constant equals its field's derived offset
(``Layout.check``), so the unpacking cannot silently drift from the declaration.
"""

from __future__ import annotations

from types import ModuleType

from testbed.errors import SolverError


class Layout:
    """A flat buffer of named fields ``(name, size)`` laid out in order (sizes in floats); a
    repeated name or an empty field is a :class:`~testbed.errors.SolverError` (a kernel
    module's own mistake, raised at its import)."""

    def __init__(self, name: str, *fields: tuple[str, int]) -> None:
        names = [field for field, _ in fields]
        if len(set(names)) != len(names):
            raise SolverError(f"layout {name}: a field name is used twice: {names}")
        if any(size < 1 for _, size in fields):
            raise SolverError(f"layout {name}: every field needs at least one float: {fields}")
        self.name = name
        self.fields = tuple(fields)
        starts, at = [], 0
        for _, size in fields:
            starts.append(at)
            at += size
        self.offsets = tuple(starts)
        self.size = at

    def offset(self, field: str) -> int:
        """The first float of ``field``."""
        return self.offsets[[name for name, _ in self.fields].index(field)]

    def span(self, field: str) -> slice:
        """``field``'s floats as a slice of the buffer."""
        start = self.offset(field)
        return slice(start, start + dict(self.fields)[field])

    def check(self, module: ModuleType, prefix: str, size_name: str) -> None:
        """Raise AssertionError unless ``module`` defines ``prefix + field`` = the derived
        offset for every field and ``size_name`` = the size."""
        for (field, _), start in zip(self.fields, self.offsets):
            value = getattr(module, prefix + field)
            assert value == start, f"{module.__name__}.{prefix}{field} = {value}, layout " \
                                   f"{self.name} says {start}"
        assert getattr(module, size_name) == self.size, \
            f"{module.__name__}.{size_name} = {getattr(module, size_name)}, layout " \
            f"{self.name} says {self.size}"

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, size={self.size}, fields={len(self.fields)})"
