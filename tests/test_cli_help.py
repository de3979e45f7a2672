"""Every command-line argument of every command has a help text, and `list --solver`."""

from __future__ import annotations

import argparse

from testbed.cli import build_parser, main


def test_every_argument_has_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, command in sub.choices.items():
        for action in command._actions:
            if isinstance(action, argparse._HelpAction) or action.dest == "debug":
                continue
            if not action.help:
                missing.append(f"{name} {action.option_strings or action.dest}")
    assert not missing, missing


def test_list_solver_shows_its_options(capsys):
    assert main(["list", "--solver", "pinocchio_dls"]) == 0
    out = capsys.readouterr().out
    assert "pinocchio_dls" in out and "max_iterations" in out and "arm_angle" not in out
    assert main(["list", "--solver", "nope"]) == 2
    assert "not a registered solver" in capsys.readouterr().err
