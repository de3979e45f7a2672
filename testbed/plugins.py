"""Out-of-tree extensions through Python entry points (``importlib.metadata``).

A package extends the testbed by declaring entry points in its ``pyproject.toml``::

    [project.entry-points."ik_testbed.solvers"]
    my_dls = "my_ik_solver:MyDLS"

Each entry point's *name* is the name the testbed knows the object by; its *value* is
``module:attribute`` (``attribute`` may be dotted). Groups used by the testbed:

* ``ik_testbed.solvers``: :class:`solvers.base.Solver` subclasses (wired in
  :mod:`solvers.registry`);
* ``ik_testbed.tasks``: task kinds.

A broken plugin never breaks the testbed: :func:`load_entry_points` returns, in place of the
object, a one-line reason (import error, exception at import, two packages claiming one name),
which the caller shows as "unavailable" the way it shows a solver whose package is missing.
Discovery reads only package metadata (no plugin code runs); loading imports the plugin's module.
"""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

SOLVER_GROUP = "ik_testbed.solvers"
"""Entry-point group of solver plugins."""
TASK_GROUP = "ik_testbed.tasks"
"""Entry-point group of task-kind plugins."""

_MAX_REASON = 300  # characters of an exception message kept in a reason


def is_entry_point(obj: object) -> bool:
    """Whether ``obj`` is an entry point: the standard library's class, or the
    ``importlib_metadata`` backport's, whose finder ``importlib.metadata`` itself returns once
    the backport is imported (dask.distributed imports it)."""
    return isinstance(obj, EntryPoint) or (
        type(obj).__name__ == "EntryPoint" and callable(getattr(obj, "load", None))
        and isinstance(getattr(obj, "value", None), str))


def origin(entry_point: EntryPoint) -> str:
    """Where an entry point comes from, for messages: ``"entry point 'my_dls' =
    'my_ik_solver:MyDLS' of my-ik-solver 0.1"``."""
    dist = getattr(entry_point, "dist", None)
    package = f"{dist.name} {dist.version}" if dist is not None else "an unknown package"
    return f"entry point {entry_point.name!r} = {entry_point.value!r} of {package}"


def find_entry_points(group: str) -> dict[str, EntryPoint | str]:
    """The entry points of ``group`` by name, without loading them (sorted by name).

    A name declared twice (by two installed packages) maps to a reason string naming both
    (which one would win is an accident of ``sys.path``, so neither is used); an empty or
    blank name is skipped with a reason under ``repr(name)``.
    """
    found: dict[str, list[EntryPoint]] = {}
    for ep in entry_points(group=group):
        found.setdefault(ep.name, []).append(ep)
    out: dict[str, EntryPoint | str] = {}
    for name in sorted(found):
        eps = found[name]
        if not name.strip() or name != name.strip():
            out[repr(name)] = f"{origin(eps[0])}: the name is empty or has surrounding spaces"
        elif len(eps) > 1:
            out[name] = (f"plugin name {name!r} is declared by several packages ("
                         + "; ".join(origin(ep) for ep in eps) + "): uninstall or rename one")
        else:
            out[name] = eps[0]
    return out


def load_entry_point(entry_point: EntryPoint) -> object | str:
    """The object an entry point names, or a one-line reason it cannot be loaded (any
    exception raised while importing the plugin's module is caught, ``SystemExit`` too)."""
    try:
        return entry_point.load()
    except (Exception, SystemExit) as exc:
        text = " ".join(str(exc).split()) or "(no message)"
        if len(text) > _MAX_REASON:
            text = text[:_MAX_REASON] + "..."
        return f"{origin(entry_point)} failed to load: {type(exc).__name__}: {text}"


def load_entry_points(group: str) -> dict[str, object | str]:
    """Every entry point of ``group``, loaded: name → the object it names, or a one-line
    reason string when it cannot be used (see :func:`find_entry_points` and
    :func:`load_entry_point`). Checking what the object is (a class of the right kind) is the
    caller's job."""
    return {name: ep if isinstance(ep, str) else load_entry_point(ep)
            for name, ep in find_entry_points(group).items()}
