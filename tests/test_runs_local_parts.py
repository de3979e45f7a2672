"""Parts encoded in the process that saves them are checked without being decoded again
(:func:`testbed.shard_run.check_local`), with the same refusals as a returned part, and the
journal records the checksum of the very bytes on disk."""

from __future__ import annotations

import hashlib

import pyarrow as pa
import pytest

from testbed.cli import main

CONFIG = """
name = "local_parts"
robots = ["nero"]
seed = 5
chunk_size = 7
[[solvers]]
name = "arm_angle"
[[tasks]]
kind = "random_poses"
n = 20
"""


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    from testbed.config import load_config

    path = tmp_path_factory.mktemp("local") / "local.toml"
    path.write_text(CONFIG)
    return path, *load_config(path)


def test_a_local_part_is_refused_like_a_returned_one(config):
    from testbed.plan import plan_shards
    from testbed.shard_run import (
        ForeignShardError,
        check_local,
        check_returned,
        robot_sources,
        run_shard_local,
    )

    _, cfg, _, digest = config
    shards = plan_shards(cfg)
    source = robot_sources(cfg)["nero"]
    result = run_shard_local(cfg, shards[0], source, "run-a", digest)
    data, record = check_local(result, shards[0], "run-a", digest)
    assert (data, record) == check_returned(result, shards[0], "run-a", digest)
    assert record.sha256 == hashlib.sha256(data).hexdigest() and record.rows == 7
    with pytest.raises(ForeignShardError, match="belongs to run"):
        check_local(result, shards[0], "run-b", digest)
    with pytest.raises(ForeignShardError, match="is shard"):
        check_local(result, shards[1], "run-a", digest)
    # the rows checked are the table's: a table of another chunk is refused
    other = run_shard_local(cfg, shards[1], source, "run-a", digest)
    with pytest.raises(ForeignShardError, match="rows of shard"):
        check_local({**result, "table": other["table"]}, shards[0], "run-a", digest)
    table = result["table"]
    moved = table.set_column(table.column_names.index("index"), "index",
                             pa.array([100] * table.num_rows, type=table.schema.field(
                                 "index").type))
    with pytest.raises(ForeignShardError, match="outside its chunk"):
        check_local({**result, "table": moved}, shards[0], "run-a", digest)
    with pytest.raises(ForeignShardError, match="rows where its record says"):
        check_local({**result, "table": table.slice(0, 3)}, shards[0], "run-a", digest)


def test_a_serial_run_never_decodes_its_parts_and_its_records_match_the_files(
        config, tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    from testbed.journal import read_journal
    from testbed.shards import check_listed_part, part_files

    def no_decoding(*args, **kwargs):
        raise AssertionError("a serial run decoded a part it had just encoded")

    path = config[0]
    out = tmp_path / "run"
    with monkeypatch.context() as patched:
        for name in ("ParquetFile",):  # what check_returned decodes a part with
            patched.setattr(pq, name, no_decoding)
        assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    journal = read_journal(out)
    parts = part_files(out)
    assert len(parts) == len(journal.shards) == 3
    for sid, part in parts.items():
        assert check_listed_part(part, journal.record(sid)) is None
    assert main(["verify", str(out)]) == 0
