"""Replay of joint paths (trajectories or null-space sweeps) as an animated GIF and a PNG
contact sheet of a 3-D stick figure: rendered offscreen by MuJoCo when OpenGL is available
(on a headless CPU machine: Debian's ``libosmesa6`` with ``MUJOCO_GL=osmesa``, set by default
when there is no display), else drawn with matplotlib, which needs no GL.

The stick figure joins the base origin, every joint origin (``Robot.joint_placements``) and the
tip; for an S-R-S arm the shoulder, elbow and wrist centres are those joint origins that lie on
the intersecting axes. Frames are in the robot's base frame, metres.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from testbed.errors import RunDataError, TestbedError
from testbed.robots import Robot


def stick_points(robot: Robot, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Polyline (nq + 2, 3): base origin, joint origins, tip origin."""
    joints = robot.joint_placements(q)[:, :3, 3]
    return np.vstack([np.zeros(3), joints, robot.fk(q)[:3, 3]])


_SCENE = """<mujoco><visual><global offwidth="{w}" offheight="{h}"/></visual><worldbody>
<light pos="0 0 3" dir="0 0 -1"/><light pos="2 -2 2" dir="-1 1 -1" diffuse=".4 .4 .4"/>
<geom type="plane" size="2 2 0.1" rgba=".85 .85 .85 1"/></worldbody></mujoco>"""


def _add_geom(scene, kind, rgba, width, a, b=None) -> None:
    """Append a sphere at ``a`` or a capsule from ``a`` to ``b`` to a MuJoCo ``MjvScene``."""
    import mujoco

    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, kind, np.full(3, width), a, np.eye(3).ravel(), rgba)
    if b is not None:
        mujoco.mjv_connector(geom, kind, width, a, b)
    scene.ngeom += 1


def mujoco_frames(polylines: list[NDArray], size: tuple[int, int] = (360, 360)
                  ) -> list[NDArray] | None:
    """RGB frames of the stick figures rendered offscreen by MuJoCo (capsule links, sphere
    joints, tip trace), or None when no OpenGL context can be made. The renderer is closed."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "osmesa")
    try:
        import mujoco

        width, height = size
        model = mujoco.MjModel.from_xml_string(_SCENE.format(w=width, h=height))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        renderer = mujoco.Renderer(model, height, width)
    except Exception:  # any GL failure means "use the fallback"
        return None
    allpts = np.vstack(polylines)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = allpts.mean(axis=0)
    camera.distance = 2.6 * max(np.ptp(allpts, axis=0).max(), 0.3)
    camera.azimuth, camera.elevation = 135.0, -20.0
    trace = np.array([p[-1] for p in polylines])
    link = np.array([0.2, 0.45, 0.8, 1.0], dtype=np.float32)
    joint = np.array([0.9, 0.5, 0.1, 1.0], dtype=np.float32)
    red = np.array([0.85, 0.1, 0.1, 1.0], dtype=np.float32)
    frames = []
    try:
        for pts in polylines:
            renderer.update_scene(data, camera=camera)
            scene = renderer.scene
            capsule, sphere = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE
            for a, b in itertools.pairwise(pts):
                if np.linalg.norm(b - a) > 1e-9:
                    _add_geom(scene, capsule, link, 0.02, a, b)
            for point in pts:
                _add_geom(scene, sphere, joint, 0.03, point)
            for a, b in itertools.pairwise(trace):
                if np.linalg.norm(b - a) > 1e-9 and scene.ngeom < scene.maxgeom:
                    _add_geom(scene, capsule, red, 0.004, a, b)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return frames


def _write_images(frames: list[NDArray], gif: Path, sheet: Path, fps: int) -> None:
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(gif, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0)
    picks = np.linspace(0, len(images) - 1, 8).round().astype(int)
    w, h = images[0].size
    grid = Image.new("RGB", (4 * w, 2 * h), "white")
    for cell, k in enumerate(picks):
        grid.paste(images[k], ((cell % 4) * w, (cell // 4) * h))
    grid.save(sheet)


def render_path(robot: Robot, path: NDArray[np.float64], out_dir: str | Path, name: str,
                title: str = "", frames: int = 60, fps: int = 15, renderer: str = "auto"
                ) -> tuple[Path, Path]:
    """Write ``<name>.gif`` (up to ``frames`` frames of the path) and ``<name>_sheet.png``
    (8 frames in a grid); rows of ``path`` with NaN are skipped. ``renderer``: ``mujoco``,
    ``matplotlib`` or ``auto`` (MuJoCo when OpenGL works). Returns both paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    path = np.asarray(path, dtype=float)
    path = path[np.all(np.isfinite(path), axis=1)]
    if path.ndim != 2 or path.shape[1] != robot.nq:
        raise RunDataError(f"the joint path has shape {path.shape}, expected (n, {robot.nq})")
    if len(path) == 0:
        raise RunDataError("the joint path has no finite configuration (no solve of it "
                           "returned joints)")
    pick = np.unique(np.linspace(0, len(path) - 1, min(frames, len(path))).round().astype(int))
    polylines = [stick_points(robot, path[i]) for i in pick]
    tip_trace = np.array([p[-1] for p in polylines])
    allpts = np.vstack(polylines)
    centre, half = allpts.mean(axis=0), max(np.ptp(allpts, axis=0).max() / 2, 0.1) * 1.1
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    gif, sheet = out_dir / f"{name}.gif", out_dir / f"{name}_sheet.png"
    if renderer in ("auto", "mujoco"):
        images = mujoco_frames(polylines)
        if images is not None:
            _write_images(images, gif, sheet, fps)
            return gif, sheet
        if renderer == "mujoco":
            raise TestbedError("MuJoCo could not create an OpenGL context (install libosmesa6 "
                               "and set MUJOCO_GL=osmesa, or use renderer='matplotlib')")

    def draw(ax, k):
        ax.cla()
        pts = polylines[k]
        ax.plot(*pts.T, "-o", color="C0", lw=3, ms=4)
        ax.plot(*tip_trace.T, color="C3", lw=0.8)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(max(0.0, centre[2] - half), centre[2] + half)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")

    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")

    def update(k):
        draw(ax, k)
        ax.set_title(f"{title} frame {k + 1}/{len(polylines)}", fontsize=9)

    FuncAnimation(fig, update, frames=len(polylines)).save(gif, writer=PillowWriter(fps=fps))
    plt.close(fig)
    sheet_fig = plt.figure(figsize=(12, 6))
    for cell, k in enumerate(np.linspace(0, len(polylines) - 1, 8).round().astype(int)):
        sub = sheet_fig.add_subplot(2, 4, cell + 1, projection="3d")
        draw(sub, k)
        sub.set_title(f"frame {k + 1}", fontsize=8)
    sheet_fig.suptitle(title, fontsize=10)
    sheet_fig.tight_layout()
    sheet_fig.savefig(sheet, dpi=90)
    plt.close(sheet_fig)
    return gif, sheet


def trajectory_path(run_dir: str | Path, variant: str | None = None,
                    task: str | None = None) -> tuple[str, str, str, NDArray[np.float64]]:
    """(robot, variant, task, joint path) of a trajectory or self-motion block of a run.

    Raises :class:`RunDataError` when the run has no such rows, listing the variants and tasks
    it has (of the trajectory and self-motion kinds)."""
    import pandas as pd

    from testbed.metrics import joint_path

    table = Path(run_dir) / "trials.parquet"
    try:
        frame = pd.read_parquet(table)
    except Exception as exc:  # a missing, damaged or foreign file (pyarrow's own errors)
        raise RunDataError(f"{table}: cannot read the run's trials ({type(exc).__name__}: "
                           f"{str(exc)[:120]})") from None
    needed = {"task_kind", "q", "variant", "task", "robot", "repetition", "index"}
    if not needed <= set(frame.columns):
        raise RunDataError(f"{table}: not a trials table of ik-testbed (columns "
                           f"{sorted(needed - set(frame.columns))} missing)")
    paths = frame[frame["task_kind"].isin(["trajectory", "self_motion"]) & frame["q"].notna()]
    if paths.empty:
        kinds = ", ".join(sorted(set(frame["task_kind"].dropna()))) or "none"
        raise RunDataError(f"{run_dir}: the run has no trajectory or self-motion task with "
                           f"joints to replay (its task kinds: {kinds})")
    for key, value in (("variant", variant), ("task", task)):
        if value and value not in set(paths[key]):
            known = ", ".join(dict.fromkeys(paths[key]))
            raise RunDataError(f"--{key} {value[:60]!r}: not in this run's trajectory or "
                               f"self-motion rows; {key}s: {known}")
    if variant:
        paths = paths[paths["variant"] == variant]
    if task:
        paths = paths[paths["task"] == task]
    if paths.empty:
        raise RunDataError(f"{run_dir}: no rows with joints for variant {variant!r} on task "
                           f"{task!r}")
    first = paths.iloc[0]
    block = paths[(paths["robot"] == first["robot"]) & (paths["variant"] == first["variant"])
                  & (paths["task"] == first["task"]) & (paths["repetition"] == 0)
                  & (paths["index"] == first["index"] if first["task_kind"] == "self_motion"
                     else True)]
    return first["robot"], first["variant"], first["task"], joint_path(block["q"])
