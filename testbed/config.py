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
  (at most 1e6 rad), ``start_q`` and ``waypoints`` within its limits (continuous joints take
  any angle; ``beyond_limits = true`` lets a path's waypoints leave them on purpose); a
  ``random_joints`` path has at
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
import re
import sys
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from testbed.errors import ConfigError, SolverError, TestbedError
from testbed.files import check_input_file, read_bounded
from testbed.tasks import RandomPosesSpec, SelfMotionSpec, TrajectorySpec, task_kind, task_kinds
from testbed.tasks.base import MAX_TARGETS, Name, Strict
from testbed.verify import TOLERANCES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


MAX_VARIANTS = 1000
"""Largest number of solver variants of one config."""
MAX_CONFIG_BYTES = 16 << 20
"""Largest config file read (10 000 joint waypoints of 64 values fit in 13 MB)."""
MAX_URDF_BYTES = 64 << 20
"""Largest URDF file a config may name (vendor files are below 1 MB; meshes are separate)."""
MAX_NESTING = 32
"""Deepest nesting of arrays and tables a config may have (real configs use at most 4)."""
_Strict = Strict


class SolverSpec(_Strict):
    """One solver entry; list-valued options expand into a grid of variants."""

    name: str = Field(description="registered solver (`ik-testbed list`)")
    label: Name | None = Field(None, description="variant name instead of the solver's")
    options: dict[str, Any] = Field(default_factory=dict, description="the solver's options; "
                                    "a list of values expands into one variant per value")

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


class RobotSpec(_Strict):
    """A robot given as a table: a URDF file (or a built-in robot) with the chain's links, a
    name and the S-R-S tolerance."""

    urdf: str | None = Field(None, description="URDF file, relative to the config file's "
                             "folder (or absolute)")
    builtin: str | None = Field(None, description="instead of urdf: a built-in robot whose "
                                "links are changed")
    name: Name | None = Field(None, description="robot id in the run's tables (default: the "
                              "built-in name or the file's stem, told apart automatically)")
    base: str | None = Field(None, description="base link (default: the file's root link)")
    tip: str | None = Field(None, description="tip link (default: the file's only leaf link)")
    axis_tolerance: float | None = Field(
        None, gt=0.0, le=0.1, description="m and rad; S-R-S tolerance of this robot, given "
        "to every solver with an axis_tolerance option (arm_angle and its baselines) unless "
        "the solver entry sets it, and used for the reachability of trajectory targets")

    @model_validator(mode="after")
    def _one_source(self) -> RobotSpec:
        if (self.urdf is None) == (self.builtin is None):
            raise ValueError("give exactly one of urdf (a file) or builtin (a built-in name)")
        return self


RobotEntry = Annotated[str | RobotSpec, Field(union_mode="left_to_right")]


def robot_refs(robots: list[str | RobotSpec], config_dir: Path | None = None,
               check_files: bool = True) -> list[Any]:
    """The :class:`~testbed.robots.identity.RobotRef` of every robot entry, ids unique
    (:func:`testbed.robots.identity.assign_ids`); relative URDF paths are resolved against
    ``config_dir`` (default: the working directory), and (``check_files``) must be files.
    :class:`ConfigError` (a ValueError, so validators report it) naming the entry
    otherwise."""
    from testbed.robots import robot_names
    from testbed.robots.identity import RobotIdentityError, assign_ids, make_ref

    refs = []
    for i, entry in enumerate(robots):
        spec = RobotSpec(builtin=entry) if isinstance(entry, str) and entry in robot_names() \
            else RobotSpec(urdf=entry) if isinstance(entry, str) else entry
        shown = entry if isinstance(entry, str) else (spec.urdf or spec.builtin)
        path = None
        if spec.urdf is not None:
            path = Path(spec.urdf).expanduser()
            if not path.is_absolute() and config_dir is not None:
                path = config_dir / path
            if check_files and _is_file(str(path)):
                try:
                    check_input_file(path, MAX_URDF_BYTES, "URDF file")
                except ConfigError as exc:
                    raise ConfigError(f"[{i}]: {exc}") from None
            if check_files and not _is_file(str(path)):
                short = shown if len(shown) <= 60 else shown[:57] + "..."
                where = f"; paths are relative to the config's folder {config_dir}" \
                    if config_dir is not None and not Path(spec.urdf).is_absolute() else ""
                raise ConfigError(f"[{i}]: unknown robot {short!r}: not a built-in name nor a "
                                 f"URDF file{where}; built-in: {', '.join(robot_names())}")
        try:
            refs.append(make_ref(i, shown, builtin=spec.builtin, urdf=path, name=spec.name,
                                 base=spec.base, tip=spec.tip,
                                 axis_tolerance=spec.axis_tolerance))
        except TestbedError as exc:
            raise ConfigError(f"[{i}]: {exc}") from None
    try:
        return assign_ids(refs)
    except RobotIdentityError as exc:
        raise ConfigError(str(exc)) from None


RandomPosesTask = RandomPosesSpec
TrajectoryTask = TrajectorySpec
SelfMotionTask = SelfMotionSpec


def _task_union() -> Any:
    """The discriminated union of every task kind's ``Spec`` (built-in and plugins)."""
    from typing import Union

    specs = tuple(kind.Spec for kind in task_kinds().values())
    return Annotated[Union[specs], Field(discriminator="kind")]  # noqa: UP007


Task = _task_union()


class ExperimentConfig(_Strict):
    """A whole experiment."""

    name: Name = Field(description="experiment name (default output results/<name>)")
    description: str = Field("", description="free text, printed in the report")
    robots: list[RobotEntry] = Field(
        min_length=1, description="built-in robot names, URDF paths (relative to the config "
        "file) or tables `{ urdf, builtin, name, base, tip, axis_tolerance }` (below)")
    solvers: list[SolverSpec] = Field(min_length=1, description="`[[solvers]]` tables")
    tasks: list[Task] = Field(min_length=1, description="`[[tasks]]` tables, by `kind`")
    tolerance: str = Field("default", description="verification profile: default (1e-5 m, "
                           "1e-4 rad), trac_ik (twist 1e-5), loose (5e-3 m, 0.05 rad)")
    time_budget: float = Field(0.05, gt=0.0, le=3600.0,
                               description="s per solve: every solver that accepts a budget "
                               "gets it as a deadline; a solve not verified within it is "
                               "charged this in the shifted geometric mean")
    repetitions: int = Field(1, ge=1, le=1000, description="times every task is run")
    resample: bool = Field(False, description="repetitions draw new targets (True) or time "
                           "the same targets again (False)")
    timing: list[Literal["blocked", "interleaved"]] = Field(
        default_factory=lambda: ["blocked"], min_length=1, max_length=2,
        description="timing modes: blocked (a variant's solves back to back, warm) and/or "
        "interleaved (variants take turns per target: the cache-cold latency a planner sees)")
    chunk_size: int | None = Field(None, ge=1, le=MAX_TARGETS, description="targets per "
                                   "shard (the unit of work that is saved, resumed and "
                                   "distributed); unset: each solver's default, about 2 s "
                                   "of solves per shard (testbed.plan.default_chunk_size)")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="base seed of every task's targets")
    baseline: str | None = Field(None, description="variant the speed ratios divide by")

    @field_validator("timing")
    @classmethod
    def _unique_modes(cls, modes: list[str]) -> list[str]:
        if len(set(modes)) != len(modes):
            raise ValueError(f"timing modes are listed twice: {modes}")
        return modes

    @field_validator("robots")
    @classmethod
    def _known_robots(cls, robots: list[str | RobotSpec], info: ValidationInfo
                      ) -> list[str | RobotSpec]:
        """Every entry a built-in name or an existing file, the ids unique; relative paths
        become absolute (resolved against ``context["config_dir"]``, default the working
        directory), so the config means the same robots from any directory."""
        context = info.context or {}
        if context.get("remote"):
            return robots  # a worker: the robots' files travel with the shards
        config_dir = context.get("config_dir")
        refs = robot_refs(robots, config_dir)
        out: list[str | RobotSpec] = []
        for entry, ref in zip(robots, refs):
            if ref.builtin is not None and isinstance(entry, str):
                out.append(entry)
            elif isinstance(entry, str):
                out.append(ref.path)
            else:
                out.append(entry if entry.urdf is None else
                           entry.model_copy(update={"urdf": ref.path}))
        return out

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
        """A task's ``robots`` name robots of the config (by id, built-in name or path,
        relative to the config file) and become their ids; task names are unique per robot."""
        robots = info.data.get("robots")
        refs = robot_refs(robots, check_files=False) if robots else []
        config_dir = (info.context or {}).get("config_dir")
        out = []
        for t, task in enumerate(tasks):
            given = getattr(task, "robots", None)
            if given and refs:
                ids = []
                for name in given:
                    found = [r.id for r in refs if name in (r.id, r.entry, r.builtin)
                             or _same_file(name, r.path, config_dir)]
                    if not found:
                        raise ValueError(f"[{t}].robots: {name!r} is not one of the config's "
                                         f"robots (ids: {', '.join(r.id for r in refs)})")
                    ids += [i for i in found if i not in ids]
                task = task.model_copy(update={"robots": ids})
            out.append(task)
        for robot in [r.id for r in refs] or [None]:
            names = [t.name for t in out if robot is None or not getattr(t, "robots", None)
                     or robot in t.robots]
            if len(set(names)) != len(names):
                twice = sorted({n for n in names if names.count(n) > 1})
                where = f" of robot {robot!r}" if robot is not None else ""
                raise ValueError(f"task names{where} are not unique: {twice} appear twice; "
                                 "give tasks a name")
        return out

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

    def robot_refs(self) -> list[Any]:
        """Every robot as a :class:`~testbed.robots.identity.RobotRef` with its unique id."""
        return robot_refs(self.robots, check_files=False)

    def robot_ids(self) -> list[str]:
        """The robots' unique ids, in config order."""
        return [r.id for r in self.robot_refs()]

    def task_robots(self, task: Any) -> list[str]:
        """Ids of the robots ``task`` runs on (its ``robots``, given as ids or as the
        config's entries; default all)."""
        refs = self.robot_refs()
        if not getattr(task, "robots", None):
            return [r.id for r in refs]
        return [r.id for r in refs if r.id in task.robots or r.entry in task.robots
                or r.path in task.robots]


def _same_file(name: str, path: str, config_dir: Path | None) -> bool:
    """Whether ``name`` (a path, relative to ``config_dir``) is the file ``path``."""
    try:
        given = Path(name).expanduser()
        if not given.is_absolute() and config_dir is not None:
            given = config_dir / given
        return given.resolve() == Path(path)
    except (OSError, ValueError):
        return False


def _is_file(name: str) -> bool:
    """Whether ``name`` is an existing file (False for names no file system accepts)."""
    try:
        return Path(name).is_file()
    except (OSError, ValueError):
        return False


def _describe(error: ValidationError) -> str:
    lines = []
    tags = set(task_kinds())
    items = error.errors()
    for item in items:
        loc = item["loc"]
        if loc and loc[-1] == "str" and any(other["loc"][:len(loc) - 1] == loc[:-1]
                                            and other["loc"] != loc for other in items):
            continue  # a table entry's errors say more than "not a string" does
        key = ""
        for part in loc:
            if isinstance(part, int):
                key += f"[{part}]"
            elif part not in tags and not str(part).startswith(("list[", "function-")):
                key += f".{part}" if key else str(part)
        key = key or "(top level)"
        message = item["msg"].removeprefix("Value error, ")
        entry = re.match(r"^(\[\d+\][\w.]*): ", message)  # an entry of a list: robots[1]
        if entry:
            key += entry.group(1)
            message = message[entry.end():]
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


def with_links(config: ExperimentConfig, robot: str, base: str | None, tip: str | None
               ) -> ExperimentConfig:
    """``config`` with the chain of ``robot`` (an id or entry of the config) cut at ``base`` /
    ``tip`` instead (the CLI's ``run --robot R --base B --tip T``); the robot keeps its id.
    ConfigError when the config has no such robot."""
    refs = config.robot_refs()
    match = [r for r in refs if robot in (r.id, r.entry, r.builtin, r.path)]
    if not match:
        raise ConfigError(f"--robot {robot[:60]!r}: not a robot of the config; its robots: "
                          f"{', '.join(r.id for r in refs)}")
    ref = match[0]
    entries = list(config.robots)
    old = entries[ref.index]
    given = old if isinstance(old, RobotSpec) else RobotSpec(
        builtin=ref.builtin, urdf=None if ref.builtin else ref.path)
    entries[ref.index] = given.model_copy(update={"name": ref.id, "base": base or given.base,
                                                  "tip": tip or given.tip})
    return config.model_copy(update={"robots": entries})


def validate_for_robots(config: ExperimentConfig) -> None:
    """The checks of a config against each of its robots (module docstring); raises
    :class:`ConfigError` naming the key."""
    from testbed.robots.identity import load_ref

    for ref in config.robot_refs():
        try:
            robot = load_ref(ref)
        except TestbedError as exc:
            raise ConfigError(f"config key 'robots[{ref.index}]': {exc}") from None
        for t, task in enumerate(config.tasks):
            if ref.id not in config.task_robots(task):
                continue
            task_kind(task.kind).validate_for_robot(robot, task, f"config key 'tasks[{t}]",
                                                    config.seed)


def toml_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` outside strings and comments in TOML ``text`` (a
    table header counts its dotted keys), found without parsing (the parser recurses)."""
    depth = deepest = 0
    i, n = 0, len(text)
    line_start = True
    while i < n:
        ch = text[i]
        if ch in "\"'":
            quote = text[i:i + 3] if text[i:i + 3] in ('"""', "'''") else ch
            i += len(quote)
            while i < n and text[i:i + len(quote)] != quote:
                if text[i] == "\\" and quote[0] == '"':
                    i += 1
                elif text[i] == "\n" and len(quote) == 1:
                    break  # an unterminated single-line string: the parser says so
                i += 1
            i += len(quote)
            line_start = False
            continue
        if ch == "#":
            while i < n and text[i] != "\n":
                i += 1
            continue
        if ch == "\n":
            line_start = True
        elif ch in "[{":
            if line_start and depth == 0 and ch == "[":  # a table header: its dotted keys
                end = text.find("\n", i)
                header = text[i:end if end >= 0 else n]
                deepest = max(deepest, header.count(".") + 1)
                i = end if end >= 0 else n
                continue
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth = max(depth - 1, 0)
        elif not ch.isspace():
            line_start = False
        if ch == "=":
            line_start = False
        i += 1
    return deepest


def load_config(path: str | Path, check_robots: bool = True
                ) -> tuple[ExperimentConfig, str, str]:
    """Read and validate a TOML config (with :func:`validate_for_robots` unless
    ``check_robots`` is False). Returns (config, raw text, sha256 of the text). The file is
    bounded before it is read (:func:`read_bounded`: a regular file of at most
    :data:`MAX_CONFIG_BYTES`, nested at most :data:`MAX_NESTING` deep)."""
    path = Path(path)
    data = read_bounded(path, MAX_CONFIG_BYTES, "config")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {data[exc.start]:#04x} at offset "
                          f"{exc.start})") from None
    depth = toml_depth(text)
    if depth > MAX_NESTING:
        raise ConfigError(f"{path}: arrays or tables nested {depth} deep, more than the "
                          f"{MAX_NESTING} a config may have")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ConfigError(f"{path}: nested too deeply to read (at most {MAX_NESTING} levels)") \
            from None
    try:
        config = ExperimentConfig.model_validate(
            raw, context={"config_dir": path.resolve().parent})
    except ValidationError as exc:
        raise ConfigError(f"{path}: {_describe(exc)}") from None
    if check_robots:
        try:
            validate_for_robots(config)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    return config, text, hashlib.sha256(data).hexdigest()
