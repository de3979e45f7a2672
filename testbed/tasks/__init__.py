"""Task kinds (plugins): ``random_poses``, ``trajectory``, ``self_motion``, and any registered
through the ``ik_testbed.tasks`` entry-point group (each entry point names a
:class:`~testbed.tasks.base.TaskKind` subclass; its ``kind`` is the config's ``kind``).

:func:`task_kinds` maps each kind to its plugin instance; :func:`task_kind` looks one up.
"""

from __future__ import annotations

import functools
import warnings

from testbed.errors import ConfigError
from testbed.tasks.base import RunContext, TaskInstance, TaskKind, TaskSpec
from testbed.tasks.random_poses import RandomPoses, RandomPosesSpec
from testbed.tasks.self_motion import SelfMotion, SelfMotionSpec
from testbed.tasks.trajectory import Trajectory, TrajectorySpec

BUILT_IN: tuple[type[TaskKind], ...] = (RandomPoses, Trajectory, SelfMotion)


@functools.lru_cache(maxsize=1)
def task_kinds() -> dict[str, TaskKind]:
    """Every task kind: the built-in ones, then the entry-point plugins (a plugin that fails to
    load, is not a TaskKind subclass or reuses a built-in kind is left out with a warning)."""
    from testbed.plugins import TASK_GROUP, load_entry_points

    kinds: dict[str, TaskKind] = {cls.kind: cls() for cls in BUILT_IN}
    for name, cls in load_entry_points(TASK_GROUP).items():
        if isinstance(cls, str):
            reason = cls
        elif not (isinstance(cls, type) and issubclass(cls, TaskKind)):
            reason = f"{cls!r} is not a TaskKind subclass"
        elif cls.kind in kinds:
            reason = f"task kind {cls.kind!r} is already registered"
        else:
            kinds[cls.kind] = cls()
            continue
        warnings.warn(f"ik_testbed.tasks plugin {name!r} not loaded: {reason}", stacklevel=2)
    return kinds


def task_kind(kind: str) -> TaskKind:
    """The plugin of ``kind`` (ConfigError listing the known kinds otherwise)."""
    kinds = task_kinds()
    if kind not in kinds:
        raise ConfigError(f"unknown task kind {kind!r}; known: {', '.join(kinds)}")
    return kinds[kind]


__all__ = [
    "RandomPoses",
    "RandomPosesSpec",
    "RunContext",
    "SelfMotion",
    "SelfMotionSpec",
    "TaskInstance",
    "TaskKind",
    "TaskSpec",
    "Trajectory",
    "TrajectorySpec",
    "task_kind",
    "task_kinds",
]
