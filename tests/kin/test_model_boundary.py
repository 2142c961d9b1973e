"""kin.from_file on bad files: a ModelFileError naming the file and what is wrong (joint, body,
attribute), never a NaN robot, and no MuJoCo log file left in the working directory."""

import os

import pytest

from jcbp import kin

NAN_MJCF = (
    '<mujoco><worldbody><body name="b1" pos="nan 0 0"><joint name="j1" type="hinge" range="-1 1" '
    'limited="true"/><geom size="0.1"/></body></worldbody></mujoco>'
)
URDF = (
    '<robot name="r"><link name="base"/><link name="l1"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" '
    'izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="j1" type="revolute"><parent link="base"/>'
    '<child link="l1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="{v}"/></joint></robot>'
)


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_a_nan_body_position_is_refused_and_no_log_file_is_written(in_tmp):
    (in_tmp / "nan.xml").write_text(NAN_MJCF)
    with pytest.raises(kin.ModelFileError, match=r"nan.xml: <body name='b1'> pos='nan 0 0' is not finite"):
        kin.from_file("nan.xml")
    assert os.listdir(in_tmp) == ["nan.xml"]


def test_a_urdf_velocity_that_is_not_a_number_names_file_and_joint(in_tmp):
    (in_tmp / "r.urdf").write_text(URDF.format(v="abc"))
    with pytest.raises(kin.ModelFileError, match=r"r.urdf: joint 'j1': <limit velocity='abc'> is not a number"):
        kin.from_file("r.urdf")
    (in_tmp / "r.urdf").write_text(URDF.format(v="2.5"))
    assert float(kin.from_file("r.urdf").qd_max[0]) == 2.5


def test_a_directory_a_txt_file_or_malformed_xml_is_a_model_file_error(in_tmp):
    with pytest.raises(kin.ModelFileError, match="the model file is a directory, expected a regular file"):
        kin.from_file(in_tmp)
    (in_tmp / "robot.txt").write_text(NAN_MJCF)
    with pytest.raises(kin.ModelFileError, match=r"unknown model format '.txt'"):
        kin.from_file("robot.txt")
    (in_tmp / "bad.xml").write_text("<mujoco><worldbody>")
    with pytest.raises(kin.ModelFileError, match="not well-formed XML"):
        kin.from_file("bad.xml")
    (in_tmp / "odd.xml").write_text("<mujoco><worldbody><body><joint type='wobble'/></body></worldbody></mujoco>")
    with pytest.raises(kin.ModelFileError, match="MuJoCo cannot compile it"):
        kin.from_file("odd.xml")
    with pytest.raises(FileNotFoundError):
        kin.from_file("missing.xml")


# --- round 2: a robot file keeps its meaning or is refused ---------------------------------------
LINK = (
    '<link name="{n}"><inertial><origin xyz="0.05 0.01 0.02"/><mass value="1"/><inertia ixx="0.1" iyy="0.2" '
    'izz="0.3" ixy="0" ixz="0" iyz="0"/></inertial></link>'
)
CHAIN = (
    '<robot name="c"><link name="base"/>' + "".join(LINK.format(n=n) for n in ("l1", "l2", "l3")) + '<link name="tip"/>'
    '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/>'
    '<axis xyz="0 0.6 0.8"/><limit lower="{lo1}" upper="{hi1}" effort="10" velocity="2"/></joint>'
    '<joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0" rpy="0 0.4 0"/>'
    '<axis xyz="1 0 0"/><limit lower="{lo2}" upper="{hi2}" effort="10" velocity="1"/></joint>'
    '<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="{o3}"/><axis xyz="0 1 0"/>'
    '<limit lower="-2" upper="2" effort="10" velocity="2"/>{mimic}</joint>'
    '<joint name="t" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0 0 0.25"/></joint></robot>'
)


def chain(**kw):
    return CHAIN.format(**{"lo1": -1, "hi1": 1, "lo2": -0.2, "hi2": 0.2, "o3": "0 0 0.3", "mimic": ""} | kw)


def test_an_inverted_urdf_limit_is_refused_naming_file_and_joint(in_tmp):
    (in_tmp / "inv.urdf").write_text(chain(lo2=0.2, hi2=-0.2))
    with pytest.raises(kin.ModelFileError, match=r"inv.urdf: joint 'j2': <limit lower=0.2 upper=-0.2>: lower > upper"):
        kin.from_file("inv.urdf")
    assert os.listdir(in_tmp) == ["inv.urdf"]


def test_equal_urdf_limits_lock_the_joint_in_kinematics_and_dynamics_like_mujoco_at_that_value(in_tmp):
    """j1 (revolute, tilted axis) locked at 0.5 rad and j2 (prismatic) at 0.1 m become fixed: the
    robot keeps j3 alone, and its tip pose and M(q) equal MuJoCo C's on the unlocked file at
    q = (0.5, 0.1, q3). No MuJoCo warning ("limit ignored") reaches a log file."""
    import mujoco
    import numpy as np

    (in_tmp / "locked.urdf").write_text(chain(lo1=0.5, hi1=0.5, lo2=0.1, hi2=0.1))
    (in_tmp / "free.urdf").write_text(chain())
    robot = kin.from_file("locked.urdf")
    assert robot.joint_names == ("j3",) and robot.locked_joints == (("j1", 0.5), ("j2", 0.1))
    with pytest.raises(KeyError, match="joint 'j1' is locked at 0.5"):
        robot.joint_index("j1")
    ref = kin.compile_model(os.path.abspath("free.urdf"))
    d = mujoco.MjData(ref)
    mine = kin.compile_model(robot.mjcf_path)
    dm = mujoco.MjData(mine)
    for q3 in (-1.3, 0.0, 0.7):
        d.qpos[:] = (0.5, 0.1, q3)
        mujoco.mj_forward(ref, d)
        pos, quat = kin.frame_pose(robot, np.array([q3]), "tip")
        tip = ref.body("tip").id
        np.testing.assert_allclose(pos, d.xpos[tip], atol=1e-12)
        np.testing.assert_allclose(abs(np.dot(quat, d.xquat[tip])), 1.0, atol=1e-12)
        M = np.zeros((3, 3))
        mujoco.mj_fullM(ref, d, M)
        dm.qpos[:] = (q3,)
        mujoco.mj_forward(mine, dm)
        Mm = np.zeros((1, 1))
        mujoco.mj_fullM(mine, dm, Mm)
        np.testing.assert_allclose(Mm[0, 0], M[2, 2], rtol=1e-12)
    assert sorted(os.listdir(in_tmp)) == ["free.urdf", "locked.urdf"]


def test_a_mimic_joint_is_refused_not_loaded_as_an_independent_joint(in_tmp):
    (in_tmp / "mimic.urdf").write_text(chain(mimic='<mimic joint="j1" multiplier="-2" offset="0.1"/>'))
    with pytest.raises(kin.ModelFileError, match=r"mimic.urdf: joint 'j3' is coupled to joint 'j1' \(URDF <mimic>"):
        kin.from_file("mimic.urdf")
    assert os.listdir(in_tmp) == ["mimic.urdf"]


@pytest.mark.parametrize(
    "text,message",
    [
        (chain(o3="1e308 0 0.3"), r"body pos \[m\] of 'l3' is 1e\+308, beyond the cap of 10000"),
        (chain(o3="0 -2e4 0"), r"body pos \[m\] of 'l3' is 20000, beyond the cap"),
        (chain(lo2=-1e300, hi2=1e300), r"joint range \[rad \| m\] of 'j2' is 1e\+300, beyond the cap"),
        (URDF.format(v="1e300"), r"joint 'j1': qd_max = 1e\+300 is beyond the cap of 1e\+09"),
    ],
)
def test_absurd_finite_magnitudes_are_refused_with_their_cap(in_tmp, text, message):
    (in_tmp / "big.urdf").write_text(text)
    with pytest.raises(kin.ModelFileError, match=message):
        kin.from_file("big.urdf")
    assert os.listdir(in_tmp) == ["big.urdf"]


def test_mujoco_s_warnings_become_python_warnings_not_a_log_file_in_the_working_directory(in_tmp):
    """Before the fold, a URDF with equal limits made MuJoCo write 'limit ignored' to
    MUJOCO_LOG.TXT in the working directory; every MuJoCo warning now goes to Python's warnings."""
    import mujoco

    (in_tmp / "locked.urdf").write_text(chain(lo1=0.5, hi1=0.5))
    with pytest.warns(UserWarning, match=r"locked.urdf: MuJoCo: joint 'j1' has equal lower and upper limits"):
        with kin.model.mujoco_warnings("locked.urdf"):
            mujoco.MjSpec.from_file("locked.urdf")
    kin.from_file("locked.urdf")  # the loader handles that warning itself (the joint is locked)
    assert os.listdir(in_tmp) == ["locked.urdf"]
