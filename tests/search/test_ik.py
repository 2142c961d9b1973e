"""search.solve_ik / search.IK: the kernel's SoA kinematics equal jcbp.kin and MuJoCo C, every
answer is inside the joint limits, reachable targets are reached (checked by MuJoCo C), the
Pallas kernel (interpret mode here) gives the XLA path's answers, bad input is refused."""

import dataclasses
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


@functools.cache
def _solved_unpruned(backend):
    robot, frame, pos, quat, _ = _problems("panda_urdf")
    opts = dict(SMALL, backend=backend, interpret=backend == "pallas", prune=False, chunk=2, restart_lam=0.011)
    return search.solve_ik(robot, frame, pos, quat, key=3, **opts)


def test_unpruned_schedule_reaches_the_targets_and_its_kernel_gives_the_xla_paths_answers():
    """prune=False: every start iterates until its problem is solved (restarts every 2 iterations
    once λ has risen above λ0; two starts restart here); the kernel (one problem per block, 12
    starts padded to 16 lanes) gives the reference path's answers."""
    robot, frame, pos, quat, mats = _problems("panda_urdf")
    a, b = _solved_unpruned("xla"), _solved_unpruned("pallas")
    assert np.all(np.asarray(a.converged))
    q = np.asarray(a.q)
    assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)
    p, _ = _mujoco_pose(robot, frame, q)
    assert np.max(np.linalg.norm(p - pos, axis=1)) < search.IKOptions().tol_pos
    np.testing.assert_allclose(np.asarray(b.q), q, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(b.converged), np.asarray(a.converged))
    np.testing.assert_array_equal(np.asarray(b.iterations), np.asarray(a.iterations))
    np.testing.assert_array_equal(np.asarray(b.start_converged), np.asarray(a.start_converged))


def test_restart_draws_of_the_hash_are_uniform_and_differ_per_start_counter_and_joint():
    from scipy import stats

    from jcbp.search import ik as ikm

    n = 4096
    a = jnp.full((n,), 12345, jnp.uint32)
    b = jnp.arange(n, dtype=jnp.uint32) * jnp.uint32(0x632BE5AB)
    u = np.asarray(ikm._hash_uniform((a, b), jnp.int32(8), 0, jnp.dtype(jnp.float32)))
    assert u.min() >= 0.0 and u.max() < 1.0
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    v = np.asarray(ikm._hash_uniform((a, b), jnp.int32(16), 0, jnp.dtype(jnp.float32)))
    w = np.asarray(ikm._hash_uniform((a, b), jnp.int32(8), 1, jnp.dtype(jnp.float32)))
    for other in (v, w):  # another counter or joint: another, uncorrelated stream
        assert np.mean(u == other) < 0.01 and abs(np.corrcoef(u, other)[0, 1]) < 0.1

    # a restart inside the kernel (interpret mode) draws the same configurations as outside
    robot, frame, pos, quat, _ = _problems("panda_urdf")
    ik = search.IK(robot, frame, backend="pallas", interpret=True, **SMALL)
    spec = ik._spec(jnp.float64)
    S = 16
    q = [jnp.full((P, S), 0.5 * (a + b)) for a, b in zip(spec.lo, spec.hi)]
    lam = jnp.where(jnp.arange(S) % 2 == 0, 100.0, 1e-3) * jnp.ones((P, 1))
    zero = jnp.zeros((P, S))
    st = ikm._State(q=q, cost=zero + 1.0, lam=lam, done=zero, it=zero)
    R = ikm._quat_rows_to_mat(jnp.asarray(quat).T)
    tgt = (
        [jnp.broadcast_to(jnp.asarray(pos)[:, i, None], (P, S)) for i in range(3)],
        [[jnp.broadcast_to(R[i, j][:, None], (P, S)) for j in range(3)] for i in range(3)],
    )
    seed = (jnp.full((P, S), 7, jnp.uint32), jnp.arange(P * S, dtype=jnp.uint32).reshape(P, S))
    out = ikm._restart_hashed(spec, st, tgt, seed, jnp.int32(8))
    kern = ikm._pallas_launch(
        spec, st, tgt, lambda sp, s, t, sd: ikm._restart_hashed(sp, s, t, sd, jnp.int32(8)), S, seed=seed
    )
    moved = np.asarray(out.q[0]) != np.asarray(q[0])
    np.testing.assert_array_equal(moved, np.asarray(lam) >= ik.options.restart_lam)  # exactly the stalled ones
    for a, b in zip(out.q + [out.cost, out.lam], kern.q + [kern.cost, kern.lam]):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("prune, nearest", [(True, False), (False, False), (True, True)])
def test_the_ik_kernels_lower_to_triton_for_cuda(prune, nearest):
    """The GPU kernels are lowered (not run: no GPU here) to Triton IR for CUDA with jax.export, so
    a primitive the Pallas Triton backend lacks fails here, not first on the device. Pruned: two
    kernels (first phase, refinement), unpruned: one; no XLA loop in either (nothing waits on the
    host)."""
    robot, frame, *_ = _problems("panda_urdf")
    ik = search.IK(robot, frame, backend="pallas", prune=prune)
    P, f32 = 4, jnp.float32
    args = (
        jax.ShapeDtypeStruct((P, 3), f32),
        jax.ShapeDtypeStruct((P, 4), f32),
        jax.ShapeDtypeStruct((P, ik.options.starts, robot.dof), f32),
        jax.ShapeDtypeStruct((P, 2), jnp.uint32),
    )
    triton = "__gpu$xla.gpu.triton"
    exp = jax.export.export(
        jax.jit(functools.partial(ik._solve, nearest=nearest)),  # nearest: the posture level's target rows
        platforms=["cuda"],
        disabled_checks=[jax.export.DisabledSafetyCheck.custom_call(triton)],
    )(*args)
    text = exp.mlir_module()
    assert text.count(triton) == (2 if prune else 1)
    assert "stablehlo.while" not in text


def test_a_second_call_with_new_targets_compiles_nothing():
    robot, frame, pos, quat, _ = _problems("panda_urdf")
    _solved("panda_urdf", "xla")
    ik = search.ik._CACHE[next(k for k in search.ik._CACHE if k[2] == search.IKOptions(**SMALL, backend="xla"))]
    before = ik._run_drawn._cache_size()
    out = search.solve_ik(robot, frame, pos[::-1].copy(), quat[::-1].copy(), key=5, backend="xla", **SMALL)
    assert ik._run_drawn._cache_size() == before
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
    with pytest.raises(ValueError, match="quat is required"):
        ik(pos)
    with pytest.raises(ValueError, match="q0 must be the current state"):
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
        dict(prune=1),
    ):
        with pytest.raises(ValueError):
            search.IKOptions(**bad)


def test_counts_have_caps_option_names_a_did_you_mean_and_arrays_are_named():
    """Round 2: solve_ik(iters=10**9) or starts=2**31 would run for hours or exhaust memory; a
    misspelt option would be a bare TypeError of a dataclass; float16 and strings name the argument."""
    robot, frame, pos, quat, _ = _problems("panda_urdf")
    for k, v in (("iters", 10**9), ("starts", 2**31), ("sns_passes", 10**6)):
        with pytest.raises(ValueError, match=f"IK option {k} = {v} is beyond its cap of {search.ik.IK_CAPS[k]}"):
            search.solve_ik(robot, frame, pos[0], quat[0], **{k: v})
    with pytest.raises(TypeError, match=r"unknown option 'strats' \(did you mean 'starts'\?\)"):
        search.solve_ik(robot, frame, pos[0], quat[0], strats=8)
    ik = search.IK(robot, frame, **SMALL)
    with pytest.raises(TypeError, match="dtype must be float32 or float64, got float16"):
        ik(pos, quat, dtype=np.float16)
    with pytest.raises(TypeError, match="pos must be an array of real numbers, got NoneType"):
        ik(None, quat)
    with pytest.raises(TypeError, match="quat must hold real numbers, got dtype <U1"):
        ik(pos[:1], ["a", "b", "c", "d"])
    with pytest.raises(ValueError, match=r"pos holds no target: shape \(0, 3\)"):
        ik(np.zeros((0, 3)), np.zeros((0, 4)))


# --- the daily loop: from the current state, statuses that say why ------------------------------
DAILY = dict(SMALL, backend="xla")


def test_from_the_current_state_the_answer_is_the_converged_one_nearest_to_it():
    robot = kin.load("panda")
    q_now = np.asarray(kin.home(robot), np.float64)
    p0, quat = kin.frame_pose(robot, jnp.asarray(q_now), "flange")
    pos = np.asarray(p0) + np.array([0.05, 0.0, 0.0])  # home + 5 cm
    near = search.solve_ik(robot, "flange", pos, np.asarray(quat), q0=q_now, key=3, **DAILY)
    cold = search.solve_ik(robot, "flange", pos, np.asarray(quat), key=3, **DAILY)
    assert near.status == search.IKStatus.CONVERGED and bool(near.converged)
    span = robot.q_max - robot.q_min
    dist = lambda q: float(np.sum(((np.asarray(q) - q_now) / span) ** 2))  # noqa: E731
    assert dist(near.q) <= dist(cold.q) + 1e-12
    assert np.max(np.abs(np.asarray(near.q) - q_now)) < 0.5  # a small motion, not another branch
    # (P, dof): one current state per problem; starts=1 solves from it alone (keep follows starts)
    one = search.solve_ik(
        robot,
        "flange",
        pos[None],
        np.asarray(quat)[None],
        q0=q_now[None],
        starts=1,
        **{k: v for k, v in DAILY.items() if k not in ("starts", "keep")},
    )
    assert one.statuses == (search.IKStatus.CONVERGED,)
    np.testing.assert_allclose(np.asarray(one.q)[0], np.asarray(near.q), atol=0.2)


def test_statuses_say_unreachable_invalid_and_limit_blocked_with_their_numbers():
    robot = kin.load("panda")
    q = np.asarray(kin.home(robot), np.float64)
    p0, quat = (np.asarray(x) for x in kin.frame_pose(robot, jnp.asarray(q), "flange"))
    base, bound = kin.reach(robot, "flange")
    pos = np.stack([p0, p0 * 1000.0, np.full(3, np.nan)])  # fine; in millimetres; not a number
    quats = np.stack([quat] * 3)
    out = search.solve_ik(robot, "flange", pos, quats, key=1, **DAILY)
    assert out.statuses == (search.IKStatus.CONVERGED, search.IKStatus.UNREACHABLE, search.IKStatus.INVALID)
    assert np.all(np.isnan(np.asarray(out.q)[2])) and not bool(np.asarray(out.converged)[2])
    with pytest.raises(search.IKError) as err:
        search.solve_ik(robot, "flange", pos, quats, key=1, throw=True, **DAILY)
    msg = str(err.value)
    d = np.linalg.norm(pos[1] - base)
    assert "2 of 3" in msg and "problem 1: unreachable" in msg and f"{d:.4g} m" in msg and f"{bound:.4g} m" in msg
    assert "problem 2: invalid" in msg
    # every joint boxed to home ± 0.05 rad and a target 30 cm away: the box blocks the task
    pt = p0 + np.array([0.3, 0.0, 0.0])
    boxed = dataclasses.replace(robot, q_min=q - 0.05, q_max=q + 0.05)
    out = search.solve_ik(boxed, "flange", pt, quat, key=2, **DAILY)
    assert out.status == search.IKStatus.LIMIT_BLOCKED and not bool(out.converged)
    assert np.all(np.asarray(out.q) >= boxed.q_min) and np.all(np.asarray(out.q) <= boxed.q_max)
