"""The command line's own surface: help texts with defaults, ``--version``, ``list --solver``,
``config init`` and ``config --schema``, and a run whose every solver is refused."""

from __future__ import annotations

import argparse
import importlib.metadata
import re

import pytest

from testbed.cli import COMMANDS, build_parser, main
from testbed.config import ExperimentConfig, load_config, tomllib
from testbed.config_template import template_text


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_every_argument_has_help():
    missing = []
    for name, command in _commands().items():
        for action in command._actions:
            if isinstance(action, argparse._HelpAction) or action.dest == "debug":
                continue
            if not action.help:
                missing.append(f"{name} {action.option_strings or action.dest}")
    assert not missing, missing


def test_every_help_shows_the_defaults_and_no_none(capsys):
    """Each option with a default worth showing says it in ``--help``; options without one
    (None, flags) show no "(default: None)" or "(default: False)"."""
    for name, command in _commands().items():
        assert main([name, "--help"]) == 0
        text = " ".join(capsys.readouterr().out.split())
        assert "(default: None)" not in text and "(default: False)" not in text, name
        for action in command._actions:
            if action.option_strings and action.default not in (None, False,
                                                                 argparse.SUPPRESS):
                assert f"(default: {action.default})" in text or "default" in action.help, \
                    (name, action.option_strings)
    assert main(["demo", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "number of targets (default: 20)" in text and "(default: nero)" in text


def test_version_is_the_installed_distribution(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == \
        f"ik-testbed {importlib.metadata.version('ik-testbed')}"
    assert main(["--version"]) == 0


def test_every_command_is_documented_in_the_top_level_help(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(command.name in out for command in COMMANDS)


def test_list_solver_shows_only_that_solver_with_its_options(capsys):
    assert main(["list", "--solver", "pinocchio_dls"]) == 0
    out = capsys.readouterr().out
    assert "pinocchio_dls" in out and "max_iterations" in out
    assert "arm_angle" not in out and "robots:" not in out and "nero" not in out
    assert main(["list", "--solver", "nope"]) == 2
    assert "not a registered solver" in capsys.readouterr().err
    assert main(["list", "--solver", "pinocchio_dsl"]) == 2
    assert "did you mean 'pinocchio_dls'?" in capsys.readouterr().err


def test_misspelt_names_get_suggestions(capsys):
    cases = {("rnu",): "did you mean 'run'?",
             ("demo", "--sed", "1"): "did you mean '--seed'?",
             ("--verison",): "did you mean '--version'?",
             ("demo", "--robot", "iiwa"): "did you mean 'iiwa14'?",
             ("simulate", "--renderer", "mujuco"): "did you mean 'mujoco'?"}
    for argv, hint in cases.items():
        assert main(list(argv)) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("ik-testbed: error: ") and hint in err, (argv, err)
        assert err.count("ik-testbed") <= 2 and "error: ik-testbed" not in err  # one prefix


# ------------------------------------------------------------------ config
def test_config_init_writes_a_template_the_loader_accepts(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    assert main(["config", "init", str(path)]) == 0
    assert f"wrote {path}" in capsys.readouterr().out
    config, text, _ = load_config(path)
    assert text == path.read_text() == template_text(path)
    assert config.robots == ["nero"] and [s.name for s in config.solvers] == \
        ["arm_angle", "pinocchio_dls"]
    before = path.read_text()
    assert main(["config", "init", str(path)]) == 2  # never replaces a file
    assert "exists" in capsys.readouterr().err and path.read_text() == before


def test_the_template_names_every_top_level_key():
    """Every top-level key of the schema appears in the template, set or commented out with
    its default, so the template cannot fall behind the schema silently; the commented values
    are the schema's defaults."""
    text = template_text().split("[[")[0]  # the top level, before the first table
    for key, field in ExperimentConfig.model_fields.items():
        if key in ("solvers", "tasks"):
            assert f"[[{key}]]" in template_text(), key
            continue
        assert re.search(rf"^#? ?{key} = ", text, re.M), key
        commented = re.search(rf"^# {key} = (.+?)\s+#", text, re.M)
        default = field.get_default(call_default_factory=True)
        if commented and default is not None:  # None (baseline, chunk_size): TOML has no
            # None, so the template shows an example value and says what unset means
            assert tomllib.loads(f"v = {commented.group(1)}")["v"] == default, key


def test_the_template_loads_with_every_commented_line_enabled(tmp_path):
    """Uncommenting every ``# key = value`` line (the optional keys and the other task kinds)
    still gives a valid config."""
    lines = []
    for line in template_text().splitlines():
        body = line[2:] if line.startswith("# ") else line
        is_setting = re.match(r"^(\[\[\w+\]\]|[a-z_]+ = )", body) is not None
        lines.append(body if line.startswith("# ") and is_setting else line)
    path = tmp_path / "full.toml"
    path.write_text("\n".join(lines).replace('baseline = "pinocchio_dls"',
                                             'baseline = "dls[restarts=0]"'))
    config, _, _ = load_config(path)
    assert [t.kind for t in config.tasks] == ["random_poses", "trajectory", "self_motion"]
    assert [v for v, _, _ in config.variants()] == ["arm_angle", "dls[restarts=0]",
                                                     "dls[restarts=50]"]


def test_config_schema_flag_is_read(capsys):
    assert main(["config", "--schema"]) == 0
    assert capsys.readouterr().out.startswith("# Experiment configs")
    assert main(["config"]) == 2
    assert "--schema" in capsys.readouterr().err


# ------------------------------------------------------------------ refusals
REFUSED = """name = "refused"
robots = ["panda"]
[[solvers]]
name = "arm_angle"
[[solvers]]
name = "arm_angle_fixed"
[[tasks]]
kind = "random_poses"
n = 3
"""


def test_a_run_whose_every_solver_is_refused_exits_2_with_the_reasons(tmp_path, capsys):
    config = tmp_path / "refused.toml"
    config.write_text(REFUSED)
    assert main(["run", str(config), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert "wrote" not in captured.out
    lines = captured.err.strip().splitlines()
    assert [line.split(":")[0:2] for line in lines[:2]] == [["ik-testbed", " refused"]] * 2
    assert "arm_angle on panda: panda is not S-R-S" in lines[0]
    assert "arm_angle_fixed on panda" in lines[1]
    assert lines[2].startswith("ik-testbed: error: every solver of the run was refused "
                               "(2 refusals")


def test_a_run_with_one_refused_solver_says_so_and_succeeds(tmp_path, capsys):
    config = tmp_path / "mixed.toml"
    config.write_text(REFUSED.replace('name = "arm_angle_fixed"', 'name = "pinocchio_dls"'))
    assert main(["run", str(config), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "wrote" in captured.out
    assert "ik-testbed: refused: arm_angle on panda" in captured.err
    assert "pinocchio_dls" not in captured.err


# ------------------------------------------------------------------ notices
def test_long_commands_say_what_they_are_doing(tmp_path, capsys, monkeypatch):
    """``report``, ``verify`` and ``simulate`` say on stderr what they start (stdout keeps the
    results); the slow parts are replaced by recorders here, the notices are what is tested."""
    import testbed
    import testbed.report
    import testbed.simulate

    config = tmp_path / "small.toml"
    config.write_text(REFUSED.replace('robots = ["panda"]', 'robots = ["nero"]'))
    testbed.run(config, out=tmp_path / "run")
    monkeypatch.setattr(testbed.report, "write_report", lambda run_dir, baseline: run_dir /
                        "summary.md")
    assert main(["report", str(tmp_path / "run")]) == 0
    captured = capsys.readouterr()
    assert captured.err.startswith("ik-testbed: report of 6 trials (2 variants, 1 task)")
    assert captured.out.startswith(f"wrote {tmp_path / 'run' / 'summary.md'}")
    assert main(["verify", str(tmp_path / "run")]) == 0
    captured = capsys.readouterr()
    assert captured.err.startswith(f"ik-testbed: re-verifying the 6 stored rows of "
                                   f"{tmp_path / 'run'}")
    assert "every verdict reproduced" in captured.out
    rendered = []
    monkeypatch.setattr(testbed.simulate, "render_path", lambda robot, path, out, name, title,
                        renderer: rendered.append(len(path)) or (out / "a.gif", out / "b.png"))
    assert main(["simulate", "--self-motion", "--out", str(tmp_path / "sim")]) == 0
    captured = capsys.readouterr()
    assert rendered == [721]
    assert "ik-testbed: rendering nero null-space sweep (ψ) (721 configurations" in captured.err
