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
    with pytest.raises(kin.ModelFileError, match="not a file"):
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
