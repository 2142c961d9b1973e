"""Random corruptions of a small valid MJCF and URDF (hypothesis): an attribute value replaced
by NaN, inf, a word, an empty, huge (1e308) or subnormal value, equal or inverted limits, a bidi
character, or the text truncated. The only allowed outcomes are a
Robot with finite geometry and limits in order, a ModelFileError or FileNotFoundError; never
another exception, and no file (MuJoCo's log) left in the working directory."""

import os
import re

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jcbp import kin

MJCF = """<mujoco model="two">
  <worldbody>
    <body name="link1" pos="0 0 0.1" quat="1 0 0 0">
      <joint name="j1" type="hinge" axis="0 0 1" range="-1.5 1.5" limited="true"/>
      <geom type="capsule" size="0.03 0.1" pos="0 0 0.1"/>
      <body name="link2" pos="0 0 0.2">
        <joint name="j2" type="slide" axis="1 0 0" range="-0.2 0.2" limited="true"/>
        <geom type="box" size="0.02 0.02 0.05"/>
        <site name="tip" pos="0 0 0.1"/>
      </body>
    </body>
  </worldbody>
  <custom><numeric name="jcbp/qd_max" data="1.5 0.5"/><numeric name="jcbp/qdd_max" data="10 5"/></custom>
</mujoco>
"""
URDF = """<robot name="one">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
</robot>
"""
VALUES = ["nan", "inf", "-inf", "abc", "", "1e400", "-1", "0", "1 2", "0 0 0", "1e-300", "NaN NaN NaN",
          "1e308", "-1e300 0 0", "5e-324", "1", "2", "\u202e1"]  # round 2: absurd, subnormal, equal/inverted limits, bidi  # fmt: skip
SETTINGS = settings(
    max_examples=50, deadline=10_000, database=None, derandomize=True, suppress_health_check=list(HealthCheck)
)


@st.composite
def corrupted(draw, text):
    spans = [m.span(1) for m in re.finditer(r'="([^"]*)"', text)]
    for _ in range(draw(st.integers(1, 2))):
        if draw(st.integers(0, 5)) == 0:
            text = text[: draw(st.integers(0, len(text)))]
            spans = [m.span(1) for m in re.finditer(r'="([^"]*)"', text)]
        elif spans:
            a, b = draw(st.sampled_from(spans))
            text = text[:a] + draw(st.sampled_from(VALUES)) + text[b:]
            spans = [m.span(1) for m in re.finditer(r'="([^"]*)"', text)]
    return text


def _outcome(tmp_path, monkeypatch, name, text):
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_text(text)
    try:
        robot = kin.from_file(name)
    except (kin.ModelFileError, FileNotFoundError):
        pass
    else:
        for x in (robot.body_pos, robot.body_quat, robot.joint_axis, robot.frame_pos, robot.qd_max, robot.qdd_max):
            assert not np.isnan(np.asarray(x)).any()
        assert np.all(robot.q_min <= robot.q_max)
        assert np.all(np.abs(robot.body_pos) <= kin.model.MAX_LENGTH)
        assert np.all(np.isfinite(kin.frame_poses(robot, np.clip(np.zeros(robot.dof), robot.q_min, robot.q_max))[0]))
        # a joint whose limits became equal is locked: no degree of freedom, not an unlimited joint
        for name, value in robot.locked_joints:
            assert name not in robot.joint_names and np.isfinite(value)
    assert os.listdir(tmp_path) == [name]
    os.remove(tmp_path / name)


@SETTINGS
@given(corrupted(MJCF))
def test_corrupted_mjcf_files_load_or_give_a_model_file_error(tmp_path_factory, text):
    from _pytest.monkeypatch import MonkeyPatch

    with MonkeyPatch.context() as mp:
        _outcome(tmp_path_factory.mktemp("m"), mp, "robot.xml", text)


@SETTINGS
@given(corrupted(URDF))
def test_corrupted_urdf_files_load_or_give_a_model_file_error(tmp_path_factory, text):
    from _pytest.monkeypatch import MonkeyPatch

    with MonkeyPatch.context() as mp:
        _outcome(tmp_path_factory.mktemp("u"), mp, "robot.urdf", text)
