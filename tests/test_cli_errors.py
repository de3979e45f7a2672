"""Malformed configs and command-line calls: every one exits 2 with one line naming the argument
or key, never a traceback. The table of cases and messages is generated into the test's
temporary directory and compared with the committed docs/cli_errors.md; regenerate that file
with ``IK_WRITE_DOCS=1 python -m pytest tests/test_cli_errors.py`` (the only way a test writes
into the checkout)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import solvers
from testbed import cli
from testbed.cli import main
from testbed.config import load_config
from testbed.runner import run_experiment

DOC = Path(__file__).resolve().parents[1] / "docs" / "cli_errors.md"
REGENERATE = "IK_WRITE_DOCS=1 python -m pytest tests/test_cli_errors.py"
NOTICE_PREFIXES = ("ik-testbed: compiling ",)
"""Notices a command may print on stderr before its error (the first numba compilation)."""

BASE = """name = "t"
robots = ["nero"]
[[solvers]]
name = "arm_angle"
[[tasks]]
kind = "random_poses"
n = 4
"""

TRAJ = """name = "t"
robots = ["nero"]
[[solvers]]
name = "arm_angle"
[[tasks]]
kind = "trajectory"
name = "line"
path = "line"
n = 5
start_q = [0.3, 0.6, -0.4, 1.2, 0.5, 0.3, -0.2]
"""

ARC = """name = "t"
robots = ["hu2020"]
[[solvers]]
name = "arm_angle"
[[tasks]]
kind = "trajectory"
name = "arc"
path = "arc"
n = 20
points = [[0.70, -0.20, 0.40], [0.75, 0.0, 0.45], [0.70, 0.20, 0.40]]
initial_psi = 1.0
initial_branch = [1, 1, -1]
"""


def _top(line: str, text: str = BASE) -> str:
    """``text`` with a top-level key added (before the first table)."""
    return text.replace('robots = ["', f'{line}\nrobots = ["', 1)


def _solver(name: str, options: str) -> str:
    return BASE.replace('name = "arm_angle"', f'name = "{name}"\noptions = {{ {options} }}')


# (what is wrong, config text or bytes) — run as `ik-testbed run CONFIG --out TMP/out`
CONFIGS = [
    ("config is not UTF-8", b'name = "t\xff"\n'),
    ("config is not TOML", "name = \n"),
    ("unknown top-level key", _top("bogus = 1")),
    ("robots is not a list", BASE.replace('robots = ["nero"]', 'robots = "nero"')),
    ("robots = []", BASE.replace('robots = ["nero"]', "robots = []")),
    ("solvers = []", 'name = "t"\nrobots = ["nero"]\nsolvers = []\n[[tasks]]\n'
                     'kind = "random_poses"\n'),
    ("tasks = []", 'name = "t"\nrobots = ["nero"]\ntasks = []\n[[solvers]]\nname = "arm_angle"\n'),
    ("unknown robot", BASE.replace('["nero"]', '["nowhere"]')),
    ("robot name of 300 characters", BASE.replace('["nero"]', f'["{"r" * 300}"]')),
    ("robot listed twice", BASE.replace('["nero"]', '["nero", "nero"]')),
    ("robot table with urdf and builtin", BASE.replace(
        '["nero"]', '[{ urdf = "arm.urdf", builtin = "nero" }]')),
    ("robot table with an unknown key", BASE.replace(
        '["nero"]', '[{ builtin = "nero", colour = "red" }]')),
    ("two robots given one name", BASE.replace(
        '["nero"]', '[{ builtin = "nero", name = "arm" }, { builtin = "iiwa14", name = "arm" }]')),
    ("robot name with a slash", BASE.replace('["nero"]', '[{ builtin = "nero", name = "a/b" }]')),
    ("robot axis_tolerance = 1", BASE.replace(
        '["nero"]', '[{ builtin = "nero", axis_tolerance = 1.0 }]')),
    ("robot tip that is not a link", BASE.replace(
        '["nero"]', '[{ builtin = "nero", tip = "hand" }]')),

    ("unknown solver", BASE.replace('name = "arm_angle"', 'name = "armangle"')),
    ("unknown solver option", _solver("pinocchio_dls", "stepz = 1")),
    ("option of the wrong type", _solver("pinocchio_dls", 'max_iterations = "many"')),
    ("grid step = 1e-9", _solver("arm_angle_grid", "step = 1e-9")),
    ("eaik scan step = 1e-12", _solver("eaik", 'lock = "scan", step = 1e-12')),
    ("DLS max_iterations = 1e9", _solver("pinocchio_dls", "max_iterations = 1000000000")),
    ("DLS time_budget = inf", _solver("pinocchio_dls", "time_budget = inf")),
    ("mink qp_solver not installed", _solver("mink", 'qp_solver = "cplex"')),
    ("n = 1e12", BASE.replace("n = 4", "n = 1e12")),
    ("n = int64 max", BASE.replace("n = 4", "n = 9223372036854775807")),
    ("n = 0", BASE.replace("n = 4", "n = 0")),
    ("seed = -1", _top("seed = -1")),
    ("repetitions = true", _top("repetitions = true")),
    ("time_budget = nan", _top("time_budget = nan")),
    ("n_psi = 1e11", BASE.replace('kind = "random_poses"\nn = 4',
                                  'kind = "self_motion"\nn_psi = 1e11')),
    ("n × n_psi too large", BASE.replace('kind = "random_poses"\nn = 4',
                                         'kind = "self_motion"\nn = 1000\nn_psi = 100000')),
    ("start_q of the wrong length", TRAJ.replace("-0.2]", "]")),
    ("start_q with NaN", TRAJ.replace("[0.3,", "[nan,")),
    ("start_q beyond a joint limit", TRAJ.replace("[0.3,", "[30.0,")),
    ("2-D arc points", ARC.replace("[[0.70, -0.20, 0.40], [0.75, 0.0, 0.45], [0.70, 0.20, 0.40]]",
                                   "[[0.70, -0.20], [0.75, 0.0], [0.70, 0.20]]")),
    ("two arc points", ARC.replace(", [0.70, 0.20, 0.40]]", "]")),
    ("collinear arc points", ARC.replace("[0.75, 0.0, 0.45]", "[0.70, 0.0, 0.40]")),
    ("2-vector displacement", TRAJ + "displacement = [0.1, 0.0]\n"),
    ("2×2 start rotation", ARC + "start_rotation = [[1.0, 0.0], [0.0, 1.0]]\n"),
    ("scaled start rotation", ARC + "start_rotation = [[2.0, 0, 0], [0, 2.0, 0], [0, 0, 2.0]]\n"),
    ("reflected end rotation", ARC + "end_rotation = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]]\n"),
    ("unreachable first point with initial_psi",
     ARC.replace("[0.70, -0.20, 0.40], [0.75, 0.0, 0.45], [0.70, 0.20, 0.40]",
                 "[5.0, -0.2, 0.4], [5.05, 0.0, 0.45], [5.0, 0.2, 0.4]")),
    ("initial_psi on a robot that is not S-R-S",
     TRAJ.replace('["nero"]', '["panda"]').replace(
         "start_q = [0.3, 0.6, -0.4, 1.2, 0.5, 0.3, -0.2]",
         "start_q = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.7]\ninitial_psi = 0.5")),
    ("initial_branch of two signs", ARC.replace("[1, 1, -1]", "[1, 1]")),
    ("radius given to a line path", TRAJ + "radius = 0.2\n"),
    ("unknown task kind", BASE.replace('"random_poses"', '"random_pose"')),
    ("experiment name with a slash", BASE.replace('name = "t"', 'name = "../t"')),
    ("two tasks with one name", BASE + '[[tasks]]\nkind = "random_poses"\nn = 2\n'),
    ("unknown tolerance profile", _top('tolerance = "tight"')),
    ("baseline is not a variant", _top('baseline = "mnk"')),
    ("repetitions = 0", _top("repetitions = 0")),
    ("time_budget as a string", _top('time_budget = "0.05"')),
    ("solver label with a space", BASE.replace('name = "arm_angle"',
                                                'name = "arm_angle"\nlabel = "arm angle"')),
    ("two variants with one name", BASE + '[[solvers]]\nname = "arm_angle"\n'),
    ("too many variants", _solver("pinocchio_dls", f"restarts = {list(range(1001))}")),
    ("option not finite (arm_angle_grid step = nan)", _solver("arm_angle_grid", "step = nan")),
    ("joints waypoint of the wrong length", TRAJ.replace(
        'path = "line"\nn = 5\nstart_q = [0.3, 0.6, -0.4, 1.2, 0.5, 0.3, -0.2]',
        'path = "joints"\nwaypoints = [[0.0] * 7, [0.1] * 6]'.replace("[0.0] * 7",
                                                                     str([0.0] * 7))
        .replace("[0.1] * 6", str([0.1] * 6)))),
    ("joints path of 1e10 samples", TRAJ.replace(
        'path = "line"\nn = 5\nstart_q = [0.3, 0.6, -0.4, 1.2, 0.5, 0.3, -0.2]',
        f'path = "joints"\nwaypoints = [{[0.0] * 7}, {[1.0] * 7}]\nmax_step = 1e-10')),
    ("n given to a joints path", TRAJ.replace(
        'path = "line"\nn = 5\nstart_q = [0.3, 0.6, -0.4, 1.2, 0.5, 0.3, -0.2]',
        f'path = "joints"\nn = 50\nwaypoints = [{[0.0] * 7}, {[0.1] * 7}]')),
    ("task for a robot not in the config", TRAJ.replace('path = "line"',
                                                        'path = "line"\nrobots = ["iiwa14"]')),
]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two tiny runs: random poses only, and one trajectory (line)."""
    root = tmp_path_factory.mktemp("runs")
    made = {}
    for name, text in (("random", BASE), ("line", TRAJ)):
        path = root / f"{name}.toml"
        path.write_text(text)
        config, raw, digest = load_config(path)
        made[name] = run_experiment(config, root / name, raw, digest, progress=False)
    (root / "broken").mkdir()
    (root / "broken" / "trials.parquet").write_text("not parquet")
    (root / "broken" / "metadata.json").write_text("{}")
    (root / "existing").mkdir()
    (root / "a_file").write_text("x")
    return root


def _calls(root: Path) -> list[tuple[str, list[str]]]:
    r, line = str(root / "random"), str(root / "line")
    return [
        ("no command", []),
        ("unknown command", ["runn"]),
        ("misspelt option before the command", ["--verison"]),
        ("misspelt option of a command", ["demo", "--sed", "3"]),
        ("unexpected argument", ["list", "robots"]),
        ("list --solver dls", ["list", "--solver", "dls"]),
        ("demo --robot nerro", ["demo", "--robot", "nerro"]),
        ("config without --schema or init", ["config"]),
        ("config init over an existing file", ["config", "init", str(root / "a_file")]),
        ("config init to a non-TOML name", ["config", "init", str(root / "new.txt")]),
        ("config ini", ["config", "ini"]),
        ("demo -n 0", ["demo", "-n", "0"]),
        ("demo -n abc", ["demo", "-n", "abc"]),
        ("demo --seed -1", ["demo", "--seed", "-1"]),
        ("demo --robot nowhere", ["demo", "--robot", "nowhere"]),
        ("demo --robot of 300 characters", ["demo", "--robot", "r" * 300]),
        ("list --tip without --robot", ["list", "--tip", "flange"]),
        ("demo --tip that is not a link", ["demo", "--tip", "hand"]),
        ("run --tip without one --robot", ["run", "CONFIG", "--tip", "link7"]),
        ("run --robot that is not the config's, with --tip", ["run", "CONFIG", "--robot",
                                                               "iiwa14", "--tip", "flange"]),
        ("bench -n 1e12", ["bench", "-n", "1e12"]),
        ("bench --batch 0", ["bench", "--batch", "0"]),
        ("run: missing config file", ["run", str(root / "missing.toml")]),
        ("run: config is a directory", ["run", str(root)]),
        ("run --out is a file", ["run", "CONFIG", "--out", str(root / "a_file")]),
        ("run --out is unwritable", ["run", "CONFIG", "--out", "/proc/ik-testbed-out"]),
        ("report: no such directory", ["report", str(root / "nope")]),
        ("report: directory without a run", ["report", str(root / "existing")]),
        ("report: damaged trials.parquet", ["report", str(root / "broken")]),
        ("report --baseline mnk", ["report", r, "--baseline", "mnk"]),
        ("simulate without a run directory", ["simulate"]),
        ("simulate --self-motion with a run directory", ["simulate", line, "--self-motion"]),
        ("simulate --self-motion --robot panda", ["simulate", "--self-motion", "--robot",
                                                  "panda"]),
        ("simulate --variant armangle", ["simulate", line, "--variant", "armangle"]),
        ("simulate --task circle", ["simulate", line, "--task", "circle"]),
        ("simulate a run without trajectories", ["simulate", r]),
        ("simulate --renderer opengl", ["simulate", line, "--renderer", "opengl"]),
        ("export-bag results/random_poses x.mcap", ["export-bag", r, str(root / "x.mcap")]),
        ("export-bag --period 0", ["export-bag", line, str(root / "y.mcap"), "--period", "0"]),
        ("export-bag --period nan", ["export-bag", line, str(root / "y.mcap"), "--period",
                                     "nan"]),
        ("export-bag to an existing folder", ["export-bag", line, str(root / "existing.mcap")]),
        ("export-bag OUT unwritable", ["export-bag", line, "/proc/ik-testbed/out.mcap"]),
        ("ros-node --option without =", ["ros-node", "--option", "step"]),
        ("ros-node --solver armangle", ["ros-node", "--solver", "armangle"]),
        ("ros-node --option step=1e-9 (grid)", ["ros-node", "--solver", "arm_angle_grid",
                                                "--option", "step=1e-9"]),
        ("feasible-psi --robot panda", ["feasible-psi", "--robot", "panda"]),
        ("feasible-psi --out is a directory", ["feasible-psi", "--out", str(root)]),
        ("reproduce hu2021", ["reproduce", "hu2021"]),
        ("viewer --port 70000", ["viewer", "--port", "70000"]),
        ("bench --tracking --out is a file", ["bench", "--tracking", "--out",
                                              str(root / "a_file")]),
    ]


def _run(argv, capsys) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def _shown(text: str, root: Path) -> str:
    repo = str(Path(__file__).resolve().parents[1])
    return text.replace(str(root), "TMP").replace(repo, "REPO").replace("|", "\\|").strip()


def test_every_malformed_input_exits_2_with_one_line(runs, capsys, tmp_path):
    rows = []
    config_path = runs / "c.toml"
    config_path.write_bytes(BASE.encode())
    cases = []
    for what, text in CONFIGS:
        path = runs / f"case{len(cases)}.toml"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        cases.append((what, ["run", str(path), "--out", str(runs / "out")], "config"))
    for what, argv in _calls(runs):
        cases.append((what, [str(config_path) if a == "CONFIG" else a for a in argv], "call"))
    failures = []
    for what, argv, kind in cases:
        code, out, err = _run(argv, capsys)
        lines = [line for line in err.strip().splitlines()
                 if not line.startswith(NOTICE_PREFIXES)]
        ok = code == 2 and len(lines) == 1 and lines[0].startswith("ik-testbed: error:") \
            and "Traceback" not in err + out
        if not ok:
            failures.append((what, code, err))
        shown = ("ik-testbed " + " ".join(a if len(a) < 60 else a[:20] + "..." for a in argv))
        rows.append((kind, what, _shown(shown, runs), code, _shown(lines[0] if lines else "",
                                                                   runs)))
    assert not failures, failures
    generated = tmp_path / "cli_errors.md"
    generated.write_text(_doc(rows))
    if os.environ.get("IK_WRITE_DOCS"):
        DOC.write_text(generated.read_text())
    assert DOC.read_text() == generated.read_text(), \
        f"docs/cli_errors.md differs from the messages of today's code ({generated}); " \
        f"regenerate it with: {REGENERATE}"


def _doc(rows) -> str:
    """The Markdown table of every case and its message (docs/cli_errors.md)."""
    configs = [r for r in rows if r[0] == "config"]
    calls = [r for r in rows if r[0] == "call"]
    text = ["# Malformed configs and command-line calls",
            "",
            "Generated by `tests/test_cli_errors.py` (do not edit): every case below is run by",
            "the test, which checks that it exits with code 2 and prints exactly one error line",
            "on stderr, without a traceback, and that this file is what today's code prints.",
            "`TMP` is the test's temporary directory, `REPO` the checkout; config cases are a",
            "small valid config (`robots = [\"nero\"]`, one `arm_angle` solver, one task) with",
            "the one change named. A genuine internal error (a bug) instead exits 1 with",
            "`ik-testbed: internal error: ...; rerun with --debug for the traceback`.",
            "",
            "Regenerate this file with:",
            "",
            "```",
            REGENERATE,
            "```",
            "",
            f"{len(rows)} cases ({len(configs)} configs, {len(calls)} calls): "
            f"{sum(r[3] == 2 for r in rows)} exit 2.",
            "",
            "## Configs (`ik-testbed run CONFIG --out TMP/out`)",
            "",
            "| what is wrong | exit | message |",
            "|---|---|---|"]
    text += [f"| {what} | {code} | `{msg}` |" for _, what, _, code, msg in configs]
    text += ["", "## Command-line calls", "", "| what is wrong | call | exit | message |",
             "|---|---|---|---|"]
    text += [f"| {what} | `{call}` | {code} | `{msg}` |" for _, what, call, code, msg in calls]
    return "\n".join(text) + "\n"


def test_every_shipped_config_is_valid():
    configs = sorted((Path(__file__).resolve().parents[1] / "experiments").glob("*.toml"))
    assert configs
    for path in configs:
        load_config(path)


def test_the_installed_command_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(_top("repetitions = true"))
    for argv in (["demo", "-n", "0"], ["run", str(bad)]):
        proc = subprocess.run([sys.executable, "-m", "testbed", *argv], capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 2, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_internal_error_is_short_and_debug_shows_it(monkeypatch, capsys):
    def broken(args):
        raise KeyError("a bug")

    monkeypatch.setattr(cli, "COMMANDS", tuple(c._replace(run=broken) if c.name == "list" else c
                                               for c in cli.COMMANDS))
    assert main(["list"]) == 1
    err = capsys.readouterr().err
    assert "internal error: KeyError" in err and "--debug" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    with pytest.raises(KeyError):
        main(["--debug", "list"])
    with pytest.raises(KeyError):
        main(["list", "--debug"])


def test_demo_refuses_eaik_on_panda_and_shows_errors(capsys):
    if "eaik" not in solvers.available():
        pytest.skip("eaik not installed")
    assert main(["demo", "--robot", "panda", "-n", "2"]) == 0
    out = capsys.readouterr().out
    eaik = next(line for line in out.splitlines() if line.startswith("eaik"))
    assert "refused" in eaik and "decomposition" in eaik
