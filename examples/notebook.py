# %% [markdown]
# # ik-testbed in a notebook
#
# A walk-through of the notebook face of the testbed: load a committed run, summarise it,
# plot it, build its report in memory; then run a small experiment of your own. The cells are
# marked `# %%`: Jupyter (with jupytext), VS Code and PyCharm open this file as a notebook,
# and `python examples/notebook.py` runs it top to bottom (from the repository's root).
#
# Conventions: lengths in metres, angles in radians, times in the summaries in µs.

# %%
import tempfile
from pathlib import Path

import testbed

# %% [markdown]
# ## A committed run
#
# `results/trajectory_circle` holds a 0.1 m circle and a 0.2 m line on NERO, solved sample
# by sample by every solver of its config. In a notebook, evaluating `results` shows the run's
# identity and a table per solver variant.

# %%
results = testbed.load_results("results/trajectory_circle")
results  # noqa: B018 (a notebook cell shows its last expression)

# %%
print(results.meta["experiment"], results.meta["date_utc"], results.meta["git_commit"][:10])
results.frame[["robot", "variant", "task", "index", "verified", "step_jump"]].head()

# %% [markdown]
# ## Summaries
#
# One row per (robot, variant, task, timing mode), the same table as the run's
# `summary.csv`: verified %, times, joint-limit margins and, for trajectories, the largest
# joint step along the path.

# %%
table = results.summary()
table[["variant", "task", "verified_pct", "median_us", "jump_max", "failures"]]

# %% [markdown]
# ## Figures
#
# `plot(kind, ...)` returns a matplotlib Figure; the keywords select rows. Where a selection
# holds several figures of that kind, the error says which values to choose from.

# %%
figure = results.plot("trajectory", robot="nero", task="circle")
figure  # noqa: B018

# %%
try:
    results.plot("times")
except testbed.TestbedError as error:
    print(error)
times = results.plot("times", task="line")

# %% [markdown]
# ## The report, before anything is written

# %%
report = testbed.report(results)
print(list(report.tables))
report.tables["Trajectories"][["variant", "task", "verified_pct", "jump_max"]]

# %%
print(report.markdown[:400])        # the text summary.md will have (this draws the figures)
list(report.figures)

# %% [markdown]
# ## A small experiment of your own
#
# A config is a TOML file or a dict of the same keys (`docs/configs.md`). This one solves
# 200 random reachable NERO targets with the arm-angle solver and Pinocchio's damped least
# squares, each answer verified by the harness.

# %%
config = {
    "name": "notebook_demo",
    "robots": ["nero"],
    "time_budget": 0.05,
    "seed": 1,
    "baseline": "pinocchio_dls",
    "solvers": [{"name": "arm_angle"}, {"name": "pinocchio_dls"}],
    "tasks": [{"kind": "random_poses", "n": 200}],
}
out_dir = Path(tempfile.mkdtemp(prefix="ik-testbed-run-")) / "run"
mine = testbed.run(config, out=out_dir)
mine.summary()[["variant", "verified_pct", "false_successes", "median_us", "ratio_vs_baseline"]]

# %%
mine.plot("profile")

# %% [markdown]
# Its report, written into the run directory: `summary.md`, `summary.csv`, `summary.tex` and
# every figure as PNG and SVG (what `ik-testbed report DIR` writes).

# %%
summary_md = testbed.report(mine).write(out_dir)
print(summary_md, sorted(p.name for p in out_dir.glob("*.png")))
