"""Paper-ready figures of a run directory: PNG (150 dpi) plus a vector copy (SVG or PDF).

:func:`make_figures` draws, from the trial DataFrame written by :mod:`testbed.runner` (one row
per solve; extra columns are ignored):

* ``times_<task>``: horizontal box plots of the time per solve (µs, log axis), one panel per
  robot, one box per solver variant (box: quartiles, whiskers: p1-p99, no outliers);
* ``margins_<task>``: horizontal box plots of the joint-limit margin (rad, min over the limited
  joints of the distance to the nearer limit) of the verified solutions;
* ``profile_<task>`` (random-pose tasks): Dolan-Moré performance profiles in time, one panel per
  robot: the fraction of trials solved *and verified* within time t (µs, log axis), with the
  config's time budget marked; ``profile_ratio_<task>``: the classic profile in the ratio
  τ = time / best verified time on the same target among the variants (failures never count);
* ``budget_<task>`` (random-pose tasks): verified % within a per-solve budget b, for decades of
  b up to the config's budget, as an annotated table-like heat map;
* ``trajectory_<robot>_<task>``: per variant the joint path (rad against sample, repetition 0)
  and the per-step joint jump (L∞, rad, log axis) with the generating path's steps dotted, the
  jump threshold dashed, failed steps marked × (on reachable or unclassified targets),
  unreachable targets as grey bands, and steps above the threshold or reported as
  discontinuous by the solver marked;
* ``self_motion_<robot>_<task>_<variant>``: end-effector position (m) and rotation (rad) drift
  along each null-space sweep against the arm angle ψ (rad).

A "trial" of a profile is one (repetition, target index) pair: the same target solved by every
variant in that repetition. Colours: :func:`variant_colours` gives each solver a fixed hue (by
its position in :func:`solvers.registered`, so the same solver has the same colour in every
run) and the variants of one solver shades of that hue; the same mapping is used in every
figure of a run. Matplotlib runs on the Agg backend; vector files carry no date, so that
regenerated figures of the same data are identical.
"""

from __future__ import annotations

import colorsys
import json
import re
import sys
import zlib
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

DPI = 150
VECTOR_FORMAT = "svg"
"""The vector format written beside every PNG ("svg" or "pdf")."""
WHISKERS = (1, 99)
"""Percentiles of the box plots' whiskers."""
POINTS_UP_TO = 30
"""Box plots of at most this many values also draw every value."""
FLOOR_DRIFT = 1e-17
"""Drifts below this (exact zeros) are drawn at this value on the log axes."""

# One hue per solver, indexed by the solver's position in solvers.registered() (registration
# order: new solvers are appended, so existing colours stay). tab10 first, then darker hues.
PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd",
    "#e6550d", "#31a354", "#756bb1", "#636363",
)
JOINT_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d",
                 "#666666")

_TIMED_KINDS = ("random_poses", "trajectory")


def _solver_order() -> list[str]:
    try:
        import solvers

        return list(solvers.registered())
    except Exception:  # the registry could not be imported: names alone decide
        return []


def _base_name(variant: str) -> str:
    """A variant's solver label: the name without its ``[option=value,...]`` suffix."""
    return re.sub(r"\[.*\]$", "", str(variant))


def _shade(colour: str, offset: float) -> str:
    """``colour`` with its HLS lightness moved by ``offset`` (clamped to 0.2-0.75, so that a
    shade stays visible on white)."""
    from matplotlib.colors import to_hex, to_rgb

    h, lightness, s = colorsys.rgb_to_hls(*to_rgb(colour))
    lightness = float(np.clip(lightness + offset, 0.2, 0.75))
    return to_hex(colorsys.hls_to_rgb(h, lightness, s))


def variant_colours(variants: Iterable[str] | Mapping[str, str]) -> dict[str, str]:
    """A hex colour for every solver variant, deterministic for the same input.

    ``variants``: variant names, or a mapping variant → solver name (the trial column
    ``solver``; without it a variant's solver is its name without the ``[...]`` suffix). Each
    solver gets the hue ``PALETTE[i]`` where ``i`` is its position in
    :func:`solvers.registered` (a solver outside the registry: a hue picked by a CRC-32 of its
    name among the remaining ones); the variants of one solver, sorted by name, get shades of
    that hue from darker to lighter (one variant: the hue itself)."""
    mapping = dict(variants) if isinstance(variants, Mapping) else \
        {v: _base_name(v) for v in variants}
    order = _solver_order()
    by_solver: dict[str, list[str]] = {}
    for variant, solver in mapping.items():
        by_solver.setdefault(str(solver), []).append(str(variant))
    colours: dict[str, str] = {}
    for solver, members in by_solver.items():
        if solver in order:
            index = order.index(solver)
        else:
            spare = max(len(PALETTE) - len(order), 1)
            index = len(order) + zlib.crc32(solver.encode()) % spare
        base = PALETTE[index % len(PALETTE)]
        members = sorted(members)
        offsets = [0.0] if len(members) == 1 else np.linspace(-0.16, 0.16, len(members))
        for variant, offset in zip(members, offsets):
            colours[variant] = _shade(base, float(offset))
    return colours


def _frame_colours(frame: pd.DataFrame) -> dict[str, str]:
    if "solver" in frame:
        pairs = frame[["variant", "solver"]].drop_duplicates("variant")
        return variant_colours(dict(zip(pairs["variant"], pairs["solver"].fillna(""))))
    return variant_colours(list(dict.fromkeys(frame["variant"])))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, run_dir: Path, stem: str, vector: str = VECTOR_FORMAT) -> Path:
    """Write ``stem.png`` (DPI) and ``stem.<vector>`` without dates; close the figure if
    pyplot manages it; return the PNG. Leaves pyplot's backend as it is."""
    png = run_dir / f"{stem}.png"
    engine = fig.get_layout_engine()
    if engine is not None:  # lay out once (at the PNG's dpi), for both files
        fig.set_dpi(DPI)
        fig.canvas.draw()
        fig.set_layout_engine("none")
    fig.savefig(png, dpi=DPI)
    if vector:
        meta = {"Date": None} if vector == "svg" else {"CreationDate": None} \
            if vector == "pdf" else {}
        import matplotlib

        with matplotlib.rc_context({"svg.hashsalt": stem}):
            fig.savefig(run_dir / f"{stem}.{vector}", metadata=meta)
    if "matplotlib.pyplot" in sys.modules:  # a pyplot figure: release it (others: a no-op)
        sys.modules["matplotlib.pyplot"].close(fig)
    return png


def _verified(group: pd.DataFrame) -> np.ndarray:
    return group["verified"].fillna(False).to_numpy(dtype=bool)


def _flag(group: pd.DataFrame, column: str) -> np.ndarray:
    if column not in group:
        return np.zeros(len(group), dtype=bool)
    return group[column].fillna(False).to_numpy(dtype=bool)


def _robot_blocks(frame: pd.DataFrame) -> list[tuple[str, list[str]]]:
    """(robot, variants in order of appearance) for every robot in order of appearance."""
    return [(robot, list(dict.fromkeys(g["variant"]))) for robot, g in _groups(frame, "robot")]


def _box_panels(plt, frame: pd.DataFrame, value, colours: dict[str, str], xlabel: str,
                title: str, log: bool, unit: str, empty: str = "no values", count: str = "n"):
    """A figure of horizontal box plots, one panel per robot, one box per variant: ``value``
    maps a (robot, variant) group to the values to plot (NaN dropped). Returns the figure or
    None when nothing has a value."""
    from matplotlib.cbook import boxplot_stats

    blocks = []
    for robot, variants in _robot_blocks(frame):
        rows = []
        for variant in variants:
            g = _where(frame, (frame["robot"] == robot) & (frame["variant"] == variant))
            data = np.asarray(value(g), dtype=float)
            data = data[np.isfinite(data)]
            if log:
                data = data[data > 0]
            rows.append((variant, data))
        if any(len(d) for _, d in rows):
            blocks.append((robot, rows))
    if not blocks:
        return None
    heights = [max(len(rows), 1) * 0.32 + 0.5 for _, rows in blocks]
    fig, axes = plt.subplots(len(blocks), 1, figsize=(7.5, sum(heights) + 0.9), sharex=True,
                             squeeze=False, layout="constrained",
                             gridspec_kw={"height_ratios": heights})
    for ax, (robot, rows) in zip(axes[:, 0], blocks):
        positions = np.arange(len(rows))[::-1]
        stats, placed, missing = [], [], []
        for (variant, data), y in zip(rows, positions):
            if not len(data):
                missing.append(y)
                continue
            s = boxplot_stats(data, whis=WHISKERS)[0]
            s["label"] = variant
            stats.append(s)
            placed.append((variant, y, data))
        artists = ax.bxp(stats, positions=[y for _, y, _ in placed], orientation="horizontal",
                         widths=0.6, patch_artist=True, showfliers=False,
                         medianprops={"color": "black", "lw": 1.2})
        for box, (variant, _, _) in zip(artists["boxes"], placed):
            box.set_facecolor(colours.get(variant, "0.6"))
            box.set_edgecolor("0.2")
            box.set_alpha(0.9)
        ax.set_yticks(positions, [v for v, _ in rows], fontsize=8)
        for variant, y, data in placed:
            if len(data) <= POINTS_UP_TO:  # few values: show them, a box alone would hide them
                ax.plot(data, np.full(len(data), y), "o", ms=5, mfc=colours.get(variant, "0.6"),
                        mec="0.1", mew=0.6, zorder=4)
            ax.annotate(f"{_num(np.median(data))} {unit}  {count}={len(data)}", (1.01, y),
                        xycoords=("axes fraction", "data"), fontsize=7, va="center",
                        annotation_clip=False)
        for y in missing:
            ax.annotate(empty, (0.01, y), xycoords=("axes fraction", "data"), fontsize=7,
                        color="0.35", va="center", style="italic")
        ax.set_ylim(-0.7, len(rows) - 0.3)
        ax.set_title(robot, fontsize=9, loc="left")
        ax.grid(axis="x", which="both", lw=0.4, alpha=0.4)
        if log:
            ax.set_xscale("log")
    axes[-1, 0].set_xlabel(xlabel)
    fig.suptitle(title, fontsize=10)
    return fig


def _num(value: float) -> str:
    """3 significant figures without scientific notation for 1e-3 ≤ |v| < 1e5."""
    if not np.isfinite(value):
        return "–"
    if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
        return f"{value:.2e}"
    return f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"


def _times_figure(plt, group, task, kind, colours):
    """Times per solve; for a trajectory one value per ``solve_trajectory`` call (its time /
    n, the same on every row of the call), so n counts calls, not steps."""
    what = "time per step (µs; the solve_trajectory call / n)" if kind == "trajectory" else \
        "time per solve (µs)"

    def values(g):
        t = g["time_ns"].to_numpy(dtype=float) / 1e3
        if kind == "trajectory" and "repetition" in g:
            return g.assign(_t=t).groupby("repetition")["_t"].mean().to_numpy()
        return t

    return _box_panels(
        plt, group, values, colours,
        what + ", log scale",
        f"{task}: {what.split(' (')[0]} (box: quartiles, whiskers: "
        f"p{WHISKERS[0]}-p{WHISKERS[1]})", log=True, unit="µs", empty="not timed",
        count="calls" if kind == "trajectory" else "n")


def _margins_figure(plt, group, task, colours):
    def verified_margin(g):
        if "margin" not in g:
            return np.empty(0)
        return g.loc[_verified(g), "margin"].to_numpy(dtype=float)

    return _box_panels(
        plt, group, verified_margin, colours,
        "joint-limit margin of verified solutions (rad; min over joints of the distance to "
        "the nearer limit)",
        f"{task}: joint-limit margin (box: quartiles, whiskers: p{WHISKERS[0]}-p{WHISKERS[1]})",
        log=False, unit="rad", empty="no verified solution")


def _trials(group: pd.DataFrame) -> pd.DataFrame:
    """Per (robot, variant, repetition, index): time (s) and whether verified; refused rows
    (index −1 or no time) are dropped."""
    keep = ((group["index"] >= 0) & group["time_ns"].notna()).to_numpy()
    g = group if keep.all() else group[keep]  # no copy of a large group that loses nothing
    return pd.DataFrame({"robot": _strings(g["robot"]), "variant": _strings(g["variant"]),
                         "repetition": g["repetition"].to_numpy(),
                         "index": g["index"].to_numpy(),
                         "time": g["time_ns"].to_numpy(dtype=float) / 1e9,
                         "verified": _verified(g)}, copy=False)


def _strings(column: pd.Series) -> Any:
    """A text column's values for a new frame: pandas' string array itself (an object array
    would make one Python string per row), or the object array of another dtype."""
    return column.array if isinstance(column.dtype, pd.StringDtype) else column.to_numpy()


def _where(frame: pd.DataFrame, mask: pd.Series) -> pd.DataFrame:
    """``frame[mask]``, or ``frame`` itself (no copy) where ``mask`` holds on every row."""
    keep = mask.to_numpy(dtype=bool)
    return frame if keep.all() else frame[keep]


def _groups(frame: pd.DataFrame, column: str) -> Iterator[tuple[Any, pd.DataFrame]]:
    """``frame.groupby(column, sort=False)``: (value, rows) per non-null value in order of
    first appearance; a frame holding one value is its own group (no copy of its rows)."""
    values = frame[column]
    present = values.notna().to_numpy()
    distinct = values[present].unique() if not present.all() else values.unique()
    if len(distinct) == 1 and present.all():
        yield distinct[0], frame
        return
    for value in distinct:
        yield value, frame[(values == value).to_numpy(dtype=bool)]


def _target_minimum(repetition: np.ndarray, index: np.ndarray, values: np.ndarray
                    ) -> np.ndarray:
    """Per row the minimum of ``values`` over the rows of its (repetition, index): the best
    verified time on a target (``groupby([...]).transform("min")``, with arrays)."""
    repetition = np.asarray(repetition, dtype=np.int64)
    index = np.asarray(index, dtype=np.int64)
    if len(index) == 0:
        return np.empty(0)
    low, span = int(index.min()), int(index.max()) - int(index.min()) + 1
    first = int(repetition.min())
    if (int(repetition.max()) - first + 1) * span < 2**62:  # one int64 code per target
        code = (repetition - first) * span + (index - low)
        if len(code) < 2 or bool(np.all(code[1:] > code[:-1])):
            return np.asarray(values, dtype=float)  # one row per target: its own value
        _, inverse = np.unique(code, return_inverse=True)
        del code
    else:
        _, inverse = np.unique(np.stack([repetition, index], axis=1), axis=0,
                               return_inverse=True)
    inverse = inverse.reshape(-1)
    best = np.full(int(inverse.max()) + 1, np.inf)
    np.minimum.at(best, inverse, values)
    return best[inverse]


def _thin(x: np.ndarray, y: np.ndarray, limit: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """At most ``limit`` points of a step curve, spread evenly over its steps."""
    if len(x) <= limit:
        return x, y
    keep = np.unique(np.r_[np.linspace(0, len(x) - 1, limit).astype(int), len(x) - 1])
    return x[keep], y[keep]


def _step_curve(values: np.ndarray, total: int) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative fraction (of ``total``) of ``values`` ≤ x, as step points (x sorted)."""
    v = np.sort(values[np.isfinite(values)])
    if total == 0 or not len(v):
        return np.empty(0), np.empty(0)
    y = np.arange(1, len(v) + 1) / total
    return _thin(v, y)


def _profile_axes(plt, robots: list[str], title: str):
    width = min(4.2 * len(robots), 12.0) + 2.6
    fig, axes = plt.subplots(1, len(robots), figsize=(width, 3.6), squeeze=False, sharey=True,
                             layout="constrained")
    fig.suptitle(title, fontsize=10)
    return fig, axes[0]


def _legend_outside(fig, colours: dict[str, str], variants: list[str], extra=()) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colours.get(v, "0.5"), lw=2) for v in variants]
    labels = list(variants)
    for handle, label in extra:
        handles.append(handle)
        labels.append(label)
    fig.legend(handles, labels, loc="outside right center", fontsize=8, frameon=False)


def _draw_profiles(axes, curves, colours, left: float, right: float) -> None:
    """Step curves ``{axis index: [(variant, x, y)]}``, each from 0 at ``left`` and held at
    its last value to ``right`` (a profile is flat after its slowest success)."""
    for k, items in curves.items():
        for variant, x, y in items:
            xs = np.r_[left, x[0], x, right] if len(x) else np.r_[left, right]
            ys = np.r_[0.0, 0.0, y, y[-1]] if len(x) else np.r_[0.0, 0.0]
            axes[k].step(xs, ys, where="post", lw=1.4, color=colours.get(variant, "0.5"))
        axes[k].set_xlim(left, right)


def _time_profile(plt, trials, task, budget, colours):
    from matplotlib.lines import Line2D

    robots = list(dict.fromkeys(trials["robot"]))
    fig, axes = _profile_axes(plt, robots, f"{task}: fraction solved and verified within t")
    variants_all: list[str] = []
    curves: dict[int, list] = {}
    lo, hi = np.inf, 0.0
    for k, robot in enumerate(robots):
        part = _where(trials, trials["robot"] == robot)
        for variant, g in _groups(part, "variant"):
            variants_all.append(variant)
            t = np.where(g["verified"], g["time"], np.nan) * 1e6
            x, y = _step_curve(t, len(g))
            curves.setdefault(k, []).append((variant, x, y))
            if len(x):
                lo, hi = min(lo, x[0]), max(hi, x[-1])
    extra = []
    if budget:
        hi = max(hi, budget * 1e6)
        for ax in axes:
            ax.axvline(budget * 1e6, color="black", ls="--", lw=0.9)
        extra.append((Line2D([], [], color="black", ls="--", lw=0.9),
                      f"time budget ({_label_time(budget)})"))
    if not np.isfinite(lo):
        lo, hi = 1.0, max(hi, 10.0)
    _draw_profiles(axes, curves, colours, lo / 1.5, hi * 1.5)
    for ax, robot in zip(axes, robots):
        ax.set_title(robot, fontsize=9, loc="left")
        ax.set_xscale("log")
        ax.set_xlabel("time per solve t (µs, log scale)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(which="both", lw=0.4, alpha=0.4)
    axes[0].set_ylabel("fraction of trials solved\nand verified within t")
    _legend_outside(fig, colours, list(dict.fromkeys(variants_all)), extra)
    return fig


def _ratio_profile(plt, trials, task, colours):
    robots = list(dict.fromkeys(trials["robot"]))
    fig, axes = _profile_axes(plt, robots, f"{task}: performance profile (ratio to the best)")
    variants_all: list[str] = []
    curves: dict[int, list] = {}
    top = 2.0
    for k, robot in enumerate(robots):
        part = _where(trials, trials["robot"] == robot)
        t_ok = np.where(part["verified"], part["time"], np.inf)
        best = _target_minimum(part["repetition"].to_numpy(), part["index"].to_numpy(), t_ok)
        tau = t_ok / np.where(np.isfinite(best) & (best > 0), best, np.nan)
        del t_ok, best
        for variant, g in _groups(part.assign(tau=tau), "variant"):
            variants_all.append(variant)
            x, y = _step_curve(g["tau"].to_numpy(dtype=float), len(g))
            curves.setdefault(k, []).append((variant, x, y))
            if len(x):
                top = max(top, x[-1])
    _draw_profiles(axes, curves, colours, 1.0 / 1.15, top * 1.5)
    for ax, robot in zip(axes, robots):
        ax.set_title(robot, fontsize=9, loc="left")
        ax.set_xscale("log")
        ax.set_xlabel("τ = time / best verified time on the target (log scale)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(which="both", lw=0.4, alpha=0.4)
    axes[0].set_ylabel("fraction of trials with\ntime ≤ τ × best (failures: τ = ∞)")
    _legend_outside(fig, colours, list(dict.fromkeys(variants_all)))
    return fig


def budgets_for(times_s: np.ndarray, budget: float | None) -> list[float]:
    """Budgets (s) for the success-vs-budget view: every decade from the one below the fastest
    time up to the config's budget (or the slowest time), and the budget itself."""
    t = times_s[np.isfinite(times_s) & (times_s > 0)]
    top = budget if budget and budget > 0 else (t.max() if len(t) else 1.0)
    low = np.floor(np.log10(t.min())) if len(t) else np.log10(top) - 4
    decades = [10.0 ** k for k in np.arange(low, np.ceil(np.log10(top)) + 1)
               if 10.0 ** k < top * (1 - 1e-9)]
    return [float(b) for b in decades[-6:]] + [float(top)]


def _label_time(seconds: float) -> str:
    if seconds >= 1:
        return f"{_num(seconds)} s"
    if seconds >= 1e-3:
        return f"{_num(seconds * 1e3)} ms"
    return f"{_num(seconds * 1e6)} µs"


def _percent(value: float) -> str:
    """One decimal, more (up to 2) where one would show 0 or 100 for a value that is not."""
    for decimals in (1, 2):
        text = f"{value:.{decimals}f}"
        if float(text) not in (0.0, 100.0) or value in (0.0, 100.0):
            return text
    return ">99.99" if value > 50 else "<0.01"


def _budget_figure(plt, trials, task, budget, colours):
    from matplotlib.transforms import ScaledTranslation

    budgets = budgets_for(trials["time"].to_numpy(dtype=float), budget)
    blocks = []
    for robot, part in _groups(trials, "robot"):
        rows, labels = [], []
        for variant, g in _groups(part, "variant"):
            ok = g["verified"].to_numpy(dtype=bool)
            t = g["time"].to_numpy(dtype=float)
            rows.append([100.0 * np.mean(ok & (t <= b)) for b in budgets])
            labels.append(variant)
        blocks.append((robot, labels, np.asarray(rows)))
    heights = [0.3 * len(labels) + 0.45 for _, labels, _ in blocks]
    fig, axes = plt.subplots(len(blocks), 1, figsize=(1.0 * len(budgets) + 3.2,
                                                      sum(heights) + 1.0),
                             squeeze=False, layout="constrained",
                             gridspec_kw={"height_ratios": heights})
    image = None
    for ax, (robot, labels, values) in zip(axes[:, 0], blocks):
        image = ax.imshow(values, cmap="viridis", vmin=0, vmax=100, aspect="auto")
        for (i, j), v in np.ndenumerate(values):
            ax.text(j, i, _percent(v), ha="center", va="center", fontsize=7,
                    color="black" if v > 55 else "white")
        ax.set_yticks(range(len(labels)), labels, fontsize=8)
        ax.tick_params(axis="y", pad=14)
        beside = ax.get_yaxis_transform() + ScaledTranslation(-8 / 72, 0, fig.dpi_scale_trans)
        ax.scatter(np.zeros(len(labels)), np.arange(len(labels)), marker="s", s=40,
                   c=[colours.get(v, "0.5") for v in labels], transform=beside, clip_on=False)
        ax.set_ylim(len(labels) - 0.5, -0.5)
        ax.set_xticks(range(len(budgets)), [_label_time(b) for b in budgets], fontsize=8)
        ax.set_title(robot, fontsize=9, loc="left")
    axes[-1, 0].set_xlabel("per-solve time budget b (the last column: the config's budget)")
    fig.colorbar(image, ax=axes[:, 0].tolist(), label="verified within b (%)", shrink=0.8)
    fig.suptitle(f"{task}: verified % within a time budget", fontsize=10)
    return fig


def _jump_threshold(meta: dict, task: str, group: pd.DataFrame) -> float:
    """The task's ``jump_threshold`` (rad): a column if present, else from the stored config
    text (JSON or TOML), else the config's default 0.1."""
    if "jump_threshold" in group and group["jump_threshold"].notna().any():
        return float(group["jump_threshold"].dropna().iloc[0])
    text = meta.get("config") if isinstance(meta, dict) else None
    config: Any = None
    if isinstance(text, str):
        try:
            config = json.loads(text)
        except ValueError:
            try:
                import tomllib

                config = tomllib.loads(text)
            except Exception:
                config = None
    for spec in (config or {}).get("tasks", []) if isinstance(config, dict) else []:
        if isinstance(spec, dict) and spec.get("name") == task and \
                spec.get("jump_threshold") is not None:
            return float(spec["jump_threshold"])
    return 0.1


def _joint_path(values) -> np.ndarray:
    rows = list(values)
    width = next((len(v) for v in rows if v is not None), 0)
    return np.array([np.full(width, np.nan) if v is None else np.asarray(v, dtype=float)
                     for v in rows], dtype=float).reshape(len(rows), width)


def _unreachable(group: pd.DataFrame) -> np.ndarray:
    """Rows whose target is classified unreachable (:mod:`testbed.tasks.reachability`)."""
    if "reachability" not in group:
        return np.zeros(len(group), dtype=bool)
    return group["reachability"].astype(object).to_numpy() == "unreachable"


def _runs(steps: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """(first, last) step of each run of consecutive True entries of ``mask``."""
    out: list[tuple[float, float]] = []
    for step, on in zip(steps, mask):
        if not on:
            continue
        if out and step == out[-1][1] + 1:
            out[-1] = (out[-1][0], step)
        else:
            out.append((step, step))
    return out


def _trajectory_figure(plt, group, robot, task, threshold, colours):
    from matplotlib.lines import Line2D

    variants = [v for v, g in group.groupby("variant", sort=False) if g["q"].notna().any()]
    if not variants:
        return None
    fig, axes = plt.subplots(len(variants), 2, figsize=(11, 1.9 * len(variants) + 1.0),
                             squeeze=False, sharex=True, layout="constrained")
    nq = 0
    seen = {"failed": False, "over": False, "reported": False, "reference": False,
            "unreachable": False}
    for ax_row, variant in zip(axes, variants):
        g = group[(group["variant"] == variant) & (group["repetition"] == 0)]
        g = g.sort_values("index")
        q = _joint_path(g["q"])
        nq = max(nq, q.shape[1])
        steps = g["index"].to_numpy()
        palette = JOINT_COLOURS if q.shape[1] <= len(JOINT_COLOURS) else \
            [plt.get_cmap("tab20")(k % 20) for k in range(q.shape[1])]
        left, right = ax_row
        for j in range(q.shape[1]):
            left.plot(steps, q[:, j], lw=1.0, color=palette[j])
        jump = g["step_jump"].to_numpy(dtype=float) if "step_jump" in g else \
            np.full(len(g), np.nan)
        right.semilogy(steps, np.where(jump > 0, jump, np.nan), lw=1.0,
                       color=colours.get(variant, "0.3"))
        if not np.any(np.isfinite(jump) & (jump > 0)):  # nothing to scale a log axis by
            right.set_ylim(threshold / 10, threshold * 10)
            right.annotate("no nonzero step", (0.5, 0.5), xycoords="axes fraction",
                           ha="center", fontsize=7, color="0.4")
        if "reference_step" in g and g["reference_step"].notna().any():
            right.semilogy(steps, g["reference_step"].to_numpy(dtype=float), ":", lw=1.2,
                           color="black")
            seen["reference"] = True
        right.axhline(threshold, color="#d62728", lw=0.8, ls="--")
        unreachable = _unreachable(g)
        failed = ~_verified(g) & ~unreachable
        over = _flag(g, "jump_exceeds")
        reported = _flag(g, "claimed_discontinuity")
        for ax in (left, right):
            top = ax.get_xaxis_transform()  # x in data, y in axes fraction
            for lo, hi in _runs(steps, unreachable):  # unreachable targets: a grey band
                ax.axvspan(lo - 0.5, hi + 0.5, color="0.85", lw=0, zorder=0)
            if over.any():  # one collection, however many steps
                ax.vlines(steps[over], 0, 1, transform=top, color="#d62728", lw=0.6,
                          alpha=0.5, zorder=0)
            if failed.any():
                ax.plot(steps[failed], np.full(failed.sum(), 0.94), "x", color="black",
                        ms=5, mew=1.2, transform=top, clip_on=False)
            if reported.any():
                ax.plot(steps[reported], np.full(reported.sum(), 0.84), "v", mfc="none",
                        mec="#ff7f0e", ms=5, mew=1.2, transform=top, clip_on=False)
        if over.any():
            right.plot(steps[over], jump[over], "o", color="#d62728", ms=3)
        seen["failed"] |= bool(failed.any())
        seen["unreachable"] |= bool(unreachable.any())
        seen["over"] |= bool(over.any())
        seen["reported"] |= bool(reported.any())
        if failed.any() or reported.any():  # an empty band at the top for the marks
            finite = q[np.isfinite(q)]
            if len(finite):
                lo, hi = float(finite.min()), float(finite.max())
                pad = max(hi - lo, 1.0) * 0.05
                left.set_ylim(lo - pad, hi + pad + 0.25 * max(hi - lo, 1.0))
            positive = jump[np.isfinite(jump) & (jump > 0)]
            if len(positive):
                lo = min(float(positive.min()), threshold) / 1.5
                hi = max(float(positive.max()), threshold) * 1.5
                right.set_ylim(lo, hi * (hi / lo) ** 0.25)
        n_fail, n_over = int(failed.sum()), int(over.sum())
        left.set_ylabel("q (rad)", fontsize=8)
        right.set_ylabel("joint step, L∞ (rad)", fontsize=8)
        n_out = int(unreachable.sum())
        left.set_title(f"{variant}: {n_fail} failed" + (f" (+ {n_out} unreachable)" if n_out
                                                         else "")
                       + f", {n_over} step{'s' * (n_over != 1)} > {threshold:g} rad",
                       fontsize=8, loc="left")
        for ax in (left, right):
            ax.tick_params(labelsize=7)
            ax.grid(lw=0.4, alpha=0.4)
    for ax in axes[-1]:
        ax.set_xlabel("sample (target index along the path)")
    handles = [Line2D([], [], color=(JOINT_COLOURS[j] if nq <= len(JOINT_COLOURS) else
                                     plt.get_cmap("tab20")(j % 20)), lw=1.5)
               for j in range(nq)]
    labels = [f"q{j + 1}" for j in range(nq)]
    handles.append(Line2D([], [], color="#d62728", ls="--", lw=0.8))
    labels.append(f"threshold {threshold:g} rad")
    if seen["reference"]:
        handles.append(Line2D([], [], color="black", ls=":", lw=1.2))
        labels.append("generating path's step")
    if seen["over"]:
        handles.append(Line2D([], [], color="#d62728", lw=0.6, alpha=0.6, marker="o", ms=3))
        labels.append("step > threshold")
    if seen["failed"]:
        handles.append(Line2D([], [], ls="", marker="x", color="black", ms=5, mew=1.2))
        labels.append("failed (not verified)")
    if seen["unreachable"]:
        from matplotlib.patches import Patch

        handles.append(Patch(color="0.85"))
        labels.append("unreachable target\n(no in-limit solution)")
    if seen["reported"]:
        handles.append(Line2D([], [], ls="", marker="v", mfc="none", mec="#ff7f0e", ms=5,
                              mew=1.2))
        labels.append("reported discontinuity")
    fig.legend(handles, labels, loc="outside right center", fontsize=8, frameon=False)
    fig.suptitle(f"{robot} {task}: joint paths and per-step joint jumps (repetition 0)",
                 fontsize=10)
    return fig


def _self_motion_figure(plt, group, robot, task, variant):
    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(2, 1, figsize=(8.5, 4.6), sharex=True, layout="constrained")
    cmap = plt.get_cmap("tab10" if group["index"].nunique() <= 10 else "tab20")
    handles, labels = [], []
    for k, (index, g) in enumerate(group.groupby("index")):
        colour = cmap(k % cmap.N)
        psi = g["psi"].to_numpy(dtype=float)
        for ax, column in zip(axes, ("position_error", "rotation_error")):
            values = g[column].to_numpy(dtype=float) if column in g else np.full(len(g), np.nan)
            ax.semilogy(psi, np.maximum(values, FLOOR_DRIFT), ".", ms=3, color=colour)
        handles.append(Line2D([], [], ls="", marker="o", ms=4, color=colour))
        labels.append(f"target {index}")
    axes[0].set_ylabel("position drift (m)")
    axes[1].set_ylabel("rotation drift (rad)")
    axes[1].set_xlabel("arm angle ψ (rad)")
    for ax in axes:
        ax.grid(which="both", lw=0.4, alpha=0.4)
    fig.legend(handles, labels, loc="outside right center", fontsize=8, frameon=False)
    fig.suptitle(f"{robot} {task} {variant}: end-effector drift along the null-space sweep\n"
                 f"(feasible ψ only; exact zeros drawn at {FLOOR_DRIFT:g})", fontsize=9)
    return fig


def label_limits(ax, lower, upper, names: list[str] | None = None, colours=None,
                 unit: str = "°", scale: float = 1.0) -> None:
    """Dashed lines at every distinct joint limit (values in rad × ``scale``), each labelled
    at the right edge with the joints it belongs to ("θ2, θ4 lower −120°"); a line of one
    joint takes that joint's colour from ``colours``. Call it after setting the y limits:
    lines outside them are left out."""
    low, high = sorted(ax.get_ylim())
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    names = names or [f"θ{j + 1}" for j in range(len(lower))]
    lines: dict[float, list[tuple[int, str]]] = {}
    for j in range(len(lower)):
        for side, value in (("lower", lower[j]), ("upper", upper[j])):
            if np.isfinite(value):
                lines.setdefault(round(float(value) * scale, 6), []).append((j, side))
    for value, owners in sorted(lines.items()):
        if not low <= value <= high:
            continue
        single = len(owners) == 1 and colours is not None
        colour = colours[owners[0][0]] if single else "0.45"
        ax.axhline(value, color=colour, lw=0.8, ls="--", zorder=0.5)
        sides = sorted({side for _, side in owners})
        text = ", ".join(names[j] for j, _ in owners) + " " + "/".join(sides) + \
            f" {value:.4g}{unit}".replace("-", "−")
        ax.annotate(text, (1.005, value), xycoords=("axes fraction", "data"), fontsize=6.5,
                    va="center", color=colour, annotation_clip=False)


def _first_mode(frame: pd.DataFrame) -> str | None:
    """The first ``timing_mode`` of a frame that has several (None: one or no such column)."""
    if "timing_mode" not in frame:
        return None
    modes = list(dict.fromkeys(frame["timing_mode"].dropna()))
    return str(modes[0]) if len(modes) > 1 else None


FIGURE_KINDS = ("times", "margins", "profile", "profile_ratio", "budget", "trajectory",
                "self_motion")
"""The figure kinds of :func:`iter_figures`: the stem prefixes of the module docstring."""


class UnmanagedFigures:
    """A stand-in for ``matplotlib.pyplot`` in the drawing functions: figures made with
    :class:`matplotlib.figure.Figure` directly, outside pyplot's figure manager.

    Such figures leave the caller's pyplot state and backend alone (a notebook keeps its
    inline backend and its open figures), are freed when no longer referenced, and display in
    Jupyter like any figure; :func:`save_figure` writes them as it writes pyplot's."""

    @staticmethod
    def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, layout=None, **kwargs):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize, layout=layout)
        FigureCanvasAgg(fig)  # a canvas that draws (layout and PNG), as pyplot's Agg does
        return fig, fig.subplots(nrows, ncols, **kwargs)

    @staticmethod
    def get_cmap(name: str):
        import matplotlib

        return matplotlib.colormaps[name]

    @staticmethod
    def close(fig) -> None:
        """Nothing to release: the figure is not registered anywhere."""


def iter_figures(frame: pd.DataFrame, meta: dict | None = None,
                 kinds: Iterable[str] | None = None, plt: Any = None
                 ) -> Iterator[tuple[str, Any]]:
    """Draw the figures of a trial frame one at a time: yields ``(stem, Figure)``.

    ``frame`` and ``meta`` as in :func:`make_figures`; ``kinds`` (default: all) limits the
    drawing to some of :data:`FIGURE_KINDS`; ``plt`` is ``matplotlib.pyplot`` or
    :class:`UnmanagedFigures` (default). Figures are drawn lazily, so a caller that saves
    each one before asking for the next holds one figure at a time; a figure with nothing to
    draw (e.g. margins where nothing was verified) is left out."""
    for stem, fig in _draw(frame, meta, kinds, plt or UnmanagedFigures()):
        if fig is not None:
            yield stem, fig


def iter_trial_figures(trials: Any, meta: dict | None = None,
                       kinds: Iterable[str] | None = None, plt: Any = None
                       ) -> Iterator[tuple[str, Any]]:
    """:func:`iter_figures` of a run read by batches (a :class:`testbed.results.RunTrials`):
    the same figures, each drawn from its own rows only (a task's timed rows, one path, one
    sweep) with only the columns it draws, so memory holds one figure's rows, not the
    table."""
    for stem, fig in _draw_rows(_TrialRows(trials), meta, kinds, plt or UnmanagedFigures()):
        if fig is not None:
            yield stem, fig


def _draw(frame: pd.DataFrame, meta: dict | None, kinds: Iterable[str] | None, plt: Any):
    """(stem, Figure or None) for every figure of :func:`iter_figures`."""
    return _draw_rows(_FrameRows(frame), meta, kinds, plt)


class _FrameRows:
    """The rows each figure draws, from a trial frame held in memory."""

    def __init__(self, frame: pd.DataFrame) -> None:
        self.frame = frame
        self.empty = frame.empty

    def colours(self) -> dict[str, str]:
        return _frame_colours(self.frame)

    def timed(self) -> tuple[str | None, Iterator[tuple[Any, str | None, pd.DataFrame]]]:
        """The first timing mode of the timed rows when they have several (else None), and
        per task (task, its kind if known, its timed rows)."""
        frame = self.frame
        timed = frame[frame["task_kind"].isin(_TIMED_KINDS)]
        if "time_ns" in timed:
            timed = timed[timed["time_ns"].notna()]
        return _first_mode(timed), ((task, None, group)
                                    for task, group in timed.groupby("task", sort=False))

    def paths(self) -> Iterator[tuple[tuple[Any, Any], pd.DataFrame]]:
        """((robot, task), rows) of every joint path (one timing mode's, when several)."""
        frame = self.frame
        if "q" not in frame:
            return iter(())
        paths = frame[frame["task_kind"] == "trajectory"]
        if _first_mode(paths) is not None:  # the joint paths of one timing mode
            paths = paths[paths["timing_mode"] == _first_mode(paths)]
        return iter(paths.groupby(["robot", "task"], sort=False))

    def sweeps(self) -> Iterator[tuple[tuple[Any, Any, Any], pd.DataFrame]]:
        """((robot, task, variant), rows) of every solved null-space sweep."""
        frame = self.frame
        sweeps = frame[(frame["task_kind"] == "self_motion") & (frame["status"] == "solved")]
        if "psi" not in sweeps:
            return iter(())
        return iter(sweeps.groupby(["robot", "task", "variant"], sort=False))


TIMED_COLUMNS = ["robot", "variant", "repetition", "index", "time_ns", "verified", "margin"]
"""The trial columns of the time, margin, profile and budget figures."""
PATH_COLUMNS = ["robot", "variant", "repetition", "index", "q", "step_jump", "reference_step",
                "reachability", "verified", "jump_exceeds", "claimed_discontinuity"]
"""The trial columns of a trajectory figure."""
SWEEP_COLUMNS = ["index", "psi", "position_error", "rotation_error"]
"""The trial columns of a self-motion figure."""


class _TrialRows:
    """The rows each figure draws, read from a run by batches (:class:`testbed.results.
    RunTrials`): per figure only its rows and :data:`TIMED_COLUMNS`, :data:`PATH_COLUMNS`
    or :data:`SWEEP_COLUMNS`."""

    def __init__(self, trials: Any) -> None:
        self.trials = trials
        self.empty = len(trials) == 0

    def colours(self) -> dict[str, str]:
        return variant_colours(self.trials.solvers)

    def timed(self) -> tuple[str | None, Iterator[tuple[Any, str | None, pd.DataFrame]]]:
        import pyarrow as pa
        import pyarrow.compute as pc

        trials = self.trials
        several = len(trials.timed_modes) > 1

        def where(table):
            return pc.fill_null(pc.and_(pc.is_in(table.column("task_kind"),
                                                 pa.array(_TIMED_KINDS)),
                                        pc.is_valid(table.column("time_ns"))), False)

        def parts():
            for task in trials.timed_tasks:
                groups = trials.groups_where(task=task)
                kinds = set().union(*(trials.kinds[g] for g in groups))
                kind = next(iter(kinds)) if len(kinds) == 1 else None
                columns = TIMED_COLUMNS + (["timing_mode"] if several else []) + \
                    (["task_kind"] if kind is None else [])
                yield task, kind, trials.read(groups, columns, where)

        return (trials.timed_modes[0] if several else None), parts()

    def paths(self) -> Iterator[tuple[tuple[Any, Any], pd.DataFrame]]:
        import pyarrow.compute as pc

        trials = self.trials
        mode = trials.path_modes[0] if len(trials.path_modes) > 1 else None

        def where(table):
            return pc.fill_null(pc.equal(table.column("task_kind"), "trajectory"), False)

        for robot, task in trials.path_pairs.get(mode, []):
            groups = trials.groups_where(robot=robot, task=task,
                                         timing_mode=... if mode is None else mode)
            yield (robot, task), trials.read(groups, PATH_COLUMNS, where)

    def sweeps(self) -> Iterator[tuple[tuple[Any, Any, Any], pd.DataFrame]]:
        import pyarrow.compute as pc

        trials = self.trials

        def where(table):
            return pc.fill_null(pc.and_(pc.equal(table.column("task_kind"), "self_motion"),
                                        pc.equal(table.column("status"), "solved")), False)

        for robot, task, variant in trials.sweeps:
            groups = trials.groups_where(robot=robot, variant=variant, task=task)
            yield (robot, task, variant), trials.read(groups, SWEEP_COLUMNS, where)


def _draw_rows(rows: Any, meta: dict | None, kinds: Iterable[str] | None, plt: Any):
    """(stem, Figure or None) for every figure of :func:`iter_figures`, from ``rows``
    (:class:`_FrameRows` or :class:`_TrialRows`), one figure's rows at a time."""
    meta = meta or {}
    wanted = set(FIGURE_KINDS if kinds is None else kinds)
    unknown = wanted - set(FIGURE_KINDS)
    if unknown:
        from testbed.errors import TestbedError

        raise TestbedError(f"unknown figure kind(s) {sorted(unknown)}; expected one of "
                           f"{', '.join(FIGURE_KINDS)}")
    budget = meta.get("time_budget_s")
    budget = float(budget) if isinstance(budget, (int, float)) and budget > 0 else None
    if rows.empty:
        return
    colours = rows.colours()

    first, tasks = rows.timed()
    for task, known, rows_of_task in tasks:
        parts = [((task, None), rows_of_task)] if first is None else \
            [((task, str(mode)), part) for mode, part in rows_of_task.groupby(
                rows_of_task["timing_mode"].fillna("unknown"), sort=False)]
        rows_of_task = None
        for (task, mode), group in parts:
            kind = group["task_kind"].iloc[0] if known is None else known
            name, suffix = (task, "") if mode is None else \
                (f"{task} ({mode} timing)", f"_{mode}")
            if "times" in wanted:
                yield f"times_{task}{suffix}", _times_figure(plt, group, name, kind, colours)
            if "margins" in wanted and (mode is None or mode == first):
                # margins do not depend on timing
                yield f"margins_{task}", _margins_figure(plt, group, task, colours)
            if kind == "random_poses" and wanted & {"profile", "profile_ratio", "budget"}:
                trials = _trials(group)
                if trials.empty:
                    continue
                if "profile" in wanted:
                    yield f"profile_{task}{suffix}", _time_profile(plt, trials, name, budget,
                                                                   colours)
                if "profile_ratio" in wanted:
                    yield f"profile_ratio_{task}{suffix}", _ratio_profile(plt, trials, name,
                                                                          colours)
                if "budget" in wanted:
                    yield f"budget_{task}{suffix}", _budget_figure(plt, trials, name, budget,
                                                                   colours)
                trials = None
        parts = group = None  # this task's rows go before the next task's are read
    if "trajectory" in wanted:
        for (robot, task), group in rows.paths():
            threshold = _jump_threshold(meta, task, group)
            yield (f"trajectory_{robot}_{task}",
                   _trajectory_figure(plt, group, robot, task, threshold, colours))
    if "self_motion" in wanted:
        for (robot, task, variant), group in rows.sweeps():
            yield (f"self_motion_{robot}_{task}_{variant}",
                   _self_motion_figure(plt, group, robot, task, variant))


def make_figures(frame: pd.DataFrame, run_dir: Path, meta: dict | None = None,
                 vector: str = VECTOR_FORMAT) -> list[Path]:
    """Write every figure of the module docstring into ``run_dir`` as PNG (``DPI``) and
    ``vector`` ("svg", "pdf" or "" for none); returns the PNG paths in a stable order.

    ``frame``: the trial DataFrame (columns of :mod:`testbed.runner`; extra columns are
    ignored, missing optional ones skip their marks; a ``timing_mode`` column with several
    values splits the time figures and profiles per mode, stems ``times_<task>_<mode>`` and
    so on). ``meta``: the run's metadata.json; used are ``time_budget_s`` (s, the profiles'
    vertical line and the budget view's last column) and ``config`` (a trajectory task's
    ``jump_threshold``). Each figure is written as soon as it is drawn (:func:`iter_figures`),
    so memory holds one figure at a time."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    return [save_figure(fig, run_dir, stem, vector)
            for stem, fig in iter_figures(frame, meta)]
