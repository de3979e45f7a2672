"""Default chunk sizes per solver (:func:`testbed.plan.default_chunk_size`): a shard of about
``SHARD_SECONDS`` at the solver's measured rate, a config's ``chunk_size`` for every variant
when it sets one, and plans that cover every target once per variant whatever the sizes."""

from __future__ import annotations

import json
import math

import pytest
import tomllib

from testbed.cli import main
from testbed.config import ExperimentConfig
from testbed.plan import (
    HARNESS_SECONDS,
    MAX_DEFAULT_CHUNK,
    MIN_DEFAULT_CHUNK,
    SHARD_SECONDS,
    SOLVE_SECONDS,
    chunk_size_of,
    chunk_sizes,
    default_chunk_size,
    plan_shards,
    solve_seconds,
)

TWO = """
name = "chunks"
robots = ["nero"]
time_budget = 0.05
timing = {timing}
{chunk}
[[solvers]]
name = "arm_angle"
[[solvers]]
name = "pinocchio_dls"
[[tasks]]
kind = "random_poses"
n = 130
"""


def _config(timing: str = '["blocked"]', chunk: str = "") -> ExperimentConfig:
    return ExperimentConfig.model_validate(tomllib.loads(TWO.format(timing=timing,
                                                                    chunk=chunk)))


def _is_nice(n: int) -> bool:
    power = 10 ** math.floor(math.log10(n))
    return n // power in (1, 2, 5) and n % power == 0


@pytest.mark.parametrize("solver", sorted(SOLVE_SECONDS))
def test_a_default_shard_takes_about_shard_seconds_at_the_measured_rate(solver):
    size = default_chunk_size([solver], 0.05)
    seconds = size * (solve_seconds(solver, 0.05) + HARNESS_SECONDS)
    assert MIN_DEFAULT_CHUNK <= size <= MAX_DEFAULT_CHUNK and _is_nice(size)
    if MIN_DEFAULT_CHUNK < size < MAX_DEFAULT_CHUNK:  # rounded down, by at most 2.5×
        assert SHARD_SECONDS / 2.5 <= seconds <= SHARD_SECONDS
    elif size == MAX_DEFAULT_CHUNK:  # the fastest solvers: bounded by memory, not time
        assert seconds <= SHARD_SECONDS


def test_rates_order_the_defaults_and_the_time_budget_caps_a_rate():
    assert default_chunk_size(["arm_angle"]) == MAX_DEFAULT_CHUNK
    assert default_chunk_size(["eaik"]) > default_chunk_size(["trac_ik"]) > \
        default_chunk_size(["pinocchio_dls"])
    # a solver that is not listed (a plugin) is taken to use its whole budget
    assert solve_seconds("a_plugin", 0.05) == 0.05
    assert default_chunk_size(["a_plugin"], 0.001) > default_chunk_size(["a_plugin"], 0.05)
    assert solve_seconds("pinocchio_dls", 0.002) == 0.002
    # an interleaved shard sums its variants' rates: smaller than either alone
    both = default_chunk_size(["eaik", "trac_ik"], 0.05)
    assert both <= min(default_chunk_size(["eaik"], 0.05), default_chunk_size(["trac_ik"],
                                                                               0.05))


def _covered(shards, variant: str) -> list[int]:
    out = []
    for s in shards:
        if variant in s.variants:
            out += range(s.start, s.stop)
    return out


def test_without_chunk_size_each_variant_gets_its_default_and_covers_every_target_once():
    config = _config()
    assert config.chunk_size is None
    sizes = chunk_sizes(config)
    assert sizes == {"arm_angle": MAX_DEFAULT_CHUNK,
                     "pinocchio_dls": default_chunk_size(["pinocchio_dls"], 0.05)}
    shards = plan_shards(config)
    dls = [s for s in shards if s.variants == ("pinocchio_dls",)]
    assert len(dls) == math.ceil(130 / sizes["pinocchio_dls"]) > 1
    assert [s.stop - s.start for s in shards if s.variants == ("arm_angle",)] == [130]
    for variant in sizes:
        assert sorted(_covered(shards, variant)) == list(range(130))
    starts = [s.start for s in shards]
    assert starts == sorted(starts)  # the first targets of every variant come first
    assert len({s.id for s in shards}) == len(shards)
    assert chunk_size_of(config, ["arm_angle"]) == (MAX_DEFAULT_CHUNK, "default")


def test_a_config_chunk_size_applies_to_every_variant_and_keeps_the_shard_ids():
    config = _config(chunk="chunk_size = 50")
    assert chunk_sizes(config) == {"arm_angle": 50, "pinocchio_dls": 50}
    shards = plan_shards(config)
    # chunk, then variant: the order and ids of plans before per-solver defaults
    assert [s.id for s in shards] == [
        f"nero__random_poses__blocked__r0__{a:07d}-{b:07d}__{v}"
        for a, b in ((0, 50), (50, 100), (100, 130)) for v in ("arm_angle", "pinocchio_dls")]


def test_an_interleaved_shard_is_sized_by_the_sum_of_its_variants_rates():
    config = _config(timing='["blocked", "interleaved"]')
    shards = plan_shards(config)
    inter = [s for s in shards if s.mode == "interleaved"]
    expected = default_chunk_size(["arm_angle", "pinocchio_dls"], 0.05)
    assert {s.stop - s.start for s in inter[:-1]} == {expected}
    assert sorted(_covered(inter, "arm_angle")) == list(range(130))
    assert all(s.solves == 2 * (s.stop - s.start) for s in inter)


def test_dry_run_and_metadata_show_the_chunk_sizes(tmp_path, capsys):
    from testbed.dry_run import chunk_line

    config = _config(timing='["blocked", "interleaved"]')
    line = chunk_line(config, plan_shards(config))
    assert "each solver's default" in line
    assert f"arm_angle {MAX_DEFAULT_CHUNK}" in line
    assert f"pinocchio_dls {default_chunk_size(['pinocchio_dls'], 0.05)}" in line
    assert "interleaved (arm_angle, pinocchio_dls)" in line
    assert "the config's chunk_size" in chunk_line(_config(chunk="chunk_size = 9"), [])
    path = tmp_path / "one.toml"
    path.write_text('name = "one"\nrobots = ["nero"]\n[[solvers]]\nname = "arm_angle"\n'
                    '[[tasks]]\nkind = "random_poses"\nn = 30\n')
    assert main(["run", str(path), "--out", str(tmp_path / "dry"), "--dry-run"]) == 0
    assert "targets per shard (each solver's default (testbed.plan.default_chunk_size" \
        in capsys.readouterr().out
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["chunk_sizes"] == {"arm_angle": MAX_DEFAULT_CHUNK}
    assert meta["chunk_size_source"] == "default" and meta["chunk_size"] is None
