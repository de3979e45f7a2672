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
import shutil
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


def _cpu_ticks(pid: int) -> int | None:
    """User + system CPU time of a process so far, in clock ticks (``/proc/<pid>/stat``
    fields 14 and 15; None if it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    return int(fields[11]) + int(fields[12])


def child_run(command: list[str], env: dict[str, str] | None = None, period: float = 0.05
              ) -> dict[str, Any]:
    """One child process and its descendants, measured: ``wall_s``, ``peak_rss_mb``,
    ``cpu_s``, ``code`` (exit code) and ``stderr``.

    The peak is the largest ``VmHWM`` (the peak resident set of a process's current program,
    from ``/proc/<pid>/status``) of the child and of every process below it (Dask workers),
    polled every ``period`` s until the child exits. Neither ``RUSAGE_CHILDREN`` (the largest
    child this process ever waited for) nor the ``ru_maxrss`` of ``os.wait4`` (which starts
    from the forking parent's own peak on Linux) is the child's own figure. Without ``/proc``
    the ``os.wait4`` figure is returned.

    ``cpu_s`` is the CPU time (user + system, s) of the child and of every process below it:
    the larger of the ``os.wait4`` figure (the child and the descendants it waited for) and
    the sum of the last values polled from ``/proc/<pid>/stat`` of the child and of each
    process below it (which counts descendants nobody waited for, such as Dask workers; at
    most ``period`` s of a process's last CPU is missed). Both are at most the true figure.
    On a shared host it is the figure that does not grow with the other jobs' load, where the
    wall time does."""
    peaks: dict[int, int] = {}
    ticks: dict[int, int] = {}
    hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    with tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=err)
        while True:
            if Path("/proc").is_dir():
                for pid in _descendants(proc.pid):
                    value = _high_water_kb(pid)
                    if value is not None:
                        peaks[pid] = max(peaks.get(pid, 0), value)
                    used = _cpu_ticks(pid)
                    if used is not None:
                        ticks[pid] = max(ticks.get(pid, 0), used)
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            time.sleep(period)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read().decode(errors="replace")
    peak_kb = max(peaks.values()) if peaks else usage.ru_maxrss
    below = sum(v for p, v in ticks.items() if p != proc.pid) / hz
    own = usage.ru_utime + usage.ru_stime  # the child and the descendants it waited for
    cpu = max(own, ticks.get(proc.pid, 0) / hz + below) if ticks else own
    return {"wall_s": wall, "peak_rss_mb": peak_kb / 1024, "cpu_s": cpu,
            "code": proc.returncode, "stderr": text}


def child_usage(command: list[str], env: dict[str, str] | None = None, period: float = 0.05
                ) -> tuple[float, float, int, str]:
    """(wall s, peak RSS MB, exit code, stderr) of one child process and its descendants
    (:func:`child_run`)."""
    run = child_run(command, env, period)
    return run["wall_s"], run["peak_rss_mb"], run["code"], run["stderr"]


def _timed_run(args: list[str]) -> dict[str, Any]:
    """Wall time, CPU time (s) and peak RSS (MB) of ``ik-testbed ARGS`` (:func:`child_run`)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = child_run([sys.executable, "-m", "testbed", *args], env)
    if run["code"] != 0:
        raise TestbedError(f"ik-testbed {' '.join(args)} failed: {run['stderr'][-800:]}")
    return {"wall_s": run["wall_s"], "peak_rss_mb": run["peak_rss_mb"], "cpu_s": run["cpu_s"]}


def bare_arm_angle_times(n: int) -> tuple[float, float]:
    """(wall s, CPU s) of n bare ``solve`` calls of arm_angle on NERO (the grid's kind of
    targets, neutral seed), no harness, in a fresh process (the loop alone is timed)."""
    code = f"""
import time, numpy as np, solvers
from testbed import load_robot, random_reachable_targets
robot = load_robot("nero"); s = solvers.make("arm_angle", robot); s.warmup()
targets, _ = random_reachable_targets(robot, 20000, 7)
seed = robot.neutral
reps = max({n} // len(targets), 1)
start, cpu = time.perf_counter(), time.process_time()
for _ in range(reps):
    for t in targets:
        s.solve(t, seed)
scale = {n} / (reps * len(targets))
print((time.perf_counter() - start) * scale, (time.process_time() - cpu) * scale)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall, cpu = out.stdout.strip().splitlines()[-1].split()
    return float(wall), float(cpu)


def bare_arm_angle(n: int) -> float:
    """Wall seconds of n bare ``solve`` calls of arm_angle on NERO
    (:func:`bare_arm_angle_times`)."""
    return bare_arm_angle_times(n)[0]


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


# ------------------------------------------------------------------ the bookkeeping grid
GRID_SIZES = (1_000, 10_000, 100_000, 1_000_000)
"""Targets of the runs of :func:`run_grid` (default)."""
GRID_CHUNKS = (100, 1_000, 10_000, 100_000)
"""``chunk_size`` values of the runs of :func:`run_grid` (default; 0: the config default)."""


def grid_config(n: int, chunk: int | None) -> str:
    """The config text of a grid run: ``n`` random reachable NERO targets solved by
    arm_angle alone (neutral seeds, as :func:`bare_arm_angle`), ``chunk`` targets per shard
    (None: the config's default ``chunk_size``)."""
    chunk_line = f"chunk_size = {chunk}\n" if chunk else ""
    return (f'name = "scale_grid"\nrobots = ["nero"]\ntime_budget = 0.05\nseed = 7\n'
            f'{chunk_line}[[solvers]]\nname = "arm_angle"\n[[tasks]]\nkind = "random_poses"\n'
            f"n = {n}\n")


def _session_seconds(run_dir: Path) -> tuple[float, float]:
    """(the run's own wall seconds from its metadata, its solvers' set-up seconds)."""
    meta = json.loads((run_dir / "metadata.json").read_text())
    setup = sum(float(v) for per in (meta.get("setup_seconds") or {}).values()
                for v in per.values() if isinstance(v, (int, float)))
    return float(meta.get("wall_seconds") or 0.0), setup


def _reader(command: str, run_dir: Path) -> dict[str, Any]:
    """Wall time, CPU time and peak RSS (MB) of ``ik-testbed report|verify RUN_DIR``."""
    return _timed_run([command, str(run_dir)])


def default_chunk_size() -> int:
    """The ``chunk_size`` a grid config without one gets for ``arm_angle`` (the plan's
    per-solver default, :func:`testbed.plan.default_chunk_size`; the config field's default
    where the plan has none)."""
    try:
        from testbed.plan import default_chunk_size as per_solver
    except ImportError:
        from testbed.config import ExperimentConfig

        return int(ExperimentConfig.model_fields["chunk_size"].default)
    return per_solver(["arm_angle"])


def _ceiling_pair(workers: int) -> dict[str, Any]:
    """:func:`ceiling` twice, one right after the other; the figure is their mean speed-up,
    capped at ``workers`` (more than N× on N CPUs means the one-process reference was slowed
    by other jobs)."""
    pair = [ceiling(workers), ceiling(workers)]
    speedups = [c["speedup"] for c in pair]
    return {"runs": pair, "speedup": min(sum(speedups) / 2, float(workers)),
            "speedups": speedups}


def run_grid(sizes: tuple[int, ...] = GRID_SIZES, chunks: tuple[int, ...] = GRID_CHUNKS,
             workers: int = 2, out: str | Path = "results/scale",
             readers_at: int | None = None, readers: bool = True) -> dict[str, Any]:
    """The harness's cost per target across run sizes and chunk sizes, against the bare
    ``solve`` loop; peak RSS of each run, of ``report`` and ``verify`` on the run of
    ``readers_at`` targets (default: the largest size) with the default chunk size, and
    ``--workers`` against the machine's ceiling (:func:`ceiling`) on that run. Every run is
    ``ik-testbed run`` in a fresh process (:func:`child_run`); prints the table and writes
    ``grid.json`` and ``grid.md`` into ``out``.

    Columns: the process's wall time (imports included), the run's own wall time
    (``metadata.json`` → ``wall_seconds``), the solvers' set-up (construction and JIT,
    ``setup_seconds``), per target the run's wall time less the set-up over the targets, as µs
    and as a multiple of the bare loop's wall time per target; then the process's CPU time
    and, per target, the CPU time less that of a 1-target run of the same config (the
    process's fixed cost: imports, kernels loaded, robot model) over the targets, as µs and as
    a multiple of the bare loop's CPU time per target. On a shared host the CPU ratio is the
    one that does not move with the other jobs' load. ``readers`` False skips ``report`` and
    ``verify`` (the ``--workers`` runs are still made)."""
    default_chunk = default_chunk_size()
    readers_at = max(sizes) if readers_at is None else readers_at
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lines: list[str] = []

    def say(line: str = "") -> None:
        print(line, flush=True)
        lines.append(line)

    from testbed.bench_rules import format_load, load_average

    bare_n = 200_000
    bare = [bare_arm_angle_times(bare_n)]
    figures: dict[str, Any] = {"default_chunk_size": default_chunk, "workers": workers,
                               "runs": [], "load_average": {"before": load_average()}}
    say(f"bare arm_angle solve loop (NERO, neutral seed, {bare_n} solves): "
        f"{bare[0][0] / bare_n * 1e6:.2f} µs per target wall, "
        f"{bare[0][1] / bare_n * 1e6:.2f} µs CPU; {format_load(figures['load_average']['before'])}")
    readers_dir: Path | None = None
    with tempfile.TemporaryDirectory() as tmp:
        one = Path(tmp) / "grid_1.toml"
        one.write_text(grid_config(1, None))
        fixed = _timed_run(["run", str(one), "--out", f"{tmp}/one", "--no-progress"])
        figures["fixed_process"] = fixed
        say(f"a 1-target run (the process's fixed cost): {fixed['wall_s']:.1f} s wall, "
            f"{fixed['cpu_s']:.1f} CPU-s")
        say()
        say("| targets | chunk_size | shards | process wall s | run wall s | set-up s | "
            "µs per target | × bare | process CPU s | CPU µs per target | CPU × bare | "
            "peak RSS MB |")
        say("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        bare_wall, bare_cpu = bare[0][0] / bare_n, bare[0][1] / bare_n
        for n in sizes:
            for chunk in sorted({*chunks, default_chunk}):
                if chunk > n and chunk != default_chunk:
                    continue
                config = Path(tmp) / f"grid_{n}_{chunk}.toml"
                config.write_text(grid_config(n, None if chunk == default_chunk else chunk))
                run_dir = Path(tmp) / f"run_{n}_{chunk}"
                usage = _timed_run(["run", str(config), "--out", str(run_dir),
                                    "--no-progress"])
                wall, setup = _session_seconds(run_dir)
                per = max(wall - setup, 0.0) / n
                cpu_per = max(usage["cpu_s"] - fixed["cpu_s"], 0.0) / n
                row = {"n": n, "chunk_size": chunk, "shards": -(-n // chunk),
                       "default": chunk == default_chunk, **usage, "run_wall_s": wall,
                       "setup_s": setup, "us_per_target": per * 1e6,
                       "ratio_vs_bare": per / bare_wall, "cpu_us_per_target": cpu_per * 1e6,
                       "cpu_ratio_vs_bare": cpu_per / bare_cpu}
                figures["runs"].append(row)
                mark = " (default)" if chunk == default_chunk else ""
                say(f"| {n} | {chunk}{mark} | {row['shards']} | {usage['wall_s']:.1f} | "
                    f"{wall:.1f} | {setup:.1f} | {per * 1e6:.2f} | {per / bare_wall:.2f} | "
                    f"{usage['cpu_s']:.1f} | {cpu_per * 1e6:.2f} | {cpu_per / bare_cpu:.2f} | "
                    f"{usage['peak_rss_mb']:.0f} |")
                if n == readers_at and chunk == default_chunk:
                    readers_dir = Path(tmp) / "readers"
                    run_dir.rename(readers_dir)
                else:
                    shutil.rmtree(run_dir)
        bare.append(bare_arm_angle_times(bare_n))
        figures["bare_us_per_target"] = [b[0] / bare_n * 1e6 for b in bare]
        figures["bare_cpu_us_per_target"] = [b[1] / bare_n * 1e6 for b in bare]
        say()
        say(f"bare solve loop again at the end: {bare[1][0] / bare_n * 1e6:.2f} µs per target "
            f"wall, {bare[1][1] / bare_n * 1e6:.2f} µs CPU (ratios above use the first figures)")
        if readers_dir is not None:
            run_row = next(r for r in figures["runs"]
                           if r["n"] == readers_at and r["default"])
            if readers:
                report = _reader("report", readers_dir)
                verify = _reader("verify", readers_dir)
                figures["readers"] = {"n": readers_at, "run": run_row["peak_rss_mb"],
                                      "report": report, "verify": verify}
                say()
                say(f"peak RSS on the {readers_at}-target run (chunk_size {default_chunk}): "
                    f"run {run_row['peak_rss_mb']:.0f} MB, report "
                    f"{report['peak_rss_mb']:.0f} MB ({report['wall_s']:.1f} s), verify "
                    f"{verify['peak_rss_mb']:.0f} MB ({verify['wall_s']:.1f} s)")
            shutil.rmtree(readers_dir)
            figures["workers_run"] = _workers_figures(
                Path(tmp) / f"grid_{readers_at}_{default_chunk}.toml", Path(tmp), workers, say)
    figures["load_average"]["after"] = load_average()
    say(format_load(figures["load_average"]["after"]))
    (out / "grid.json").write_text(json.dumps(figures, indent=2))
    (out / "grid.md").write_text("\n".join(lines) + "\n")
    return figures


def _workers_figures(config: Path, tmp: Path, workers: int, say: Any) -> dict[str, Any]:
    """``--workers N`` against serial on ``config``, between two measurements of the
    machine's ceiling (:func:`_ceiling_pair`, before the serial run and after the parallel
    one): wall-time speed-up, its share of the mean ceiling, and the CPU time of every
    process of each run (the parallel run's extra CPU is what the client, the scheduler, the
    workers' start and the results' transfer cost)."""
    before = _ceiling_pair(workers)
    serial = _timed_run(["run", str(config), "--out", f"{tmp}/serial", "--no-progress"])
    shutil.rmtree(tmp / "serial")
    parallel = _timed_run(["run", str(config), "--out", f"{tmp}/parallel", "--no-progress",
                           "--workers", str(workers)])
    parallel_wall, _ = _session_seconds(tmp / "parallel")
    shutil.rmtree(tmp / "parallel")
    after = _ceiling_pair(workers)
    top = min((before["speedup"] + after["speedup"]) / 2, float(workers))
    speedup = serial["wall_s"] / parallel["wall_s"]
    result = {"ceiling_before": before, "ceiling_after": after, "ceiling": top,
              "serial": serial, "workers": parallel, "parallel_run_wall_s": parallel_wall,
              "speedup": speedup, "of_ceiling": speedup / top,
              "cpu_ratio": parallel["cpu_s"] / serial["cpu_s"]}
    say(f"--workers {workers} on {config.stem}: serial {serial['wall_s']:.1f} s "
        f"({serial['cpu_s']:.1f} CPU-s), --workers {workers} {parallel['wall_s']:.1f} s "
        f"({parallel['cpu_s']:.1f} CPU-s over all its processes, {result['cpu_ratio']:.2f}× "
        f"serial's; peak RSS {parallel['peak_rss_mb']:.0f} MB per process at most): speed-up "
        f"{speedup:.2f}×; the machine's {workers}-process ceiling {top:.2f}× (a CPU-bound loop "
        f"alone vs {workers} at once, twice before the serial run: "
        f"{', '.join(f'{v:.2f}' for v in before['speedups'])}; twice after the parallel one: "
        f"{', '.join(f'{v:.2f}' for v in after['speedups'])}; capped at {workers}): "
        f"{100 * speedup / top:.0f} % of it")
    return result
