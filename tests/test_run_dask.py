"""Runs on Dask that cannot mix or hang: two runs on one scheduler keep their own rows, a saved
shard is released at once (a later worker death cannot recompute it), lost workers end the run
with exit 2 and the resume hint, an unreachable scheduler leaves nothing behind, and one Ctrl-C
stops a run with workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from testbed.cli import main
from tests.test_run_integrity import _comparable

pytest.importorskip("dask.distributed", reason="the Dask tests need dask.distributed")

ROOT = Path(__file__).resolve().parents[1]
CONFIG = """
name = "dask_runs"
robots = ["nero"]
seed = {seed}
chunk_size = 15
[[solvers]]
name = "arm_angle"
[[tasks]]
kind = "random_poses"
n = 90
"""


def _config(tmp_path: Path, seed: int) -> Path:
    path = tmp_path / f"seed{seed}.toml"
    path.write_text(CONFIG.format(seed=seed))
    return path


def _serial(tmp_path: Path, seed: int) -> pd.DataFrame:
    import testbed

    return _comparable(testbed.run(_config(tmp_path, seed), out=tmp_path / f"serial{seed}")
                       .frame)


def _until(condition, what: str, limit: float = 120.0):
    """Wait on a condition (a generous deadline, never a timing assertion)."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    pytest.fail(f"{what}: not reached within {limit} s")


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import Client, LocalCluster

    local = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                         dashboard_address=None)
    client = Client(local)
    yield local, client
    client.close()
    local.close()


def test_two_runs_on_one_scheduler_keep_their_own_rows(cluster, tmp_path):
    """Configs that differ only in their seed, submitted at once to one scheduler with one
    worker: each run holds exactly the rows of its own serial run."""
    import testbed

    local, _ = cluster
    outcome: dict[int, object] = {}

    def run(seed: int) -> None:
        try:
            outcome[seed] = testbed.run(_config(tmp_path, seed), out=tmp_path / f"d{seed}",
                                        scheduler=local.scheduler_address).frame
        except Exception as exc:  # reported below
            outcome[seed] = exc

    threads = [threading.Thread(target=run, args=(seed,)) for seed in (1, 2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for seed in (1, 2):
        assert isinstance(outcome[seed], pd.DataFrame), outcome[seed]
        pd.testing.assert_frame_equal(_comparable(outcome[seed]), _serial(tmp_path, seed))
        meta = json.loads((tmp_path / f"d{seed}" / "metadata.json").read_text())
        assert meta["status"] == "complete"


def test_a_saved_shard_is_released_by_the_scheduler(cluster, tmp_path):
    """Nothing of a saved shard stays on the cluster, so a worker that dies later cannot make
    the scheduler recompute it."""
    from testbed.config import load_config
    from testbed.runner import run_experiment

    local, client = cluster
    config, text, digest = load_config(_config(tmp_path, 3))
    saved: list[str] = []

    def held() -> list[str]:
        keys = client.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.tasks))
        return [k for k in map(str, keys) if any(k.endswith(s) for s in saved)]

    def check(shard) -> None:
        saved.append(shard.id)
        _until(lambda: not held(), "the scheduler forgets a saved shard")

    run_experiment(config, tmp_path / "run", text, digest, progress=False,
                   scheduler=local.scheduler_address, on_shard=check)
    assert len(saved) == 6


def test_lost_workers_end_the_run_with_the_resume_hint(tmp_path):
    from dask.distributed import LocalCluster

    from testbed.config import load_config
    from testbed.executors import WorkersLost
    from testbed.runner import run_experiment

    local = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                         dashboard_address=None)
    try:
        path = _config(tmp_path, 4)
        config, text, digest = load_config(path)

        def lose_them(shard) -> None:
            local.scale(0)
            _until(lambda: not local.scheduler_info.get("workers"), "every worker gone")

        run = tmp_path / "run"
        with pytest.raises(WorkersLost) as caught:
            run_experiment(config, run, text, digest, progress=False,
                           scheduler=local.scheduler_address, worker_timeout=1.0,
                           on_shard=lose_them)
    finally:
        local.close()
    assert "no worker is connected for 1 s" in str(caught.value)
    assert "--resume" in str(caught.value)
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "interrupted" and meta["shards_saved"] >= 1
    assert main(["run", str(path), "--out", str(run), "--resume", "--no-progress"]) == 0
    pd.testing.assert_frame_equal(_comparable(pd.read_parquet(run / "trials.parquet")),
                                  _serial(tmp_path, 4))


def test_an_unreachable_scheduler_is_exit_2_and_leaves_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", str(_config(tmp_path, 5)), "--out", str(out), "--no-progress",
                 "--scheduler", "tcp://127.0.0.1:9", "--worker-timeout", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--scheduler" in err[0]
    assert not (out / "metadata.json").exists()


def test_one_ctrl_c_stops_a_run_with_workers(tmp_path):
    path = _config(tmp_path, 6)
    path.write_text(CONFIG.format(seed=6).replace("n = 90", "n = 3000").replace(
        "chunk_size = 15", "chunk_size = 30"))
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "testbed", "run", str(path), "--out",
                             str(run), "--no-progress", "--workers", "1"], cwd=ROOT,
                            env={**os.environ, "PYTHONPATH": str(ROOT)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _until(lambda: list((run / "trials.parquet").glob("*.parquet"))
           if (run / "trials.parquet").is_dir() else proc.poll() is not None,
           "a first shard saved", 600)
    proc.send_signal(signal.SIGINT)  # once
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "interrupted"
