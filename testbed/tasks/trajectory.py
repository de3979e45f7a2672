"""Task kind ``trajectory``: a path of poses solved in order, each from the previous answer."""

from __future__ import annotations

import functools
import time
import warnings
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
import pandas as pd
from pydantic import Field, field_validator, model_validator

from testbed.errors import ConfigError, TestbedError
from testbed.metrics import joint_steps, verified_elbow_steps, verified_steps
from testbed.paths import arc_path, circle_path, joint_space_path, line_path, random_waypoints
from testbed.poses import wrap_angle
from testbed.robots import Robot
from testbed.targets import task_seed
from testbed.tasks.base import (
    MAX_TARGETS,
    Matrix3,
    Name,
    RunContext,
    TaskInstance,
    TaskKind,
    TaskSpec,
    Vector3,
    budget_kwargs,
    gc_paused,
    timed_call,
    verified_within_budget,
)
from testbed.tasks.common import (
    reachability_stats,
    result_columns,
    success_stats,
    time_stats,
)
from testbed.tasks.reachability import (
    UNREACHABLE,
    classify_generated,
    classify_poses,
    counts,
    first_unreachable,
    srs_solver,
)

_POSE_PATHS = ("circle", "line", "arc")
PATH_KEYS: dict[str, tuple[str, ...]] = {
    "radius": ("circle",), "plane": ("circle",), "displacement": ("line",),
    "points": ("arc",), "start_rotation": ("arc",), "end_rotation": ("arc",),
    "acceleration_fraction": ("line", "arc"), "n": _POSE_PATHS, "start_q": _POSE_PATHS,
    "initial_psi": _POSE_PATHS, "initial_branch": _POSE_PATHS,
    "waypoints": ("joints",), "waypoint_count": ("random_joints",),
    "margin": ("random_joints",), "max_step": ("joints", "random_joints"),
    "beyond_limits": ("joints",)}
"""The paths that use each key of a trajectory task that not every path uses (a key given
to another path is refused, not silently ignored)."""


class TrajectorySpec(TaskSpec):
    """A path of ``n`` poses solved in order, each from the previous answer.

    ``circle``: centre = tip position at ``start_q`` (or a seeded random q), orientation held,
    radius ``radius`` in the plane ``plane`` of the base frame. ``line``: from the start pose
    by ``displacement`` (m), orientation held. ``arc``: through ``points`` (three positions, m),
    orientation interpolated from ``start_rotation`` to ``end_rotation`` (row-major 3×3, or the
    start pose's), position and orientation on one trapezoidal velocity profile.
    ``initial_psi`` (S-R-S robots): the first seed is the closed-form solution at the first
    target with that arm angle, on ``initial_branch`` (s2, s4, s6) or the branch of ``start_q``.
    ``joints``: the FK of the piecewise-linear joint path through ``waypoints`` sampled at
    ``max_step`` (a continuous solution exists by construction; ``n`` is not used); waypoints
    must be within the joint limits unless ``beyond_limits = true``.
    ``random_joints``: the same through ``waypoint_count`` random in-limit configurations.
    ``robots`` limits the task to some of the config's robots (joint values are per robot).
    """

    kind: Literal["trajectory"]
    name: Name = "trajectory"
    path: Literal["circle", "line", "arc", "joints", "random_joints"] = Field(
        description="shape of the path")
    n: Annotated[int, Field(ge=2, le=MAX_TARGETS)] = Field(200, description="poses on the path")
    start_q: list[float] | None = Field(None, min_length=1, max_length=64,
                                        description="rad; start configuration (default: a "
                                        "seeded random q halfway to mid-range, away from "
                                        "singularities)")
    radius: float = Field(0.05, gt=0.0, le=100.0, description="m; circle radius")
    plane: Literal["xy", "yz", "xz"] = Field("yz", description="circle plane (base frame)")
    displacement: Vector3 = Field(default_factory=lambda: [0.0, 0.1, 0.0],
                                  description="m; line displacement (base frame)")
    points: Annotated[list[Vector3], Field(min_length=3, max_length=3)] | None = Field(
        None, description="m; arc: start, middle and end positions")
    start_rotation: Matrix3 | None = Field(None, description="arc: start orientation")
    end_rotation: Matrix3 | None = Field(None, description="arc: end orientation")
    acceleration_fraction: float = Field(0.25, gt=0.0, le=0.5, description="fraction of the "
                                         "path spent accelerating (and decelerating)")
    initial_psi: float | None = Field(None, description="rad; arm angle of the first seed")
    initial_branch: Annotated[list[Literal[-1, 1]], Field(min_length=3, max_length=3)] | None \
        = Field(None, description="branch signs (s2, s4, s6) of the first seed")
    jump_threshold: float = Field(0.1, gt=0.0, description="rad; larger steps are counted")
    waypoints: list[Annotated[list[float], Field(min_length=1, max_length=64)]] | None = Field(
        None, max_length=10_000, description="path 'joints': configurations (rad) the joint "
        "path goes through; the first is the start")
    beyond_limits: bool = Field(False, description="path 'joints': its waypoints may leave "
                                "the joint limits on purpose (no in-limit solution is then "
                                "guaranteed); otherwise a waypoint beyond a limit is refused")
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
    def _path_keys(self) -> TrajectorySpec:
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


def _helper_for(robot: Robot):
    """A geometric arm-angle evaluator for S-R-S robots (None otherwise; with the robot's
    ``axis_tolerance``, :func:`testbed.tasks.reachability.srs_solver`)."""
    return srs_solver(robot)


SINGULAR_MARGIN = 0.35
"""rad: a default start keeps the middle joint of each spherical triple this far from
aligning its outer axes, and the elbow this far from straight or folded (S-R-S arms)."""
REACH_MARGIN = 0.01
"""m: a default start keeps the wrist centre this much farther inside the elbow's reach than
the path moves it (S-R-S arms)."""
CONDITION_MIN = 0.05
"""Other arms: a default start's Jacobian has σ_min / σ_max at least this."""


def _wrist_distance(helper: Any, q: Any) -> float:
    """|SW| (m): shoulder centre to wrist centre at ``q`` (:class:`solvers.arm_angle.
    geometry.SRSGeometry` constants)."""
    geo = helper.geometry
    pose = helper.robot.fk(q)
    return float(np.linalg.norm(pose[:3, :3] @ geo.wrist_in_tip + pose[:3, 3] - geo.shoulder))


@functools.lru_cache(maxsize=16)
def _reach(helper: Any) -> tuple[float, float]:
    """(smallest, largest) |SW| the elbow makes within joint 4's limits (m): the elbow law
    |SW|² = K − 2|s⊥||w⊥|cos(q4 + β) grows towards the straight elbow q4_straight."""
    robot, geo = helper.robot, helper.geometry
    lo, hi = float(robot.lower[3]), float(robot.upper[3])
    candidates = [lo, hi] + [v for v in (geo.q4_straight, geo.q4_straight + np.pi,
                                         geo.q4_straight - np.pi) if lo <= v <= hi]
    distances = []
    for q4 in candidates:
        q = np.array(robot.neutral)
        q[3] = q4
        distances.append(_wrist_distance(helper, q))
    return min(distances), max(distances)


def singularity_distance(robot: Robot, q: Any, clearance: float = 0.0) -> float:
    """How far ``q`` is from a singular configuration, scaled so that below 1 is too close.

    S-R-S arms: the smallest of |sin(q_mid + φ)| of the shoulder and wrist triples (their outer
    axes aligned at q_mid = −φ; :class:`solvers.arm_angle.geometry.SRSGeometry`) and
    |sin(q4 − q4_straight)| (straight or folded elbow), over sin(:data:`SINGULAR_MARGIN`),
    and the wrist centre's room inside the elbow's reach (:func:`_reach`: the path moves the
    wrist by up to ``clearance`` m, with the tip's orientation held) over ``clearance`` +
    :data:`REACH_MARGIN`. Other arms: σ_min / σ_max of the tip's 6 × nq Jacobian (base frame)
    over :data:`CONDITION_MIN`."""
    helper = srs_solver(robot)
    if helper is not None:
        geo = helper.geometry
        angles = (q[1] + geo.phi[0], q[5] + geo.phi[1], q[3] - geo.q4_straight)
        turn = min(abs(np.sin(v)) for v in angles) / np.sin(SINGULAR_MARGIN)
        near, far = _reach(helper)
        distance = _wrist_distance(helper, q)
        room = min(distance - near, far - distance) / (clearance + REACH_MARGIN)
        return float(min(turn, room))
    import pinocchio as pin

    data = robot.model.createData()
    jac = pin.computeFrameJacobian(robot.model, data, np.asarray(q, dtype=np.float64),
                                   robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
    sigma = np.linalg.svd(jac, compute_uv=False)
    return float(sigma[-1] / sigma[0]) / CONDITION_MIN if sigma[0] > 0 else 0.0


def default_start(robot: Robot, rng: np.random.Generator, clearance: float = 0.0,
                  tries: int = 200) -> Any:
    """The default start of a pose path: a seeded random configuration halfway to mid-range,
    ``q = (q_random + q_mid) / 2``, redrawn until it keeps away from singularities
    (:func:`singularity_distance` ≥ 1 with ``clearance``, the distance in m the path moves
    the tip from the start); after ``tries`` draws the farthest one."""
    best, best_distance = None, -np.inf
    for _ in range(tries):
        q = robot.random_q(rng) * 0.5 + robot.neutral * 0.5
        distance = singularity_distance(robot, q, clearance)
        if distance >= 1.0:
            return q
        if distance > best_distance:
            best, best_distance = q, distance
    return best


def _clearance(spec: Any) -> float:
    """m: how far a pose path moves the tip from its start pose (circle: its radius; line:
    its displacement; an arc's points are given, so 0)."""
    if spec.path == "circle":
        return float(spec.radius)
    if spec.path == "line":
        return float(np.linalg.norm(spec.displacement))
    return 0.0


def check_joints_for(q: Any, robot: Robot, key: str, within_limits: bool = True) -> None:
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


CHECK_ALL_MAX = 20_000
"""Pose paths of at most this many points are classified point by point when the config is
checked (longer ones when the run builds them)."""


def path_fix(spec: Any) -> str:
    """What to change in a pose path whose points are not reachable."""
    seed = "" if spec.start_q is not None else ", or another seed (the default start is a " \
        "seeded random configuration)"
    if spec.path == "circle":
        return (f"choose start_q (the circle is centred on its tip position), a radius "
                f"smaller than {spec.radius:g} m or another plane{seed}")
    if spec.path == "line":
        return f"choose start_q or a shorter displacement{seed}"
    return "choose points within reach (the arc goes through them) or other rotations"


def _feasible_text(intervals: Any) -> str:
    if not intervals:
        return "none on this branch"
    return ", ".join(f"[{lo:.3g}, {hi:.3g}]" for lo, hi in intervals[:3])


def _warn_unreachable(robot: Robot, spec: Any, inst: TaskInstance, key: str) -> None:
    """Say (a UserWarning) how many points of the path are unreachable, and the fix; they
    are a normal result of the run, counted in their own column."""
    found = counts(inst.reachability)
    if not found[UNREACHABLE]:
        return
    index, reason = first_unreachable(robot, inst.targets, inst.reachability)
    warnings.warn(f"{key}': {found[UNREACHABLE]} of {len(inst.targets)} points of trajectory "
                  f"'{spec.name}' are unreachable on {robot.name} (the first: point {index}, "
                  f"{reason}); they are counted as unreachable, not as failures; to avoid "
                  f"them {path_fix(spec)}", ReachabilityWarning, stacklevel=2)


class ReachabilityWarning(UserWarning):
    """A configured path holds targets no configuration within the limits reaches."""


class Trajectory(TaskKind):
    """Trajectories: one shard per path, solved by ``solver.solve_trajectory`` (each solver's
    own tracking: the base class warm-starts every target from the previous answer; arm_angle
    applies its ``continuity`` mode), timed as one call: each row's time is the call's / n."""

    kind = "trajectory"
    Spec = TrajectorySpec
    title = "Trajectories"
    summary_columns: ClassVar[list[str]] = [
        "robot", "variant", "clock", "task", "n", "unreachable", "unknown", "verified_pct",
        "verified_spread", "failures", "false_successes",
        "median_us", "jump_max", "reference_jump_max", "jump_ratio", "jumps_over",
        "jumps_reported", "elbow_step_max_mm", "psi_step_max", "margin_min"]

    def build(self, robot: Robot, spec: Any, seed: int) -> TaskInstance:
        rng = np.random.default_rng([seed, 1])
        if spec.path in ("joints", "random_joints"):
            if spec.path == "joints":
                points = np.asarray(spec.waypoints, dtype=np.float64)
            else:
                points = random_waypoints(robot.lower, robot.upper, spec.waypoint_count,
                                          spec.margin, rng)
            reference = joint_space_path(points, spec.max_step)
            targets = np.stack([robot.fk(q) for q in reference[1:]])
            return TaskInstance(spec.name, self.kind, targets, seed, start=reference[0],
                                extra={"reference": reference[1:],
                                       "jump_threshold": spec.jump_threshold},
                                reachability=classify_generated(robot, reference[1:], targets))
        start_q = robot.check_q(spec.start_q, "start_q") if spec.start_q is not None else \
            default_start(robot, rng, _clearance(spec))
        start_pose = robot.fk(start_q)
        if spec.path == "circle":
            targets = circle_path(start_pose, spec.radius, spec.plane, spec.n)
        elif spec.path == "line":
            targets = line_path(start_pose, np.asarray(spec.displacement), spec.n,
                                spec.acceleration_fraction)
        else:
            r0 = np.asarray(spec.start_rotation) if spec.start_rotation else start_pose[:3, :3]
            r1 = np.asarray(spec.end_rotation) if spec.end_rotation else r0
            targets = arc_path(np.asarray(spec.points), r0, r1, spec.n,
                               spec.acceleration_fraction)
        start = start_q
        if spec.initial_psi is not None:
            helper = _helper_for(robot)
            if helper is None:
                raise TestbedError(f"task {spec.name}: initial_psi needs an S-R-S robot")
            branch = tuple(spec.initial_branch) if spec.initial_branch else \
                helper.branch_of(start_q)
            start = dict(helper.branches(targets[0], spec.initial_psi, labels=True))[branch]
        return TaskInstance(spec.name, self.kind, targets, seed, start=start,
                            extra={"jump_threshold": spec.jump_threshold},
                            reachability=classify_poses(robot, targets))

    def size(self, spec: Any) -> int:
        return spec.n if spec.path not in ("joints", "random_joints") else -1  # once built

    def chunks(self, spec: Any, chunk_size: int) -> list[tuple[int, int]]:
        return [(0, -1)]  # a path is solved in order: one shard (-1: to its end)

    def validate_for_robot(self, robot: Robot, spec: Any, key: str, config_seed: int) -> None:
        if spec.path == "joints":
            for w, point in enumerate(spec.waypoints or []):
                try:
                    check_joints_for(point, robot, f"{key}.waypoints[{w}]",
                                     within_limits=not spec.beyond_limits)
                except ConfigError as exc:
                    if "limits" not in str(exc) or spec.beyond_limits:
                        raise
                    raise ConfigError(f"{exc}; set beyond_limits = true for a path that "
                                      "leaves the limits on purpose") from None
            return  # reachable by construction (the FK of in-limit configurations)
        if spec.path == "random_joints":
            span = float(np.max(robot.upper - robot.lower))
            samples = (spec.waypoint_count - 1) * span / spec.max_step
            if samples > MAX_TARGETS:
                raise ConfigError(f"{key}.max_step': up to {samples:.3g} samples on "
                                  f"{robot.name}, more than {MAX_TARGETS}")
            if not np.all(robot.upper - robot.lower > 2 * spec.margin):
                raise ConfigError(f"{key}.margin': {spec.margin:g} rad leaves no range of "
                                  f"some joint of {robot.name}")
            return
        if spec.start_q is not None:
            check_joints_for(spec.start_q, robot, f"{key}.start_q")
        helper = _helper_for(robot)
        if helper is None:
            if spec.initial_psi is not None:
                import solvers

                try:
                    solvers.make("arm_angle", robot)
                except TestbedError as exc:
                    raise ConfigError(f"{key}.initial_psi': needs an S-R-S robot; {exc}") \
                        from None
            return
        seed = task_seed(config_seed, robot.name, spec.name, 0)
        try:
            probe = spec.model_copy(update={"n": 2, "initial_psi": None})
            inst = self.build(robot, probe, seed)
        except TestbedError as exc:
            raise ConfigError(f"{key}': {exc}") from None
        start, first = inst.start, inst.targets[0]
        feasible = helper.feasible_intervals(first)
        if not any(feasible.values()):
            why = "out of reach" if not feasible else "beyond the joint limits on every branch"
            raise ConfigError(f"{key}': the first point of trajectory '{spec.name}' is {why} "
                              f"of {robot.name} (position {np.round(first[:3, 3], 4).tolist()}"
                              f" m); {path_fix(spec)}")
        if spec.n <= CHECK_ALL_MAX:
            _warn_unreachable(robot, spec, self.build(robot, spec.model_copy(
                update={"initial_psi": None}), seed), key)
        if spec.initial_psi is not None:
            branch = tuple(spec.initial_branch) if spec.initial_branch else \
                helper.branch_of(start)
            if not dict(helper.branches(first, spec.initial_psi, labels=True)).get(branch) \
                    is not None:
                raise ConfigError(f"{key}.initial_psi': no closed-form solution of the first "
                                  f"point on branch {branch} at ψ = {spec.initial_psi:g}; "
                                  "choose another initial_psi (a feasible one: "
                                  f"{_feasible_text(feasible.get(branch))}) or initial_branch")

    def run(self, solver: Any, inst: TaskInstance, span: tuple[int, int], ctx: RunContext
            ) -> dict[str, Any]:
        robot = solver.robot
        count = len(inst.targets)
        kwargs = budget_kwargs(solver, ctx.time_budget)
        timed_call(solver.solve_trajectory, inst.targets[:2], inst.start, **kwargs)  # warm-up
        with gc_paused():
            start = time.perf_counter_ns()
            results, _, error = timed_call(solver.solve_trajectory, inst.targets, inst.start,
                                           **kwargs)
            elapsed = time.perf_counter_ns() - start
        if results is None:
            results = [None] * count
        cols = result_columns(robot.nq, results, [error] * count, [elapsed // count] * count)
        seed_q = [None] * count
        seed_q[0] = inst.start
        cols["seed_q"] = seed_q
        path = cols["q"]
        # steps as the harness counts them for every solver (testbed.metrics.verified_steps):
        # from the seed to the first answer too, between verified configurations only
        from testbed.verify_batch import verify_rows

        verified = verify_rows(robot, inst.targets, path, ctx.tolerance)["verified"]
        cols["step_jump"] = verified_steps(robot, inst.start, path, verified)
        cols["elbow_step"] = verified_elbow_steps(robot, inst.start, path, verified)
        reference = inst.extra.get("reference")
        cols["reference_step"] = joint_steps(robot, np.vstack([np.asarray(inst.start)[None],
                                                               reference])) \
            if reference is not None else np.full(count, np.nan)
        helper = _helper_for(robot)
        if helper is not None:
            psi = np.array([helper.arm_angle(q) if np.all(np.isfinite(q)) else np.nan
                            for q in path])
            cols["psi"] = psi
            cols["psi_step"] = np.concatenate([[np.nan], wrap_angle(np.diff(psi))])
        threshold = inst.extra["jump_threshold"]
        cols["jump_exceeds"] = np.nan_to_num(cols["step_jump"], nan=0.0) > threshold
        infos = [{} if r is None else r.info for r in results]
        cols["claimed_discontinuity"] = np.array([bool(i.get("discontinuity", False))
                                                  for i in infos])
        cols["min_step"] = np.array([float(i.get("min_step", np.nan)) for i in infos])
        return cols

    def verified_counts(self, group: pd.DataFrame, budget: float) -> tuple[int, int]:
        """Verified within the budget, over the targets not known to be unreachable."""
        counted = group["reachability"].astype(object).to_numpy() != "unreachable"
        ok = verified_within_budget(group, budget) & counted
        return int(ok.sum()), int(counted.sum())

    def summarize(self, group: pd.DataFrame, budget: float) -> dict[str, Any]:
        row = success_stats(group, budget)
        row.update(reachability_stats(group, budget))
        row.update(time_stats(group, budget))
        verified = group["verified"].to_numpy(dtype=bool)
        margins = group.loc[verified, "margin"]
        row.update(margin_median=margins.median(), margin_min=margins.min(),
                   jump_max=group["step_jump"].max(), jump_median=group["step_jump"].median(),
                   jumps_over=int(group["jump_exceeds"].fillna(False).astype(bool).sum()),
                   elbow_step_max_mm=1e3 * group["elbow_step"].max(),
                   psi_step_max=group["psi_step"].abs().max(),
                   failures=int((~verified & (group["reachability"].astype(object)
                                               .to_numpy() != "unreachable")).sum()),
                   jumps_reported=int(group["claimed_discontinuity"].fillna(False)
                                      .astype(bool).sum()))
        if group["reference_step"].notna().any():
            reference = group["reference_step"].max()
            row.update(reference_jump_max=reference,
                       jump_ratio=row["jump_max"] / reference if reference > 0 else np.nan)
        return row
