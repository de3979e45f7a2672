"""The viewer's control panel (viser GUI) and the HTML it shows.

Controls: the target (position, 1 cm nudges, a new random target), the arm angle ψ (slider,
branch, play self-motion), the joints, other solvers (picker and table) and, with
``--results``, a replay (run, frame slider, play). The HTML builders are plain functions.

The joint readout carries the exact values shown in a ``<div id="ikv-state">`` whose data
attributes are ``seq`` (change number), ``status``, ``psi`` (rad), ``branch`` (``s2,s4,s6``),
``q`` (JSON list, rad, full precision) and ``target`` (JSON 4×4): browser tests read them.
Angles are radians; lengths metres; times µs.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Sequence

import numpy as np
import viser

from solvers.arm_angle.solver import BRANCH_LABELS, BranchLabel
from testbed.errors import InvalidInputError
from testbed.robots import Robot
from testbed.viewer.comparison import SolverAnswer
from testbed.viewer.replay import ReplayTrack
from testbed.viewer.scene import BRANCH_COLORS
from testbed.viewer.session import ArmView, format_branch

NUDGES = ("x−", "x+", "y−", "y+", "z−", "z+")
NUDGE_STEP = 0.01
"""m per nudge button press."""

_OK, _BAD, _WARN = "#2b8a3e", "#c92a2a", "#e8590c"


def _rgb(color: Sequence[int]) -> str:
    return "rgb({},{},{})".format(*color)


def _x(psi: float, width: float) -> float:
    return (psi + math.pi) / (2 * math.pi) * width


def bars_html(view: ArmView, width: int = 250) -> str:
    """Feasible ψ of every branch as bars over (−π, π]: coloured where feasible, grey where a
    joint is beyond its limits; a black tick at the current ψ on the current branch, a red
    one at a refused request."""
    row, left = 15, 78
    rows = []
    requested = view.extra.get("requested_psi")
    for k, label in enumerate(BRANCH_LABELS):
        y = k * row
        mark = "▶ " if label == view.branch else ""
        spans = view.intervals.get(label, [])
        rows.append(f'<text x="0" y="{y + 11}" font-size="10">{mark}{format_branch(label)}'
                    "</text>")
        rows.append(f'<rect x="{left}" y="{y + 3}" width="{width}" height="9" fill="#ddd"/>')
        for lo, hi in spans:
            x0, x1 = _x(lo, width), _x(hi, width)
            rows.append(f'<rect x="{left + x0:.1f}" y="{y + 3}" width="{max(x1 - x0, 1.5):.1f}" '
                        f'height="9" fill="{_rgb(BRANCH_COLORS[label])}"/>')
        if not spans:
            rows.append(f'<text x="{left + width / 2}" y="{y + 11}" font-size="9" '
                        'text-anchor="middle" fill="#666">no feasible ψ</text>')
        if label == view.branch and view.psi is not None:
            x = left + _x(view.psi, width)
            rows.append(f'<rect x="{x - 1:.1f}" y="{y}" width="2" height="15" fill="#000"/>')
            if requested is not None:
                x = left + _x(requested, width)
                rows.append(f'<rect x="{x - 1:.1f}" y="{y}" width="2" height="15" '
                            f'fill="{_BAD}"/>')
    y = len(BRANCH_LABELS) * row + 10
    for text, psi in (("−π", -math.pi), ("0", 0.0), ("π", math.pi)):
        rows.append(f'<text x="{left + _x(psi, width):.1f}" y="{y}" font-size="9" '
                    f'text-anchor="middle">{text}</text>')
    if not view.intervals:
        rows.append(f'<text x="{left}" y="{y + 12}" font-size="10" fill="{_BAD}">target out of '
                    "reach: no branch</text>")
    height = y + 16
    return (f'<svg id="ikv-bars" width="{left + width + 4}" height="{height}" '
            f'style="font-family:sans-serif">{"".join(rows)}</svg>')


def status_html(view: ArmView) -> str:
    """The last change in words, coloured by outcome, with the harness's verdict."""
    refused = view.status in ("refused",) or view.q is None
    color = _BAD if refused else _OK
    lines = [f'<b style="color:{color}">{html.escape(view.status)}</b>: '
             f"{html.escape(view.message)}"]
    if view.verdict is not None:
        verdict = "verified" if view.verdict.success else f"NOT verified ({view.verdict.reason})"
        lines.append(f"{verdict}; position error {view.verdict.position_error:.1e} m, "
                     f"margin {view.margin:.3f} rad")
    if view.q is None:
        lines.append("the arm shows the last configuration (red)")
    return (f'<div id="ikv-status" data-status="{html.escape(view.status)}" '
            'style="font-size:12px;padding:2px 8px">' + "<br>".join(lines) + "</div>")


def joints_html(view: ArmView, robot: Robot) -> str:
    """The joint values shown (rad) beside their limits, and the machine-readable state."""
    q = view.q
    body = []
    for j, name in enumerate(robot.joint_names):
        value = "—" if q is None else f"{q[j]:+.4f}"
        lo, hi = robot.lower[j], robot.upper[j]
        near = q is not None and min(q[j] - lo, hi - q[j]) < 0.05
        style = f' style="color:{_WARN}"' if near else ""
        body.append(f"<tr><td>{html.escape(name)}</td><td{style}>{value}</td>"
                    f"<td>[{lo:+.3f}, {hi:+.3f}]</td></tr>")
    state = {
        "seq": str(view.seq), "status": view.status,
        "psi": "" if view.psi is None else repr(float(view.psi)),
        "branch": "" if view.branch is None else ",".join(str(s) for s in view.branch),
        "q": "" if q is None else json.dumps([float(v) for v in q]),
        "target": json.dumps(np.asarray(view.target).tolist()),
    }
    attributes = " ".join(f'data-{key}="{html.escape(value)}"' for key, value in state.items())
    psi = "—" if view.psi is None else f"{view.psi:+.4f}"
    return (f'<div id="ikv-state" {attributes} style="font-size:12px;padding:2px 8px">'
            f"ψ = <span id=\"ikv-psi\">{psi}</span> rad, branch "
            f"{format_branch(view.branch)}, arm-angle call {view.solve_ns / 1e3:.0f} µs"
            '<table style="width:100%;font-size:12px"><tr><th align="left">joint</th>'
            '<th align="left">q (rad)</th><th align="left">limits</th></tr>'
            + "".join(body) + "</table></div>")


def comparison_html(view: ArmView, answers: Sequence[SolverAnswer],
                    colors: dict[str, Sequence[int]]) -> str:
    """Table of the shown arm-angle answer and the picked solvers' answers: time of one call
    (µs), the harness's verdict, joint-limit margin (rad), claimed status."""
    def row(name, swatch, time_us, verified, reason, margin, status):
        mark = f'<span style="color:{_OK}">✔</span>' if verified else \
            f'<span style="color:{_BAD}" title="{html.escape(reason)}">✘</span>'
        t = "—" if not math.isfinite(time_us) else f"{time_us:.0f}"
        m = "—" if not math.isfinite(margin) else f"{margin:.3f}"
        dot = f'<span style="color:{_rgb(swatch)}">●</span> ' if swatch else ""
        return (f"<tr><td>{dot}{html.escape(name)}</td><td>{t}</td><td>{mark}</td><td>{m}</td>"
                f"<td>{html.escape(status)}</td></tr>")

    verdict = view.verdict
    rows = [row("arm_angle (shown)", (70, 110, 200), view.solve_ns / 1e3,
                bool(verdict and verdict.success), verdict.reason if verdict else "no answer",
                view.margin, view.status)]
    rows += [row(a.solver, colors.get(a.solver), a.time_us, a.verified, a.reason, a.margin,
                 a.status if a.status != "refused" else a.reason[:60]) for a in answers]
    return ('<table id="ikv-compare" style="width:100%;font-size:12px;padding:2px 8px">'
            '<tr><th align="left">solver</th><th align="left">µs</th><th align="left">ok</th>'
            '<th align="left">margin</th><th align="left">status</th></tr>' + "".join(rows) +
            '</table><div style="font-size:10px;color:#666;padding:0 8px">one call each, '
            "timed in the viewer (not a benchmark); ok = verified by Pinocchio FK and limits"
            "</div>")


def timeline_html(track: ReplayTrack, k: int, width: int = 320) -> str:
    """The replay's frames as a strip: red ticks at failures, orange at joint jumps, grey at
    infeasible ψ of a sweep, black at the current frame."""
    n = max(len(track) - 1, 1)
    parts = [f'<rect x="0" y="4" width="{width}" height="10" fill="#cfe8d4"/>']
    for frames, color, top in ((track.gaps, "#999", 4), (track.failures, _BAD, 2),
                               (track.jumps, _WARN, 0)):
        for i in frames:
            parts.append(f'<rect x="{i / n * width - 0.75:.1f}" y="{top}" width="1.5" '
                         f'height="{18 - 2 * top}" fill="{color}"/>')
    parts.append(f'<rect x="{k / n * width - 1:.1f}" y="0" width="2" height="18" fill="#000"/>')
    legend = (f"{len(track.failures)} failures (red), {len(track.jumps)} jumps (orange)"
              + (f", {len(track.gaps)} infeasible ψ (grey)" if len(track.gaps) else ""))
    return (f'<div id="ikv-timeline" style="padding:2px 8px;font-size:11px">'
            f'<svg width="{width}" height="18">{"".join(parts)}</svg><br>{legend}<br>'
            f"{html.escape(track.describe(k))}<br>"
            f'<span style="color:#666">{html.escape(track.target_note)}</span></div>')


class Panel:
    """The GUI handles; the server wires their callbacks."""

    def __init__(self, server: viser.ViserServer, robot: Robot, solver_names: Sequence[str],
                 tracks: Sequence[ReplayTrack], initial_position: Sequence[float]) -> None:
        gui = server.gui
        gui.configure_theme(control_width="large", show_share_button=False)
        gui.add_markdown(f"**ik-testbed viewer** — {robot.name} ({robot.base} → {robot.tip}). "
                         "Drag the target gizmo; slide ψ for null-space motion.")
        with gui.add_folder("Target"):
            self.position = gui.add_vector3("position (m)", tuple(initial_position),
                                            step=0.001)
            self.nudge = gui.add_button_group(f"nudge {NUDGE_STEP * 100:.0f} cm", NUDGES)
            self.random_target = gui.add_button("random reachable target")
        with gui.add_folder("Arm angle ψ"):
            self.psi = gui.add_slider("ψ (rad)", -math.pi, math.pi, 0.001, 0.0)
            self.branch = gui.add_dropdown("branch", [format_branch(b) for b in BRANCH_LABELS])
            self.play = gui.add_button("play self-motion")
            self.status = gui.add_html("")
            self.bars = gui.add_html("")
        tabs = gui.add_tab_group()
        with tabs.add_tab("Joints"):
            self.joints = gui.add_html("")
        with tabs.add_tab("Compare solvers"):
            self.picks = {name: gui.add_checkbox(name, False) for name in solver_names}
            if not solver_names:
                gui.add_markdown("no other solver is available here")
            self.compare = gui.add_html("")
        self.track = self.frame = self.replay_play = self.timeline = None
        if tracks:
            with tabs.add_tab("Replay"):
                self.track = gui.add_dropdown("run", [t.label for t in tracks])
                self.frame = gui.add_slider("frame", 0, max(len(tracks[0]) - 1, 1), 1, 0)
                self.replay_play = gui.add_button("play replay")
                self.timeline = gui.add_html("")

    def show(self, view: ArmView, robot: Robot) -> None:
        """Update every control that reflects the arm (callbacks see ``client is None``)."""
        if view.psi is not None:
            self.psi.value = float(view.psi)
        if view.branch is not None:
            self.branch.value = format_branch(view.branch)
        self.position.value = tuple(float(v) for v in view.target[:3, 3])
        self.status.content = status_html(view)
        self.bars.content = bars_html(view)
        self.joints.content = joints_html(view, robot)


def parse_branch(text: str) -> BranchLabel:
    """Branch label of the dropdown text ``(+1, +1, −1)``."""
    for label in BRANCH_LABELS:
        if format_branch(label) == text:
            return label
    raise InvalidInputError(f"branch: unknown label {text!r}")
