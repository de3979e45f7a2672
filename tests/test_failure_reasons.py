"""The demo names why each failure class failed; ``bench --scaling`` measures each child's
own peak memory."""

from __future__ import annotations

import sys

import numpy as np


def test_failure_reasons_name_every_class():
    from testbed.tasks.common import failure_reasons

    status = ["solved", "solved", "solved", "not_converged", "not_converged", "error",
              "joint_limits", "solved"]
    message = ["converged", "converged", "converged", "time budget reached",
               "iteration cap reached", "ValueError: bad", "", "converged"]
    claimed = np.array([True, True, True, False, False, False, False, True])
    verified = np.array([True, True, False, False, False, False, False, False])
    limits = np.array([0.0, 0.0, 0.2, 0.0, 0.0, np.inf, 0.0, 0.0])
    times = np.array([1e6, 9e7, 1e6, 5e7, 1e6, 1e6, 1e6, 1e6])  # ns; budget 0.05 s
    reasons = failure_reasons(status, message, claimed, verified, limits, times, 0.05)
    assert reasons == {"over budget": 1, "claimed, beyond limits": 1,
                       "stopped at the budget": 1, "not converged: iteration cap reached": 1,
                       "error: ValueError": 1, "joint_limits": 1, "claimed, pose off": 1}


def test_the_demo_prints_the_reasons(capsys):
    from testbed.cli import main

    assert main(["demo", "--robot", "hu2020", "-n", "3"]) == 0
    out = capsys.readouterr().out
    assert "why the others failed" in out and "over budget: verified but slower" in out


def test_each_child_gets_its_own_peak_memory():
    """A child that holds 300 MB, then one that holds nothing: the second's peak is its own
    (RUSAGE_CHILDREN would report the first's again)."""
    from testbed.scale_bench import child_usage

    # the big child holds its pages for 3 s, so that the 50 ms polling sees them even when a
    # loaded host schedules the parent late (child_usage reads VmHWM while the child lives)
    big = [sys.executable, "-c", "import time; b = bytearray(300 * 2**20); "
           "b[::4096] = b'x' * len(b[::4096]); time.sleep(3)"]
    small = [sys.executable, "-c", "pass"]
    _, peak_big, code_big, _ = child_usage(big)
    _, peak_small, code_small, _ = child_usage(small)
    assert code_big == code_small == 0
    assert peak_big > 300 and peak_small < peak_big - 200
