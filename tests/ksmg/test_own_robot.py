"""Your own robot from a URDF through `jcbp run`: a 3-link arm (root link with the first joint's
housing, unnamed collision elements) meets its task; when every converged start collides, the
error names the closest colliding pair and counts the starts per reason."""

import json
from pathlib import Path

from jcbp import cli

DATA = Path(__file__).resolve().parents[2] / "examples" / "own_robot"


def test_a_three_link_urdf_arm_runs_through_jcbp_run(tmp_path):
    argv = [
        "run",
        str(DATA / "scene.toml"),
        str(DATA / "task.task"),
        "--short",
        "--no-animation",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(argv) == 0
    rep = json.loads((tmp_path / "summary.json").read_text())
    approach, process = rep["phases"]
    assert approach["valid"] > 0 and approach["rejected"]["collision"] < approach["converged"]
    assert process["e_eq_final"] < 1e-3
    assert process["min_distance_m"] >= 0.01 - 1e-3 and process["limit_violation"]["position"] == 0.0


def test_no_valid_target_names_the_closest_colliding_pair_and_counts_the_reasons(tmp_path, capsys):
    """The ball sits on the line the pen must draw: every converged start has the pen in it."""
    scene = (DATA / "scene.toml").read_text().replace('"three_link.urdf"', json.dumps(str(DATA / "three_link.urdf")))
    scene = scene.replace("pos = [0.0, -0.4, 0.3]", "pos = [0.4, 0.0, 0.45]")
    (tmp_path / "scene.toml").write_text(scene)
    argv = [
        "run",
        str(tmp_path / "scene.toml"),
        str(DATA / "task.task"),
        "--short",
        "--no-animation",
        "--out",
        str(tmp_path / "out"),
    ]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "0 valid" in err and " joint limits, " in err and " collision;" in err
    assert "closest colliding pairs: obstacle/Ball – three_link/" in err, err
