"""``ik-testbed config init``: a commented experiment config to start from.

The template is a small valid config (one robot, two solvers, one random-pose task of 100
targets: a run of a few seconds once the kernels are compiled) that names every top-level key
with its default and meaning, and shows the other task kinds commented out. Every key is
described in full by ``ik-testbed config --schema`` (``docs/configs.md``).
"""

from __future__ import annotations

from pathlib import Path

from testbed.errors import ConfigError

TEMPLATE = '''\
# An ik-testbed experiment (TOML). Run it with:   ik-testbed run {path}
# then:   ik-testbed report results/<name>
# Every key, its type, default, unit and bounds: ik-testbed config --schema
# Units: metres, radians, seconds.

name = "my_experiment"          # names the output directory results/<name>: letters, digits, ._-
description = "what this run is for (printed in the report)"
robots = ["nero"]               # built-in names (ik-testbed list) or URDF file paths
# tolerance = "default"         # verification: default (1e-5 m, 1e-4 rad), trac_ik, loose
# time_budget = 0.05            # s per solve: a deadline for every solver that takes one
# repetitions = 1               # times every task is run
# resample = false              # repetitions draw new targets (true) or reuse them (false)
# timing = ["blocked"]          # and/or "interleaved" (solvers take turns per target)
# chunk_size = 1000             # targets per shard (unset: each solver's default, ~2 s)
# seed = 0                      # base seed of every task's targets
# baseline = "pinocchio_dls"    # the variant speed ratios divide by

# One [[solvers]] table per solver (ik-testbed list; options: ik-testbed list --solver NAME).
[[solvers]]
name = "arm_angle"

[[solvers]]
name = "pinocchio_dls"
# label = "dls"                 # the variant's name instead of the solver's
# options = {{ restarts = [0, 50] }}   # a list of values expands into one variant per value

# One [[tasks]] table per task, chosen by kind.
[[tasks]]
kind = "random_poses"           # reachable targets: FK of random joints within the limits
n = 100
# seed_policy = "neutral"       # initial guess: neutral (mid-range), random, near (+ sigma)

# A trajectory: a path of poses solved in order (continuity and jumps are measured).
# [[tasks]]
# kind = "trajectory"
# name = "circle"
# path = "circle"               # line, circle, arc, joints, random_joints
# n = 200
# radius = 0.05
# start_q = [0.3, 0.6, -0.4, 1.2, 0.5, 0.3, -0.2]   # the robot's joint count

# Self-motion: sweep the arm angle at fixed targets (S-R-S arms).
# [[tasks]]
# kind = "self_motion"
# n = 10
# n_psi = 73
'''
"""The template; ``{path}`` is the file it is written to."""


def template_text(path: str | Path = "experiment.toml") -> str:
    """The template config naming ``path`` in its first comment."""
    return TEMPLATE.format(path=path)


def write_template(path: str | Path) -> Path:
    """Write the template to ``path``; refuses (:class:`ConfigError`) to replace a file."""
    out = Path(path)
    if out.exists():
        raise ConfigError(f"{str(out)[:200]}: exists; config init never replaces a file "
                          "(give another path or remove it)")
    if out.suffix != ".toml":
        raise ConfigError(f"{str(out)[:200]}: expected a .toml file name")
    try:
        with out.open("x", encoding="utf-8") as handle:
            handle.write(template_text(out))
    except OSError as exc:
        raise ConfigError(f"{str(out)[:200]}: cannot write it ({exc.strerror or exc})") \
            from None
    return out
