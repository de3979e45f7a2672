"""The rules every benchmark applies to every solver alike (``bench``, ``bench --overhead``,
``bench --tracking``), and what each benchmark records about them.

* **Seed policies** (:data:`SEED_POLICIES`): ``shared``, one mid-range configuration
  (``robot.neutral``) for every call, as a benchmark loop usually does; ``random``, a new
  configuration drawn uniformly within the joint limits for every call, as a control loop or a
  planner sees it. Solvers that cache per seed (the arm-angle kernel's seed cache, the
  locked-joint peers' library robots) are fast with the first and pay with the second, so
  per-call benchmarks report both side by side. Tracking warm-starts each sample from the
  previous answer (a new seed per call by construction) and has no shared-seed variant.
* **Repetitions and best-of** (:data:`REPEATS`): a whole-call figure (a trajectory, a batch) is
  the best of :data:`REPEATS` runs after one untimed warm-up call, for every solver; per-call
  figures are medians over all targets, every solver timed on the same targets.
* **Settings**: every solver runs with its options' defaults, which follow the library's
  documented configuration; :func:`settings_source` says where they come from (printed by the
  benchmarks, and stored with their figures).
* **Host load**: the 1, 5 and 15 min load averages are recorded before and after each
  benchmark (:func:`load_average`); on a shared host, compare ratios within one run.
"""

from __future__ import annotations

import os

import numpy as np

from testbed.errors import InvalidInputError

REPEATS = 3
"""Runs of every whole-call figure (best of them is reported), the same for every solver."""

SEED_POLICIES = {
    "shared": "one shared mid-range seed for every call",
    "random": "a new random seed within the limits per call",
}
"""Seed policies of the per-call benchmarks and what they mean."""

SETTINGS = {
    "arm_angle": "this project's closed form, options at their defaults "
                 "(solvers/arm_angle/solver.py)",
    "arm_angle_fixed": "arm_angle's closed form with ψ held at the seed's arm angle (Hu et al. "
                       "2020's non-optimised column)",
    "arm_angle_grid": "arm_angle's closed form, ψ by a 0.01 rad grid scan (the vendor's sampled "
                      "search)",
    "pinocchio_dls": "Pinocchio's documented CLIK example (damped least squares on the SE(3) log "
                     "error), joint limits by clamping",
    "mink": "mink's QP with one FrameTask (cost 1) and a ConfigurationLimit, iterated to "
            "convergence",
    "trac_ik": "TRAC-IK's defaults (solve type Speed, 5 ms timeout) with eps = 5e-6 so that its "
               "acceptance implies the default tolerance profile",
    "eaik": "EAIK's own joint locking (fixed_axes), double precision, joint 3 at the seed's "
            "value",
    "ik_geo": "ik-geo's spherical_two_intersecting family on the 6R chain with joint 3 at the "
              "seed's value",
    "rtb_lm": "roboticstoolbox-python's documented defaults (ilimit 30, slimit 100, Chan "
              "damping), tol = 4e-11 for the default profile",
    "rtb_nr": "roboticstoolbox-python's documented defaults (pinv), tol = 4e-11 for the "
              "default profile",
    "rtb_gn": "roboticstoolbox-python's documented defaults (pinv), tol = 4e-11 for the "
              "default profile",
    "ikpy": "IKPy's documented full-pose call (orientation_mode='all', SciPy least squares "
            "defaults)",
    "pybullet": "PyBullet Quickstart null-space IK, iterated as its accurate-IK example",
    "pink": "Pink's examples (FrameTask, ConfigurationLimit, daqp, damping 1e-12), iterated to "
            "convergence",
    "drake": "Drake's InverseKinematics as in its tutorials, SNOPT feasibility tolerances 1e-9",
}
"""Where each built-in solver's default settings come from (details: its module docstring)."""


def settings_source(name: str) -> str:
    """Where the default settings of solver ``name`` come from (one line)."""
    return SETTINGS.get(name, f"its options' defaults (solver {name!r}, see its module)")


def load_average() -> dict[str, float]:
    """The host's 1, 5 and 15 min load averages (``os.getloadavg``); NaN where unavailable."""
    try:
        one, five, fifteen = os.getloadavg()
    except OSError:  # pragma: no cover - platforms without getloadavg
        one = five = fifteen = float("nan")
    return {"1min": one, "5min": five, "15min": fifteen}


def format_load(load: dict[str, float]) -> str:
    """``load average 1.23 / 1.10 / 0.98 (1, 5, 15 min)``."""
    return (f"load average {load['1min']:.2f} / {load['5min']:.2f} / {load['15min']:.2f} "
            "(1, 5, 15 min)")


def policy_seeds(robot, n: int, policy: str, rng_seed: int = 2) -> np.ndarray:
    """Seeds ``(n, nq)`` of a :data:`SEED_POLICIES` policy for ``robot``: the mid-range
    configuration repeated, or configurations uniform within the limits (a generator seeded
    with ``rng_seed``, so every solver gets the same seeds)."""
    if policy == "shared":
        return np.tile(robot.neutral, (n, 1))
    if policy == "random":
        return robot.random_q(np.random.default_rng(rng_seed), n)
    raise InvalidInputError(f"seed policy must be one of {sorted(SEED_POLICIES)}, got "
                            f"{policy!r}")
