"""Screenshots of a bag in a real viewer: Foxglove Studio 1.48, an open-source release of
Foxglove's app (MPL-2.0; the last published on npm, as ``@foxglove/studio-base``, with a
self-contained web bundle), in headless Chromium driven by Playwright.

    python -m testbed.foxglove_shot BAG_FOLDER --out results/ros/foxglove_nero_sweep.png

fetches the viewer once with ``npm pack`` (``@foxglove/studio-base@1.48.0``, ``react`` and
``react-dom`` 17.0.2, ~37 MB, into ``~/.cache/ik-testbed/foxglove``), serves it and the bag's
MCAP file on 127.0.0.1 (with HTTP range requests, as Foxglove reads remote files), opens it
as Foxglove's ``remote-file`` data source with the layout of :data:`LAYOUT` (one 3D panel; the
same file is ``docs/foxglove_layout.json`` for Foxglove's own app) and screenshots the panel at
three moments of the playback, side by side. Needs Node's ``npm``, the system ``chromium``
(Debian) and Playwright (extra ``dev``).

Foxglove's 3D panel draws ``/tf`` frames by default; the robot model (``/robot_description``)
and markers are shown once their topics are switched on, which the layout does.
"""

from __future__ import annotations

import argparse
import http.server
import json
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from pathlib import Path

from testbed.errors import TestbedError

PACKAGES = ("@foxglove/studio-base@1.48.0", "react@17.0.2", "react-dom@17.0.2")
CACHE = Path.home() / ".cache" / "ik-testbed" / "foxglove"
VIEWPORT = {"width": 1400, "height": 900}
PANEL_LEFT = 421
"""px; where the 3D panel starts right of the data-source sidebar in :data:`VIEWPORT`."""

LAYOUT = {
    "configById": {"3D!ik": {
        "followTf": "base_link",
        "cameraState": {"distance": 2.1, "perspective": True, "phi": 65, "thetaOffset": 35,
                        "target": [0, 0, 0.42], "targetOffset": [0, 0, 0],
                        "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01,
                        "far": 500},
        "scene": {"transforms": {"showLabel": False, "axisScale": 0.35, "lineWidth": 2}},
        "transforms": {},
        "topics": {"/robot_description": {"visible": True},
                   "/arm_angle_markers": {"visible": True}},
        "layers": {"grid": {"visible": True, "frameLocked": True, "label": "Grid",
                            "instanceId": "grid", "layerId": "foxglove.Grid", "size": 2,
                            "divisions": 20, "lineWidth": 1, "color": "#248eff80",
                            "position": [0, 0, 0], "rotation": [0, 0, 0], "order": 1}},
    }},
    "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
    "layout": "3D!ik",
}
"""A Foxglove layout: one 3D panel following the base frame with the robot model and the
arm-angle markers switched on (``followTf`` is set to the bag's base link when written)."""

_INDEX = """<!doctype html>
<html><head><meta charset="utf-8"><title>Foxglove Studio 1.48 · ik-testbed</title>
<style>html,body,#root{margin:0;height:100%;width:100%;}</style></head>
<body><div id="root"></div>
<script src="react.production.min.js"></script>
<script src="react-dom.production.min.js"></script>
<script>window.react = window.React; window["react-dom"] = window.ReactDOM;</script>
<script src="studio/assets/index.js"></script>
<script>window.IK_LAYOUT = LAYOUT_JSON;</script>
<script src="main.js"></script>
</body></html>
"""

# The app with an in-memory layout store holding one layout; the page's URL names the data
# source and the layout (Foxglove's deep links: ds, ds.url, layoutId).
_MAIN = """(async function () {
  await window.initI18n();
  const now = new Date().toISOString();
  const layout = {id: "ik-testbed", name: "ik-testbed", permission: "CREATOR_WRITE",
    baseline: {data: window.IK_LAYOUT, savedAt: now}, working: undefined, syncInfo: undefined};
  const store = new Map([["ik-testbed", layout]]);
  const layoutStorage = {
    list: async () => [...store.values()],
    get: async (_ns, id) => store.get(id),
    put: async (_ns, l) => { store.set(l.id, l); return l; },
    delete: async (_ns, id) => { store.delete(id); },
    importLayouts: async () => {},
    migrateUnnamespacedLayouts: async () => {},
  };
  const values = new Map([["launchPreference", "web"]]);
  const appConfiguration = {
    get: (k) => values.get(k), set: async (k, v) => { values.set(k, v); },
    addChangeListener: () => {}, removeChangeListener: () => {},
  };
  ReactDOM.render(React.createElement(window.App, {
    deepLinks: [window.location.href], appConfiguration, layoutStorage,
    dataSources: [new window.RemoteDataSourceFactory()], extensionLoaders: [],
    enableGlobalCss: true,
  }), document.getElementById("root"));
})();
"""


def layout_for(base: str) -> dict:
    """:data:`LAYOUT` following the frame ``base``."""
    layout = json.loads(json.dumps(LAYOUT))
    layout["configById"]["3D!ik"]["followTf"] = base
    return layout


def fetch_viewer(cache: Path = CACHE) -> Path:
    """The unpacked packages under ``cache`` (fetched with ``npm pack`` the first time)."""
    marker = cache / "ready"
    if marker.is_file():
        return cache
    npm = shutil.which("npm")
    if npm is None:
        raise TestbedError("npm not found: install Node.js (Debian: apt-get install npm)")
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        done = subprocess.run([npm, "pack", *PACKAGES], cwd=tmp, capture_output=True, text=True)
        if done.returncode != 0:
            raise TestbedError(f"npm pack {' '.join(PACKAGES)} failed: "
                               f"{done.stderr.strip()[-300:]}")
        for archive in Path(tmp).glob("*.tgz"):
            name = "studio" if archive.name.startswith("foxglove") else \
                archive.name.rsplit("-", 1)[0]
            with tarfile.open(archive) as tar:
                tar.extractall(Path(tmp) / name, filter="data")
            shutil.rmtree(cache / name, ignore_errors=True)
            shutil.move(str(Path(tmp) / name / "package"), cache / name)
    marker.write_text("\n".join(PACKAGES) + "\n")
    return cache


class _RangeHandler(http.server.SimpleHTTPRequestHandler):
    """Static files with single HTTP byte ranges."""

    def log_message(self, *args) -> None:
        pass

    def end_headers(self) -> None:
        self.send_header("Accept-Ranges", "bytes")
        super().end_headers()

    def do_GET(self) -> None:
        match = re.fullmatch(r"bytes=(\d+)-(\d*)", self.headers.get("Range", ""))
        path = Path(self.translate_path(self.path))
        if match is None or not path.is_file():
            super().do_GET()
            return
        size = path.stat().st_size
        first = int(match.group(1))
        last = min(int(match.group(2) or size - 1), size - 1)
        self.send_response(206)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Range", f"bytes {first}-{last}/{size}")
        self.send_header("Content-Length", str(last - first + 1))
        self.end_headers()
        with path.open("rb") as f:
            f.seek(first)
            self.wfile.write(f.read(last - first + 1))


def screenshot(bag: Path, out: Path, base: str, moments: tuple[float, ...] = (0.1, 0.45, 0.8),
               timeout: float = 900.0) -> Path:
    """Screenshots of ``bag`` (a rosbag2 folder with one MCAP file) in Foxglove at the given
    fractions of its playback, side by side in ``out`` (PNG); returns ``out``."""
    from PIL import Image
    from playwright.sync_api import sync_playwright

    from testbed.viewer.browser import CHROMIUM_FLAGS, find_chromium

    mcap = sorted(Path(bag).glob("*.mcap"))
    if len(mcap) != 1:
        raise TestbedError(f"{bag}: expected one .mcap file in the bag folder, found {len(mcap)}")
    chromium = find_chromium()
    if chromium is None:
        raise TestbedError("no system Chromium (apt-get install chromium)")
    viewer = fetch_viewer()
    with tempfile.TemporaryDirectory() as tmp:
        site = Path(tmp)
        (site / "studio").symlink_to(viewer / "studio")
        for name in ("react", "react-dom"):
            shutil.copy(viewer / name / "umd" / f"{name}.production.min.js", site)
        (site / "index.html").write_text(_INDEX.replace("LAYOUT_JSON",
                                                        json.dumps(layout_for(base))))
        (site / "main.js").write_text(_MAIN)
        shutil.copy(mcap[0], site / "bag.mcap")
        server = http.server.ThreadingHTTPServer(
            ("127.0.0.1", 0), lambda *a: _RangeHandler(*a, directory=str(site)))
        threading.Thread(target=server.serve_forever, daemon=True).start()
        root = f"http://127.0.0.1:{server.server_address[1]}"
        shots = []
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium, headless=True,
                                            args=[f for f in CHROMIUM_FLAGS
                                                  if f != "--headless"])
                page = browser.new_page(viewport=VIEWPORT)
                page.goto(f"{root}/index.html?ds=remote-file&ds.url={root}/bag.mcap"
                          "&layoutId=ik-testbed", wait_until="commit", timeout=timeout * 1e3)
                # loaded when the topic list shows the bag's /tf type
                page.get_by_text("tf2_msgs/msg/TFMessage").first.wait_for(
                    timeout=timeout * 1e3)
                time.sleep(5)
                for k, fraction in enumerate(moments):
                    page.mouse.click(10 + fraction * (VIEWPORT["width"] - 20), 843)  # seek
                    page.mouse.move(VIEWPORT["width"] * 0.6, VIEWPORT["height"] * 0.5)
                    time.sleep(12)  # the panel renders the new time (SwiftShader, no GPU)
                    shots.append(site / f"shot{k}.png")
                    page.screenshot(path=shots[-1])
                browser.close()
        finally:
            server.shutdown()
        # the first shot whole (the topic list), the others the 3D panel only
        images = [Image.open(s).convert("RGB") for s in shots]
        images[1:] = [image.crop((PANEL_LEFT, 0, *image.size)) for image in images[1:]]
        sheet = Image.new("RGB", (sum(i.width for i in images), images[0].height), "white")
        left = 0
        for image in images:
            sheet.paste(image, (left, 0))
            left += image.width
        out.parent.mkdir(parents=True, exist_ok=True)
        sheet.resize((sheet.width * 2 // 3, sheet.height * 2 // 3)).save(out)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m testbed.foxglove_shot",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="rosbag2 folder written by ik-testbed export-bag")
    parser.add_argument("--out", default="results/ros/foxglove_nero_sweep.png")
    parser.add_argument("--base", default="base_link", help="frame the 3D panel follows")
    args = parser.parse_args(argv)
    print(f"wrote {screenshot(Path(args.bag), Path(args.out), args.base)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
