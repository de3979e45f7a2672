"""Simulation workflow outputs: stick-figure GIF and contact sheet, feasible-ψ figure, ROS 2 bag."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from testbed import random_reachable_targets
from testbed.feasible_figure import plot_feasible_arm_angles
from testbed.simulate import render_path, stick_points


def test_stick_figure_ends_at_the_tip(nero):
    q = nero.neutral
    points = stick_points(nero, q)
    assert points.shape == (nero.nq + 2, 3)
    np.testing.assert_allclose(points[-1], nero.fk(q)[:3, 3])


def _sweep(nero):
    solver = solvers.make("arm_angle", nero)
    targets, qs = random_reachable_targets(nero, 1, seed=0)
    return solver.self_motion(targets[0], np.linspace(-np.pi, np.pi, 61), solver.branch_of(qs[0]))


def test_mujoco_offscreen_render(tmp_path, nero):
    from testbed.simulate import mujoco_frames

    if mujoco_frames([stick_points(nero, nero.neutral)], (64, 64)) is None:
        pytest.skip("no OpenGL context for MuJoCo (apt-get install libosmesa6)")
    gif, sheet = render_path(nero, _sweep(nero), tmp_path, "mj", frames=6, renderer="mujoco")
    from PIL import Image

    with Image.open(sheet) as image:
        assert np.asarray(image).std() > 5  # not a blank frame
    assert gif.stat().st_size > 1000


def test_self_motion_gif_and_sheet(tmp_path, nero):
    path = _sweep(nero)
    gif, sheet = render_path(nero, path, tmp_path, "sweep", frames=6, renderer="matplotlib")
    from PIL import Image

    with Image.open(gif) as image:
        assert image.n_frames >= 2
    assert sheet.stat().st_size > 10_000


def test_feasible_psi_figure(tmp_path, nero):
    solver = solvers.make("arm_angle", nero)
    targets, _ = random_reachable_targets(nero, 1, seed=11)
    path = plot_feasible_arm_angles(solver, targets[0], tmp_path / "f.png", samples=181)
    assert path.stat().st_size > 10_000
