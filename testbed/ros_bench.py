"""How many good targets a ROS node answers while a hostile stream floods its ``target_pose``.

``python -m testbed.ros_bench [--solver NAME ...] [--out results/ros_hostile]`` starts one
``ik-testbed ros-node`` process per solver (NERO, its own ``ROS_DOMAIN_ID``) and, from this
process, publishes 8 good probe targets ``probe_period`` s apart while a stream of unreachable
targets runs at 200 Hz:

* ``none``: no stream (every probe must be answered: the probes are good);
* ``far``: rigid targets 1 km away and 1e300 m away, alternating (the node refuses them by
  its reach bound, no solve);
* ``near``: targets inside the reach bound that no joint vector within the limits reaches
  (the FK of an elbow beyond its limit): each is solved, up to the node's time budget.

A probe counts as answered when a ``joint_states`` message that reaches the probe's pose (the
harness's verdict, :func:`testbed.verify.verify`, in this process) arrives before the next
probe (the probes lie centimetres apart, far beyond the verification tolerance). The probes are
distinct poses that every solver reaches from the previous probe's answer without a budget
(:func:`good_probe_targets`: answers of the fixed-ψ baseline near the mid-range pose, so even
that solver has them). The table (``summary.md``) gives answered probes per solver and stream,
and the median and largest answer latency (ms, wall clock on this machine: noisy; the counts
are the result).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from testbed.errors import TestbedError

HOSTILE_RATE = 200.0
"""Hz of the hostile stream."""


def good_probe_targets(robot, count: int = 8, spread: float = 0.15, seed: int = 0
                       ) -> list[np.ndarray]:
    """``count`` distinct reachable targets near the mid-range pose, each the FK of a
    verified answer of ``arm_angle_fixed`` (so a solver restricted to one arm angle reaches
    them too) to the FK of the mid-range joints moved by up to ``spread`` rad per joint."""
    import solvers
    from testbed.verify import verify

    fixed = solvers.make("arm_angle_fixed", robot)
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    for _ in range(1000):
        q = robot.into_limits(robot.neutral + rng.uniform(-spread, spread, robot.nq))
        target = robot.fk(q)
        answer = fixed.solve(target, robot.neutral)
        if verify(robot, target, answer.q).success:
            out.append(robot.fk(answer.q))
            if len(out) == count:
                return out
    raise TestbedError(f"{robot.name}: fewer than {count} fixed-ψ probe targets found")


def near_unreachable_targets(robot, count: int = 16, seed: int = 1) -> list[np.ndarray]:
    """Targets within the reach bound that no q within the limits reaches: the FK of random
    joints with the elbow (joint 4) 0.4 rad beyond its lower limit, which no joint vector
    within the limits reaches on an S-R-S arm (the shoulder–wrist distance fixes |q4|)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        q = robot.random_q(rng)
        q[3] = robot.lower[3] - 0.4
        out.append(robot.fk(q))
    return out


def _pose_msg(PoseStamped, target: np.ndarray, base: str):
    from testbed.poses import rotation_to_quat

    msg = PoseStamped()
    msg.header.frame_id = base
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, target[:3, 3])
    w, x, y, z = map(float, rotation_to_quat(target[:3, :3]))
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = w, x, y, z
    return msg


def _far_msgs(PoseStamped, base: str) -> list:
    out = []
    for distance in (1e3, 1e300):
        msg = PoseStamped()
        msg.header.frame_id = base
        msg.pose.position.x, msg.pose.position.z = distance, 0.3
        msg.pose.orientation.w = 1.0
        out.append(msg)
    return out


def measure(solver: str, stream: str, domain: int, probe_period: float = 0.5,
            log_dir: Path | None = None, node_args: tuple[str, ...] = ()) -> dict:
    """One node process with ``solver`` (and ``node_args`` of ``ros-node``); 8 probes during
    ``stream``; the counts."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from testbed.robots import load_robot
    from testbed.verify import verify

    robot = load_robot("nero")
    probes = good_probe_targets(robot)
    hostile = {"none": [], "far": _far_msgs(PoseStamped, robot.base),
               "near": [_pose_msg(PoseStamped, t, robot.base)
                        for t in near_unreachable_targets(robot)]}[stream]
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    log = open(log_dir / f"{solver}_{stream}.log", "w") if log_dir else subprocess.DEVNULL
    node = subprocess.Popen([sys.executable, "-m", "testbed", "ros-node", "--robot", "nero",
                             "--solver", solver, *node_args], env=env, stdout=log,
                            stderr=subprocess.STDOUT)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    rclpy.init()
    client = rclpy.create_node("ros_bench_client")
    received: list[tuple[float, np.ndarray]] = []
    client.create_subscription(JointState, "joint_states",
                               lambda m: received.append((time.perf_counter(),
                                                          np.array(m.position))), 100)
    publisher = client.create_publisher(PoseStamped, "target_pose", 100)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor()
    executor.add_node(client)
    try:
        deadline = time.perf_counter() + 300  # imports, warm-up and discovery of a slow peer
        while not received and time.perf_counter() < deadline and node.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        if not received:
            return {"solver": solver, "stream": stream, "answered": None,
                    "note": f"node did not start (exit {node.poll()})"}
        while publisher.get_subscription_count() == 0 and time.perf_counter() < deadline:
            executor.spin_once(timeout_sec=0.05)  # the node's subscription is matched too
        sent: list[float] = []
        period = 1.0 / HOSTILE_RATE
        start = time.perf_counter()
        clock = {"next": start, "k": 0}

        def spin_until(moment: float) -> None:
            """Spin, publishing the hostile stream on schedule (late messages are sent in a
            burst, so the mean rate holds when this process is starved of CPU)."""
            while (now := time.perf_counter()) < moment:
                while hostile and now >= clock["next"]:
                    publisher.publish(hostile[clock["k"] % len(hostile)])
                    clock["k"] += 1
                    clock["next"] += period
                executor.spin_once(timeout_sec=max(0.0, min(clock["next"], moment) - now))

        for i, probe in enumerate(probes):
            spin_until(start + (i + 0.5) * probe_period)
            publisher.publish(_pose_msg(PoseStamped, probe, robot.base))
            sent.append(time.perf_counter())
        end = time.perf_counter() + probe_period
        spin_until(end)
        k = clock["k"]
        latencies = []
        for i, (probe, at) in enumerate(zip(probes, sent)):
            until = sent[i + 1] if i + 1 < len(sent) else end
            for stamp, q in received:
                if at <= stamp <= until and verify(robot, probe, q).success:
                    latencies.append(stamp - at)
                    break
        rate = k / (time.perf_counter() - start) if hostile else 0.0
        return {"solver": solver, "stream": stream, "answered": len(latencies),
                "probes": len(probes), "hostile_sent": k, "hostile_rate": rate,
                "median_ms": 1e3 * float(np.median(latencies)) if latencies else math.nan,
                "max_ms": 1e3 * max(latencies) if latencies else math.nan, "note": ""}
    finally:
        executor.shutdown()
        client.destroy_node()
        rclpy.shutdown()
        node.terminate()
        try:
            node.wait(timeout=30)
        except subprocess.TimeoutExpired:
            node.kill()
        if log_dir:
            log.close()


def _table(rows: list[dict], streams: list[str]) -> str:
    timed = [s for s in ("far", "near") if s in streams]
    head = "| solver | " + " | ".join(f"answered, {s}" for s in streams) + " | " + \
        " | ".join(f"latency ms during {s} (median / max)" for s in timed) + " |"
    lines = [head, "|" + "---|" * (len(streams) + len(timed) + 1)]
    for solver in dict.fromkeys(r["solver"] for r in rows):
        mine = {r["stream"]: r for r in rows if r["solver"] == solver}
        cells = []
        for s in streams:
            r = mine.get(s)
            cells.append("–" if r is None or r["answered"] is None else
                         f"{r['answered']}/{r['probes']}")
        for s in [s for s in ("far", "near") if s in streams]:
            r = mine.get(s)
            cells.append("–" if r is None or not r.get("answered") else
                         f"{r['median_ms']:.1f} / {r['max_ms']:.1f}")
        lines.append(f"| {solver} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the measurement for every (or each named) solver; write ``OUT/summary.md``."""
    import solvers

    parser = argparse.ArgumentParser(prog="python -m testbed.ros_bench",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--solver", action="append", help="solver (repeatable; default all)")
    parser.add_argument("--stream", action="append", choices=["none", "far", "near"],
                        help="hostile stream (repeatable; default all three)")
    parser.add_argument("--out", default="results/ros_hostile", help="output directory")
    parser.add_argument("--domain", type=int, default=61, help="first ROS_DOMAIN_ID to use")
    parser.add_argument("--target-rate", help="ros-node --target-rate (default: the node's)")
    args = parser.parse_args(argv)
    node_args = ("--target-rate", args.target_rate) if args.target_rate else ()
    names = args.solver or solvers.available()
    streams = args.stream or ["none", "far", "near"]
    out = Path(args.out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    rows = []
    for i, name in enumerate(names):
        for j, stream in enumerate(streams):
            row = measure(name, stream, args.domain + (i * len(streams) + j) % 40,
                          log_dir=out / "logs", node_args=node_args)
            rows.append(row)
            print(f"{name:16s} {stream:5s} answered {row['answered']}/{row.get('probes', 8)} "
                  f"hostile {row.get('hostile_rate', 0):.0f} Hz {row['note']}", flush=True)
    load = os.getloadavg()
    command = "python -m testbed.ros_bench" + " ".join(["", *(argv or sys.argv[1:])])
    text = (f"# ROS node under a hostile stream\n\nGenerated by `{command}` "
            f"(load average at the end {load[0]:.1f}, {os.cpu_count()} cores; node options: "
            f"{' '.join(node_args) or 'defaults'}). 8 probes 0.5 s "
            f"apart; hostile stream at {HOSTILE_RATE:.0f} Hz (module docstring of "
            f"`testbed/ros_bench.py`).\n\n{_table(rows, streams)}\n")
    (out / "summary.md").write_text(text)
    print(f"wrote {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
