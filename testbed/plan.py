"""The plan of a run: its shards, their ids and seeds, and the time they are expected to take.

A *shard* is one unit of work: (robot, task, timing mode, repetition, chunk of targets,
variant) — an interleaved shard holds every variant. Its id names all of it, the robot by its
unique id (:mod:`testbed.robots.identity`), so two robots never share a shard, whatever their
files are called; the plan refuses ids that would still collide (also on a file system that
ignores case). A shard's targets depend only on (config seed, robot id, task name, the
repetition when ``resample``, and the chunk's target indices):
:func:`testbed.targets.task_seed` and :meth:`testbed.tasks.base.TaskKind.build_chunk`.

The same plan gives the progress bar's remaining time and ``ik-testbed run --dry-run``'s
estimate (:func:`estimate_seconds`): solves per shard times each variant's seconds per solve
(measured on the finished shards during a run, or by a short calibration beforehand).

Chunk sizes: a config's ``chunk_size`` applies to every variant. Without one, each variant
gets its solver's default (:func:`default_chunk_size`): the targets that take about
:data:`SHARD_SECONDS` at the solver's measured seconds per solve (:data:`SOLVE_SECONDS`, at most
the config's ``time_budget``) plus the harness's own cost per target
(:data:`HARNESS_SECONDS`), rounded down to 1, 2 or 5 × 10^k and kept within
:data:`MIN_DEFAULT_CHUNK`-:data:`MAX_DEFAULT_CHUNK`; an interleaved shard (every variant in
turn) sums its variants' seconds. Shards of variants with different chunk sizes are ordered
by their first target, so an interrupted run still holds the first targets of every variant.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from testbed.errors import TestbedError
from testbed.shards import safe_id
from testbed.targets import task_seed as task_seed  # re-exported: the shards' seeds
from testbed.tasks import task_kind

SHARD_SECONDS = 2.0
"""s: what a shard of the default chunk size takes at most at its solver's
:data:`SOLVE_SECONDS` (about 0.5-2 s: the rates are 95th percentiles, the chunk is rounded
down). Long enough that a shard's fixed cost (a part encoded and written, a journal line,
the host's load: ~10-20 ms) is a few per cent of it; short enough that a Ctrl-C loses little,
the progress bar moves and the shards spread over workers."""
HARNESS_SECONDS = 15e-6
"""s per target the harness adds to a solve (timing, batched verification, the trial table,
the Parquet part): ``ik-testbed bench --grid``, 10⁶ arm_angle targets at 10 000 per shard."""
MIN_DEFAULT_CHUNK = 10
"""Fewest targets of a default chunk (a solver slower than :data:`SHARD_SECONDS` / 10)."""
MAX_DEFAULT_CHUNK = 20_000
"""Most targets of a default chunk: memory (a run's peak RSS grows 1-3 kB per target of its
shard: ~0.4 GB at 20 000, ``docs/runs.md`` "Scale"), not time, bounds the fastest solvers."""
SOLVE_SECONDS: dict[str, float] = {
    "arm_angle": 13e-6, "arm_angle_fixed": 44e-6, "arm_angle_grid": 330e-6,
    "pinocchio_dls": 51e-3, "mink": 51e-3, "trac_ik": 7.0e-3, "eaik": 460e-6,
    "ik_geo": 700e-6, "rtb_lm": 2.6e-3, "rtb_nr": 18e-3, "rtb_gn": 15e-3, "ikpy": 55e-3,
    "pybullet": 55e-3, "pink": 36e-3, "drake": 16e-3,
}
"""s per solve of each built-in solver for the default chunk sizes: the 95th percentile of its
blocked solves in ``results/random_poses/summary.csv`` (30 000 targets per robot, time budget
50 ms, the larger of NERO's and iiwa14's, over the variants of the committed config); for the
arm-angle baselines, which that config does not run, the 95th percentile of their solves in
``results/hu2020/trials.parquet`` (the arc path). A solver not listed (a plugin) is taken to
use its whole ``time_budget``."""


def solve_seconds(solver: str, time_budget: float | None = None) -> float:
    """Seconds per solve :func:`default_chunk_size` plans ``solver`` with: its
    :data:`SOLVE_SECONDS`, at most ``time_budget`` (s); an unlisted solver: ``time_budget``
    (0.05 s without one)."""
    budget = 0.05 if time_budget is None else float(time_budget)
    return min(SOLVE_SECONDS.get(solver, budget), budget)


def default_chunk_size(solvers: Iterable[str], time_budget: float | None = None) -> int:
    """Targets of a default chunk for a shard that runs ``solvers`` (names; several for an
    interleaved shard) with ``time_budget`` (s): :data:`SHARD_SECONDS` over the sum of their
    :func:`solve_seconds` plus :data:`HARNESS_SECONDS` each, rounded down to 1, 2 or 5 × 10^k,
    within :data:`MIN_DEFAULT_CHUNK`-:data:`MAX_DEFAULT_CHUNK` (module docstring)."""
    names = list(solvers)
    per_target = sum(solve_seconds(n, time_budget) + HARNESS_SECONDS for n in names)
    raw = SHARD_SECONDS / per_target if per_target > 0 else float(MAX_DEFAULT_CHUNK)
    if raw >= MAX_DEFAULT_CHUNK:
        return MAX_DEFAULT_CHUNK
    power = 10 ** int(np.floor(np.log10(max(raw, 1.0))))
    nice = max(m * power for m in (1, 2, 5) if m * power <= raw) if raw >= 1 else 1
    return int(min(max(nice, MIN_DEFAULT_CHUNK), MAX_DEFAULT_CHUNK))


def chunk_size_of(config: Any, variants: Iterable[str]) -> tuple[int, str]:
    """(targets per shard of a shard running ``variants``, where the figure comes from:
    ``"config"`` when the config sets ``chunk_size``, else ``"default"``,
    :func:`default_chunk_size` of the variants' solvers)."""
    if config.chunk_size is not None:
        return int(config.chunk_size), "config"
    solver_of = {v: s for v, s, _ in config.variants()}
    return default_chunk_size([solver_of[v] for v in variants], config.time_budget), "default"


def chunk_sizes(config: Any) -> dict[str, int]:
    """Targets per blocked shard of every variant of ``config`` (:func:`chunk_size_of`)."""
    return {v: chunk_size_of(config, [v])[0] for v, _, _ in config.variants()}


@dataclass(frozen=True)
class Shard:
    """One unit of work (module docstring)."""

    id: str
    robot: str
    """The robot's id, unique within the run (:mod:`testbed.robots.identity`)."""
    task: int
    """Index of the task in ``config.tasks``."""
    mode: str
    repetition: int
    start: int
    stop: int
    """Target indices ``[start, stop)`` (``stop`` −1: to the end of a path)."""
    variants: tuple[str, ...]
    solves: int
    """Solves in the shard (for progress, the ETA and ``--dry-run``)."""


def shard_id(robot: str, task: str, mode: str, rep: int, start: int, stop: int,
             variant: str | None) -> str:
    """The id of a shard: robot id, task, mode, repetition, chunk and variant, file-name
    safe; a long one keeps 140 characters and a hash of the whole."""
    chunk = f"{start:07d}-{stop:07d}" if stop >= 0 else "path"
    text = f"{robot}__{task}__{mode}__r{rep}__{chunk}"
    if variant is not None:
        text += f"__{variant}"
    sid = safe_id(text)
    if len(sid) > 180:  # file names stay short: a long variant name is hashed
        sid = sid[:140] + "__" + hashlib.sha256(sid.encode()).hexdigest()[:16]
    return sid


def selected(config: Any, robots: Iterable[str] | None = None,
             variants: Iterable[str] | None = None, tasks: Iterable[str] | None = None,
             arguments: tuple[str, str, str] = ("--robot", "--solver", "--task")
             ) -> tuple[list[str], list[str], list[str]]:
    """The robot ids, variants and task names of ``config`` a run is limited to (all by
    default). A robot may be given by id or as the config names it; a solver by variant, by
    solver name or by its ``label`` (both select all its variants). TestbedError naming the
    argument (``arguments``: how the caller calls them) and an unknown value."""
    refs = config.robot_refs()
    names = {"robot": [r.id for r in refs], "solver": [v for v, _, _ in config.variants()],
             "task": list(dict.fromkeys(t.name for t in config.tasks))}
    chosen = {}
    for key, given, argument in zip(("robot", "solver", "task"), (robots, variants, tasks),
                                    arguments):
        if not given:
            chosen[key] = names[key]
            continue
        given = list(given)
        if key == "solver":  # a solver name or label selects all its variants
            aliases = {v: {v, spec.name, spec.label or spec.name}
                       for spec in config.solvers for v, _ in spec.variants()}
        elif key == "robot":  # an id, or the entry as the config gives it
            aliases = {r.id: {r.id, r.entry, r.path, r.builtin} for r in refs}
        else:
            aliases = {n: {n} for n in names[key]}
        picked = [n for n in names[key] if aliases[n] & set(given)]
        unknown = [g for g in given if not any(g in a for a in aliases.values())]
        if unknown:
            raise TestbedError(f"{argument} {unknown[0][:100]!r}: not in the config; its "
                               f"{key}s: {', '.join(names[key])}")
        chosen[key] = picked
    return chosen["robot"], chosen["solver"], chosen["task"]


def plan_shards(config: Any, robots: list[str] | None = None,
                variants: list[str] | None = None, tasks: list[str] | None = None
                ) -> list[Shard]:
    """Every shard of ``config`` (limited to the given robots, variants, task names), in the
    serial run's order: repetition, robot, task, chunk (by its first target), timing mode,
    variant (rotated by the repetition), so an interrupted run holds whole repetitions of every
    robot first. Chunk boundaries come from the task's sizes and each shard's chunk size
    (:func:`chunk_size_of`: the config's ``chunk_size``, else the variants' default), so
    planning needs no model. TestbedError if two shards would have one id (or ids equal but
    for case)."""
    robots, variants, tasks = selected(config, robots, variants, tasks)
    shards = []
    for rep in range(config.repetitions):
        for robot in robots:
            order = variants[rep % len(variants):] + variants[:rep % len(variants)] \
                if variants else []
            for t, spec in enumerate(config.tasks):
                if spec.name not in tasks or robot not in config.task_robots(spec):
                    continue
                plugin = task_kind(spec.kind)
                made: list[tuple[tuple[int, int, int], Shard]] = []
                for m, mode in enumerate(config.timing):
                    if mode == "interleaved" and not plugin.interleavable:
                        continue  # the kind has only the blocked mode (noted in metadata)
                    groups = [(None, tuple(order))] if mode == "interleaved" else \
                        [(v, (v,)) for v in order]
                    for rank, (variant, members) in enumerate(groups):
                        size = chunk_size_of(config, members)[0]
                        for span in plugin.chunks(spec, size):
                            made.append(((span[0], m, rank), Shard(
                                shard_id(robot, spec.name, mode, rep, *span, variant),
                                robot, t, mode, rep, *span, members,
                                solves_of(spec, span) * len(members))))
                made.sort(key=lambda item: item[0])  # by first target, mode, variant order
                shards += [shard for _, shard in made]
    _check_unique(shards)
    return shards


def _check_unique(shards: list[Shard]) -> None:
    seen: dict[str, Shard] = {}
    for shard in shards:
        other = seen.setdefault(shard.id.lower(), shard)
        if other is not shard:
            raise TestbedError(f"shards {other.id!r} and {shard.id!r} would share one part "
                               "file (ids equal but for case); give the robots, tasks or "
                               "solver labels names that differ by more than case")


def solves_of(spec: Any, span: tuple[int, int]) -> int:
    """Solves of a shard (a joint path of unknown length counts its ``n``)."""
    if span[1] < 0:
        return int(getattr(spec, "n", 200))
    return (span[1] - span[0]) * getattr(spec, "n_psi", 1)


def solves_per_variant(shards: Iterable[Shard]) -> dict[str, int]:
    """Solves of every variant over ``shards`` (an interleaved shard's split evenly)."""
    out: dict[str, int] = {}
    for shard in shards:
        each = shard.solves // max(len(shard.variants), 1)
        for v in shard.variants:
            out[v] = out.get(v, 0) + each
    return out


def rate_key(shard: Shard, kind: str) -> tuple[str, str, str]:
    """(robot, variant-or-'+'-joined variants, task kind): what a seconds-per-solve rate is
    measured for (a path's solves cost differently from random poses')."""
    return shard.robot, "+".join(shard.variants), kind


def estimate_seconds(shards: Iterable[Shard], kinds: Mapping[int, str],
                     rates: Mapping[tuple[str, str, str], float], workers: int = 1
                     ) -> float | None:
    """Seconds ``shards`` are expected to take on ``workers`` processes: each shard's solves
    times the seconds per solve of its :func:`rate_key` (a key not measured takes the mean of
    the same variant's other kinds and robots, else the slowest rate measured); None without
    any rate. ``kinds``: task index → task kind."""
    if not rates:
        return None
    slowest = max(rates.values())
    by_variant: dict[str, list[float]] = {}
    for (_, variant, _), rate in rates.items():
        by_variant.setdefault(variant, []).append(rate)
    total = 0.0
    for shard in shards:
        key = rate_key(shard, kinds[shard.task])
        rate = rates.get(key)
        if rate is None:
            near = by_variant.get(key[1])
            rate = float(np.mean(near)) if near else slowest
        total += shard.solves * rate
    return total / max(workers, 1)


def format_seconds(s: float) -> str:
    """``s`` as ``42 s``, ``12 min`` or ``3.1 h``."""
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min" if s < 7200 else f"{s / 3600:.1f} h"
