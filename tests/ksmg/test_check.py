"""`jcbp run --check`: the conflict diagnosis finds nothing in the shipped examples, names the
contradictory constraint added to the thesis deburring task by its file:line, and exits 0 on a valid
task with redundant, consistent constraints (information, not a failure)."""

from pathlib import Path

import pytest

from jcbp import cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = [
    ("following_a_line/scene.toml", "following_a_line/task.task"),
    ("deburring/scene.toml", "deburring/task.task"),
    ("deburring/scene.toml", "deburring/task_action.task"),
    ("deburring_cluttered/scene.toml", "deburring/task.task"),
    ("welding/scene.toml", "welding/task.toml"),
]


@pytest.mark.parametrize("scene,taskfile", EXAMPLES)
def test_check_finds_no_conflict_in_the_shipped_examples(scene, taskfile, capsys):
    assert cli.main(["run", str(ROOT / "examples" / scene), str(ROOT / "examples" / taskfile), "--check"]) == 0
    out = capsys.readouterr().out
    checks = [line for line in out.splitlines() if line.startswith("check ")]
    assert checks and all(line.endswith("no conflicts found (32 samples)") for line in checks), out


def test_check_names_the_contradiction_added_to_the_thesis_deburring_task(capsys):
    bad = ROOT / "tests" / "ksmg" / "data" / "deburring_contradictory.task"
    assert cli.main(["run", str(ROOT / "examples" / "deburring" / "scene.toml"), str(bad), "--check"]) == 1
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if "contradiction" in line]
    assert len(lines) == 1, out
    assert f"tangent_eq ({bad}:22)" in lines[0] and f"parallel ({bad}:23)" in lines[0]
    assert "cannot hold together" in lines[0] and "at 100% of the samples" in lines[0]
    assert f"Fix: change tangent_eq ({bad}:22) or parallel ({bad}:23) (a target, a primitive) so that" in lines[0]


def test_check_reports_each_kind_of_conflict_by_file_and_line(capsys):
    """tests/ksmg/data/line_conflicts.task: following_a_line plus a height band the TCP target
    violates (line 23), a band on level 2 the TCP coincidence locks (line 24), and the coincidence
    written twice (line 25: redundant, information only)."""
    bad = ROOT / "tests" / "ksmg" / "data" / "line_conflicts.task"
    scene = ROOT / "examples" / "following_a_line" / "scene.toml"
    assert cli.main(["run", str(scene), str(bad), "--check"]) == 1
    out = capsys.readouterr().out
    found = [line.strip().removeprefix("check task1: ") for line in out.splitlines()[1:]]
    at = {k: f"({bad}:{k})" for k in (21, 23, 24, 25)}
    kinds = [line.split(":")[0] for line in found]
    assert kinds == ["contradiction (error)", "contradiction (error)", "sacrificed (warning)", "redundant (info)"], out
    assert at[21] in found[0] and at[23] in found[0] and at[23] in found[1] and at[25] in found[1]
    assert f"signed_distance_2 {at[24]} (level 2) has 1 of its 1 rows locked" in found[2]
    assert at[21] in found[3] and at[25] in found[3]


def test_check_exits_0_on_a_valid_task_with_redundant_consistent_constraints(capsys):
    """tests/ksmg/data/line_redundant.task: following_a_line plus the TCP coincidence written again
    (line 24) and the TCP on a plane that contains P1 (line 25): three redundant pairs, no error."""
    ok = ROOT / "tests" / "ksmg" / "data" / "line_redundant.task"
    scene = ROOT / "examples" / "following_a_line" / "scene.toml"
    assert cli.main(["run", str(scene), str(ok), "--check"]) == 0
    out = capsys.readouterr().out
    found = [line.strip().removeprefix("check task1: ") for line in out.splitlines()[1:]]
    assert [line.split(":")[0] for line in found] == ["redundant (info)"] * 3, out
    at = {k: f"({ok}:{k})" for k in (22, 24, 25)}
    assert at[22] in found[0] and at[24] in found[0] and at[25] in found[1] and at[25] in found[2]
    assert all("are consistent" in line and "Fix: nothing needed" in line for line in found)


def test_check_runs_on_a_robot_with_a_continuous_joint(tmp_path, capsys):
    """examples/own_robot with its yaw joint continuous (no position limits): the diagnosis samples
    that joint over a full turn instead of stopping at q_region, an argument nobody passed."""
    import numpy as np

    from jcbp import kin
    from jcbp.task.diagnose import default_region

    own = ROOT / "examples" / "own_robot"
    (tmp_path / "arm.urdf").write_text(
        (own / "three_link.urdf").read_text().replace('type="revolute"', 'type="continuous"', 1)
    )
    scene = (own / "scene.toml").read_text().replace('"three_link.urdf"', '"arm.urdf"').replace('"three_link"', '"arm"')
    (tmp_path / "scene.toml").write_text(scene)
    assert cli.main(["run", str(tmp_path / "scene.toml"), str(own / "task.task"), "--check"]) == 0
    assert "check task1: no conflicts found (32 samples)" in capsys.readouterr().out
    robot = kin.from_file(tmp_path / "arm.urdf")
    assert robot.q_min[0] == -np.inf
    lo, hi = default_region(kin.System((robot,)))
    np.testing.assert_array_equal(lo, [-np.pi, -2.0, -2.5])
    np.testing.assert_array_equal(hi, [np.pi, 2.0, 2.5])
