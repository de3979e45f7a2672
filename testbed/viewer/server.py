"""The viewer's web server: one :class:`Viewer` wires the arm-angle session, the 3-D scene, the
panel, the solver comparison and the replay to a viser server.

It binds to 127.0.0.1 by default, prints its URL, needs no display and stops cleanly on SIGINT
or SIGTERM (:meth:`Viewer.serve_forever`). Page callbacks run on viser's threads; every change
of the arm happens under one lock and is sent to the page as one atomic batch, the joint
readout last (so a page that shows the new joints has received the new arm too).

A small API for tests and scripts drives the same paths as the page: :meth:`Viewer.set_target`,
:meth:`Viewer.set_psi`, :meth:`Viewer.set_branch`, :meth:`Viewer.pick_solvers`,
:meth:`Viewer.show_frame` and :attr:`Viewer.view`.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import viser
from numpy.typing import ArrayLike, NDArray

import solvers
from solvers.arm_angle.solver import BranchLabel
from testbed.errors import SolverError, TestbedError
from testbed.poses import quat_to_rotation
from testbed.robots import Robot
from testbed.targets import random_reachable_targets
from testbed.viewer.comparison import ComparisonWorker, SolverAnswer, SolverPool, comparable_solvers
from testbed.viewer.elbow import branch_circles, wrist_centre
from testbed.viewer.panel import (
    NUDGE_STEP,
    NUDGES,
    Panel,
    comparison_html,
    parse_branch,
    timeline_html,
)
from testbed.viewer.replay import ReplayTrack, load_tracks
from testbed.viewer.scene import SceneView
from testbed.viewer.session import ArmAngleSession, ArmView

LOOPBACK = ("127.0.0.1", "localhost", "::1")
FRAME_PERIOD = 1 / 30
"""s between frames of self-motion and replay playback."""


class Viewer:
    """An interactive arm-angle viewer of ``robot`` served at :attr:`url`.

    Args:
        robot: an S-R-S 7-joint arm (the arm-angle solver refuses others, with the reason).
        host, port: where to listen; port 0 picks a free port. If the port is taken, viser
            takes the next free one and the viewer says so.
        results: a results directory to replay (``trials.parquet``), or None.
        seed: seed of the first (random reachable) target.
        log: print the URL and notes (False in tests).
    """

    def __init__(self, robot: Robot, host: str = "127.0.0.1", port: int = 8080,
                 results: str | Path | None = None, seed: int = 11, log: bool = True) -> None:
        self.robot = robot
        try:
            self.solver = solvers.make("arm_angle", robot)
        except SolverError as exc:  # not S-R-S: the reason names the joints
            raise SolverError(f"the viewer needs an S-R-S arm for its arm-angle tools: {exc}"
                              ) from None
        self.solver.warmup()
        self.tracks: list[ReplayTrack] = load_tracks(results, robot) if results else []
        self._rng = np.random.default_rng(seed)
        targets, _ = random_reachable_targets(robot, 1, seed=seed)
        self.session = ArmAngleSession(self.solver, targets[0])
        self._lock = threading.RLock()
        self._player: threading.Thread | None = None
        self._stop_play = threading.Event()
        self._target_id = 0
        self._target_seed = robot.neutral.copy()
        self._answers: list[SolverAnswer] = []
        self._log = log

        self.server = viser.ViserServer(host=host, port=port, label="ik-testbed viewer",
                                        verbose=False)
        self.port = self.server.get_port()
        self.host = host
        self.notes: list[str] = []
        if port and self.port != port:
            self.notes.append(f"port {port} is in use; serving on port {self.port} instead")
        if host not in LOOPBACK:
            self.notes.append(f"listening on {host}: anyone who can reach this machine can "
                              "open the viewer")
        self.server.initial_camera.position = (0.95, -0.85, 0.75)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.3)
        self.scene = SceneView(self.server, robot, self.solver.geometry.shoulder)
        self.pool = SolverPool(robot)
        self.solver_names = comparable_solvers()
        self.panel = Panel(self.server, robot, self.solver_names, self.tracks,
                           self.session.view.target[:3, 3])
        self.worker = ComparisonWorker(self.pool, self._on_answers)
        self._wire()
        self._render(self.session.view)
        if self.tracks:
            self._show_track_frame(0, 0)

    # ------------------------------------------------------------------ public API
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def view(self) -> ArmView:
        """The arm as last shown."""
        return self.session.view

    @property
    def answers(self) -> list[SolverAnswer]:
        """The picked solvers' answers for the current target (empty until they arrive)."""
        return list(self._answers)

    def set_target(self, target: ArrayLike) -> ArmView:
        """Move the target (as a gizmo drag does) and show the arm-angle answer."""
        self._stop_playing()
        with self._lock:
            return self._move_target(np.asarray(target, dtype=float), move_gizmo=True)

    def set_psi(self, psi: float) -> ArmView:
        """Ask for arm angle ψ (as the slider does)."""
        self._stop_playing()
        with self._lock:
            return self._render(self.session.set_psi(psi))

    def set_branch(self, branch: BranchLabel) -> ArmView:
        """Ask for a branch (as the dropdown does)."""
        self._stop_playing()
        with self._lock:
            return self._render(self.session.set_branch(branch))

    def pick_solvers(self, names: Sequence[str]) -> None:
        """Tick exactly these solvers in the comparison (as the checkboxes do)."""
        for name, box in self.panel.picks.items():
            box.value = name in names
        self._compare()

    def show_frame(self, track: int, frame: int) -> ArmView:
        """Show frame ``frame`` of replay track ``track``."""
        self._stop_playing()
        with self._lock:
            return self._show_track_frame(track, frame)

    def serve_forever(self) -> int:
        """Print the URL and serve until SIGINT or SIGTERM; then stop. Returns 0."""
        stop = threading.Event()
        previous = {sig: signal.signal(sig, lambda *_: stop.set())
                    for sig in (signal.SIGINT, signal.SIGTERM)}
        print(f"ik-testbed viewer: {self.robot.name} at {self.url}  (Ctrl+C stops)", flush=True)
        for note in self.notes:
            print(f"ik-testbed viewer: note: {note}", flush=True)
        try:
            while not stop.wait(0.25):
                pass
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.stop()
        print("ik-testbed viewer: stopped", flush=True)
        return 0

    def stop(self) -> None:
        """Stop playback, the solver thread and the web server."""
        self._stop_playing()
        self.worker.stop()
        self.server.stop()

    # ------------------------------------------------------------------ wiring
    def _wire(self) -> None:
        panel, scene = self.panel, self.scene

        @scene.target.on_update
        def _(event) -> None:
            self._stop_playing()
            with self._lock:
                pose = np.eye(4)
                pose[:3, :3] = quat_to_rotation(scene.target.wxyz)
                pose[:3, 3] = scene.target.position
                self._move_target(pose, move_gizmo=False)

        @panel.position.on_update
        def _(event) -> None:
            if event.client is None:
                return
            with self._lock:
                pose = self.view.target.copy()
                pose[:3, 3] = panel.position.value
            self.set_target(pose)

        @panel.nudge.on_click
        def _(event) -> None:
            axis, sign = divmod(NUDGES.index(event.target.value), 2)
            with self._lock:
                pose = self.view.target.copy()
                pose[axis, 3] += NUDGE_STEP * (1 if sign else -1)
            self.set_target(pose)

        @panel.random_target.on_click
        def _(event) -> None:
            seed = int(self._rng.integers(2**31))
            self.set_target(random_reachable_targets(self.robot, 1, seed=seed)[0][0])

        @panel.psi.on_update
        def _(event) -> None:
            if event.client is not None:
                self.set_psi(panel.psi.value)

        @panel.branch.on_update
        def _(event) -> None:
            if event.client is not None:
                self.set_branch(parse_branch(panel.branch.value))

        @panel.play.on_click
        def _(event) -> None:
            if self._playing():
                self._stop_playing()
            else:
                self._play_self_motion()

        for box in panel.picks.values():
            box.on_update(lambda event: self._compare() if event.client is not None else None)

        if panel.track is not None:
            @panel.track.on_update
            def _(event) -> None:
                if event.client is None:
                    return
                self._stop_playing()
                with self._lock:
                    self._show_track_frame(self._track_index(), 0)

            @panel.frame.on_update
            def _(event) -> None:
                if event.client is not None:
                    self.show_frame(self._track_index(), int(panel.frame.value))

            @panel.replay_play.on_click
            def _(event) -> None:
                if self._playing():
                    self._stop_playing()
                else:
                    self._play_replay()

    # ------------------------------------------------------------------ drawing
    def _render(self, view: ArmView, move_gizmo: bool = True) -> ArmView:
        """Send the view to the page: scene first, joint readout last, as one batch."""
        with self.server.atomic():
            shoulder = self.solver.geometry.shoulder
            circles = branch_circles(self.solver, view.target)
            self.scene.show(view, circles, shoulder, wrist_centre(self.solver, view.target),
                            move_target=move_gizmo)
            self.panel.compare.content = comparison_html(view, self._answers,
                                                         self._ghost_colors())
            self.panel.show(view, self.robot)
        self.server.flush()
        return view

    def _move_target(self, target: NDArray, move_gizmo: bool) -> ArmView:
        self._target_seed = self.view.shown_q.copy()
        self._target_id += 1
        self._answers = []
        view = self._render(self.session.move_target(target), move_gizmo)
        self._compare()
        return view

    def _ghost_colors(self) -> dict[str, tuple[int, int, int]]:
        return {name: color for name in self.solver_names
                if (color := self.scene.ghost_color(name)) is not None}

    # ------------------------------------------------------------------ comparison
    def _compare(self) -> None:
        names = [name for name, box in self.panel.picks.items() if box.value]
        with self._lock:
            if not names:
                self._answers = []
                self.scene.show_ghosts({})
                self.panel.compare.content = comparison_html(self.view, [], {})
                self.server.flush()
                return
            self.worker.submit(self._target_id, self.view.target, self._target_seed, names)

    def _on_answers(self, request_id: int, answers: list[SolverAnswer]) -> None:
        with self._lock:
            if request_id != self._target_id:
                return  # the target moved on meanwhile
            self._answers = answers
            with self.server.atomic():
                self.scene.show_ghosts({a.solver: a.q for a in answers})
                self.panel.compare.content = comparison_html(self.view, answers,
                                                             self._ghost_colors())
            self.server.flush()

    # ------------------------------------------------------------------ playback
    def _playing(self) -> bool:
        return self._player is not None and self._player.is_alive()

    def _stop_playing(self) -> None:
        player = self._player
        if player is not None and player is not threading.current_thread():
            self._stop_play.set()
            player.join(timeout=2)
        self._player = None

    def _start_player(self, frames, button, label: str) -> None:
        self._stop_play.clear()
        original = button.label

        def run() -> None:
            button.label = "stop"
            try:
                for step in frames:
                    if self._stop_play.is_set():
                        break
                    with self._lock:
                        step()
                    time.sleep(FRAME_PERIOD)
            finally:
                button.label = original

        self._player = threading.Thread(target=run, name=label, daemon=True)
        self._player.start()

    def _play_self_motion(self) -> None:
        """One turn of ψ on the current branch from the current ψ; infeasible ψ skipped
        (the bars show where)."""
        with self._lock:
            psis, _ = self.session.self_motion_path()
        if len(psis) == 0:
            with self._lock:
                self._render(self.session.set_psi(self.view.psi or 0.0))
            return
        self._start_player([lambda p=p: self._render(self.session.set_psi(p)) for p in psis],
                           self.panel.play, "viewer-self-motion")

    def _play_replay(self) -> None:
        track = self._track_index()
        start = int(self.panel.frame.value)
        frames = range(start + 1 if start < len(self.tracks[track]) - 1 else 0,
                       len(self.tracks[track]))
        self._start_player([lambda k=k: self._show_track_frame(track, k) for k in frames],
                           self.panel.replay_play, "viewer-replay")

    # ------------------------------------------------------------------ replay
    def _track_index(self) -> int:
        labels = [t.label for t in self.tracks]
        return labels.index(self.panel.track.value)

    def _show_track_frame(self, index: int, k: int) -> ArmView:
        track = self.tracks[index]
        k = int(min(max(k, 0), len(track) - 1))
        q = track.q[k] if np.all(np.isfinite(track.q[k])) else None
        view = self.session.show_recorded(track.targets[k], q, f"replay {track.label}: "
                                          f"{track.describe(k)}")
        marks = np.r_[track.failures, track.jumps].astype(int)
        colors = np.array([[200, 40, 40]] * len(track.failures) +
                          [[240, 140, 20]] * len(track.jumps)).reshape(-1, 3)
        self.scene.show_trace(track.targets[:, :3, 3], track.targets[marks, :3, 3], colors)
        self.panel.timeline.content = timeline_html(track, k)
        if self.panel.track.value != track.label:
            self.panel.track.value = track.label
        if self.panel.frame.max != max(len(track) - 1, 1):
            self.panel.frame.max = max(len(track) - 1, 1)
        self.panel.frame.value = k
        self._target_seed = view.shown_q.copy()
        self._target_id += 1
        self._answers = []
        return self._render(view)


def run_viewer(robot_name: str, base: str | None = None, tip: str | None = None,
               host: str = "127.0.0.1", port: int = 8080, results: str | None = None,
               seed: int = 11) -> int:
    """``ik-testbed viewer``: load the robot, serve until Ctrl+C. Returns the exit code."""
    from testbed.robots import load_robot

    if not 0 <= port <= 65535:
        raise TestbedError(f"--port: expected 0-65535, got {port}")
    try:
        robot = load_robot(robot_name, base, tip)
        try:
            viewer = Viewer(robot, host, port, results, seed)
        except OSError as exc:
            raise TestbedError(f"--host {host} --port {port}: cannot listen ({exc})") from None
    except KeyboardInterrupt:  # Ctrl+C while starting: no traceback
        print("ik-testbed viewer: interrupted while starting", file=sys.stderr)
        return 130
    return viewer.serve_forever()

