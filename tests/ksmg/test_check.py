"""`jcbp run --check`: the conflict diagnosis finds nothing in the shipped examples and names the
contradictory constraint added to the thesis deburring task by its file:line."""

from pathlib import Path

import pytest

from jcbp import cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = [("following_a_line/scene.toml", "following_a_line/task.task"), ("deburring/scene.toml", "deburring/task.task"),
            ("deburring/scene.toml", "deburring/task_action.task"),
            ("deburring_cluttered/scene.toml", "deburring/task.task"), ("welding/scene.toml", "welding/task.toml")]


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
