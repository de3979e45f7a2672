"""Figures of a run (testbed.figures): every figure as PNG + SVG, one colour per variant kept
across figures and runs, legible labels, the marks and lines the captions promise."""

from __future__ import annotations

import colorsys
import itertools
import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_rgb

import solvers
from testbed import figures
from testbed.figures import PALETTE, budgets_for, make_figures, variant_colours
from tests.synthetic_trials import ROBOTS, VARIANTS, synthetic_frame, synthetic_meta


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    frame = synthetic_frame()
    return out, frame, make_figures(frame, out, synthetic_meta())


def test_every_figure_is_written_as_png_and_svg(made):
    out, _, pngs = made
    stems = {p.stem for p in pngs}
    expected = {"times_random_poses", "margins_random_poses", "profile_random_poses",
                "profile_ratio_random_poses", "budget_random_poses", "times_line",
                "margins_line", *(f"trajectory_{r}_line" for r in ROBOTS),
                *(f"self_motion_{r}_self_motion_arm_angle" for r in ROBOTS)}
    assert stems == expected
    for png in pngs:
        assert png.parent == out and png.suffix == ".png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        svg = png.with_suffix(".svg").read_text()
        assert svg.lstrip().startswith("<?xml") and "<svg" in svg
        assert "<dc:date>" not in svg  # no date: regenerated figures are identical


def test_vector_files_are_reproducible(made, tmp_path):
    out, frame, _ = made
    again = make_figures(frame[frame["task"] == "random_poses"], tmp_path, synthetic_meta())
    assert len(again) == 5
    for png in again:
        assert png.with_suffix(".svg").read_bytes() == \
            (out / png.name).with_suffix(".svg").read_bytes(), png.name


def test_pdf_can_replace_svg(tmp_path):
    frame = synthetic_frame(n=5, steps=6)
    pngs = make_figures(frame[frame["task_kind"] == "self_motion"], tmp_path, {}, vector="pdf")
    assert pngs and all(p.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-" for p in pngs)
    assert not list(tmp_path.glob("*.svg"))


def test_variant_colours_are_deterministic_and_follow_the_registry():
    names = list(VARIANTS)
    mapping = dict(VARIANTS)
    first = variant_colours(mapping)
    assert first == variant_colours(dict(reversed(list(mapping.items()))))  # order-free
    assert len(set(first.values())) == len(first)  # one colour per variant
    # a lone variant of a solver has its solver's palette colour, whatever else is in the run
    order = solvers.registered()
    assert first["arm_angle"] == PALETTE[order.index("arm_angle")]
    assert variant_colours({"arm_angle": "arm_angle"})["arm_angle"] == first["arm_angle"]
    assert first["mink"] == PALETTE[order.index("mink")]
    # variants of one solver: shades (same hue, different lightness) of its colour
    hls = {v: colorsys.rgb_to_hls(*to_rgb(first[v])) for v in names}
    base = colorsys.rgb_to_hls(*to_rgb(PALETTE[order.index("pinocchio_dls")]))
    for v in ("dls[restarts=0]", "dls[restarts=50]"):
        hue_gap = abs(hls[v][0] - base[0])
        assert min(hue_gap, 1 - hue_gap) < 0.02  # hue is circular
    assert abs(hls["dls[restarts=0]"][1] - hls["dls[restarts=50]"][1]) > 0.2
    # names alone: the solver is the name without its [options]; unknown solvers still get one
    by_name = variant_colours(["arm_angle", "arm_angle[x=1]", "arm_angle[x=2]", "my_solver"])
    assert by_name == variant_colours(["my_solver", "arm_angle[x=2]", "arm_angle",
                                       "arm_angle[x=1]"])
    assert len(set(by_name.values())) == 4


def _colours_in(svg: str) -> set[str]:
    return {c.lower() for c in re.findall(r"(?:fill|stroke)[:=]\s*\"?(#[0-9a-fA-F]{6})", svg)}


def test_each_variant_has_the_same_colour_in_every_figure(made):
    out, frame, _ = made
    colours = variant_colours(dict(zip(frame["variant"], frame["solver"])))
    for stem in ("times_random_poses", "profile_random_poses", "profile_ratio_random_poses",
                 "times_line", "margins_line"):
        found = _colours_in((out / f"{stem}.svg").read_text())
        for variant in VARIANTS:
            assert colours[variant].lower() in found, (stem, variant)


def test_time_box_labels_do_not_overlap_with_many_variants():
    """18 variants per robot (as the random-pose experiment has): the figure grows with the
    count and no two y labels overlap."""
    plt = figures._pyplot()
    frame = synthetic_frame(n=5)
    frame = frame[frame["task"] == "random_poses"].copy()
    many = []
    for k in range(18):
        part = frame[frame["variant"] == "mink"].copy()
        part["variant"] = f"a_rather_long_solver_name[option={k}]"
        many.append(part)
    frame = pd.concat(many)
    fig = figures._times_figure(plt, frame, "random_poses", "random_poses",
                                variant_colours(list(frame["variant"].unique())))
    assert fig.get_figheight() > 0.3 * 18 * len(ROBOTS)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    figure_box = fig.bbox
    for ax in fig.axes:
        boxes = [t.get_window_extent(renderer) for t in ax.get_yticklabels() if t.get_text()]
        assert len(boxes) == 18
        for a, b in itertools.pairwise(boxes):
            assert not a.overlaps(b)
        for box in boxes:  # inside the figure: not cut off
            assert box.x0 >= figure_box.x0 - 1 and box.x1 <= figure_box.x1 + 1
    plt.close(fig)


def test_profiles_mark_the_budget_and_reach_the_verified_fraction():
    plt = figures._pyplot()
    frame = synthetic_frame(n=20)
    trials = figures._trials(frame[frame["task"] == "random_poses"])
    assert set(trials["variant"]) == set(VARIANTS)  # the refused variant has no trials
    colours = variant_colours(dict(VARIANTS))
    fig = figures._time_profile(plt, trials, "random_poses", 0.005, colours)
    for ax, robot in zip(fig.axes, ROBOTS):
        assert ax.get_xscale() == "log"
        assert "µs" in ax.get_xlabel()
        vlines = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
        assert [float(np.asarray(ln.get_xdata())[0]) for ln in vlines] == [5000.0]
        part = trials[trials["robot"] == robot]
        curves = {ln.get_color(): ln for ln in ax.get_lines() if ln.get_linestyle() == "-"}
        for variant, g in part.groupby("variant"):
            line = curves[colours[variant]]
            assert np.asarray(line.get_ydata())[-1] == pytest.approx(g["verified"].mean())
    plt.close(fig)
    fig = figures._ratio_profile(plt, trials, "random_poses", colours)
    for ax in fig.axes:  # the fastest verified solver reaches its verified fraction at τ = 1
        line = {ln.get_color(): ln for ln in ax.get_lines()}[colours["arm_angle"]]
        x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
        assert y[x <= 1.0].max() == pytest.approx(1.0)
    plt.close(fig)


def test_budgets_are_decades_up_to_the_config_budget():
    assert budgets_for(np.array([3e-6, 2e-3]), 0.05) == pytest.approx(
        [1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.05])
    assert budgets_for(np.array([3e-6]), 1e-5) == pytest.approx([1e-6, 1e-5])
    assert budgets_for(np.array([2e-4, 3e-3]), None)[-1] == pytest.approx(3e-3)


def test_trajectory_figure_marks_failures_jumps_and_reported_discontinuities():
    plt = figures._pyplot()
    frame = synthetic_frame()
    group = frame[(frame["task"] == "line") & (frame["robot"] == "nero")]
    colours = variant_colours(dict(VARIANTS))
    fig = figures._trajectory_figure(plt, group, "nero", "line", 0.1, colours)
    axes = np.asarray(fig.axes[:2 * len(VARIANTS)]).reshape(-1, 2)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:7] == [f"q{j}" for j in range(1, 8)]
    for needed in ("threshold 0.1 rad", "generating path's step", "step > threshold",
                   "failed (not verified)", "reported discontinuity"):
        assert needed in labels
    assert all(ax.get_xlabel().startswith("sample") for ax in axes[-1])
    assert axes[0, 1].get_yscale() == "log" and "rad" in axes[0, 1].get_ylabel()
    row = {v: k for k, v in enumerate(VARIANTS)}

    def marks(ax, marker):
        return sum(len(ln.get_xdata()) for ln in ax.get_lines() if ln.get_marker() == marker)

    assert marks(axes[row["dls[restarts=0]"], 0], "x") == 3  # its three failed steps
    assert marks(axes[row["arm_angle"], 0], "v") == 1  # the reported discontinuity
    assert marks(axes[row["mink"], 1], "o") >= 1  # the jump above the threshold
    assert ":" in {ln.get_linestyle() for ln in axes[0, 1].get_lines()}  # generating path
    plt.close(fig)


def test_jump_threshold_comes_from_the_stored_config():
    frame = synthetic_frame(n=2, steps=4)
    meta = synthetic_meta()
    meta["config"] = meta["config"].replace('"jump_threshold": 0.1', '"jump_threshold": 0.25')
    assert figures._jump_threshold(meta, "line", frame) == 0.25
    toml = 'name = "x"\n[[tasks]]\nkind = "trajectory"\nname = "line"\njump_threshold = 0.3\n'
    assert figures._jump_threshold({"config": toml}, "line", frame) == 0.3
    assert figures._jump_threshold({}, "line", frame) == 0.1


def test_tolerates_extra_and_missing_optional_columns(tmp_path):
    frame = synthetic_frame(n=4, steps=5).drop(columns=["claimed_discontinuity", "margin"])
    frame = frame[(frame["robot"] == "nero") & (frame["task_kind"] != "self_motion")]
    frame["another_new_column"] = "x"
    pngs = make_figures(frame, tmp_path, None)
    assert {"times_random_poses", "trajectory_nero_line"} <= {p.stem for p in pngs}
    assert make_figures(frame.iloc[:0], tmp_path / "empty", {}) == []


def test_limit_lines_are_labelled_with_their_joints():
    plt = figures._pyplot()
    fig, ax = plt.subplots()
    ax.set_ylim(-200, 200)
    lower, upper = np.deg2rad([-150, -120, -150]), np.deg2rad([150, 120, 100])
    figures.label_limits(ax, lower, upper, colours=["r", "g", "b"], scale=180 / np.pi)
    texts = {t.get_text(): t.get_color() for t in ax.texts}
    assert texts == {"θ1, θ3 lower −150°": "0.45", "θ2 lower −120°": "g",
                     "θ3 upper 100°": "b", "θ2 upper 120°": "g", "θ1 upper 150°": "r"}
    assert len([ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]) == 5
    plt.close(fig)


def test_figure9_overlays_the_papers_final_joints(tmp_path, monkeypatch):
    from testbed.reproduce import OURS, TABLE2, write_figure9

    rows = []
    for column, variant in OURS.items():
        if variant is None:
            continue
        end = np.deg2rad(TABLE2[column])
        for i in range(5):
            rows.append({"variant": variant, "repetition": 0, "index": i,
                         "q": list(end * (0.5 + 0.5 * i / 4))})
    rows += [{"variant": "mink", "repetition": 0, "index": i, "q": [0.0] * 7}
             for i in range(5)]
    frame = pd.DataFrame(rows)
    captured = {}
    original = figures.save_figure

    def keep(fig, run_dir, stem, vector="svg"):
        captured["fig"] = fig
        captured["markers"] = [
            [(float(ln.get_xdata()[0]), float(ln.get_ydata()[0])) for ln in ax.get_lines()
             if ln.get_marker() == "o"] for ax in fig.axes]
        captured["titles"] = [ax.get_title(loc="left") for ax in fig.axes]
        return original(fig, run_dir, stem, vector)

    monkeypatch.setattr(figures, "save_figure", keep)
    lower, upper = np.deg2rad([-150, -120] * 3 + [-150]), np.deg2rad([150, 120] * 3 + [150])
    png = write_figure9(frame, lower, upper, tmp_path)
    assert png == tmp_path / "figure9.png" and png.is_file()
    assert (tmp_path / "figure9.svg").is_file()
    fixed, paper, other = captured["markers"][:3]
    assert [y for _, y in paper] == pytest.approx(TABLE2["the paper's method"])
    assert [y for _, y in fixed] == pytest.approx(TABLE2["non-optimised (ψ held at 1 rad)"])
    assert [x for x, _ in paper] == pytest.approx([4e-3] * 7)  # last sample, 1 ms period
    assert other == []  # no paper column for mink
    assert "0.000°" in captured["titles"][1] and "Table 2" in captured["titles"][1]


def test_two_timing_modes_are_not_pooled(tmp_path):
    frame = synthetic_frame(n=6, steps=5)
    frame = frame[frame["robot"] == "nero"]
    interleaved = frame[frame["task_kind"] != "self_motion"].copy()
    interleaved["timing_mode"] = "interleaved"
    interleaved["time_ns"] *= 2
    pngs = make_figures(pd.concat([frame, interleaved]), tmp_path, synthetic_meta())
    stems = {p.stem for p in pngs}
    for mode in ("blocked", "interleaved"):
        assert {f"times_random_poses_{mode}", f"profile_random_poses_{mode}",
                f"budget_random_poses_{mode}", f"times_line_{mode}"} <= stems
    assert {"margins_random_poses", "trajectory_nero_line"} <= stems
    assert "times_random_poses" not in stems


def test_figures_of_a_trial_table_read_back_through_its_schema(tmp_path):
    """The dtypes a stored run has (numpy q vectors, nullable bools as objects, float times)."""
    from testbed.results import Results
    from tests.synthetic_trials import write_synthetic_run

    frame = Results.read(write_synthetic_run(tmp_path / "run")).frame
    frame = frame[frame["robot"] == "nero"]
    pngs = make_figures(frame, tmp_path / "figures", synthetic_meta())
    assert {"times_random_poses", "profile_random_poses", "trajectory_nero_line",
            "self_motion_nero_self_motion_arm_angle"} <= {p.stem for p in pngs}
