"""The Python API of the runner: :func:`run` an experiment, :func:`load_results` of a run.

Example (a notebook cell)::

    import testbed
    results = testbed.run("experiments/random_poses.toml", out="runs/rp", workers=2,
                          robots=["nero"], solvers=["arm_angle", "dls"])
    frame = results.frame                      # one row per solve (testbed.results.COLUMNS)
    frame.groupby("variant")["verified"].mean()
    testbed.write_report("runs/rp")            # summary.md / .csv / .tex and figures
    again = testbed.load_results("runs/rp")    # the same Results, read back
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from testbed.results import Results


def run(config: str | Path | Any, out: str | Path, *, workers: int = 0,
        scheduler: str | None = None, resume: bool = False, force: bool = False,
        robots: list[str] | None = None, solvers: list[str] | None = None,
        tasks: list[str] | None = None, progress: bool = False) -> Results:
    """Run an experiment and return its trials.

    ``config`` is a TOML path, an :class:`~testbed.config.ExperimentConfig` or a dict of the
    same keys. ``out`` is the run directory (refused if non-empty unless ``resume`` or
    ``force``). ``workers`` > 0 runs on a local Dask cluster of that many processes,
    ``scheduler`` on an existing one. ``robots`` (ids or the config's entries) / ``solvers``
    (variants, solver names or labels: those select all their variants) / ``tasks`` limit the
    run to a subset of the config. Errors are
    :class:`~testbed.errors.TestbedError` subclasses naming the key or argument.
    """
    from testbed.config import ExperimentConfig, load_config, validate_for_robots
    from testbed.runner import run_experiment, selected

    if isinstance(config, (str, Path)):
        cfg, text, digest = load_config(config)
    else:
        cfg = config if isinstance(config, ExperimentConfig) else \
            ExperimentConfig.model_validate(config)
        validate_for_robots(cfg)
        text = cfg.model_dump_json(indent=1)
        digest = hashlib.sha256(text.encode()).hexdigest()
    selected(cfg, robots, solvers, tasks, ("robots=", "solvers=", "tasks="))  # names checked
    run_experiment(cfg, Path(out), text, digest, progress=progress, resume=resume,
                   force=force, workers=workers, scheduler=scheduler, robots=robots,
                   variants=solvers, tasks=tasks)
    return Results.read(out)


def load_results(run_dir: str | Path) -> Results:
    """The trials and metadata (``results.meta``) of a run directory."""
    return Results.read(run_dir)


def write_report(run_dir: str | Path, baseline: str | None = None) -> Path:
    """Write ``summary.{md,csv,tex}`` and the figures of a run directory; returns summary.md."""
    from testbed.report import write_report as _write

    return _write(Path(run_dir), baseline)


__all__ = ["load_results", "run", "write_report"]

