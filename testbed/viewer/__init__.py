"""``ik-testbed viewer``: an interactive arm-angle viewer in the browser, built on viser
(extra ``viewer``: ``pip install -e ".[viewer]"``).

Drag the target and see the arm-angle answer, the elbow circle with every branch's feasible ψ
arcs, the ψ slider (infeasible ψ refused), a branch selector, self-motion playback, other
solvers' answers as ghost arms with their time, verdict and margin, and a replay of a results
directory. Modules: :mod:`.session` (the arm's state, no web), :mod:`.elbow` (elbow circle and
arcs), :mod:`.comparison` (other solvers), :mod:`.replay` (results directories),
:mod:`.scene` and :mod:`.panel` (viser drawing and controls), :mod:`.server` (the
:class:`Viewer` that wires them).

Conventions: base frame, metres, radians; targets are ``transform_tip_to_base`` 4×4.
"""

from __future__ import annotations

from testbed.errors import TestbedError


def missing_viser() -> str | None:
    """Why the viewer cannot start here (viser not installed), or None."""
    try:
        import viser  # noqa: F401
    except ImportError as exc:
        return f"the viewer needs viser (pip install -e \".[viewer]\"): {exc}"
    return None


def run_viewer(robot: str, base: str | None = None, tip: str | None = None,
               host: str = "127.0.0.1", port: int = 8080, results: str | None = None,
               seed: int = 11) -> int:
    """Serve the viewer until Ctrl+C (see :func:`testbed.viewer.server.run_viewer`)."""
    reason = missing_viser()
    if reason:
        raise TestbedError(reason)
    from testbed.viewer.server import run_viewer as serve

    return serve(robot, base, tip, host, port, results, seed)


__all__ = ["missing_viser", "run_viewer"]
