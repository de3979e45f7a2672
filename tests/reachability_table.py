"""The reachability figures of ``docs/runs.md``: unreachable points of the documented circle
(r = 0.05 m, n = 200) on each S-R-S robot, with the default start (a seeded random
configuration halfway to mid-range, redrawn away from singularities,
:func:`testbed.tasks.trajectory.default_start`) against the plain halfway-to-mid-range draw
(the first draw of the same generator), for config seed 2026 and seeds 0-39.

Run ``python -m tests.reachability_table`` (about a minute).
"""

from __future__ import annotations

import numpy as np

from testbed import load_robot
from testbed.paths import circle_path
from testbed.runner import build_task, task_seed
from testbed.tasks import TrajectorySpec
from testbed.tasks.reachability import classify_poses, counts

SPEC = TrajectorySpec(kind="trajectory", name="circle", path="circle", radius=0.05, n=200)


def plain_start_unreachable(robot, config_seed: int) -> int:
    """Unreachable points when the start is the first halfway-to-mid-range draw."""
    rng = np.random.default_rng([task_seed(config_seed, robot.name, SPEC.name), 1])
    start = robot.random_q(rng) * 0.5 + robot.neutral * 0.5
    targets = circle_path(robot.fk(start), SPEC.radius, SPEC.plane, SPEC.n)
    return counts(classify_poses(robot, targets))["unreachable"]


def default_start_unreachable(robot, config_seed: int) -> int:
    """Unreachable points with the runner's default start."""
    return counts(build_task(robot, SPEC, config_seed).reachability)["unreachable"]


def main() -> None:
    """Print the table."""
    print("| robot | start | unreachable of 200, seed 2026 | seeds 0-39 with unreachable "
          "points | unreachable points over seeds 0-39 |")
    print("|---|---|---|---|---|")
    for name in ("nero", "iiwa14", "hu2020"):
        robot = load_robot(name)
        for label, count in (("halfway to mid-range", plain_start_unreachable),
                             ("default (away from singularities)", default_start_unreachable)):
            seeds = [count(robot, seed) for seed in range(40)]
            print(f"| {name} | {label} | {count(robot, 2026)} | {sum(s > 0 for s in seeds)} "
                  f"of 40 | {sum(seeds)} of 8000 |")


if __name__ == "__main__":
    main()
