"""search.solve_ik / search.IK: the kernel's SoA kinematics equal jcbp.kin and MuJoCo C, every
answer is inside the joint limits, reachable targets are reached (checked by MuJoCo C), the
Pallas kernel (interpret mode here) gives the XLA path's answers, bad input is refused."""

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jcbp import kin, search
from jcbp.search import _soa

ROOT = Path(__file__).resolve().parents[2]
PANDA_URDF = ROOT / "benchmarks" / "data" / "panda_kin.urdf"
FK_TOL_64 = 1e-12  # [m | rad] float64 SoA walk vs jcbp.kin
FK_TOL_32 = 5e-6  # [m | rad] float32 FK vs MuJoCo C (a few ulps over a 1 m chain)
SMALL = dict(starts=12, keep=3, first_iters=8, iters=24, chunk=8)  # one compiled config for the tests
P = 5


def _frame(robot):
    return "flange" if "flange" in robot.frame_names else robot.frame_names[-1]


def _mujoco_pose(robot, frame, qs):
    """Float64 pose of a named frame (body or site) by MuJoCo C mj_kinematics."""
    m = kin.compile_model(robot.mjcf_path)
    d = mujoco.MjData(m)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, frame)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, frame)
    pos, mats = [], []
    for q in np.asarray(qs, np.float64):
        d.qpos[: robot.dof] = q
        mujoco.mj_kinematics(m, d)
        if body >= 0:
            pos.append(d.xpos[body].copy())
            mats.append(d.xmat[body].reshape(3, 3).copy())
        else:
            pos.append(d.site_xpos[site].copy())
            mats.append(d.site_xmat[site].reshape(3, 3).copy())
    return np.array(pos), np.array(mats)


def _rot_angle(Ra, Rb):
    """Angle [rad] of Ra Rbᵀ, accurate at small angles."""
    E = Ra @ np.swapaxes(Rb, -1, -2)
    v = 0.5 * np.stack([E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0], E[..., 1, 0] - E[..., 0, 1]], -1)
    c = 0.5 * (np.trace(E, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(np.linalg.norm(v, axis=-1), c)


@pytest.mark.parametrize("name", ["iiwa7", "panda", "kr6r900", "dkp400"])
def test_soa_walk_equals_kin_fk_and_jacobian(name):
    robot = kin.load(name)
    frame = _frame(robot)
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -np.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, np.pi)
    qs = rng.uniform(lo, hi, size=(16, robot.dof))
    R, p, J = _soa.forward(robot, _soa.chain(robot, frame), [jnp.asarray(qs[:, j]) for j in range(robot.dof)])
    full = lambda x: np.broadcast_to(np.asarray(x, np.float64), (16,))  # noqa: E731  (constants are floats)
    R = np.stack([np.stack([full(R[i][j]) for j in range(3)], -1) for i in range(3)], -2)
    p = np.stack([full(x) for x in p], -1)
    J = np.stack([np.stack([full(J[i][j]) for j in range(robot.dof)], -1) for i in range(6)], -2)
    R_ref, p_ref = jax.vmap(lambda q: kin.frame_transform(robot, q, frame))(jnp.asarray(qs))
    J_ref = jax.vmap(lambda q: kin.jacobian(robot, q, frame))(jnp.asarray(qs))
    assert np.max(np.abs(R - np.asarray(R_ref))) < FK_TOL_64
    assert np.max(np.abs(p - np.asarray(p_ref))) < FK_TOL_64
    assert np.max(np.abs(J - np.asarray(J_ref))) < FK_TOL_64


@pytest.mark.parametrize("name", [n for n in kin.ZOO if n != "mobile_dual_iiwa"] + ["panda_urdf"])
def test_float32_fk_matches_mujoco_c_on_every_zoo_robot(name):
    """Issue 15 item 8: float32 FK within a few ulps of MuJoCo C (the rotation products run at
    HIGHEST precision, so a TF32 default on a GPU cannot degrade them)."""
    robot = kin.from_file(PANDA_URDF) if name == "panda_urdf" else kin.load(name)
    frame = "panda_hand_tcp" if name == "panda_urdf" else _frame(robot)
    rng = np.random.default_rng(1)
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -np.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, np.pi)
    qs = rng.uniform(lo, hi, size=(64, robot.dof))
    robot32 = jax.tree.map(lambda x: np.asarray(x, np.float32), robot)  # as with jax_enable_x64 off
    R, p = jax.vmap(lambda q: kin.frame_transform(robot32, q, frame))(jnp.asarray(qs, jnp.float32))
    assert R.dtype == jnp.float32
    p_ref, R_ref = _mujoco_pose(robot, frame, qs)
    assert np.max(np.linalg.norm(np.asarray(p, np.float64) - p_ref, axis=1)) < FK_TOL_32
    assert np.max(_rot_angle(np.asarray(R, np.float64), R_ref)) < FK_TOL_32


@functools.cache
def _problems(name):
    robot = kin.from_file(PANDA_URDF) if name == "panda_urdf" else kin.load(name)
    frame = "panda_hand_tcp" if name == "panda_urdf" else _frame(robot)
    rng = np.random.default_rng(7)
    q_t = rng.uniform(robot.q_min, robot.q_max, size=(P, robot.dof))
    q_t[0, 3] = robot.q_max[3]  # a target with joint 4 on its limit (issue 15 item 9)
    q_t[1, 1] = robot.q_min[1]
    pos, mats = _mujoco_pose(robot, frame, q_t)
    quat = np.array([_mat_to_quat(R) for R in mats])
    return robot, frame, pos, quat, mats


def _mat_to_quat(R):
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, R.reshape(-1))
    return q


@functools.cache
def _solved(name, backend):
    robot, frame, pos, quat, _ = _problems(name)
    opts = dict(SMALL, backend=backend, interpret=backend == "pallas")
    return search.solve_ik(robot, frame, pos, quat, key=3, **opts)


@pytest.mark.parametrize("name", ["panda_urdf", "iiwa7"])
def test_solve_ik_reaches_every_target_inside_the_limits(name):
    robot, frame, pos, quat, mats = _problems(name)
    out = _solved(name, "xla")
    q = np.asarray(out.q)
    assert q.shape == (P, robot.dof)
    assert np.all(np.asarray(out.converged)), out
    assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)  # hard limits: not one ulp outside
    p, R = _mujoco_pose(robot, frame, q)
    opts = search.IKOptions(**SMALL)
    assert np.max(np.linalg.norm(p - pos, axis=1)) < opts.tol_pos
    assert np.max(_rot_angle(R, mats)) < opts.tol_rot
    # the reported errors are MuJoCo's to rounding
    np.testing.assert_allclose(np.asarray(out.pos_error), np.linalg.norm(p - pos, axis=1), atol=1e-9)
    np.testing.assert_allclose(np.asarray(out.rot_error), _rot_angle(R, mats), atol=1e-7)


def test_pallas_kernel_in_interpret_mode_gives_the_xla_paths_answers():
    a, b = _solved("panda_urdf", "xla"), _solved("panda_urdf", "pallas")
    np.testing.assert_allclose(np.asarray(b.q), np.asarray(a.q), atol=1e-9)
    np.testing.assert_array_equal(np.asarray(b.converged), np.asarray(a.converged))
    np.testing.assert_array_equal(np.asarray(b.iterations), np.asarray(a.iterations))


def test_a_second_call_with_new_targets_compiles_nothing():
    robot, frame, pos, quat, _ = _problems("panda_urdf")
    _solved("panda_urdf", "xla")
    ik = search.ik._CACHE[next(k for k in search.ik._CACHE if k[2] == search.IKOptions(**SMALL, backend="xla"))]
    before = ik._run._cache_size()
    out = search.solve_ik(robot, frame, pos[::-1].copy(), quat[::-1].copy(), key=5, backend="xla", **SMALL)
    assert ik._run._cache_size() == before
    q = np.asarray(out.q)
    assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)


def test_bad_input_is_refused_at_the_boundary():
    robot, frame, pos, quat, _ = _problems("panda_urdf")
    with pytest.raises(KeyError, match="no frame"):
        search.IK(robot, "no_such_frame")
    with pytest.raises(TypeError, match="kin.Robot"):
        search.IK("panda", frame)
    ik = search.IK(robot, frame, **SMALL)
    with pytest.raises(ValueError, match=r"pos must have shape"):
        ik(pos[:, :2], quat)
    with pytest.raises(ValueError, match=r"quat must have shape"):
        ik(pos, quat[:2])
    with pytest.raises(ValueError, match="unit quaternion"):
        ik(pos, 2 * quat)
    with pytest.raises(ValueError, match="finite"):
        ik(np.where(np.arange(3) == 1, np.nan, pos), quat)
    with pytest.raises(ValueError, match="quat is required"):
        ik(pos)
    with pytest.raises(ValueError, match="q0 must have shape"):
        ik(pos, quat, q0=np.zeros((P, 4, 3)))
    with pytest.raises(ValueError, match="fewer than keep"):
        ik(pos, quat, q0=np.zeros((1, robot.dof)))
    for bad in (
        dict(starts=0),
        dict(keep=100),
        dict(tol_pos=-1.0),
        dict(up=0.5),
        dict(backend="cuda"),
        dict(block=100),
        dict(first_iters=100),
        dict(lam0=1e9),
        dict(starts=True),
    ):
        with pytest.raises(ValueError):
            search.IKOptions(**bad)
