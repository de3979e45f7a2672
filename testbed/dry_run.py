"""``ik-testbed run CONFIG --dry-run``: what a run would do and how long it would take.

The plan is the run's own (:func:`testbed.plan.plan_shards`, limited like the run by
``--robot/--solver/--task``; with ``--resume`` only the shards the directory does not hold
yet). Each (robot, variant, task kind) of the plan is calibrated once in this process through
the runner's own shard code (:func:`testbed.shard_run.run_shard`: the same timed loop,
verification and table): first a 2-target shard, which builds the solver and compiles what it
needs (its set-up time), then a :data:`CALIBRATION_TARGETS`-target shard whose seconds per
solve are the rate. The estimate is :func:`testbed.plan.estimate_seconds` — the same function
the progress bar's remaining time uses — over the plan's shards, divided by the workers.
Nothing is written.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from testbed.plan import (
    Shard,
    chunk_size_of,
    estimate_seconds,
    format_seconds,
    plan_shards,
    rate_key,
    solves_per_variant,
)

CALIBRATION_TARGETS = 20
"""Targets of the calibration shard of each (robot, variant, task kind)."""


def _sample(shard: Shard, count: int) -> Shard:
    """The first ``count`` targets of ``shard`` (a path keeps its whole instance; the runner
    solves only its first ``count`` points: ``run_shard(limit=)``)."""
    if shard.stop < 0:
        return shard
    stop = min(shard.stop, shard.start + count)
    per = shard.solves // max(shard.stop - shard.start, 1)
    return dataclasses.replace(shard, stop=stop, solves=(stop - shard.start) * per)


def calibrate(config: Any, shards: list[Shard], count: int = CALIBRATION_TARGETS
              ) -> tuple[dict[tuple, float], dict[str, dict[str, Any]]]:
    """(seconds per solve by :func:`testbed.plan.rate_key`, set-up by robot → variant: s or
    a refusal) from one short shard per key of ``shards`` (module docstring)."""
    from testbed.shard_run import robot_sources, run_shard

    kinds = {t: spec.kind for t, spec in enumerate(config.tasks)}
    firsts: dict[tuple, Shard] = {}
    for shard in shards:
        firsts.setdefault(rate_key(shard, kinds[shard.task]), shard)
    sources = robot_sources(config, {s.robot for s in firsts.values()})
    rates: dict[tuple, float] = {}
    setup: dict[str, dict[str, Any]] = {}
    for key, shard in firsts.items():
        source = sources[shard.robot]
        _, info = run_shard(config, _sample(shard, 2), source, limit=2)  # build and compile
        for variant, cost in info["setup_seconds"].items():
            setup.setdefault(shard.robot, {}).setdefault(variant, cost)
        sample = _sample(shard, count)
        limit = count if shard.stop < 0 else None
        started = time.perf_counter()
        table, _ = run_shard(config, sample, source, limit=limit)
        seconds = time.perf_counter() - started
        solved = count if shard.stop < 0 else sample.solves
        refused = table.num_rows and set(table.column("status").to_pylist()) == {"refused"}
        rates[key] = 0.0 if refused else seconds / max(solved, 1)
    return rates, setup


def chunk_line(config: Any, plan: list[Shard]) -> str:
    """One line: the targets per shard of every variant (and of the interleaved shards), and
    whether they come from the config's ``chunk_size`` or the solvers' defaults
    (:func:`testbed.plan.chunk_size_of`)."""
    sizes: dict[str, int] = {}
    for shard in plan:
        name = shard.variants[0] if len(shard.variants) == 1 and shard.mode == "blocked" \
            else "interleaved (" + ", ".join(shard.variants) + ")"
        sizes.setdefault(name[:80], chunk_size_of(config, shard.variants)[0])
    source = chunk_size_of(config, [])[1]
    how = "the config's chunk_size" if source == "config" else \
        "each solver's default (testbed.plan.default_chunk_size: ~2 s per shard)"
    return f"targets per shard ({how}): " + ", ".join(f"{v} {n}" for v, n in sizes.items())


def dry_run(config: Any, out_dir: Path, *, resume: bool = False, workers: int = 0,
            robots: list[str] | None = None, variants: list[str] | None = None,
            tasks: list[str] | None = None) -> str:
    """The dry run's text (module docstring)."""
    plan = plan_shards(config, robots, variants, tasks)
    done: set[str] = set()
    if resume and Path(out_dir).is_dir():
        from testbed.journal import read_journal
        from testbed.shards import part_files

        on_disk = part_files(out_dir)
        done = {sid for sid in read_journal(out_dir).shards if sid in on_disk}
    todo = [s for s in plan if s.id not in done]
    kinds = {t: spec.kind for t, spec in enumerate(config.tasks)}
    lines = [f"dry run of {config.name!r} into {out_dir} (nothing is written): "
             f"{len(plan)} shards, {sum(s.solves for s in plan)} solves",
             chunk_line(config, plan)]
    if resume:
        lines.append(f"--resume: {len(done)} shards already saved there, {len(todo)} to run")
    if not todo:
        return "\n".join([*lines, "nothing to run"])
    rates, setup = calibrate(config, todo)
    per_variant = solves_per_variant(todo)
    lines += ["", f"{'robot':<16}{'variant':<28}{'task kind':<14}{'solves':>11}"
              f"{'µs/solve':>11}{'time':>9}"]
    for key, rate in rates.items():
        robot, variant, kind = key
        solves = sum(s.solves for s in todo if rate_key(s, kinds[s.task]) == key)
        shown = f"{rate * 1e6:.1f}" if rate else "refused"
        lines.append(f"{robot:<16}{variant[:27]:<28}{kind:<14}{solves:>11}{shown:>11}"
                     f"{format_seconds(solves * rate):>9}")
    lines.append("")
    lines.append("solves per variant: " + ", ".join(f"{v} {n}" for v, n in per_variant.items()))
    setups = [f"{robot}/{v} {c:.2g} s" if isinstance(c, float) else f"{robot}/{v} {c[:60]}"
              for robot, items in setup.items() for v, c in items.items()]
    lines.append("set-up (construction and compilation, once per process): " +
                 ", ".join(setups))
    serial = estimate_seconds(todo, kinds, rates, 1) or 0.0
    text = f"estimated time: {format_seconds(serial)} serial"
    if workers:
        text += f", {format_seconds(serial / workers)} on {workers} workers (at best)"
    lines.append(text + "; the harness's own cost per solve is included (the calibration "
                 "runs the runner's shard code)")
    return "\n".join(lines)
