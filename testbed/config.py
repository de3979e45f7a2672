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
  :mod:`testbed.poses`), ``initial_branch`` three signs, a ``joints`` path of at most
  :data:`MAX_TARGETS` samples; a key that only another path uses is refused (``PATH_KEYS``);
* against each robot (:func:`validate_for_robots`, run by :func:`load_config`): a task's
  ``robots`` are among the config's; ``start_q`` and ``waypoints`` have the robot's joint count
  (at most 1e6 rad), ``start_q`` within its limits (continuous joints take any angle;
  ``waypoints`` may leave them on purpose); a ``random_joints`` path has at
  most :data:`MAX_TARGETS` samples and its ``margin`` leaves every joint some range;
  ``initial_psi`` needs an S-R-S robot and a first point within reach at that arm angle; on an
  S-R-S robot the first point of every pose trajectory must have a feasible arm angle on some
  branch (checked analytically; other robots are not checked, an unreachable point is then a
  normal result of the run).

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


_POSE_PATHS = ("circle", "line", "arc")
PATH_KEYS: dict[str, tuple[str, ...]] = {
    "radius": ("circle",), "plane": ("circle",), "displacement": ("line",),
    "points": ("arc",), "start_rotation": ("arc",), "end_rotation": ("arc",),
    "acceleration_fraction": ("line", "arc"), "n": _POSE_PATHS, "start_q": _POSE_PATHS,
    "initial_psi": _POSE_PATHS, "initial_branch": _POSE_PATHS,
    "waypoints": ("joints",), "waypoint_count": ("random_joints",),
    "margin": ("random_joints",), "max_step": ("joints", "random_joints")}
"""The paths that use each key of a trajectory task that not every path uses (a key given
to another path is refused, not silently ignored)."""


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
    name: Name = "trajectory"
    path: Literal["circle", "line", "arc", "joints", "random_joints"]
    robots: list[str] | None = Field(None, min_length=1,
                                     description="robots the task is for (default: all)")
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
    waypoints: list[Annotated[list[float], Field(min_length=1, max_length=64)]] | None = Field(
        None, max_length=10_000, description="path 'joints': configurations (rad) the joint "
        "path goes through; the first is the start")
    waypoint_count: int = Field(3, ge=2, le=1000, description="path 'random_joints': random "
                                "in-limit configurations the joint path goes through")
    margin: float = Field(0.05, ge=0.0, le=10.0,
                          description="path 'random_joints': rad kept from limits")
    max_step: float = Field(0.002, gt=0.0, le=1.0, description="paths 'joints' and "
                            "'random_joints': largest joint move (rad) between samples")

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
        if self.path == "joints" and (self.waypoints is None or len(self.waypoints) < 2):
            raise ValueError("path 'joints' needs waypoints = at least two configurations")
        unused = sorted(k for k in self.model_fields_set
                        if self.path not in PATH_KEYS.get(k, (self.path,)))
        if unused:
            users = " / ".join(sorted(PATH_KEYS[unused[0]]))
            raise ValueError(f"{', '.join(unused)}: not used by path '{self.path}' (only by "
                             f"{users})")
        if self.path == "joints":
            length = sum(max(abs(a - b) for a, b in zip(p, q))
                         for p, q in zip(self.waypoints, self.waypoints[1:])
                         if len(p) == len(q))
            if length / self.max_step > MAX_TARGETS:
                raise ValueError(f"waypoints and max_step give {length / self.max_step:.3g} "
                                 f"samples, more than {MAX_TARGETS}")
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
    def _unique_tasks(cls, tasks: list[Any], info: ValidationInfo) -> list[Any]:
        for robot in info.data.get("robots") or [None]:
            names = [t.name for t in tasks if robot is None or not getattr(t, "robots", None)
                     or robot in t.robots]
            if len(set(names)) != len(names):
                twice = sorted({n for n in names if names.count(n) > 1})
                where = f" of robot {robot!r}" if robot is not None else ""
                raise ValueError(f"task names{where} are not unique: {twice} appear twice; "
                                 "give tasks a name")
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


def _check_joints(q: Any, robot: Any, key: str, within_limits: bool = True) -> None:
    """A configuration of ``robot`` given in a config: its joint count, at most 1e6 rad, and
    (``within_limits``) within its limits (a continuous joint takes any angle); ConfigError
    naming ``key`` otherwise."""
    from testbed.poses import MAX_JOINT_ABS

    arr = np.asarray(q, dtype=np.float64)
    if arr.shape != (robot.nq,):
        raise ConfigError(f"{key}': robot {robot.name} has {robot.nq} joints, got {arr.size} "
                          "values")
    huge = np.flatnonzero(np.abs(arr) > MAX_JOINT_ABS)
    if huge.size:
        raise ConfigError(f"{key}[{int(huge[0])}]': {arr[huge[0]]:g} is beyond ±"
                          f"{MAX_JOINT_ABS:g} rad")
    if not within_limits:
        return
    limited = ~np.asarray(robot.continuous, dtype=bool)
    outside = np.flatnonzero(limited & ((arr < robot.lower) | (arr > robot.upper)))
    if outside.size:
        j = int(outside[0])
        raise ConfigError(f"{key}[{j}]': {arr[j]:g} is beyond joint {j + 1}'s limits "
                          f"[{robot.lower[j]:.4g}, {robot.upper[j]:.4g}] of {robot.name}")


def validate_for_robots(config: ExperimentConfig) -> None:
    """The checks of a config against each of its robots (module docstring); raises
    :class:`ConfigError` naming the key."""
    import solvers
    from testbed.robots import load_robot

    for t, task in enumerate(config.tasks):
        for name in getattr(task, "robots", None) or []:
            if name not in config.robots:
                raise ConfigError(f"config key 'tasks[{t}].robots': {name!r} is not one of the "
                                  f"config's robots {config.robots}")
    for r, robot_name in enumerate(config.robots):
        try:
            robot = load_robot(robot_name)
        except TestbedError as exc:
            raise ConfigError(f"config key 'robots[{r}]': {exc}") from None
        helper = None
        for t, task in enumerate(config.tasks):
            if not isinstance(task, TrajectoryTask) or (task.robots and
                                                        robot_name not in task.robots):
                continue
            key = f"config key 'tasks[{t}]"
            if task.path == "joints":
                for w, point in enumerate(task.waypoints or []):  # may leave the limits
                    _check_joints(point, robot, f"{key}.waypoints[{w}]", within_limits=False)
                continue  # reachable by construction (the FK of in-limit configurations)
            if task.path == "random_joints":
                span = float(np.max(robot.upper - robot.lower))
                samples = (task.waypoint_count - 1) * span / task.max_step
                if samples > MAX_TARGETS:
                    raise ConfigError(f"{key}.max_step': up to {samples:.3g} samples on "
                                      f"{robot.name}, more than {MAX_TARGETS}")
                if not np.all(robot.upper - robot.lower > 2 * task.margin):
                    raise ConfigError(f"{key}.margin': {task.margin:g} rad leaves no range of "
                                      f"some joint of {robot.name}")
                continue
            if task.start_q is not None:
                _check_joints(task.start_q, robot, f"{key}.start_q")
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
