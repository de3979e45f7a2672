"""Every solver over real URDF files: which refuse a robot when built (and why), and how many
per-solve error rows the others give. The table in ``docs/runs.md`` ("Peers and robots").

Robots: the URDF files of ``tests/data`` (the vendor's NERO file at its root link ``world`` and
at ``base_link``, the Gen3-like and continuous-wrist arms, the Sawyer-like arm), the built-in
robots, and two arms of example-robot-data with their chains named (Baxter's right arm, the
Kinova Gen2 arm). Each solver that is built solves 5 random reachable targets (seed 0) from
the mid-range configuration with a 0.2 s budget.

Run ``python -m tests.peer_survey`` (about a minute).
"""

from __future__ import annotations

from pathlib import Path

import solvers
from testbed import load_robot, random_reachable_targets
from testbed.errors import SolverError
from testbed.robots import example_robot_data_dir, robot_names

DATA = Path(__file__).with_name("data")


def robots() -> list[tuple[str, str, str | None, str | None]]:
    """(label, name or file, base, tip) of every robot surveyed."""
    erd = example_robot_data_dir()
    return [("tests/data/nero_description.urdf", str(DATA / "nero_description.urdf"), None,
             None),
            ("… with base = base_link", str(DATA / "nero_description.urdf"), "base_link", None),
            ("tests/data/gen3_like.urdf", str(DATA / "gen3_like.urdf"), None, None),
            ("tests/data/srs7_continuous_wrist.urdf", str(DATA / "srs7_continuous_wrist.urdf"),
             None, None),
            ("tests/data/sawyer_like.urdf (tip right_hand)", str(DATA / "sawyer_like.urdf"),
             None, "right_hand"),
            *[(name, name, None, None) for name in robot_names()],
            ("example-robot-data Baxter, right arm",
             str(erd / "baxter_description" / "urdf" / "baxter.urdf"), "right_arm_mount",
             "right_hand_link"),
            ("example-robot-data Kinova Gen2", str(erd / "kinova_description" / "robots" /
                                                  "kinova.urdf"), None,
             "j2s6s200_end_effector")]


def survey(n: int = 5) -> list[tuple[str, int, dict[str, str], int, dict[str, str]]]:
    """Per robot: (label, solvers built, refusals {solver: reason}, error rows, first error
    message per solver)."""
    out = []
    for label, source, base, tip in robots():
        robot = load_robot(source, base=base, tip=tip)
        targets, _ = random_reachable_targets(robot, n, seed=0)
        built, refused, errors, messages = 0, {}, 0, {}
        for name in solvers.available():
            try:
                solver = solvers.make(name, robot)
            except SolverError as exc:
                refused[name] = str(exc)
                continue
            built += 1
            for target in targets:
                result = solver.solve(target, robot.neutral, time_budget=0.2)
                if result.status.value == "error":
                    errors += 1
                    messages.setdefault(name, result.message[:100])
        out.append((label, built, refused, errors, messages))
    return out


def main() -> None:
    """Print the survey as a Markdown table."""
    print("| robot | solvers built | refused when built | per-solve error rows |")
    print("|---|---|---|---|")
    for label, built, refused, errors, messages in survey():
        names = ", ".join(sorted(refused)) or "–"
        print(f"| {label} | {built} | {len(refused)} ({names}) | {errors}"
              + (f" {messages}" if messages else "") + " |")


if __name__ == "__main__":
    main()
