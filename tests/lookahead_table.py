"""The lookahead table of ``docs/continuity.md``: the online tracker (``greedy``) with and
without a lookahead, and the ``global`` mode, on every joint-defined path of
``experiments/harsh_paths.toml`` (continuous by construction: the FK of a joint path) and on
the 1 kHz sine streams of ``ik-testbed bench --stream``.

Every answer is verified independently of the solver (Pinocchio FK of the robot and its
limits, :func:`testbed.verify.verify`), and the largest step is the harness's metric
(:func:`testbed.metrics.verified_steps`: from the last verified configuration, the seed before
the first). Time per sample: the whole ``solve_trajectory`` call divided by the samples, one
call per mode in one process (the host's load is printed beside it).

Run ``.venv/bin/python -m tests.lookahead_table [--lookahead 16,64,256] [--out DIR]``; it
prints the Markdown table and writes it into ``DIR/README.md`` when ``--out`` is given.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HARSH = ROOT / "experiments" / "harsh_paths.toml"
STREAM_SAMPLES = 8000
VENDOR_NERO = "tests/data/nero_description.urdf"  # the vendor's NERO URDF (near-S-R-S)


def joint_paths() -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(robot, path name, targets, start) of every joint-defined trajectory task of the harsh
    config, then the 8 s streams of NERO, iiwa14 and the vendor's NERO URDF."""
    from testbed.config import load_config
    from testbed.robots import load_robot
    from testbed.runner import build_task
    from testbed.stream_bench import sine_stream

    config = load_config(HARSH)[0]
    cases = []
    for task in config.tasks:
        if getattr(task, "path", None) not in ("joints", "random_joints"):
            continue
        for name in config.task_robots(task):
            robot = load_robot(name)
            inst = build_task(robot, task, config.seed)
            cases.append((name, task.name, inst.targets, inst.start))
    for name in ("nero", "iiwa14", VENDOR_NERO):
        robot = load_robot(name)
        joints = sine_stream(robot, STREAM_SAMPLES)
        targets = np.stack([robot.fk(q) for q in joints[1:]])
        cases.append((name, f"stream {STREAM_SAMPLES} samples", targets, joints[0]))
    return cases


def _largest(robot, targets: np.ndarray, start: np.ndarray, results) -> tuple[float, int]:
    """(largest verified step, unverified samples) of one mode's answers."""
    from testbed.metrics import verified_steps
    from testbed.verify import verify

    q = np.array([np.full(robot.nq, np.nan) if r.q is None else r.q for r in results])
    ok = np.array([r.q is not None and verify(robot, t, r.q).success
                   for t, r in zip(targets, results)])
    steps = verified_steps(robot, start, q, ok)
    return float(np.nanmax(steps)) if ok.any() else float("nan"), int((~ok).sum())


def table(lookaheads: list[int]) -> list[str]:
    """The Markdown table (module docstring)."""
    import solvers
    from testbed.robots import load_robot

    modes = [("greedy", {}, "greedy")] + [
        (f"lookahead {n}", {"lookahead": n}, "greedy") for n in lookaheads] + [
        ("global", {}, "global")]
    head = "| robot | path | samples | " + " | ".join(m[0] for m in modes) + " |"
    lines = [head, "|" + "---|" * (3 + len(modes))]
    seconds = {m[0]: [] for m in modes}
    for name, path, targets, start in joint_paths():
        robot = load_robot(name)
        cells = []
        for label, options, continuity in modes:
            solver = solvers.make("arm_angle", robot, **options)
            solver.solve_trajectory(targets[:2], start, continuity)  # compile / load first
            began = time.perf_counter()
            results = solver.solve_trajectory(targets, start, continuity)
            seconds[label].append((time.perf_counter() - began) / len(targets))
            largest, bad = _largest(robot, targets, start, results)
            cell = f"{largest:.3g}" + (f" ({bad})" if bad else "")
            cells.append(f"**{cell}**" if largest <= 0.05 and not bad else cell)
        lines.append(f"| {name} | {path} | {len(targets)} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    medians = [f"{1e6 * float(np.median(seconds[m[0]])):.0f}" for m in modes]
    lines.append("| | median µs per sample (over paths) | | " + " | ".join(medians) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else "")
    parser.add_argument("--lookahead", default="16,64,256,1024",
                        help="comma-separated lookaheads in samples (default 16,64,256,1024)")
    parser.add_argument("--out", default=None, help="write DIR/README.md with the table")
    args = parser.parse_args()
    lookaheads = [int(v) for v in args.lookahead.split(",") if v]
    load = os.getloadavg()[0]
    lines = table(lookaheads)
    text = "\n".join([
        "# Online tracking with a lookahead", "",
        "Generated by `python -m tests.lookahead_table` (module docstring: what is measured). "
        "Largest step per path in rad, by the harness's rule (between verified "
        "configurations, the seed step included); (n) samples not verified; **bold**: within "
        f"the 0.05 rad goal. Host load average at the start: {load:.1f} on {os.cpu_count()} "
        "cores.", "", *lines, ""])
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "README.md").write_text(text)


if __name__ == "__main__":
    main()
