"""Experiment configurations: TOML files validated with pydantic.

A config names robots, solvers (each with options; a list of values expands into a grid, each
point a named variant), tasks, a tolerance profile, a per-solve time budget, repetitions and a
seed. Any unknown key, wrong type, unknown robot, solver or option is reported as one
:class:`ConfigError` naming the key and the allowed values.

Example::

    name = "random_poses"
    robots = ["nero"]
    [[solvers]]
    name = "pinocchio_dls"
    options = { restarts = [0, 50] }      # two variants
    [[tasks]]
    kind = "random_poses"
    n = 1000
"""

from __future__ import annotations

import hashlib
import itertools
import sys
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from testbed.errors import ConfigError, SolverError
from testbed.verify import TOLERANCES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SolverSpec(_Strict):
    """One solver entry; list-valued options expand into a grid of variants."""

    name: str
    label: str | None = None
    options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _known_solver(cls, name: str) -> str:
        from solvers import registered

        if name not in registered():
            raise ValueError(f"unknown solver {name!r}; registered: {', '.join(registered())}")
        return name

    def variants(self) -> list[tuple[str, dict[str, Any]]]:
        """(variant name, options) for every grid point."""
        keys = list(self.options)
        grids = [v if isinstance(v, list) else [v] for v in self.options.values()]
        out = []
        base = self.label or self.name
        for values in itertools.product(*grids):
            opts = dict(zip(keys, values))
            varying = [f"{k}={v}" for k, v, g in zip(keys, values, grids) if len(g) > 1]
            out.append((f"{base}[{','.join(varying)}]" if varying else base, opts))
        return out


class RandomPosesTask(_Strict):
    """``n`` targets from q uniform within limits; initial guess by ``seed_policy``."""

    kind: Literal["random_poses"]
    name: str = "random_poses"
    n: int = Field(1000, gt=0)
    seed_policy: Literal["neutral", "random", "near"] = "neutral"
    sigma: float = Field(0.1, ge=0.0, description="noise (rad) of the 'near' policy")


class TrajectoryTask(_Strict):
    """A path of ``n`` poses solved in order, each from the previous answer.

    ``circle``: centre = tip position at ``start_q`` (or a seeded random q), orientation held,
    radius ``radius`` in the plane ``plane`` of the base frame. ``line``: from the start pose
    by ``displacement`` (m), orientation held. ``arc``: through ``points`` (three positions, m),
    orientation interpolated from ``start_rotation`` to ``end_rotation`` (row-major 3×3, or the
    start pose's), position and orientation on one trapezoidal velocity profile.
    ``initial_psi`` (S-R-S robots): the first seed is the closed-form solution at the first
    target with that arm angle, on ``initial_branch`` (s2, s4, s6) or the branch of ``start_q``.
    ``joints``: the FK of the piecewise-linear joint path through ``waypoints`` sampled at
    ``max_step`` (a continuous solution exists by construction; ``n`` is not used).
    ``random_joints``: the same through ``waypoint_count`` random in-limit configurations.
    ``robots`` limits the task to some of the config's robots (joint values are per robot).
    """

    kind: Literal["trajectory"]
    name: str = "trajectory"
    path: Literal["circle", "line", "arc", "joints", "random_joints"]
    robots: list[str] | None = Field(None, description="robots the task is for (default: all)")
    n: int = Field(200, gt=1)
    start_q: list[float] | None = None
    radius: float = Field(0.05, gt=0.0)
    plane: Literal["xy", "yz", "xz"] = "yz"
    displacement: list[float] = Field(default_factory=lambda: [0.0, 0.1, 0.0])
    points: list[list[float]] | None = None
    start_rotation: list[list[float]] | None = None
    end_rotation: list[list[float]] | None = None
    acceleration_fraction: float = Field(0.25, gt=0.0, le=0.5)
    initial_psi: float | None = None
    initial_branch: list[Literal[-1, 1]] | None = None
    jump_threshold: float = Field(0.1, gt=0.0, description="rad; larger steps are counted")
    waypoints: list[list[float]] | None = Field(
        None, description="path 'joints': configurations (rad) the joint path goes through; "
        "the first is the start")
    waypoint_count: int = Field(3, ge=2, le=1000, description="path 'random_joints': random "
                                "in-limit configurations the joint path goes through")
    margin: float = Field(0.05, ge=0.0, description="path 'random_joints': rad kept from limits")
    max_step: float = Field(0.002, gt=0.0, le=1.0, description="paths 'joints' and "
                            "'random_joints': largest joint move (rad) between samples")

    @model_validator(mode="after")
    def _arc_needs_points(self) -> TrajectoryTask:
        if self.path == "arc" and (self.points is None or len(self.points) != 3):
            raise ValueError("path 'arc' needs points = three [x, y, z] positions")
        if self.path == "joints" and (self.waypoints is None or len(self.waypoints) < 2):
            raise ValueError("path 'joints' needs waypoints = at least two configurations")
        if self.initial_branch is not None and len(self.initial_branch) != 3:
            raise ValueError("initial_branch needs three signs [s2, s4, s6]")
        return self


class SelfMotionTask(_Strict):
    """For ``n`` random reachable targets, a sweep of ``n_psi`` arm angles over (−π, π]."""

    kind: Literal["self_motion"]
    name: str = "self_motion"
    n: int = Field(5, gt=0)
    n_psi: int = Field(721, gt=1)


Task = Annotated[RandomPosesTask | TrajectoryTask | SelfMotionTask, Field(discriminator="kind")]


class ExperimentConfig(_Strict):
    """A whole experiment."""

    name: str
    description: str = ""
    robots: list[str]
    solvers: list[SolverSpec]
    tasks: list[Task]
    tolerance: str = "default"
    time_budget: float = Field(0.05, gt=0.0, description="s; failures are charged this")
    repetitions: int = Field(1, gt=0)
    seed: int = 0
    baseline: str | None = None

    @field_validator("robots")
    @classmethod
    def _known_robots(cls, robots: list[str]) -> list[str]:
        from testbed.robots import robot_names

        for name in robots:
            if name not in robot_names() and not Path(name).is_file():
                raise ValueError(f"unknown robot {name!r}; built-in: {', '.join(robot_names())}")
        return robots

    @field_validator("tolerance")
    @classmethod
    def _known_tolerance(cls, name: str) -> str:
        if name not in TOLERANCES:
            raise ValueError(f"unknown tolerance profile {name!r}; known: {', '.join(TOLERANCES)}")
        return name

    @model_validator(mode="after")
    def _options_and_baseline(self) -> ExperimentConfig:
        from solvers.registry import _load, solver_class

        for i, spec in enumerate(self.solvers):
            if _load(spec.name)[0] is None:
                continue  # unavailable here: the runner records it, options cannot be checked
            cls = solver_class(spec.name)
            for _, options in spec.variants():
                try:
                    cls.parse_options(**options)
                except SolverError as exc:
                    raise ValueError(f"solvers[{i}].options: {exc}") from None
        names = [v for s in self.solvers for v, _ in s.variants()]
        if len(set(names)) != len(names):
            raise ValueError(f"variant names are not unique: {names}; give solvers a label")
        if self.baseline is not None and self.baseline not in names:
            raise ValueError(f"baseline {self.baseline!r} is not a variant; variants: {names}")
        return self

    def variants(self) -> list[tuple[str, str, dict[str, Any]]]:
        """(variant name, solver name, options) of every solver variant."""
        return [(v, s.name, o) for s in self.solvers for v, o in s.variants()]


def _describe(error: ValidationError) -> str:
    lines = []
    tags = {"random_poses", "trajectory", "self_motion"}
    for item in error.errors():
        key = ""
        for part in item["loc"]:
            if isinstance(part, int):
                key += f"[{part}]"
            elif part not in tags:
                key += f".{part}" if key else str(part)
        key = key or "(top level)"
        message = item["msg"].removeprefix("Value error, ")
        if item["type"] == "extra_forbidden":
            message = "unknown key"
        elif item["type"] == "literal_error" and "expected" in item.get("ctx", {}):
            message = f"expected one of {item['ctx']['expected']}"
        lines.append(f"config key '{key}': {message}")
    return "; ".join(lines)


def load_config(path: str | Path) -> tuple[ExperimentConfig, str, str]:
    """Read and validate a TOML config. Returns (config, raw text, sha256 of the text)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    try:
        config = ExperimentConfig.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {_describe(exc)}") from None
    return config, text, hashlib.sha256(text.encode()).hexdigest()
