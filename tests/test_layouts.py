"""Declared kernel buffer layouts (solvers.arm_angle.layout): every module constant is its
field's derived offset, fields never overlap, and a bad declaration is refused."""

from __future__ import annotations

import pytest

from solvers.arm_angle import online
from solvers.arm_angle.layout import Layout
from solvers.arm_angle.tracking import reachable
from testbed.errors import SolverError

DECLARED = [(online.OUT, online, "O_", "OUT_SIZE"), (online.TRACKER, online, "K_", "K_SIZE"),
            (reachable.INTERVAL, reachable, "R_", "R_SIZE"),
            (reachable.PIECE, reachable, "PC_", "PC_SIZE")]


@pytest.mark.parametrize("layout, module, prefix, size", DECLARED,
                         ids=[d[0].name for d in DECLARED])
def test_module_constants_are_the_declared_offsets(layout, module, prefix, size):
    layout.check(module, prefix, size)
    taken = [False] * layout.size
    for field, width in layout.fields:
        span = layout.span(field)
        assert span.stop - span.start == width
        assert not any(taken[span]), f"{field} overlaps another field"
        taken[span] = [True] * width
    assert all(taken)  # no gap either


def test_tracker_buffer_holds_geometry_state_and_tracker():
    assert online.BUFFER_SIZE == online.GEO_SIZE + online.STATE_SIZE + online.TRACKER.size
    assert online.TRACKER.span("OUT").stop - online.K_OUT == online.OUT_SIZE


def test_a_drifted_constant_is_caught():
    class Fake:
        __name__ = "fake"
        X_A, X_B, X_SIZE = 0, 2, 5

    with pytest.raises(AssertionError, match="X_B = 2"):
        Layout("fake", ("A", 1), ("B", 4)).check(Fake, "X_", "X_SIZE")


@pytest.mark.parametrize("fields, match", [((("A", 1), ("A", 2)), "twice"),
                                           ((("A", 0),), "at least one")])
def test_bad_declarations_are_refused(fields, match):
    with pytest.raises(SolverError, match=match):
        Layout("bad", *fields)
