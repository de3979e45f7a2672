"""An out-of-tree task kind: targets on a grid of positions with one fixed orientation.

Registered by this package's ``ik_testbed.tasks`` entry point (``pyproject.toml``); a config
then uses it as ``[[tasks]] kind = "grid_poses"``. Unlike ``random_poses`` the targets are not
reachable by construction: a grid point out of reach is a normal result (a failed row).

Conventions: positions in metres in the robot's base frame; ``rotation`` row-major 3×3 (the
tip's orientation at the mid-range configuration by default).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from testbed.tasks import RandomPoses, TaskInstance
from testbed.tasks.base import Name, TaskSpec, Vector3


class GridPosesSpec(TaskSpec):
    """``steps`` positions per axis on the box from ``lower`` to ``upper`` (m), each solved
    from the mid-range configuration."""

    kind: Literal["grid_poses"]
    name: Name = "grid_poses"
    lower: Vector3 = Field(default_factory=lambda: [0.2, -0.3, 0.2], description="m; box corner")
    upper: Vector3 = Field(default_factory=lambda: [0.5, 0.3, 0.6], description="m; box corner")
    steps: int = Field(4, ge=2, le=100, description="grid points per axis")


class GridPoses(RandomPoses):
    """Grid poses: built here, run, verified and summarised as random poses are."""

    kind = "grid_poses"
    Spec = GridPosesSpec
    title = "Grid of positions (plugin task kind)"

    def size(self, spec: Any) -> int:
        return spec.steps**3

    def build(self, robot: Any, spec: Any, seed: int) -> TaskInstance:
        axes = [np.linspace(lo, hi, spec.steps) for lo, hi in zip(spec.lower, spec.upper)]
        points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        targets = np.tile(robot.fk(robot.neutral), (len(points), 1, 1))
        targets[:, :3, 3] = points
        seeds = np.tile(robot.neutral, (len(points), 1))
        return TaskInstance(spec.name, self.kind, targets, seed, seeds=seeds)
