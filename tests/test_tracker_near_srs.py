"""Near-S-R-S arms tracked online: every reachable sample is solved (verified by the harness on
the true model: the tracker's refinement runs the fallbacks solve has), and steps are flagged
by the one rule (a step above jump_threshold)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import solvers
from testbed import load_robot
from testbed.metrics import pair_steps
from testbed.verify_batch import verify_rows
from tests.near_srs_arms import displaced_shoulder_robot
from tests.test_tracker import sine_stream

VENDOR_NERO = Path(__file__).parent / "data" / "nero_description.urdf"


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    folder = tmp_path_factory.mktemp("near_srs")
    return {"iiwa14, 0.436 mm": (displaced_shoulder_robot("iiwa14", 4.36e-4, folder), 1e-3),
            "nero, 1 mm": (displaced_shoulder_robot("nero", 1e-3, folder), 1e-3),
            "vendor nero": (load_robot(VENDOR_NERO), 1e-6)}


@pytest.mark.parametrize("arm", ["iiwa14, 0.436 mm", "nero, 1 mm", "vendor nero"])
def test_every_sample_of_a_stream_is_solved_on_the_true_model(arms, arm):
    robot, tolerance = arms[arm]
    solver = solvers.make("arm_angle", robot, axis_tolerance=tolerance)
    assert solver.near_srs
    joints = sine_stream(robot, 1500, seed=3)
    targets = np.stack([robot.fk(q) for q in joints[1:]])
    results = solver.solve_trajectory(targets, joints[0])
    q = np.array([np.full(7, np.nan) if r.q is None else r.q for r in results])
    verified = verify_rows(robot, targets, q, "default")["verified"]
    assert verified.all(), f"{(~verified).sum()} of {len(targets)} samples not verified"
    assert all(r.status.value == "solved" and "refine_steps" in r.info for r in results)
    steps = pair_steps(robot, np.vstack([joints[:1], q[:-1]]), q)
    flagged = np.array([r.info["discontinuity"] for r in results])
    np.testing.assert_array_equal(flagged, steps > solver.options.jump_threshold)
    np.testing.assert_allclose([r.info["step"] for r in results], steps, atol=1e-12)
    tracker = solver.tracker(joints[0])
    for target, expected in zip(targets[:50], results[:50]):
        np.testing.assert_array_equal(tracker.step(target).q, expected.q)
