"""The browser viewer (``ik-testbed viewer``): its logic without a browser, its command line,
and the page itself in headless Chromium driven by Playwright.

The browser tests start a :class:`testbed.viewer.server.Viewer` on a free port in this process,
open it in the system Chromium (Debian's ``chromium``, installed by ``.ci/run``), act through
the page (ψ slider input, nudge buttons, branch dropdown, solver checkboxes, replay slider) and
through the viewer's API, and compare every joint vector the page shows with an independent
arm-angle solver's answer for the same target and ψ. Without Chromium or Playwright they skip
with the reason, except under CI (``CI`` set), where they fail: there they must run.

No test asserts how long anything took: every wait is on a condition of the page or the
server (a state, a sequence number, drawn pixels) with the generous deadline :data:`WAIT`, and
ends as soon as the condition holds; the latency figures are printed, not asserted.
"""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

import solvers
from testbed import load_robot, random_reachable_targets, verify
from testbed.errors import TestbedError
from testbed.viewer.elbow import ELBOW_JOINT, arc_segments, branch_circles
from testbed.viewer.session import ArmAngleSession, contains, nearest_feasible

CI = bool(os.environ.get("CI"))
WAIT = 180.0
"""Deadline (s) of a wait on the page or the server: generous, since a software-rendered page
on a loaded 2-core machine is slow (the page's own waits: :data:`testbed.viewer.browser.
PAGE_TIMEOUT_S`)."""
TRIAL_CONFIG = """name = "viewer_trial"
description = "a short circle and one self-motion sweep, for the viewer's replay test"
robots = ["nero"]
seed = 7

[[solvers]]
name = "arm_angle"

[[solvers]]
name = "pinocchio_dls"

[[tasks]]
kind = "trajectory"
name = "circle"
path = "circle"
n = 40
start_q = [0.3, 0.6, -0.4, 1.2, 0.5, 0.3, -0.2]
radius = 0.1
plane = "yz"

[[tasks]]
kind = "self_motion"
name = "sweep"
n = 1
n_psi = 73
"""


def _unavailable(reason: str):
    if CI:
        pytest.fail(f"the viewer's browser test must run in CI: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def arm(nero):
    """An arm-angle solver of its own: the reference the page is checked against."""
    solver = solvers.make("arm_angle", nero)
    solver.warmup()
    return solver


# ---------------------------------------------------------------------- logic, no browser
def test_interval_helpers():
    intervals = [(-2.0, -1.0), (0.5, 1.0)]
    assert contains(intervals, -1.5) and not contains(intervals, 0.0)
    assert contains([(3.0, math.pi)], -math.pi)  # −π and π are the same arm angle
    assert nearest_feasible(intervals, 0.1) == 0.5
    assert nearest_feasible(intervals, -0.6) == -1.0
    assert nearest_feasible(intervals, -1.2) == -1.2
    assert nearest_feasible([(2.5, 3.0)], -3.0) == 3.0  # across ±π
    assert nearest_feasible([], 0.0) is None


def test_session_shows_the_solvers_own_answers(nero, arm):
    targets, _ = random_reachable_targets(nero, 2, seed=11)
    session = ArmAngleSession(solvers.make("arm_angle", nero), targets[0])
    view = session.view
    expected = arm.solve(targets[0], nero.neutral)
    np.testing.assert_array_equal(view.q, expected.q)
    assert (view.psi, view.branch) == (expected.info["psi"], expected.info["branch"])
    assert view.verdict.success and view.intervals == arm.feasible_intervals(targets[0])

    lo, hi = max(view.intervals[view.branch], key=lambda iv: iv[1] - iv[0])
    psi = (lo + hi) / 2
    view = session.set_psi(psi)
    assert view.status == "solved" and view.psi == psi
    np.testing.assert_array_equal(view.q, dict(arm.branches(targets[0], psi, labels=True))
                                  [view.branch])
    np.testing.assert_allclose(nero.fk(view.q), targets[0], atol=1e-9)  # end effector held

    seed = view.q
    view = session.move_target(targets[1])
    np.testing.assert_array_equal(view.q, arm.solve(targets[1], seed).q)


def test_session_refuses_infeasible_psi_and_branches(nero, arm):
    targets, _ = random_reachable_targets(nero, 1, seed=11)
    session = ArmAngleSession(solvers.make("arm_angle", nero), targets[0])
    branch = session.view.branch
    feasible = session.view.intervals[branch]
    grid = np.linspace(-3.1, 3.1, 621)
    gap = next(p for p in grid if not contains(feasible, p))
    view = session.set_psi(gap)
    assert view.status == "refused" and "refused" in view.message and "beyond" in view.message
    assert view.psi == nearest_feasible(feasible, gap) and view.verdict.success
    assert view.extra["requested_psi"] == pytest.approx(gap)
    assert nero.within_limits(view.q, 1e-9)

    empty = [b for b, ivs in view.intervals.items() if not ivs]
    assert empty, "seed 11 has branches without a feasible ψ"
    before = view.q
    view = session.set_branch(empty[0])
    assert view.status == "refused" and "no feasible ψ" in view.message
    np.testing.assert_array_equal(view.q, before)

    far = targets[0].copy()
    far[:3, 3] = [3.0, 0.0, 0.0]
    view = session.move_target(far)
    assert view.q is None and view.status == "unreachable" and view.intervals == {}
    np.testing.assert_array_equal(view.shown_q, before)  # the last arm stays, marked
    assert session.set_psi(0.0).status == "refused"


def test_elbow_circle_is_where_the_elbow_goes(nero, arm):
    """The drawn circle and arcs are the true elbow positions: joint 4's origin at each ψ."""
    targets, _ = random_reachable_targets(nero, 1, seed=3)
    circles = branch_circles(arm, targets[0])
    assert len(circles) == 8
    for psi in (-2.5, -0.4, 0.9, 3.0):
        for label, q in arm.branches(targets[0], psi, labels=True):
            elbow = nero.joint_placements(q)[ELBOW_JOINT][:3, 3]
            np.testing.assert_allclose(circles[label].points(np.array([psi]))[0], elbow,
                                       atol=1e-9)
    intervals = arm.feasible_intervals(targets[0])
    arcs = arc_segments(circles, intervals, ring_step=0.0)
    assert len(arcs) == sum(len(v) for v in intervals.values())
    for label, points in arcs:  # every arc point is an elbow position of a feasible ψ
        lo, hi = next(iv for iv in intervals[label]
                      if np.allclose(points[0], circles[label].points(np.array([iv[0]]))[0])
                      or iv[1] - iv[0] < 1e-3)
        assert hi >= lo


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, nero):
    """A small results directory made by the runner (a circle and a ψ sweep)."""
    from testbed.config import load_config
    from testbed.runner import run_experiment

    folder = tmp_path_factory.mktemp("viewer_run")
    config_path = folder / "viewer_trial.toml"
    config_path.write_text(TRIAL_CONFIG)
    config, text, digest = load_config(config_path)
    run_experiment(config, folder / "run", text, digest, progress=False)
    return folder / "run"


def test_replay_tracks(run_dir, nero):
    import pandas as pd

    from testbed.viewer.replay import load_tracks

    tracks = {t.label: t for t in load_tracks(run_dir, nero)}
    assert set(tracks) == {"circle · arm_angle", "circle · pinocchio_dls",
                           "sweep · arm_angle · target 0"}  # DLS has no self-motion
    frame = pd.read_parquet(run_dir / "trials.parquet")
    rows = frame[(frame["variant"] == "arm_angle") & (frame["task"] == "circle")]
    circle = tracks["circle · arm_angle"]
    assert circle.target_note == "targets stored in the run"
    np.testing.assert_array_equal(circle.verified, rows["verified"].to_numpy(bool))
    np.testing.assert_array_equal(circle.jump, rows["jump_exceeds"].to_numpy(bool))
    for k in (0, 17, 39):
        np.testing.assert_array_equal(circle.q[k], rows["q"].iloc[k])
        assert verify(nero, circle.targets[k], circle.q[k]).success
    sweep = tracks["sweep · arm_angle · target 0"]
    assert len(sweep) == 73 and len(sweep.gaps) == int((~sweep.verified).sum())
    assert len(sweep.failures) == 0
    with pytest.raises(TestbedError, match=r"no trials\.parquet"):
        load_tracks(run_dir.parent, nero)


def test_replay_rebuilds_targets_of_a_table_without_them(run_dir, nero, tmp_path):
    """A table written without stored targets: the replay rebuilds them from the run's config,
    and they equal the targets the run stored."""
    import shutil

    import pandas as pd

    from testbed.viewer.replay import load_tracks

    old = tmp_path / "old_run"
    shutil.copytree(run_dir, old)
    frame = pd.read_parquet(old / "trials.parquet")
    shutil.rmtree(old / "trials.parquet")
    frame.drop(columns=["px", "py", "pz", "qw", "qx", "qy", "qz"]).to_parquet(
        old / "trials.parquet")
    stored = {t.label: t for t in load_tracks(run_dir, nero)}
    rebuilt = {t.label: t for t in load_tracks(old, nero)}
    circle = rebuilt["circle · arm_angle"]
    assert circle.target_note == "targets rebuilt from the run's config"
    np.testing.assert_allclose(circle.targets, stored["circle · arm_angle"].targets, atol=1e-12)
    with pytest.raises(TestbedError, match="it has nero"):
        load_tracks(run_dir, load_robot("iiwa14"))


def test_comparison_answers_are_verified_by_the_harness(nero):
    from testbed.viewer.comparison import SolverPool

    pool = SolverPool(nero)
    targets, _ = random_reachable_targets(nero, 1, seed=5)
    answer = pool.answer("pinocchio_dls", targets[0], nero.neutral)
    assert answer.verified == verify(nero, targets[0], answer.q).success
    assert answer.time_us > 0 and (answer.q is None or math.isfinite(answer.margin))
    solvers.register("viewer_test_broken", _BrokenSolver)
    try:
        broken = pool.answer("viewer_test_broken", targets[0], nero.neutral)
    finally:
        solvers.unregister("viewer_test_broken")
    assert broken.status == "error" and not broken.verified and "RuntimeError" in broken.reason


class _BrokenSolver(solvers.Solver):
    name = "viewer_test_broken"
    description = "raises on every solve"

    def _solve(self, target, seed):
        raise RuntimeError("broken on purpose")


# ---------------------------------------------------------------------- command line
def test_cli_bad_input_exits_2_with_the_reason(capsys):
    from testbed.cli import main

    for args, reason in ((["--port", "70000"], "--port: expected 0-65535"),
                         (["--robot", "panda"], "needs an S-R-S arm"),
                         (["--robot", "nosuch"], "unknown robot"),
                         (["--results", "/nonexistent"], "no trials.parquet")):
        assert main(["viewer", "--port", "0", *args]) == 2
        assert reason in capsys.readouterr().err


def test_cli_prints_url_and_stops_cleanly_on_sigint():
    process = subprocess.Popen([sys.executable, "-m", "testbed", "viewer", "--port", "0"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        deadline = time.monotonic() + WAIT
        while time.monotonic() < deadline and url is None:
            line = process.stdout.readline()
            if not line:
                break
            if line.startswith("ik-testbed viewer:") and "http://127.0.0.1:" in line:
                url = line.split()[4]
        assert url and url.startswith("http://127.0.0.1:"), "no URL printed"
        import urllib.request

        with urllib.request.urlopen(url, timeout=WAIT) as response:
            assert response.status == 200 and b"<html" in response.read().lower()
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=WAIT)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode in (0, 130), err
    assert "Traceback" not in err and "stopped" in out


def test_a_taken_port_is_said(nero):
    import socket

    from testbed.viewer.server import Viewer

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        viewer = Viewer(nero, port=port, log=False)
        try:
            assert viewer.port != port and viewer.url == f"http://127.0.0.1:{viewer.port}/"
            assert any(f"port {port} is in use" in note for note in viewer.notes)
        finally:
            viewer.stop()


# ---------------------------------------------------------------------- in the browser
@pytest.fixture(scope="module")
def viewer(run_dir, nero):
    if CI and not shutil.which("chromium"):
        pytest.fail("the viewer's browser test must run in CI: /usr/bin/chromium is missing")
    from testbed.viewer.server import Viewer

    started = Viewer(nero, port=0, results=run_dir, log=False)
    yield started
    started.stop()


@pytest.fixture(scope="module")
def page(viewer):
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as exc:
        _unavailable(f"Playwright not installed (extra 'dev'): {exc}")
    from testbed.viewer.browser import find_chromium, open_page

    if find_chromium() is None:
        _unavailable("no system Chromium (apt-get install chromium)")
    with open_page(viewer.url) as tab:
        yield tab


def _state(page) -> dict:
    from testbed.viewer.browser import page_state

    return page_state(page)


def _settle(page, viewer, after: int, timeout: float = WAIT) -> dict:
    """Wait until the page shows a change numbered above ``after`` and equal to the server's
    latest view; return the page's state."""
    page.wait_for_function(f"() => +document.querySelector('#ikv-state').dataset.seq > {after}",
                           timeout=timeout * 1000)
    deadline = time.monotonic() + timeout
    while True:
        state = _state(page)
        if int(state["seq"]) == viewer.view.seq or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert int(state["seq"]) == viewer.view.seq
    return state


def _shown(state: dict) -> tuple[np.ndarray, np.ndarray, float, tuple[int, ...]]:
    """(target, q, ψ, branch) exactly as the page shows them."""
    return (np.array(json.loads(state["target"])), np.array(json.loads(state["q"])),
            float(state["psi"]), tuple(int(s) for s in state["branch"].split(",")))


def _slider_input(page, label: str):
    """The number box of a viser slider, found through its label."""
    slider_id = page.locator("label", has_text=label).first.get_attribute("for")
    return page.locator(f'[id="{slider_id}"] + div input')


def _canvas_screenshot(page) -> np.ndarray:
    from PIL import Image

    from testbed.viewer.browser import VIEWPORT

    # the panel floats over the right 420 px
    png = page.screenshot(clip={"x": 0, "y": 0, "width": VIEWPORT["width"] - 420,
                                "height": VIEWPORT["height"]})
    with Image.open(io.BytesIO(png)) as image:
        return np.asarray(image.convert("RGB")).astype(int)


def _arm_pixels(pixels: np.ndarray) -> int:
    """Pixels of the arm's blue (shaded): blue clearly above red and green."""
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    return int(((b - r > 50) & (b - g > 25)).sum())


def _drawn(page, condition, timeout: float = WAIT) -> np.ndarray:
    """The canvas once ``condition(pixels)`` holds, checked after each few painted frames of
    the software renderer (or the last screenshot at the deadline, for the caller's assert)."""
    from testbed.viewer.browser import next_frames

    deadline = time.monotonic() + timeout
    while True:
        next_frames(page)
        pixels = _canvas_screenshot(page)
        if condition(pixels) or time.monotonic() > deadline:
            return pixels


def _scene_drawn(pixels: np.ndarray) -> tuple[float, int, int]:
    """(share of pixels off the background, distinct colours, arm pixels) of a canvas."""
    background = np.median(pixels.reshape(-1, 3), axis=0)
    differs = np.abs(pixels - background).sum(axis=2) > 30
    colours = len(np.unique(pixels.reshape(-1, 3) // 8, axis=0))
    return float(differs.mean()), colours, _arm_pixels(pixels)


def _shows_scene(pixels: np.ndarray) -> bool:
    share, colours, arm = _scene_drawn(pixels)
    return share > 0.02 and colours > 50 and arm > 400


def test_page_draws_the_scene(viewer, page):
    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=11)[0][0])
    pixels = _drawn(page, _shows_scene)
    share, colours, arm = _scene_drawn(pixels)
    assert share > 0.02 and colours > 50, (share, colours)
    assert arm > 400, "the arm is not drawn"
    page.screenshot(path=str(Path(tempfile.gettempdir()) / "ik_viewer_test.png"))


def test_psi_slider_in_the_page_gives_arm_angle_answers(viewer, page, arm):
    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=11)[0][0])
    target, _, _, branch = _shown(_settle(page, viewer, viewer.view.seq - 1))
    lo, hi = max(arm.feasible_intervals(target)[branch], key=lambda iv: iv[1] - iv[0])
    box = _slider_input(page, "ψ (rad)")
    for psi in (round(lo + 0.3 * (hi - lo), 3), round(lo + 0.7 * (hi - lo), 3)):
        seq = viewer.view.seq
        box.fill(str(psi))
        box.press("Enter")
        state = _settle(page, viewer, seq)
        shown_target, q, shown_psi, shown_branch = _shown(state)
        assert state["status"] == "solved" and shown_psi == psi and shown_branch == branch
        np.testing.assert_array_equal(shown_target, target)
        expected = dict(arm.branches(target, psi, labels=True))[branch]
        np.testing.assert_allclose(q, expected, rtol=0, atol=1e-12)
        assert verify(viewer.robot, target, q).success
    seq = viewer.view.seq  # keyboard: one slider step
    page.locator(f'[id="{page.locator("label", has_text="ψ (rad)").first.get_attribute("for")}"]'
                 " [role=slider]").press("ArrowRight")
    state = _settle(page, viewer, seq)
    _, q, shown_psi, _ = _shown(state)
    assert shown_psi == pytest.approx(psi + 0.001, abs=1e-9)
    np.testing.assert_allclose(q, dict(arm.branches(target, shown_psi, labels=True))[branch],
                               rtol=0, atol=1e-12)


def test_infeasible_psi_is_shown_and_refused_in_the_page(viewer, page, arm):
    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=11)[0][0])
    target, _, _, branch = _shown(_settle(page, viewer, viewer.view.seq - 1))
    feasible = arm.feasible_intervals(target)[branch]
    gap = next(p for p in np.round(np.linspace(-3.1, 3.1, 621), 3) if not contains(feasible, p))
    box = _slider_input(page, "ψ (rad)")
    seq = viewer.view.seq
    box.fill(str(gap))
    box.press("Enter")
    state = _settle(page, viewer, seq)
    _, q, shown_psi, _ = _shown(state)
    assert state["status"] == "refused"
    assert shown_psi == nearest_feasible(feasible, gap)
    np.testing.assert_allclose(q, dict(arm.branches(target, shown_psi, labels=True))[branch],
                               rtol=0, atol=1e-12)
    text = page.inner_text("#ikv-status")
    assert "refused" in text and "beyond" in text
    assert page.locator("#ikv-bars").count() == 1  # the feasible set is drawn
    assert float(box.input_value()) == pytest.approx(shown_psi, abs=1e-6)  # slider snapped


def test_target_moves_in_the_page_give_arm_angle_answers_and_latency(viewer, page, arm):
    """Nudge buttons move the target through the page; each shown arm is the arm-angle
    answer from the previous configuration. Latency: in the page, from the click to the new
    joints in the DOM and to the next painted frame."""
    from testbed.viewer.browser import nudge_latency

    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=11)[0][0])
    _settle(page, viewer, viewer.view.seq - 1)
    before_pixels = _canvas_screenshot(page)
    dom_ms, frame_ms = [], []
    for k in range(4):  # each nudge button once (latency figures: python -m testbed.viewer.browser)
        state = _state(page)
        old_target, old_q, _, _ = _shown(state)
        name = ("z+", "y−", "z−", "y+")[k % 4]
        seq = int(state["seq"])
        dom, frame = nudge_latency(page, name)
        state = _settle(page, viewer, seq)
        target, q, psi, branch = _shown(state)
        axis, sign = {"y": 1, "z": 2}[name[0]], 1 if name[1] == "+" else -1
        expected_target = old_target.copy()
        expected_target[axis, 3] += 0.01 * sign
        np.testing.assert_allclose(target, expected_target, rtol=0, atol=1e-15)
        expected = arm.solve(target, old_q)
        np.testing.assert_allclose(q, expected.q, rtol=0, atol=1e-12)
        assert (psi, branch) == (expected.info["psi"], expected.info["branch"])
        dom_ms.append(dom)
        frame_ms.append(frame)
    # a large move redraws the arm in the canvas
    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=4)[0][0])

    def redrawn(pixels):
        return (np.abs(pixels - before_pixels).sum(axis=2) > 30).mean() > 0.002

    moved = np.abs(_drawn(page, redrawn) - before_pixels).sum(axis=2) > 30
    assert moved.mean() > 0.002
    summary = (f"viewer latency, nudge click → joints in the page: median "
               f"{np.median(dom_ms):.1f} ms (p90 {np.percentile(dom_ms, 90):.1f}); → next "
               f"painted frame: median {np.median(frame_ms):.1f} ms "
               f"(p90 {np.percentile(frame_ms, 90):.1f}), n = {len(dom_ms)}")
    print(summary)
    (Path(tempfile.gettempdir()) / "ik_viewer_latency.txt").write_text(summary + "\n")
    assert all(math.isfinite(v) and v > 0 for v in dom_ms + frame_ms)


def test_dragging_the_target_gizmo_in_the_page(viewer, page, arm):
    """A mouse drag on the gizmo's z arrow moves the target along its own z axis; the arm
    shown is the arm-angle answer for the target and ψ the page shows."""
    from testbed.viewer.browser import drag_target_arrow

    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=11)[0][0])
    before, _, _, _ = _shown(_settle(page, viewer, viewer.view.seq - 1))
    seq = viewer.view.seq
    for attempt, grab in enumerate((0.185, 0.175, 0.19)):
        # the cone is a few pixels wide in a software-rendered frame: a grab can miss it
        drag_target_arrow(page, viewer, axis=2, pixels=-12, grab=grab)
        try:
            page.wait_for_function(
                f"() => +document.querySelector('#ikv-state').dataset.seq > {seq}",
                timeout=30_000)
            break
        except Exception:
            print(f"gizmo drag {attempt + 1} missed the arrow (grab at {grab} m); again")
    time.sleep(0.3)
    state = _settle(page, viewer, seq)
    target, q, psi, branch = _shown(state)
    moved = target[:3, 3] - before[:3, 3]
    assert np.linalg.norm(moved) > 1e-3 and state["status"] in ("solved", "singular")
    assert moved @ before[:3, 2] < -0.99 * np.linalg.norm(moved)  # along −z of the target
    np.testing.assert_allclose(target[:3, :3], before[:3, :3], atol=1e-6)  # no rotation
    np.testing.assert_allclose(q, dict(arm.branches(target, psi, labels=True))[branch],
                               rtol=0, atol=1e-12)
    assert verify(viewer.robot, target, q).success


def test_target_through_the_viewer_api(viewer, page, arm):
    targets, _ = random_reachable_targets(viewer.robot, 3, seed=21)
    for target in targets:
        seed = viewer.view.shown_q.copy()
        seq = viewer.view.seq
        viewer.set_target(target)
        state = _settle(page, viewer, seq)
        shown_target, q, psi, branch = _shown(state)
        np.testing.assert_array_equal(shown_target, target)
        expected = arm.solve(target, seed)
        np.testing.assert_allclose(q, expected.q, rtol=0, atol=1e-12)
        assert (psi, branch) == (expected.info["psi"], expected.info["branch"])


def test_branch_selector_in_the_page(viewer, page, arm):
    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=11)[0][0])
    target, _, _, branch = _shown(_settle(page, viewer, viewer.view.seq - 1))
    intervals = arm.feasible_intervals(target)
    other = next(b for b, ivs in intervals.items() if ivs and b != branch)
    text = "(" + ", ".join(f"{s:+d}" for s in other) + ")"
    seq = viewer.view.seq
    page.locator("label", has_text="branch").first.click()
    page.get_by_role("option", name=text, exact=True).click()
    state = _settle(page, viewer, seq)
    _, q, shown_psi, shown_branch = _shown(state)
    assert shown_branch == other and contains(intervals[other], shown_psi)
    np.testing.assert_allclose(q, dict(arm.branches(target, shown_psi, labels=True))[other],
                               rtol=0, atol=1e-12)


def test_solver_picker_shows_ghosts_and_a_verified_table(viewer, page):
    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=11)[0][0])
    _settle(page, viewer, viewer.view.seq - 1)
    page.get_by_role("tab", name="Compare solvers").click()
    page.locator("label", has_text="pinocchio_dls").first.click()
    page.wait_for_function("() => document.querySelector('#ikv-compare')"
                           ".textContent.includes('pinocchio_dls')", timeout=WAIT * 1000)
    deadline = time.monotonic() + WAIT
    while not viewer.answers and time.monotonic() < deadline:
        time.sleep(0.05)
    (answer,) = viewer.answers
    assert answer.verified == verify(viewer.robot, viewer.view.target, answer.q).success
    row = page.locator("#ikv-compare tr", has_text="pinocchio_dls").inner_text()
    assert ("✔" if answer.verified else "✘") in row
    page.locator("label", has_text="pinocchio_dls").first.click()  # untick
    page.wait_for_function("() => !document.querySelector('#ikv-compare')"
                           ".textContent.includes('pinocchio_dls')", timeout=WAIT * 1000)
    page.get_by_role("tab", name="Joints").click()


def test_play_self_motion_in_the_page(viewer, page, arm):
    viewer.set_target(random_reachable_targets(viewer.robot, 1, seed=11)[0][0])
    target, _, _, branch = _shown(_settle(page, viewer, viewer.view.seq - 1))
    seq = viewer.view.seq
    page.get_by_role("button", name="play self-motion").click()
    page.wait_for_function(f"() => +document.querySelector('#ikv-state').dataset.seq > {seq + 5}",
                           timeout=WAIT * 1000)
    page.get_by_role("button", name="stop").click()
    state = _settle(page, viewer, seq + 5)
    shown_target, q, psi, shown_branch = _shown(state)
    np.testing.assert_array_equal(shown_target, target)
    assert shown_branch == branch and contains(arm.feasible_intervals(target)[branch], psi)
    np.testing.assert_allclose(q, dict(arm.branches(target, psi, labels=True))[branch],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(viewer.robot.fk(q), target, atol=1e-9)


def test_replay_in_the_page(viewer, page, run_dir):
    import pandas as pd

    assert viewer.tracks[0].label == "circle · arm_angle"
    frame = pd.read_parquet(run_dir / "trials.parquet")
    rows = frame[(frame["variant"] == "arm_angle") & (frame["task"] == "circle")]
    page.get_by_role("tab", name="Replay").click()
    box = _slider_input(page, "frame")
    seq = viewer.view.seq
    box.fill("25")
    box.press("Enter")
    state = _settle(page, viewer, seq)
    _, q, _, _ = _shown(state)
    assert state["status"] == "recorded"
    np.testing.assert_array_equal(q, rows["q"].iloc[25])
    assert "frame 26/40" in page.inner_text("#ikv-timeline")
    seq = viewer.view.seq  # another run: the ψ sweep, its infeasible ψ marked
    page.locator("label", has_text="run").first.click()
    page.get_by_role("option", name="sweep · arm_angle · target 0").click()
    state = _settle(page, viewer, seq)
    sweep = viewer.tracks[2]
    assert sweep.label == "sweep · arm_angle · target 0" and state["status"] == "recorded"
    timeline = page.inner_text("#ikv-timeline")
    assert "frame 1/73" in timeline and f"{len(sweep.gaps)} infeasible ψ (grey)" in timeline
