"""System metadata stored with every result: versions, CPU, git state, date, host load."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

PACKAGES = ("ik-testbed", "pin", "mink", "mujoco", "numpy", "numba", "qpsolvers", "daqp", "osqp",
            "pandas", "pyarrow", "pydantic")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _cpu_mhz() -> list[float] | None:
    """Current frequency (MHz) of each CPU this process may run on, where the system shows it
    (``/sys/.../cpufreq/scaling_cur_freq``, else ``/proc/cpuinfo``'s "cpu MHz"); None if not."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    out = []
    for cpu in cpus:
        try:
            text = Path(f"/sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_cur_freq").read_text()
            out.append(int(text.strip()) / 1000.0)
        except (OSError, ValueError):
            break
    if out and len(out) == len(cpus):
        return out
    try:
        mhz = [float(line.split(":", 1)[1]) for line in
               Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("cpu MHz")]
    except (OSError, ValueError):
        return None
    return mhz or None


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask; ``os.cpu_count()`` elsewhere)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def host_load() -> dict:
    """The host's load now: load averages over 1, 5 and 15 min (runnable processes, from
    ``os.getloadavg``), CPUs of the machine and usable by this process, their frequencies
    (MHz, where readable), the host name and the UTC time. A load above the usable CPUs means
    processes waited for a core: wall-clock figures are then inflated."""
    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except OSError:
        load = None
    mhz = _cpu_mhz()
    return {"time_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "host": platform.node(), "load_avg": load, "cpu_count": os.cpu_count(),
            "cpus_usable": usable_cpus(),
            "cpu_mhz": None if mhz is None else [round(v) for v in mhz]}


def load_warning(meta: dict) -> str | None:
    """A sentence when the host's 1-minute load average exceeded its usable CPUs at the start
    or end of a run session or after a shard (:func:`host_load` records), else None."""
    samples = []
    for session in meta.get("host_load") or []:
        samples += [session.get("start"), session.get("end")]
    samples += [info.get("load") for info in (meta.get("shards") or {}).values()]
    worst = None
    for sample in samples:
        if not sample or not sample.get("load_avg"):
            continue
        ratio = sample["load_avg"][0] / max(sample.get("cpus_usable") or 1, 1)
        if worst is None or ratio > worst[0]:
            worst = (ratio, sample)
    if worst is None or worst[0] <= 1.0:
        return None
    sample = worst[1]
    return (f"the host was overloaded: 1-minute load average up to {sample['load_avg'][0]:g} "
            f"on {sample.get('cpus_usable')} usable CPUs ({sample.get('host')}, "
            f"{sample.get('time_utc')}); wall-clock times are inflated, and the verified % of "
            "clock-limited solvers depends on the load")


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def system_metadata() -> dict:
    """Package versions, CPU model and count, thread settings, git commit and dirty flag (tracked
    files outside ``results/`` modified), date."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    # dirty = tracked source changed; regenerated results/ do not make the code dirty
    status = _git("status", "--porcelain", "--untracked-files=no", "--", ".", ":!results")
    return {
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "thread_env": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                       "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")},
        "packages": versions,
    }
