"""Experiment configurations: TOML files validated with pydantic.

A config names robots, solvers (each with options; a list of values expands into a grid, each
point a named variant), tasks, a tolerance profile, a per-solve time budget, repetitions and a
seed. Any unknown key, wrong type, unknown robot, solver or option is reported as one
:class:`ConfigError` naming the key and the allowed values.

Validation is strict and bounded, so that a run that starts also ends:

* types are exact (``repetitions = true`` or ``n = 1e3`` are not integers, ``"0.1"`` is not a
  number) and every float is finite;
* counts are bounded: ``n`` ≤ :data:`MAX_TARGETS` per task (trajectories ≥ 2 poses),
  self-motion ``n`` × ``n_psi`` ≤ :data:`MAX_TARGETS`, ``repetitions`` ≤ 1000, at most
  :data:`MAX_VARIANTS` solver variants; ``0 ≤ seed < 2**63``;
* ``robots``, ``solvers`` and ``tasks`` are non-empty and without duplicates; the experiment's,
  tasks' and labels' names are file-name safe (letters, digits, ``._-``, ≤ 100 characters);
* trajectory shapes: ``displacement`` a 3-vector, ``points`` three 3-vectors not on one line,
  ``start_rotation`` / ``end_rotation`` 3×3 rotations (orthonormal to 1e-9, det +1, as
  :mod:`testbed.poses`), ``initial_branch`` three signs; a key that only another path uses is
  refused;
* against each robot (:func:`validate_for_robots`, run by :func:`load_config`): ``start_q``
  has the robot's joint count and lies within its limits; ``initial_psi`` needs an S-R-S robot
  and a first point within reach at that arm angle; on an S-R-S robot the first point of every
  trajectory must have a feasible arm angle on some branch (checked analytically; other robots
  are not checked, an unreachable point is then a normal result of the run).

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

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from testbed.errors import ConfigError, SolverError, TestbedError
from testbed.verify import TOLERANCES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


MAX_TARGETS = 1_000_000
"""Largest number of targets (poses) of one task, and of ψ samples × targets of a sweep."""
MAX_VARIANTS = 1000
"""Largest number of solver variants of one config."""
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$"
"""Experiment, task and label names: safe as file names (they name result files)."""

Name = Annotated[str, Field(pattern=NAME_PATTERN)]
Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Matrix3 = Annotated[list[Vector3], Field(min_length=3, max_length=3)]
Count = Annotated[int, Field(ge=1, le=MAX_TARGETS)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class SolverSpec(_Strict):
    """One solver entry; list-valued options expand into a grid of variants."""

    name: str
    label: Name | None = None
    options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _known_solver(cls, name: str) -> str:
        from solvers import registered

        if name not in registered():
            raise ValueError(f"unknown solver {name!r}; registered: {', '.join(registered())}")
        return name

    @field_validator("options")
    @classmethod
    def _valid_options(cls, options: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        from solvers.registry import _load

        name = info.data.get("name")
        if name is None:
            return options
        solver = _load(name)[0]
        sizes = [len(v) if isinstance(v, list) else 1 for v in options.values()]
        if int(np.prod(sizes)) > MAX_VARIANTS:
            raise ValueError(f"{int(np.prod(sizes))} variants exceed {MAX_VARIANTS}")
        if solver is None:
            return options  # unavailable here: the runner records it, options cannot be checked
        grids = [v if isinstance(v, list) else [v] for v in options.values()]
        for values in itertools.product(*grids):
            try:
                solver.parse_options(**dict(zip(options, values)))
            except SolverError as exc:
                raise ValueError(str(exc)) from None
        return options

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
    name: Name = "random_poses"
    n: Count = 1000
    seed_policy: Literal["neutral", "random", "near"] = "neutral"
    sigma: float = Field(0.1, ge=0.0, le=10.0, description="noise (rad) of the 'near' policy")


PATH_KEYS = {"circle": {"radius", "plane"}, "line": {"displacement"},
             "arc": {"points", "start_rotation", "end_rotation"}}
"""Keys of a trajectory task that only one path uses."""


class TrajectoryTask(_Strict):
    """A path of ``n`` poses solved in order, each from the previous answer.

    ``circle``: centre = tip position at ``start_q`` (or a seeded random q), orientation held,
    radius ``radius`` in the plane ``plane`` of the base frame. ``line``: from the start pose
    by ``displacement`` (m), orientation held. ``arc``: through ``points`` (three positions, m),
    orientation interpolated from ``start_rotation`` to ``end_rotation`` (row-major 3×3, or the
    start pose's), position and orientation on one trapezoidal velocity profile.
    ``initial_psi`` (S-R-S robots): the first seed is the closed-form solution at the first
    target with that arm angle, on ``initial_branch`` (s2, s4, s6) or the branch of ``start_q``.
    """

    kind: Literal["trajectory"]
    name: Name = "trajectory"
    path: Literal["circle", "line", "arc"]
    n: Annotated[int, Field(ge=2, le=MAX_TARGETS)] = 200
    start_q: list[float] | None = Field(None, min_length=1, max_length=64)
    radius: float = Field(0.05, gt=0.0, le=100.0)
    plane: Literal["xy", "yz", "xz"] = "yz"
    displacement: Vector3 = Field(default_factory=lambda: [0.0, 0.1, 0.0])
    points: Annotated[list[Vector3], Field(min_length=3, max_length=3)] | None = None
    start_rotation: Matrix3 | None = None
    end_rotation: Matrix3 | None = None
    acceleration_fraction: float = Field(0.25, gt=0.0, le=0.5)
    initial_psi: float | None = None
    initial_branch: Annotated[list[Literal[-1, 1]], Field(min_length=3, max_length=3)] | None \
        = None
    jump_threshold: float = Field(0.1, gt=0.0, description="rad; larger steps are counted")

    @field_validator("start_rotation", "end_rotation")
    @classmethod
    def _is_rotation(cls, rows: list[list[float]] | None) -> list[list[float]] | None:
        if rows is not None:
            from testbed.poses import check_pose, make_pose

            try:
                check_pose(make_pose(rows), "rotation")
            except TestbedError as exc:
                raise ValueError(str(exc).removeprefix("rotation: rotation block is ")
                                 .removeprefix("rotation: ")) from None
        return rows

    @model_validator(mode="after")
    def _path_keys(self) -> TrajectoryTask:
        if self.path == "arc":
            if self.points is None:
                raise ValueError("path 'arc' needs points = three [x, y, z] positions")
            p0, pm, p1 = (np.asarray(p) for p in self.points)
            normal = np.cross(pm - p0, p1 - p0)
            if not np.linalg.norm(normal) > 1e-9 * max(1.0, np.abs(self.points).max()) ** 2:
                raise ValueError("points: the three arc points are on one line (or equal)")
        for path, keys in PATH_KEYS.items():
            if path != self.path and keys & self.model_fields_set:
                used = ", ".join(sorted(keys & self.model_fields_set))
                raise ValueError(f"{used}: only used by path '{path}', not '{self.path}'")
        return self


class SelfMotionTask(_Strict):
    """For ``n`` random reachable targets, a sweep of ``n_psi`` arm angles over (−π, π]."""

    kind: Literal["self_motion"]
    name: Name = "self_motion"
    n: Count = 5
    n_psi: Annotated[int, Field(ge=2, le=MAX_TARGETS)] = 721

    @model_validator(mode="after")
    def _bounded(self) -> SelfMotionTask:
        if self.n * self.n_psi > MAX_TARGETS:
            raise ValueError(f"n × n_psi = {self.n * self.n_psi} exceeds {MAX_TARGETS} sweep "
                             "points")
        return self


Task = Annotated[RandomPosesTask | TrajectoryTask | SelfMotionTask, Field(discriminator="kind")]


class ExperimentConfig(_Strict):
    """A whole experiment."""

    name: Name
    description: str = ""
    robots: list[str] = Field(min_length=1)
    solvers: list[SolverSpec] = Field(min_length=1)
    tasks: list[Task] = Field(min_length=1)
    tolerance: str = "default"
    time_budget: float = Field(0.05, gt=0.0, le=3600.0,
                               description="s; failures are charged this")
    repetitions: int = Field(1, ge=1, le=1000)
    seed: int = Field(0, ge=0, le=2**63 - 1)
    baseline: str | None = None

    @field_validator("robots")
    @classmethod
    def _known_robots(cls, robots: list[str]) -> list[str]:
        from testbed.robots import robot_names

        for name in robots:
            if name not in robot_names() and not _is_file(name):
                shown = name if len(name) <= 60 else name[:57] + "..."
                raise ValueError(f"unknown robot {shown!r} (not a built-in name nor a URDF "
                                 f"file); built-in: {', '.join(robot_names())}")
        if len(set(robots)) != len(robots):
            raise ValueError(f"robots are listed twice: {robots}")
        return robots

    @field_validator("tolerance")
    @classmethod
    def _known_tolerance(cls, name: str) -> str:
        if name not in TOLERANCES:
            raise ValueError(f"unknown tolerance profile {name!r}; known: {', '.join(TOLERANCES)}")
        return name

    @field_validator("solvers")
    @classmethod
    def _unique_variants(cls, specs: list[SolverSpec]) -> list[SolverSpec]:
        names = [v for s in specs for v, _ in s.variants()]
        if len(names) > MAX_VARIANTS:
            raise ValueError(f"{len(names)} variants exceed {MAX_VARIANTS}")
        if len(set(names)) != len(names):
            raise ValueError(f"variant names are not unique: {names}; give solvers a label")
        return specs

    @field_validator("tasks")
    @classmethod
    def _unique_tasks(cls, tasks: list[Any]) -> list[Any]:
        names = [t.name for t in tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"task names are not unique: {names}; give tasks a name")
        return tasks

    @field_validator("baseline")
    @classmethod
    def _baseline_is_a_variant(cls, baseline: str | None, info: ValidationInfo) -> str | None:
        specs = info.data.get("solvers")
        if baseline is None or specs is None:
            return baseline
        names = [v for s in specs for v, _ in s.variants()]
        if baseline not in names:
            raise ValueError(f"baseline {baseline!r} is not a variant; variants: {names}")
        return baseline

    def variants(self) -> list[tuple[str, str, dict[str, Any]]]:
        """(variant name, solver name, options) of every solver variant."""
        return [(v, s.name, o) for s in self.solvers for v, o in s.variants()]


def _is_file(name: str) -> bool:
    """Whether ``name`` is an existing file (False for names no file system accepts)."""
    try:
        return Path(name).is_file()
    except (OSError, ValueError):
        return False


def _describe(error: ValidationError) -> str:
    lines = []
    tags = {"random_poses", "trajectory", "self_motion"}
    for item in error.errors():
        key = ""
        for part in item["loc"]:
            if isinstance(part, int):
                key += f"[{part}]"
            elif part not in tags and not str(part).startswith(("list[", "function-")):
                key += f".{part}" if key else str(part)
        key = key or "(top level)"
        message = item["msg"].removeprefix("Value error, ")
        if item["type"] == "extra_forbidden":
            message = "unknown key"
        elif item["type"] == "literal_error" and "expected" in item.get("ctx", {}):
            message = f"expected one of {item['ctx']['expected']}"
        elif item["type"] == "string_pattern_mismatch":
            message = "expected a name of letters, digits and ._- (at most 100 characters)"
        given = item.get("input")
        if item["type"] not in ("extra_forbidden", "value_error") and \
                isinstance(given, (bool, int, float, str)):
            shown = repr(given) if len(repr(given)) <= 40 else repr(given)[:37] + "..."
            message += f" (got {shown})"
        lines.append(f"config key '{key}': {message}")
    return "; ".join(lines).replace("\n", " ")


def _first_pose(robot: Any, task: TrajectoryTask, seed: int) -> tuple[Any, Any]:
    """(start configuration, first target) of a trajectory task as the runner builds them."""
    from testbed.runner import build_task

    inst = build_task(robot, task.model_copy(update={"n": 2, "initial_psi": None}), seed)
    return inst.start, inst.targets[0]


def validate_for_robots(config: ExperimentConfig) -> None:
    """The checks of a config against each of its robots (module docstring); raises
    :class:`ConfigError` naming the key."""
    import solvers
    from testbed.robots import load_robot

    for r, robot_name in enumerate(config.robots):
        try:
            robot = load_robot(robot_name)
        except TestbedError as exc:
            raise ConfigError(f"config key 'robots[{r}]': {exc}") from None
        helper = None
        for t, task in enumerate(config.tasks):
            if not isinstance(task, TrajectoryTask):
                continue
            key = f"config key 'tasks[{t}]"
            if task.start_q is not None:
                q = np.asarray(task.start_q)
                if q.shape != (robot.nq,):
                    raise ConfigError(f"{key}.start_q': robot {robot.name} has {robot.nq} joints, "
                                      f"got {q.size} values")
                outside = np.flatnonzero((q < robot.lower) | (q > robot.upper))
                if outside.size:
                    j = int(outside[0])
                    raise ConfigError(f"{key}.start_q[{j}]': {q[j]:g} is beyond joint {j + 1}'s "
                                      f"limits [{robot.lower[j]:.4g}, {robot.upper[j]:.4g}] of "
                                      f"{robot.name}")
            if helper is None:
                try:
                    helper = solvers.make("arm_angle", robot)
                except TestbedError as exc:
                    helper = exc
            if isinstance(helper, TestbedError):
                if task.initial_psi is not None:
                    raise ConfigError(f"{key}.initial_psi': needs an S-R-S robot; {helper}")
                continue
            try:
                start, first = _first_pose(robot, task, config.seed)
            except TestbedError as exc:
                raise ConfigError(f"{key}': {exc}") from None
            feasible = helper.feasible_intervals(first)
            if not any(feasible.values()):
                why = "out of reach" if not feasible else "beyond the joint limits on every branch"
                raise ConfigError(f"{key}': the first point of trajectory '{task.name}' is {why} "
                                  f"of {robot.name} (position {np.round(first[:3, 3], 4).tolist()}"
                                  " m)")
            if task.initial_psi is not None:
                branch = tuple(task.initial_branch) if task.initial_branch else \
                    helper.branch_of(start)
                if not dict(helper.branches(first, task.initial_psi, labels=True)).get(branch) \
                        is not None:
                    raise ConfigError(f"{key}.initial_psi': no closed-form solution of the first "
                                      f"point on branch {branch} at ψ = {task.initial_psi:g}")


def load_config(path: str | Path, check_robots: bool = True
                ) -> tuple[ExperimentConfig, str, str]:
    """Read and validate a TOML config (with :func:`validate_for_robots` unless
    ``check_robots`` is False). Returns (config, raw text, sha256 of the text)."""
    try:
        path = Path(path)
        data = path.read_bytes()
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ConfigError(f"cannot read config {str(path)[:200]}: {reason}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {data[exc.start]:#04x} at offset "
                          f"{exc.start})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    try:
        config = ExperimentConfig.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {_describe(exc)}") from None
    if check_robots:
        try:
            validate_for_robots(config)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    return config, text, hashlib.sha256(data).hexdigest()
