"""Where shards run: in this process, or as Dask tasks on a local or an existing cluster.

An executor is opened (a cluster started, a scheduler reached, a worker seen) before the run
directory is touched, so a scheduler that cannot be reached leaves nothing behind. Its
:meth:`results` yields every shard's returned part as it finishes; the caller checks and
saves it (:func:`testbed.shard_run.check_returned`).

On Dask:

* every task key holds the run id (config hash, output directory, a random nonce) and the
  session, so two runs on one scheduler never share a task, even of the same config;
* a result is released as soon as it is handed over, so a worker that dies later never makes
  the scheduler recompute a shard that is already saved; the robots' URDF bytes are tasks of
  their own (recomputable), not scattered data a dead worker would take with it;
* when no worker is connected (all died, or none ever joined) or the scheduler is gone for
  ``worker_timeout`` seconds (default :data:`WORKER_TIMEOUT`), :class:`WorkersLost` ends the
  run (exit 2, status ``interrupted``, the resume hint); a shard that killed the workers it ran
  on (Dask's ``allowed-failures``, 3 by default) ends it with :class:`ShardCrashed`;
* Ctrl-C cancels the tasks in flight and closes the client at once.
"""

from __future__ import annotations

import logging
import queue
import re
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

from testbed.errors import TestbedError
from testbed.plan import Shard
from testbed.shard_run import (
    RobotSource,
    check_local,
    check_returned,
    run_shard_local,
    run_shard_remote,
)

WORKER_TIMEOUT = 60.0
"""s: how long a Dask run waits with no worker connected (or no scheduler) before it ends
with exit 2 and the resume hint."""
CONNECT_TIMEOUT = 30.0
"""s: how long connecting to ``--scheduler`` may take."""
POLL = 0.5
"""s between checks of the cluster while waiting for a result."""
_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc|ws|wss)://[^\s/]+(:\d{1,5})?/?$")


class WorkersLost(TestbedError):
    """No Dask worker (or no scheduler) for longer than the worker timeout."""


class ShardCrashed(TestbedError):
    """A shard killed every worker it was given (a crash inside a solver)."""


def check_scheduler(address: str) -> str:
    """``address`` if it is a scheduler address (``tcp://HOST:PORT``, ``tls://``, ...) or an
    existing scheduler file (a regular JSON file of at most 1 MB); TestbedError naming
    ``--scheduler`` and what is expected otherwise."""
    shown = address if len(address) <= 80 else address[:77] + "..."
    if _ADDRESS.match(address):
        port = address.rsplit(":", 1)[-1].rstrip("/")
        if port.isdigit() and not 0 < int(port) < 65536:
            raise TestbedError(f"--scheduler {shown!r}: port {port} is not in 1-65535")
        return address
    path = Path(address)
    try:
        regular = path.is_file()
    except (OSError, ValueError):
        regular = False
    if not regular:
        raise TestbedError(f"--scheduler {shown!r}: expected a scheduler address "
                           "(tcp://HOST:PORT) or an existing scheduler file")
    import json

    from testbed.config import read_bounded

    try:
        info = json.loads(read_bounded(path, 1 << 20, "--scheduler file"))
    except (TestbedError, ValueError) as exc:
        raise TestbedError(f"--scheduler {shown!r}: not a Dask scheduler file "
                           f"({str(exc)[:100]})") from None
    if not isinstance(info, dict) or not isinstance(info.get("address"), str):
        raise TestbedError(f"--scheduler {shown!r}: not a Dask scheduler file (no 'address')")
    return address


class SerialExecutor:
    """Shards one after the other in this process; their parts are checked without being
    decoded again (:func:`testbed.shard_run.check_local`)."""

    workers = 1
    description = "serial (this process)"
    check = staticmethod(check_local)
    """How the runner checks a result of this executor before saving it."""

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def results(self, config: Any, todo: list[Shard], sources: dict[str, RobotSource],
                run_id: str, config_sha256: str, session: int
                ) -> Iterator[tuple[Shard, dict[str, Any]]]:
        for shard in todo:
            yield shard, run_shard_local(config, shard, sources[shard.robot], run_id,
                                         config_sha256)


class DaskExecutor:
    """Shards as Dask tasks (module docstring); ``workers`` > 0 starts a ``LocalCluster`` of
    single-threaded processes, ``scheduler`` joins an existing cluster. Every result came from
    another process and is checked in full (:func:`testbed.shard_run.check_returned`)."""

    check = staticmethod(check_returned)
    """How the runner checks a result of this executor before saving it."""

    def __init__(self, workers: int = 0, scheduler: str | None = None,
                 worker_timeout: float = WORKER_TIMEOUT) -> None:
        self.n_workers = workers
        self.scheduler = scheduler
        self.worker_timeout = worker_timeout
        self.client: Any = None
        self.cluster: Any = None
        self.description = (f"dask scheduler {scheduler}" if scheduler else
                            f"dask LocalCluster, {workers} single-threaded workers")

    @property
    def workers(self) -> int:
        if self.client is None:
            return max(self.n_workers, 1)
        try:
            return max(len(self.client.scheduler_info().get("workers", {})), 1)
        except Exception:
            return max(self.n_workers, 1)

    def open(self) -> None:
        """Start the cluster or reach the scheduler, and wait for a worker (WorkersLost
        after ``worker_timeout``); TestbedError naming ``--scheduler`` if unreachable."""
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - a dependency
            raise TestbedError(f"--workers/--scheduler need dask.distributed ({exc})") from None
        if self.scheduler:
            address = check_scheduler(self.scheduler)
            kwargs = {"scheduler_file": address} if "://" not in address else \
                {"address": address}
            try:
                self.client = Client(**kwargs, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exc:
                raise TestbedError(f"--scheduler {address[:80]}: cannot connect within "
                                   f"{CONNECT_TIMEOUT:g} s ({type(exc).__name__}: "
                                   f"{str(exc)[:120]})") from None
        else:
            logging.getLogger("distributed").setLevel(logging.WARNING)
            self.cluster = LocalCluster(
                n_workers=self.n_workers, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.WARNING,
                env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                     "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"})
            self.client = Client(self.cluster)
        try:
            self.client.wait_for_workers(1, timeout=self.worker_timeout)
        except (TimeoutError, OSError) as exc:
            self.close()
            raise WorkersLost(f"no Dask worker joined {self.description} within "
                              f"{self.worker_timeout:g} s ({type(exc).__name__})") from None

    def close(self) -> None:
        for thing in (self.client, self.cluster):
            if thing is None:
                continue
            try:
                thing.close(timeout=10)
            except TypeError:
                thing.close()
            except Exception:  # closing after a fault: nothing more to save
                pass
        self.client = self.cluster = None

    def _connected_workers(self) -> int | None:
        """Workers the scheduler knows now (None: the scheduler cannot be asked)."""
        try:
            if self.client.status not in ("running", "connecting"):
                return None
            return len(self.client.scheduler_info().get("workers", {}))
        except Exception:
            return None

    def results(self, config: Any, todo: list[Shard], sources: dict[str, RobotSource],
                run_id: str, config_sha256: str, session: int
                ) -> Iterator[tuple[Shard, dict[str, Any]]]:
        from dask.distributed import as_completed

        client = self.client
        config_json = config.model_dump_json(exclude_unset=True)
        prefix = f"{run_id}-s{session}"
        robots = {rid: client.submit(_payload, src.payload(), key=f"robot-{prefix}-{rid}",
                                     pure=False)
                  for rid, src in sources.items() if any(s.robot == rid for s in todo)}
        futures = {}
        for shard in todo:
            future = client.submit(run_shard_remote, run_id, config_sha256, config_json,
                                   asdict(shard), robots[shard.robot], pure=False,
                                   key=f"shard-{prefix}-{shard.id}")
            futures[future.key] = (future, shard)
        arrived: queue.Queue = queue.Queue()
        stop = threading.Event()

        def feed() -> None:
            try:
                for future in as_completed([f for f, _ in futures.values()]):
                    if stop.is_set():
                        return
                    arrived.put(future)
            except Exception as exc:  # the client closed under us
                arrived.put(exc)

        threading.Thread(target=feed, daemon=True, name="ik-testbed-dask-results").start()
        lost_since: float | None = None
        try:
            while futures:
                try:
                    item = arrived.get(timeout=POLL)
                except queue.Empty:  # a finished future as_completed has not announced
                    item = next((f for f, _ in futures.values() if f.done()), None)
                    if item is None:
                        lost_since = self._watch(lost_since)
                        continue
                if isinstance(item, Exception):
                    raise WorkersLost(f"{self.description}: the connection ended "
                                      f"({type(item).__name__}: {str(item)[:120]})")
                if item.key not in futures:  # announced after it was taken above
                    continue
                future, shard = futures.pop(item.key)
                result = self._result(future, shard)
                future.release()  # saved: never recomputed when a worker dies later
                lost_since = None
                yield shard, result
        finally:
            stop.set()
            for future, _ in futures.values():
                future.cancel()
            for future in robots.values():
                future.release()

    def _watch(self, lost_since: float | None) -> float | None:
        """Raise WorkersLost once no worker (or no scheduler) has been seen for
        ``worker_timeout`` s; returns since when none has been seen (None: some are)."""
        count = self._connected_workers()
        if count:
            return None
        now = time.monotonic()
        if lost_since is None:
            return now
        if now - lost_since >= self.worker_timeout:
            what = "the scheduler is unreachable" if count is None else \
                "no worker is connected"
            raise WorkersLost(f"{self.description}: {what} for {self.worker_timeout:g} s")
        return lost_since

    def _result(self, future: Any, shard: Shard) -> dict[str, Any]:
        """The shard's returned part. A result that finished on a worker which died before it
        was fetched is recomputed by the scheduler; meanwhile the cluster is watched as while
        waiting (:meth:`_watch`), so a cluster with no worker left ends the run."""
        from distributed.scheduler import KilledWorker

        lost_since: float | None = None
        try:
            while True:
                try:
                    return future.result(timeout=POLL)
                except TimeoutError:
                    lost_since = self._watch(lost_since)
        except KilledWorker as exc:
            raise ShardCrashed(f"shard {shard.id} killed every Dask worker it ran on "
                               f"({str(exc)[:160]}); a solver crashes the process on it") \
                from None
        except TestbedError:
            raise
        except Exception as exc:
            if type(exc).__name__ in ("CancelledError", "FutureCancelledError"):
                raise WorkersLost(f"shard {shard.id} was cancelled by the cluster "
                                  f"({str(exc)[:120]})") from None
            raise


def _payload(payload: dict[str, Any]) -> dict[str, Any]:
    """A robot's source as a Dask task's result (recomputed if its worker is lost)."""
    return payload


def make_executor(workers: int = 0, scheduler: str | None = None,
                  worker_timeout: float = WORKER_TIMEOUT) -> SerialExecutor | DaskExecutor:
    """The executor of a run (options checked here, before any work)."""
    if workers and scheduler:
        raise TestbedError("--workers and --scheduler exclude each other (--workers starts a "
                           "local cluster, --scheduler uses an existing one)")
    if not worker_timeout > 0:
        raise TestbedError(f"worker_timeout: expected a positive number of seconds, got "
                           f"{worker_timeout!r}")
    if scheduler:
        check_scheduler(scheduler)
    if workers or scheduler:
        return DaskExecutor(workers, scheduler, worker_timeout)
    return SerialExecutor()
