"""Robot identity in runs: unique ids, robots as tables in configs, paths relative to the
config file, the URDF copy and sha256 a run stores (verify/report/resume from any directory),
``--base/--tip`` on the command line."""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from testbed.cli import main
from testbed.config import load_config
from testbed.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
IIWA14 = ROOT / "testbed" / "robots" / "urdf" / "iiwa14.urdf"
SAWYER_LIKE = ROOT / "tests" / "data" / "sawyer_like.urdf"
VENDOR = ROOT / "tests" / "data" / "nero_description.urdf"
TOLERANCE = "axis_tolerance = 1e-3"
SOLVERS = """
[[solvers]]
name = "arm_angle"
[[tasks]]
kind = "random_poses"
n = 12
"""


def _twisted_iiwa14(path: Path) -> Path:
    """The iiwa14 URDF with its flange turned 90° about z, still named ``iiwa14``."""
    text = IIWA14.read_text()
    start = text.index('<joint name="flange_joint"') if 'name="flange_joint"' in text else \
        text.rindex("<joint")
    head, tail = text[:start], text[start:]
    origin = tail.index('rpy="')
    end = tail.index('"', origin + 5)
    rpy = [float(v) for v in tail[origin + 5:end].split()]
    rpy[2] += np.pi / 2
    tail = tail[:origin + 5] + " ".join(repr(v) for v in rpy) + tail[end:]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(head + tail)
    return path


def _write(tmp: Path, text: str, name: str = "config.toml") -> Path:
    path = tmp / name
    path.write_text(textwrap.dedent(text))
    return path


def test_two_robots_with_one_urdf_name_are_told_apart_and_never_mixed(tmp_path):
    """The issue's case: the built-in iiwa14 and a copy whose flange is turned 90°, both named
    iiwa14 in their URDF: two groups, each solved and verified on its own targets."""
    import testbed

    _twisted_iiwa14(tmp_path / "robots" / "twisted_iiwa14.urdf")
    config = _write(tmp_path, 'name = "twins"\nrobots = ["iiwa14", "robots/twisted_iiwa14.urdf"]'
                    + SOLVERS)
    frame = testbed.run(config, out=tmp_path / "run").frame
    assert sorted(frame["robot"].unique()) == ["iiwa14", "twisted_iiwa14"]
    for _, group in frame.groupby("robot"):
        assert len(group) == 12 and group["verified"].all()
        assert not (group["claimed_success"] & ~group["verified"]).any()
    both = frame.pivot(index="index", columns="robot", values="target_seed")
    assert (both["iiwa14"] != both["twisted_iiwa14"]).all()  # own targets per robot
    assert main(["verify", str(tmp_path / "run")]) == 0


def test_files_that_share_a_file_name_get_their_folder_in_their_id(tmp_path):
    from testbed.runner import plan_shards

    for folder in ("kuka", "franka"):
        (tmp_path / folder).mkdir()
    shutil.copy(IIWA14, tmp_path / "kuka" / "robot.urdf")
    shutil.copy(SAWYER_LIKE, tmp_path / "franka" / "robot.urdf")
    config, _, _ = load_config(_write(tmp_path, '''
        name = "shared_names"
        robots = ["kuka/robot.urdf", { urdf = "franka/robot.urdf", tip = "right_hand" }]
        ''' + SOLVERS))
    assert config.robot_ids() == ["kuka-robot", "franka-robot"]
    shards = plan_shards(config)
    assert len({s.id for s in shards}) == len(shards) == 2
    assert {s.robot for s in shards} == {"kuka-robot", "franka-robot"}


@pytest.mark.parametrize("robots, both", [
    ('[{ urdf = "a.urdf", name = "arm" }, { builtin = "iiwa14", name = "arm" }]',
     ("robots[0]", "robots[1]", "'arm'")),
    ('["a.urdf", "a.urdf"]', ("robots[0]", "robots[1]", "listed twice")),
    ('["iiwa14", { builtin = "iiwa14" }]', ("robots[0]", "robots[1]", "listed twice")),
])
def test_robots_that_cannot_be_told_apart_are_refused_naming_both(tmp_path, capsys, robots,
                                                                   both):
    shutil.copy(IIWA14, tmp_path / "a.urdf")
    config = _write(tmp_path, f'name = "clash"\nrobots = {robots}' + SOLVERS)
    assert main(["run", str(config), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert all(text in err for text in both), err
    assert "Traceback" not in err


def test_same_file_with_two_tips_gets_the_tips_in_the_ids(tmp_path):
    config, _, _ = load_config(_write(tmp_path, f'''
        name = "two_tips"
        robots = [{{ urdf = "{SAWYER_LIKE}", tip = "right_hand" }},
                  {{ urdf = "{SAWYER_LIKE}", tip = "right_l_finger_tip" }}]
        ''' + SOLVERS))
    assert config.robot_ids() == ["sawyer_like-right_hand", "sawyer_like-right_l_finger_tip"]


def test_paths_in_a_config_are_relative_to_its_file_not_the_working_directory(tmp_path,
                                                                              monkeypatch):
    (tmp_path / "conf" / "arms").mkdir(parents=True)
    shutil.copy(SAWYER_LIKE, tmp_path / "conf" / "arms" / "sawyer.urdf")
    table = ('{ urdf = "arms/sawyer.urdf", base = "base", tip = "right_hand", name = "sawyer", '
             'axis_tolerance = 1e-3 }')  # the issue's form
    path = _write(tmp_path / "conf", f'name = "relative"\nrobots = ["nero", {table}]' + SOLVERS)
    monkeypatch.chdir(tmp_path)  # another directory than the config's
    config, _, _ = load_config(path)
    assert config.robot_ids() == ["nero", "sawyer"]
    ref = config.robot_refs()[1]
    assert Path(ref.path) == (tmp_path / "conf" / "arms" / "sawyer.urdf").resolve()
    with pytest.raises(ConfigError, match=r"robots\[1\].*relative to the config's folder"):
        load_config(_write(tmp_path / "conf", 'name = "x"\nrobots = ["nero", "nowhere.urdf"]'
                           + SOLVERS, "bad.toml"))


def test_a_urdf_with_a_gripper_needs_its_tip_and_the_refusal_says_so(tmp_path):
    with pytest.raises(ConfigError, match=r"robots\[0\].*several leaf links.*name the tip"):
        load_config(_write(tmp_path, f'name = "x"\nrobots = ["{SAWYER_LIKE}"]' + SOLVERS))


def test_the_robot_axis_tolerance_reaches_solvers_that_have_the_option(tmp_path):
    from testbed.robots.identity import load_ref
    from testbed.runner import variant_options

    config, _, _ = load_config(_write(tmp_path, f'''
        name = "tolerance"
        robots = [{{ urdf = "{VENDOR}", base = "base_link", name = "vendor", {TOLERANCE} }}]
        [[solvers]]
        name = "arm_angle"
        [[solvers]]
        name = "arm_angle"
        label = "strict"
        options = {{ axis_tolerance = 1e-6 }}
        [[solvers]]
        name = "pinocchio_dls"
        [[tasks]]
        kind = "random_poses"
        n = 3
        '''))
    robot = load_ref(config.robot_refs()[0])
    assert robot.name == "vendor" and robot.base == "base_link"
    assert variant_options(config, robot, "arm_angle")[1] == {"axis_tolerance": 1e-3}
    assert variant_options(config, robot, "strict")[1] == {"axis_tolerance": 1e-6}
    assert variant_options(config, robot, "pinocchio_dls")[1] == {}


def test_the_documented_config_example_loads(tmp_path):
    from testbed.config_docs import EXAMPLE

    (tmp_path / "arms").mkdir()
    shutil.copy(SAWYER_LIKE, tmp_path / "arms" / "sawyer.urdf")
    config, _, _ = load_config(_write(tmp_path, EXAMPLE))
    assert config.robot_ids() == ["nero", "iiwa14", "sawyer"]


@pytest.fixture(scope="module")
def urdf_run(tmp_path_factory):
    """A run of a URDF robot (the sawyer-like arm, tip given), its config beside the file."""
    import testbed

    tmp = tmp_path_factory.mktemp("urdf_run")
    shutil.copy(SAWYER_LIKE, tmp / "sawyer.urdf")
    config = _write(tmp, '''
        name = "urdf_run"
        robots = [{ urdf = "sawyer.urdf", tip = "right_hand" }]
        [[solvers]]
        name = "arm_angle"
        [[tasks]]
        kind = "random_poses"
        n = 15
        [[tasks]]
        kind = "trajectory"
        name = "sweep"
        path = "random_joints"
        waypoint_count = 2
        max_step = 0.1
        ''')
    testbed.run(config, out=tmp / "run")
    return tmp


def test_a_run_stores_its_robots_and_reverifies_from_anywhere(urdf_run, tmp_path, monkeypatch,
                                                              capsys):
    """Move the run elsewhere, delete the original URDF, verify from another directory: the
    run's own copy is used; a changed original is noted, and the verdicts still reproduce."""
    import json

    run = tmp_path / "moved"
    shutil.copytree(urdf_run / "run", run)
    meta = json.loads((run / "metadata.json").read_text())
    record = meta["robots"]["sawyer"]
    assert record["tip"] == "right_hand" and record["copy"] == "robots/sawyer.urdf"
    assert (run / record["copy"]).read_bytes() == SAWYER_LIKE.read_bytes()
    meta["robots"]["sawyer"]["path"] = str(tmp_path / "gone.urdf")
    (run / "metadata.json").write_text(json.dumps(meta))
    monkeypatch.chdir(tmp_path)
    assert main(["verify", str(run)]) == 0
    assert "every verdict reproduced" in capsys.readouterr().out
    changed = tmp_path / "changed.urdf"
    changed.write_text(SAWYER_LIKE.read_text().replace("sawyer_like", "edited"))
    meta["robots"]["sawyer"]["path"] = str(changed)
    (run / "metadata.json").write_text(json.dumps(meta))
    assert main(["verify", str(run)]) == 0
    assert "has changed since the run" in capsys.readouterr().out
    assert main(["report", str(run)]) == 0
    assert "has changed since the run" in (run / "summary.md").read_text()
    (run / "robots" / "sawyer.urdf").write_text("<robot/>")  # a tampered copy is refused
    assert main(["verify", str(run)]) == 2


def test_resume_refuses_a_robot_file_that_changed(urdf_run, tmp_path, capsys):
    work = tmp_path / "work"
    shutil.copytree(urdf_run, work)
    (work / "sawyer.urdf").write_text(SAWYER_LIKE.read_text().replace(
        'rpy="0 -1.5707963267948966 0"', 'rpy="0 -1.5 0"'))
    assert main(["run", str(work / "config.toml"), "--out", str(work / "run"), "--resume",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "'sawyer'" in err and "sha256" in err and "--force" in err


def test_the_robot_travels_with_a_remote_shard(urdf_run, tmp_path):
    """A Dask task gets the URDF bytes with the shard: no file is read on the worker."""
    from dataclasses import asdict

    from testbed.runner import plan_shards, robot_sources, run_shard_remote

    config, _, _ = load_config(urdf_run / "config.toml")
    source = robot_sources(config)["sawyer"]
    shard = plan_shards(config)[0]
    shutil.move(urdf_run / "sawyer.urdf", tmp_path / "away.urdf")
    try:
        payload = {"ref": asdict(source.ref), "data": source.data, "sha256": source.sha256}
        result = run_shard_remote("run-1", "c0ffee", config.model_dump_json(
            exclude_unset=True), asdict(shard), payload)
    finally:
        shutil.move(tmp_path / "away.urdf", urdf_run / "sawyer.urdf")
    info = result["info"]
    assert info["rows"] == 15 and info["load"]["cpus_usable"] >= 1
    assert (result["run_id"], result["shard"]) == ("run-1", shard.id)


def test_base_and_tip_on_the_command_line(tmp_path, capsys):
    assert main(["list", "--robot", str(SAWYER_LIKE)]) == 2
    assert "name the tip link" in capsys.readouterr().err
    assert main(["list", "--robot", str(SAWYER_LIKE), "--tip", "right_hand"]) == 0
    assert "S-R-S exactly" in capsys.readouterr().out
    config = _write(tmp_path, f'name = "cli_tip"\nrobots = ["{SAWYER_LIKE}"]' + SOLVERS)
    assert main(["run", str(config), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    capsys.readouterr()
    assert main(["run", str(config), "--out", str(tmp_path / "run"), "--no-progress",
                 "--robot", "sawyer_like", "--tip", "right_hand"]) == 0
    frame = pd.read_parquet(tmp_path / "run" / "trials.parquet")
    assert set(frame["robot"]) == {"sawyer_like"} and frame["verified"].all()
    assert main(["run", str(config), "--out", str(tmp_path / "run2"), "--tip", "x"]) == 2
    assert "exactly one --robot" in capsys.readouterr().err


def test_host_load_is_stored_at_start_and_end_and_an_overload_is_warned(urdf_run):
    import json

    from testbed.metadata import load_warning

    meta = json.loads((urdf_run / "run" / "metadata.json").read_text())
    session = meta["host_load"][0]
    for when in ("start", "end"):
        assert len(session[when]["load_avg"]) == 3 and session[when]["cpus_usable"] >= 1
    quiet = {"host_load": [{"start": {"load_avg": [0.5, 0.5, 0.5], "cpus_usable": 2}}]}
    busy = {"host_load": [{"start": {"load_avg": [0.5, 0.5, 0.5], "cpus_usable": 2},
                           "end": {"load_avg": [6.2, 5.0, 3.0], "cpus_usable": 2,
                                   "host": "h", "time_utc": "t"}}]}
    assert load_warning(quiet) is None
    assert "6.2 on 2 usable CPUs" in load_warning(busy)
