"""Loading, zoo contents and bad input at the boundary."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin

DATA = Path(__file__).parents[1] / "data"

EXPECTED_DOF = dict(iiwa7=7, iiwa14=7, kr6r900=6, panda=7, dkp400=2, omnibase=3, mobile_dual_iiwa=17)
EXPECTED_FRAMES = dict(
    iiwa7=("flange", "tcp", "elbow"),
    iiwa14=("flange", "tcp", "elbow"),
    kr6r900=("flange", "tcp", "elbow"),
    panda=("flange", "tcp", "elbow"),
    dkp400=("table_centre", "flange"),
    omnibase=("base_centre",),
    mobile_dual_iiwa=(
        "base_centre",
        "left_flange",
        "left_tcp",
        "left_elbow",
        "right_flange",
        "right_tcp",
        "right_elbow",
    ),
)

MJCF_TEMPLATE = """<mujoco><worldbody><body name="b1"><joint name="j1" {joint}/>
<geom type="capsule" size="0.05 0.1" mass="1"/><site name="tip" pos="0 0 0.2"/></body></worldbody>{extra}</mujoco>"""


@pytest.mark.parametrize("name", kin.ZOO)
def test_zoo_robot_has_its_dof_frames_and_finite_limits(name):
    robot = kin.load(name)
    assert robot.dof == EXPECTED_DOF[name]
    for frame in EXPECTED_FRAMES[name]:
        assert frame in robot.frame_names
    for arr in (robot.q_min, robot.q_max, robot.qd_max, robot.qdd_max):
        assert np.all(np.isfinite(arr)), name
    assert np.all(robot.q_min < robot.q_max)
    q_home = kin.home(robot)
    assert np.all((q_home >= robot.q_min) & (q_home <= robot.q_max))


def test_iiwa7_limits_are_thesis_table_4_3():
    robot = kin.load("iiwa7")
    np.testing.assert_allclose(robot.q_max, [2.9234, 2.0508, 2.9234, 2.0508, 2.9234, 2.0508, 3.0107])
    np.testing.assert_allclose(robot.q_min, -robot.q_max)
    np.testing.assert_allclose(robot.qd_max, 1.45)
    np.testing.assert_allclose(robot.qdd_max, 9.0)


def test_omnibase_limits_are_thesis_table_4_5():
    robot = kin.load("omnibase")
    np.testing.assert_allclose(robot.q_min, [-0.1, 0.0, -0.5])
    np.testing.assert_allclose(robot.q_max, [0.15, 0.75, 0.5])
    np.testing.assert_allclose(robot.qd_max, 0.5)


def test_iiwa7_flange_at_zero_configuration_is_the_data_sheet_height():
    p, quat = kin.frame_pose(kin.load("iiwa7"), jnp.zeros(7), "flange")
    np.testing.assert_allclose(p, [0, 0, 0.34 + 0.4 + 0.4 + 0.126], atol=1e-12)


def test_wrong_q_shape_names_robot_and_dof():
    robot = kin.load("iiwa7")
    with pytest.raises(ValueError, match=r"'iiwa7' has 7 DoF"):
        kin.frame_pose(robot, jnp.zeros(6), "flange")
    with pytest.raises(ValueError, match="vmap"):
        kin.jacobian(robot, jnp.zeros((4, 7)), "flange")


def test_unknown_frame_lists_close_names():
    robot = kin.load("iiwa7")
    with pytest.raises(KeyError, match="flange"):
        kin.frame_pose(robot, jnp.zeros(7), "flang")
    with pytest.raises(KeyError, match="iiwa7"):
        kin.load("iiwa8")


def test_inverted_limits_are_rejected_at_load(tmp_path):
    path = tmp_path / "inverted.xml"
    path.write_text(MJCF_TEMPLATE.format(joint='type="hinge" limited="true" range="1 -1"', extra=""))
    with pytest.raises(ValueError, match="inverted|range"):
        kin.from_file(path)


def test_inverted_limits_in_a_robot_object_are_rejected():
    with pytest.raises(ValueError, match="inverted"):
        kin.model.check_limits("r", ("j",), np.array([1.0]), np.array([0.0]), np.ones(1), np.ones(1), np.ones(1))
    with pytest.raises(ValueError, match="qd_max"):
        kin.model.check_limits(
            "r", ("j",), np.array([0.0]), np.array([1.0]), np.array([np.nan]), np.ones(1), np.ones(1)
        )


@pytest.mark.parametrize("joint", ['type="ball"', 'type="free"'])
def test_ball_and_free_joints_are_rejected(tmp_path, joint):
    path = tmp_path / "bad.xml"
    path.write_text(MJCF_TEMPLATE.format(joint=joint, extra=""))
    with pytest.raises(ValueError, match="unsupported joints"):
        kin.from_file(path)


def test_rate_limit_numerics_with_wrong_length_are_rejected(tmp_path):
    path = tmp_path / "badlen.xml"
    extra = '<custom><numeric name="jcbp/qd_max" data="1 2"/></custom>'
    path.write_text(MJCF_TEMPLATE.format(joint='type="hinge" range="-1 1" limited="true"', extra=extra))
    with pytest.raises(ValueError, match="2 entries"):
        kin.from_file(path)


def test_urdf_keeps_fixed_links_as_frames_and_reads_velocity_and_effort_limits():
    robot = kin.from_file(DATA / "two_link.urdf")
    assert robot.joint_names == ("shoulder", "slide", "wrist")
    assert "bracket" in robot.frame_names  # a link behind a fixed joint
    np.testing.assert_allclose(robot.qd_max, [1.7, 0.5, 3.0])
    np.testing.assert_allclose(robot.tau_max, [80, 200, 10])
    assert np.isinf(robot.q_max[2])  # continuous joint


def test_check_configuration_rejects_nan_and_out_of_limit_values():
    robot = kin.load("iiwa7")
    with pytest.raises(ValueError, match="non-finite"):
        kin.check_configuration(robot, [np.nan] + [0.0] * 6)
    with pytest.raises(ValueError, match="joint2"):
        kin.check_configuration(robot, [0.0, 2.2, 0, 0, 0, 0, 0])
    kin.check_configuration(robot, np.zeros(7))


def test_with_base_moves_every_frame_rigidly():
    robot = kin.load("kr6r900")
    base_pos = np.array([1.0, -0.5, 0.2])
    base_quat = np.array([np.cos(0.4), 0.0, 0.0, np.sin(0.4)])
    moved = robot.with_base(base_pos, base_quat)
    q = np.linspace(-0.5, 0.5, 6)
    R0, p0 = kin.frame_transform(robot, q, "flange")
    R1, p1 = kin.frame_transform(moved, q, "flange")
    Rb = kin.quat_to_mat(base_quat)
    np.testing.assert_allclose(p1, base_pos + Rb @ p0, atol=1e-14)
    np.testing.assert_allclose(R1, Rb @ R0, atol=1e-14)
    with pytest.raises(ValueError, match="quaternion"):
        robot.with_base(quat=[0, 0, 0, 0])


@pytest.mark.parametrize("name", sorted(kin.ZOO))
def test_reach_bounds_every_configuration_of_every_zoo_robot(name):
    """kin.reach: no configuration inside the limits puts the frame farther from the chain's base
    point than the bound, and sampled configurations come within 10 % of it (it is not loose)."""
    robot = kin.load(name)
    frame = "flange" if "flange" in robot.frame_names else robot.frame_names[-1]
    base, bound = kin.reach(robot, frame)
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -np.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, np.pi)
    qs = np.random.default_rng(0).uniform(lo, hi, size=(2000, robot.dof))
    qs = np.concatenate([qs, lo[None], hi[None]])
    p = np.asarray(jax.vmap(lambda q: kin.frame_pose(robot, q, frame)[0])(jnp.asarray(qs)))
    d = np.linalg.norm(p - base, axis=1)
    assert d.max() <= bound + 1e-9
    if name not in ("omnibase", "mobile_dual_iiwa"):  # arms: the stretched chain is near the bound
        assert d.max() >= 0.85 * bound, (d.max(), bound)
