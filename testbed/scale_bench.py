"""``ik-testbed bench --scaling``: serial against ``--workers 2``, wall time and peak memory.

Three measurements, each in fresh processes:

1. the machine's own ceiling: a trivial CPU-bound job (a pure-Python loop) in one process,
   then in N processes at once — the speed-up N processes can get here at best;
2. ``experiments/scale_arm_angle.toml`` (10⁶ arm_angle solves): serial and with N Dask
   workers, and the bare ``solve`` loop over the same number of targets, so the harness's
   cost is a ratio;
3. a config of every solver (default ``experiments/random_poses.toml`` limited to one robot,
   one repetition and the blocked mode): serial and with N workers.

Peak RSS is each run's own: the largest peak resident set (``VmHWM``) of the run's process or
of any process below it, polled while it runs (:func:`child_usage`), not a sum over processes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from testbed.errors import TestbedError

ROOT = Path(__file__).resolve().parents[1]


def _spin(n: int) -> int:
    total = 0
    for i in range(n):
        total += i * i % 7
    return total


def ceiling(processes: int, loops: int = 20_000_000) -> dict[str, float]:
    """Seconds of a CPU-bound loop alone and in ``processes`` processes at once; speed-up."""
    code = f"import testbed.scale_bench as s; s._spin({loops})"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    one = time.perf_counter() - start
    start = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env) for _ in range(processes)]
    for p in procs:
        p.wait()
    many = time.perf_counter() - start
    return {"one_s": one, "many_s": many, "speedup": processes * one / many}


def _descendants(root: int) -> list[int]:
    """``root`` and every process below it (from ``/proc/*/stat``)."""
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat[stat.rindex(")") + 2:].split()[1])
        parents.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += parents.get(pid, [])
    return out


def _high_water_kb(pid: int) -> int | None:
    """``VmHWM`` of a process (kB): the peak resident set of its current program."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        return None
    return None


def child_usage(command: list[str], env: dict[str, str] | None = None, period: float = 0.05
                ) -> tuple[float, float, int, str]:
    """(wall s, peak RSS MB, exit code, stderr) of one child process and its descendants.

    The peak is the largest ``VmHWM`` (the peak resident set of a process's current program,
    from ``/proc/<pid>/status``) of the child and of every process below it (Dask workers),
    polled every ``period`` s until the child exits. Neither ``RUSAGE_CHILDREN`` (the largest
    child this process ever waited for) nor the ``ru_maxrss`` of ``os.wait4`` (which starts
    from the forking parent's own peak on Linux) is the child's own figure. Without ``/proc``
    the ``os.wait4`` figure is returned."""
    peaks: dict[int, int] = {}
    with tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=err)
        while True:
            if Path("/proc").is_dir():
                for pid in _descendants(proc.pid):
                    value = _high_water_kb(pid)
                    if value is not None:
                        peaks[pid] = max(peaks.get(pid, 0), value)
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            time.sleep(period)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read().decode(errors="replace")
    peak_kb = max(peaks.values()) if peaks else usage.ru_maxrss
    return wall, peak_kb / 1024, proc.returncode, text


def _timed_run(args: list[str]) -> dict[str, Any]:
    """Wall time and peak RSS (MB, :func:`child_usage`) of ``ik-testbed ARGS``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    wall, peak, code, err = child_usage([sys.executable, "-m", "testbed", *args], env)
    if code != 0:
        raise TestbedError(f"ik-testbed {' '.join(args)} failed: {err[-800:]}")
    return {"wall_s": wall, "peak_rss_mb": peak}


def bare_arm_angle(n: int) -> float:
    """Seconds of n bare ``solve`` calls of arm_angle on NERO (same target kind), no harness."""
    code = f"""
import time, numpy as np, solvers
from testbed import load_robot, random_reachable_targets
robot = load_robot("nero"); s = solvers.make("arm_angle", robot); s.warmup()
targets, _ = random_reachable_targets(robot, 20000, 7)
seed = robot.neutral
reps = {n} // len(targets)
start = time.perf_counter()
for _ in range(reps):
    for t in targets:
        s.solve(t, seed)
print((time.perf_counter() - start) * {n} / (reps * len(targets)))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    return float(out.stdout.strip().splitlines()[-1])


def run_scaling(workers: int = 2, sweep_config: str | None = None, robot: str = "nero",
                out: str | Path = "results/bench_scaling") -> dict[str, Any]:
    """All three measurements (module docstring); prints them and writes ``scaling.json``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures: dict[str, Any] = {"workers": workers, "ceiling": ceiling(workers)}
    print(f"ceiling: a CPU-bound loop {figures['ceiling']['one_s']:.2f} s alone, "
          f"{figures['ceiling']['many_s']:.2f} s as {workers} processes at once: "
          f"speed-up {figures['ceiling']['speedup']:.2f}×")
    with tempfile.TemporaryDirectory() as tmp:
        big = str(ROOT / "experiments" / "scale_arm_angle.toml")
        serial = _timed_run(["run", big, "--out", f"{tmp}/s", "--no-progress"])
        parallel = _timed_run(["run", big, "--out", f"{tmp}/p", "--no-progress",
                               "--workers", str(workers)])
        bare = bare_arm_angle(1_000_000)
        figures["arm_angle_1e6"] = {"serial": serial, "workers": parallel, "bare_solve_s": bare,
                                    "harness_ratio_serial": serial["wall_s"] / bare}
        print(f"10⁶ arm_angle solves: bare solve loop {bare:.1f} s; run serial "
              f"{serial['wall_s']:.1f} s ({serial['wall_s'] / bare:.1f}× bare, peak RSS "
              f"{serial['peak_rss_mb']:.0f} MB); --workers {workers} {parallel['wall_s']:.1f} s "
              f"(speed-up {serial['wall_s'] / parallel['wall_s']:.2f}×)")
        if sweep_config:
            args = ["run", sweep_config, "--robot", robot, "--no-progress"]
            serial = _timed_run([*args, "--out", f"{tmp}/ss"])
            parallel = _timed_run([*args, "--out", f"{tmp}/sp", "--workers", str(workers)])
            figures["sweep"] = {"config": sweep_config, "robot": robot, "serial": serial,
                                "workers": parallel}
            print(f"sweep {sweep_config} on {robot}: serial {serial['wall_s']:.0f} s (peak RSS "
                  f"{serial['peak_rss_mb']:.0f} MB), --workers {workers} "
                  f"{parallel['wall_s']:.0f} s (speed-up "
                  f"{serial['wall_s'] / parallel['wall_s']:.2f}×, ceiling "
                  f"{figures['ceiling']['speedup']:.2f}×)")
    (out / "scaling.json").write_text(json.dumps(figures, indent=2))
    return figures
