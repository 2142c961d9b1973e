"""Your own robot from a URDF through `jcbp run`: a 3-link arm (root link with the first joint's
housing, unnamed collision elements) meets its task; when every converged start collides, the
error names the closest colliding pair and counts the starts per reason."""

import json
from pathlib import Path

import pytest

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


def _locked_arm(tmp_path):
    """examples/own_robot with a hand link between link3 and the tip on a revolute joint whose
    URDF limits are equal (lower = upper = 0.4 rad): a locked joint, as exported URDFs have."""
    text = (DATA / "three_link.urdf").read_text()
    fix = text[text.index('  <joint name="tip_fix"') : text.index("</robot>")]
    text = text.replace(
        fix,
        '  <link name="hand"><inertial><mass value="0.2"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" '
        'iyz="0"/></inertial></link>\n  <joint name="hand_lock" type="revolute"><parent link="link3"/><child link="hand"/>'
        '<origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="0.4" upper="0.4" velocity="2" effort="50"/></joint>\n'
        '  <joint name="tip_fix" type="fixed"><parent link="hand"/><child link="tip"/><origin xyz="0 0 0.06"/></joint>\n',
    )
    (tmp_path / "locked.urdf").write_text(text)
    free = text.replace('lower="0.4" upper="0.4"', 'lower="-1" upper="1"')
    (tmp_path / "free.urdf").write_text(free)
    scene = (DATA / "scene.toml").read_text().replace('"three_link.urdf"', '"locked.urdf"')
    (tmp_path / "scene.toml").write_text(scene.replace('robot = "three_link"', 'robot = "locked"'))
    return tmp_path


@pytest.mark.slow
def test_a_locked_urdf_joint_stays_at_its_value_through_jcbp_run(tmp_path):
    """The locked joint is no degree of freedom of the run (3 joint columns, hand_lock not among
    them), and the pen tip the run drove onto the line is where MuJoCo C puts it on the unlocked
    file with hand_lock = 0.4 at the run's final q: the solver never moved it."""
    import mujoco
    import numpy as np

    from jcbp import kin

    d = _locked_arm(tmp_path)
    assert cli.main(["run", str(d / "scene.toml"), str(DATA / "task.task"), "--short", "--no-animation",
                     "--out", str(d / "out")]) == 0  # fmt: skip
    motion = np.load(d / "out" / "motion.npz")
    assert list(motion["joints"]) == ["locked/yaw", "locked/shoulder", "locked/elbow"]
    m = kin.compile_model(str(d / "free.urdf"))
    data = mujoco.MjData(m)
    data.qpos[:] = [*motion["q"][-1], 0.4]
    mujoco.mj_kinematics(m, data)
    np.testing.assert_allclose(data.xpos[m.body("tip").id], [0.4, 0.05, 0.45], atol=1e-3)
