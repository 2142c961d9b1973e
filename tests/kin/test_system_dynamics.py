"""Multi-robot System (3.33), base placement in dynamics, forward dynamics, collision distances."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jcbp import kin

from .helpers import random_configurations

TOL_DISTANCE = 1e-9  # [m]


def _welding_cell():
    table = kin.load("dkp400", base_pos=[1.2, 0.0, 0.0])
    agilus = kin.load("kr6r900", base_pos=[0.0, 0.0, 0.4], base_quat=[np.cos(0.2), 0, 0, np.sin(0.2)])
    return kin.System((agilus, table))


def test_system_jacobian_is_block_diagonal_of_robot_jacobians():
    system = _welding_cell()
    agilus, table = system.robots
    q = jnp.concatenate([jnp.linspace(-0.4, 0.4, 6), jnp.array([0.3, -0.7])])
    pocs = (("kr6r900", "tcp"), ("kr6r900", "flange"), ("dkp400", "table_centre"))
    J = kin.system_jacobian(system, q, pocs)
    qa, qt = system.split(q)
    assert J.shape == (18, 8)
    np.testing.assert_allclose(J[0:6, :6], kin.jacobian(agilus, qa, "tcp"), atol=1e-15)
    np.testing.assert_allclose(J[6:12, :6], kin.jacobian(agilus, qa, "flange"), atol=1e-15)
    np.testing.assert_allclose(J[12:18, 6:], kin.jacobian(table, qt, "table_centre"), atol=1e-15)
    assert np.all(J[0:12, 6:] == 0) and np.all(J[12:18, :6] == 0)
    p, _ = kin.system_frame_pose(system, q, "dkp400", "table_centre")
    np.testing.assert_allclose(p, kin.frame_pose(table, qt, "table_centre")[0], atol=1e-15)


def test_system_rejects_duplicate_names_and_wrong_sizes():
    r = kin.load("iiwa7")
    with pytest.raises(ValueError, match="unique"):
        kin.System((r, r))
    s = kin.System((r, r.renamed("iiwa7_b")))
    assert s.dof == 14
    with pytest.raises(ValueError, match="14 DoF"):
        s.split(jnp.zeros(13))
    with pytest.raises(KeyError, match="iiwa7_b"):
        s.index("iiwa7_c")


def test_dynamics_of_a_placed_robot_match_mujoco_c_with_the_same_placement():
    """A tilted base changes gravity in joint space; MJX sees the placement."""
    base_pos = np.array([0.5, 0.2, 0.1])
    base_quat = np.array([np.cos(0.3), np.sin(0.3), 0.0, 0.0])
    robot = kin.load("iiwa7", base_pos=base_pos, base_quat=base_quat)
    m = kin.compile_model(robot.mjcf_path)
    m2 = mujoco.MjModel.from_xml_path(robot.mjcf_path)
    root = m2.body(robot.body_names[0]).id
    m2.body_pos[root] = base_pos + kin.quat_to_mat(base_quat) @ m.body_pos[root]
    m2.body_quat[root] = kin.quat_mul(base_quat, m.body_quat[root])
    d = mujoco.MjData(m2)
    for q in random_configurations(robot, 5, seed=31):
        qd = np.full(7, 0.3)
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(m2, d)
        M = np.zeros((7, 7))
        mujoco.mj_fullM(m2, d, M)
        np.testing.assert_allclose(kin.mass_matrix(robot, q), M, atol=1e-9)
        np.testing.assert_allclose(kin.bias_forces(robot, q, qd), d.qfrc_bias, atol=1e-9)
        R, p = kin.frame_transform(robot, q, "flange")
        np.testing.assert_allclose(p, d.site_xpos[m2.site("flange").id], atol=1e-10)


def test_forward_dynamics_inverts_inverse_dynamics():
    robot = kin.load("panda")
    rng = np.random.default_rng(5)
    for q in random_configurations(robot, 5, seed=32):
        qd, qdd = rng.normal(size=7), rng.normal(size=7)
        tau = kin.inverse_dynamics(robot, q, qd, qdd)
        np.testing.assert_allclose(kin.forward_dynamics(robot, q, qd, tau), qdd, atol=1e-9)


def check_against_mujoco(scene, qs, D):
    """Every separated pair equals MuJoCo C's mj_geomDistance (sphere/capsule pairs through MJX,
    sphere/capsule–box pairs through jcbp's box distance); penetrating pairs have the right sign;
    contact-only pairs (box–box, box–plane) are exact in contact and positive while apart."""
    pairs, names = scene.pairs
    kinds = np.array(scene.pair_kinds)
    m = scene.model
    d = mujoco.MjData(m)
    seen = set()
    for q, row in zip(qs, D):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        ref = np.array([mujoco.mj_geomDistance(m, d, int(a), int(b), 50.0, None) for a, b in pairs])
        sep = (ref > 1e-9) & (kinds != "contact-only")
        np.testing.assert_allclose(row[sep], ref[sep], atol=TOL_DISTANCE)
        pen = ref < -1e-6
        assert np.all(row[pen] < 0), [names[i] for i in np.flatnonzero(pen & (row >= 0))]
        assert np.all(row[(kinds == "contact-only") & (ref > 0)] > 0)
        seen |= {(k, "sep" if s else "pen") for k, s, p in zip(kinds, sep, pen) if s or p}
    assert np.all(np.isfinite(D))
    return seen


@pytest.mark.parametrize("name", ["iiwa7", "panda", "kr6r900", "dkp400", "mobile_dual_iiwa"])
def test_collision_distances_match_mujoco_geom_distance(name):
    robot = kin.load(name)
    pairs, names = kin.collision_pairs(robot)
    assert len(pairs) > 0 and len(names) == len(pairs)
    dist = jax.jit(jax.vmap(kin.collision_distances, (None, 0)))
    qs = random_configurations(robot, 50, seed=33)
    scene = kin.scene.Scene(kin.System((robot,)))
    seen = check_against_mujoco(scene, qs, np.asarray(dist(robot, qs)))
    assert ("mjx", "sep") in seen or set(scene.pair_kinds) == {"contact-only"}, seen  # dkp400: boxes only


def test_home_configuration_is_collision_free():
    for name in kin.ZOO:
        robot = kin.load(name)
        pairs, _ = kin.collision_pairs(robot)
        if len(pairs):
            assert np.min(kin.collision_distances(robot, kin.home(robot))) > 0, name
