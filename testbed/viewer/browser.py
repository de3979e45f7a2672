"""Driving the viewer's page in headless Chromium with Playwright: for the browser test, the
README screenshot and the latency figure.

Uses the system Chromium (Debian's ``chromium``; Playwright's own browser download is not used)
with flags for a closed network and WebGL on SwiftShader (no GPU). Regenerate the README's
figures with::

    python -m testbed.viewer.browser --out results/viewer

which writes ``viewer.png`` (the page with two ghost solvers picked) and ``latency.json``
(nudge click → new joints in the page, and → the next painted frame, in the page's clock; and
the server's own time per target move; ms).
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    # WebGL for viser's three.js canvas without a GPU: ANGLE on SwiftShader
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
)
VIEWPORT = {"width": 1000, "height": 700}
PAGE_TIMEOUT_S = 300.0
"""Deadline (s) of every wait on the page (load, canvas, actions): generous, since a
software-rendered page on a loaded machine is slow (27 s to the canvas seen at a load average
of 10 on 2 cores); waits end as soon as their condition holds."""
SCREENSHOT_VIEWPORT = {"width": 1400, "height": 960}

NUDGE_LATENCY_JS = """async (name) => {
    const seq0 = document.querySelector('#ikv-state').dataset.seq;
    const button = [...document.querySelectorAll('button')]
        .find(b => b.textContent.trim() === name);
    return await new Promise(resolve => {
        let t0 = 0;
        const observer = new MutationObserver(() => {
            const state = document.querySelector('#ikv-state');
            if (!state || state.dataset.seq === seq0) return;
            observer.disconnect();
            const t1 = performance.now();
            requestAnimationFrame(() => requestAnimationFrame(
                () => resolve([t1 - t0, performance.now() - t0])));
        });
        observer.observe(document.body, {subtree: true, childList: true, attributes: true});
        t0 = performance.now();
        button.click();
    });
}"""
"""Click a nudge button and time, in the page, until the joint readout changes (it is sent
after the arm, in the same batch) and until two animation frames later (the canvas has been
painted with the new arm)."""


def find_chromium() -> str | None:
    """Path of the system Chromium, or None."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    return "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None


@contextmanager
def open_page(url: str, viewport: dict | None = None,
              timeout: float = PAGE_TIMEOUT_S) -> Iterator:
    """A Playwright page of headless system Chromium at ``url``, the scene loaded (the joint
    readout and the canvas exist). Every wait of the page (navigation, selectors, actions)
    defaults to ``timeout`` seconds. Raises RuntimeError when Chromium is missing."""
    from playwright.sync_api import sync_playwright

    chromium = find_chromium()
    if chromium is None:
        raise RuntimeError("no system Chromium (apt-get install chromium)")
    with sync_playwright() as playwright, tempfile.TemporaryDirectory() as profile:
        context = playwright.chromium.launch_persistent_context(
            profile, executable_path=chromium, headless=True, args=list(CHROMIUM_FLAGS),
            viewport=viewport or VIEWPORT)
        try:
            context.set_default_timeout(timeout * 1000)
            context.set_default_navigation_timeout(timeout * 1000)
            page = context.new_page()
            page.goto(url)
            page.wait_for_selector("#ikv-state")
            page.wait_for_selector("canvas")
            yield page
        finally:
            context.close()


def next_frames(page, frames: int = 3) -> None:
    """Wait until the page has drawn ``frames`` more animation frames (the canvas then shows
    what the page last received, and pointer hits use the new scene)."""
    page.evaluate("""n => new Promise(resolve => {
        const step = k => k ? requestAnimationFrame(() => step(k - 1)) : resolve();
        step(n);
    })""", frames)


def page_state(page) -> dict[str, str]:
    """The data attributes of the page's ``#ikv-state`` (see :mod:`testbed.viewer.panel`)."""
    return page.eval_on_selector("#ikv-state", "e => ({...e.dataset})")


def nudge_latency(page, name: str) -> tuple[float, float]:
    """(ms to the new joints in the DOM, ms to the next painted frame) of one nudge click."""
    dom, frame = page.evaluate(NUDGE_LATENCY_JS, name)
    return float(dom), float(frame)


def project(page, viewer, point) -> tuple[float, float]:
    """Page pixel (CSS) of a base-frame point, through the camera the page reported to the
    server (viser's camera: OpenCV axes, x right, y down, z forward; vertical field of view).
    The canvas's size is read from the page: the reported image size is the render
    resolution, which viser lowers when frames are slow."""
    from testbed.poses import quat_to_rotation

    (client,) = list(viewer.server.get_clients().values())[:1]
    camera = client.camera
    left, top, width, height = page.eval_on_selector(
        "canvas", "c => { const r = c.getBoundingClientRect(); "
                  "return [r.left, r.top, r.width, r.height]; }")
    rotation, position = quat_to_rotation(camera.wxyz), np.asarray(camera.position)
    x, y, z = rotation.T @ (np.asarray(point, dtype=float) - position)
    focal = height / 2 / np.tan(camera.fov / 2)
    return left + width / 2 + focal * x / z, top + height / 2 + focal * y / z


def camera_still(viewer, quiet: float = 0.5, timeout: float = 60.0) -> None:
    """Wait until the page has reported no camera move for ``quiet`` s (keyboard and orbit
    moves of viser's camera are damped, so they go on after the input), at most ``timeout``
    s (a camera that never settles is then used as it is)."""
    import time

    (client,) = list(viewer.server.get_clients().values())[:1]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if time.time() - client.camera.update_timestamp > quiet:
            return
        time.sleep(0.05)


def drag_target_arrow(page, viewer, axis: int, pixels: float, steps: int = 8,
                      grab: float = 0.185) -> None:
    """Drag the target gizmo's arrow of the target's own axis ``axis`` (0 x, 1 y, 2 z: the
    gizmo is drawn in the target frame) with the mouse, grabbing its cone ``grab`` m from the
    target, by ``pixels`` along the arrow's direction on the screen (negative: backwards)."""
    camera_still(viewer)
    target = viewer.view.target
    direction = target[:3, axis]
    start = np.array(project(page, viewer, target[:3, 3] + grab * direction))
    tip = np.array(project(page, viewer, target[:3, 3] + 0.2 * direction))
    step = (tip - start) / np.linalg.norm(tip - start) * pixels / steps
    next_frames(page)
    page.mouse.move(*start)
    next_frames(page, 1)
    page.mouse.down()
    for k in range(1, steps + 1):
        page.mouse.move(*(start + k * step))
        page.wait_for_timeout(30)
    page.mouse.up()


def summarise(dom_ms: list[float], frame_ms: list[float]) -> dict:
    """Median and p90 of both latencies (ms)."""
    return {"n": len(dom_ms),
            "dom_ms": {"median": float(np.median(dom_ms)), "p90": float(np.percentile(dom_ms, 90))},
            "frame_ms": {"median": float(np.median(frame_ms)),
                         "p90": float(np.percentile(frame_ms, 90))}}


def main(argv: list[str] | None = None) -> int:
    """Screenshot and latency of the viewer of NERO in headless Chromium."""
    import time

    from testbed import load_robot
    from testbed.viewer.server import Viewer

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--out", default="results/viewer")
    parser.add_argument("--robot", default="nero")
    parser.add_argument("-n", type=int, default=40, help="nudge clicks timed")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    viewer = Viewer(load_robot(args.robot), port=0, log=False)
    try:
        with open_page(viewer.url, SCREENSHOT_VIEWPORT) as page:
            viewer.pick_solvers(["pinocchio_dls", "mink"])
            deadline = time.monotonic() + 60
            while not viewer.answers and time.monotonic() < deadline:
                time.sleep(0.05)
            page.get_by_role("tab", name="Compare solvers").click()
            close = page.locator("button.mantine-Notification-closeButton")
            if close.count():
                close.first.click()  # the "software WebGL" notice
            page.wait_for_timeout(1500)
            page.screenshot(path=str(out / "viewer.png"))
            viewer.pick_solvers([])  # the latency is of the arm alone
            dom_ms, frame_ms = [], []
            for k in range(args.n):
                seq = viewer.view.seq
                dom, frame = nudge_latency(page, ("z+", "y−", "z−", "y+")[k % 4])
                while int(page_state(page)["seq"]) <= seq:
                    time.sleep(0.01)
                dom_ms.append(dom)
                frame_ms.append(frame)
            server_ms = []  # the server's share: solve, verify, scene and panel messages
            target = viewer.view.target.copy()
            for k in range(args.n):
                moved = target.copy()
                moved[2, 3] += 0.01 * (k % 2)
                start = time.perf_counter()
                viewer.set_target(moved)
                server_ms.append((time.perf_counter() - start) * 1e3)
    finally:
        viewer.stop()
    from testbed.metadata import system_metadata

    meta = system_metadata()
    figures = summarise(dom_ms, frame_ms)
    figures["server_ms"] = {"median": float(np.median(server_ms)),
                            "p90": float(np.percentile(server_ms, 90))}
    import subprocess

    version = subprocess.run([find_chromium(), "--version"], capture_output=True, text=True)
    figures.update(browser=version.stdout.strip(), viewport=SCREENSHOT_VIEWPORT,
                   renderer="SwiftShader (software WebGL, no GPU)",
                   machine=f"{meta.get('cpu_model')}, {meta.get('cpu_count')} cores, "
                   f"{platform.machine()}, Python {platform.python_version()}",
                   date_utc=meta.get("date_utc"), git_commit=meta.get("git_commit"),
                   robot=args.robot, measured="nudge click → #ikv-state changed (dom_ms); "
                   "→ two animation frames later (frame_ms); the page's performance.now(); "
                   "server_ms: Viewer.set_target in the server (solve, verify, messages)")
    (out / "latency.json").write_text(json.dumps(figures, indent=2) + "\n")
    print(f"wrote {out / 'viewer.png'} and {out / 'latency.json'}: click → joints in the page "
          f"{figures['dom_ms']['median']:.1f} ms median (p90 {figures['dom_ms']['p90']:.1f}), "
          f"→ painted frame {figures['frame_ms']['median']:.1f} ms median, server "
          f"{figures['server_ms']['median']:.1f} ms median, n = {len(dom_ms)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
