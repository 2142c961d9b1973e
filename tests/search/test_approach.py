"""search.Approach: batched == single, vmap exactness, targets satisfy their constraints and the
limits exactly, collision status from the scene, determinism, sharding, selection."""

import functools
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin, search, task
from jcbp.cases import welding

TOL = 1e-6
ROBOT = kin.load("iiwa7")
SYSTEM = kin.System((ROBOT,))
TCP = ROBOT.frame_names[-1]
BALL = np.array([0.45, 0.35, 0.5])  # an obstacle; problem 1's target lies inside it


def pose_levels(target):
    pos, quat = target
    return [[task.cartesian_pose(("iiwa7", TCP), lambda t: pos, lambda t: quat)]]


def _targets():
    rng = np.random.default_rng(4)
    q_ok = rng.uniform(0.6 * ROBOT.q_min, 0.6 * ROBOT.q_max)
    p0, r0 = kin.frame_pose(ROBOT, q_ok, TCP)
    return (jnp.stack([p0, jnp.asarray(BALL)]), jnp.stack([r0, r0]))


@functools.cache
def pose_search():
    scene = kin.Scene(SYSTEM, (kin.Obstacle("ball", "sphere", (0.08,), pos=tuple(BALL)),))
    ap = search.Approach(SYSTEM, pose_levels, iters=150, gain=1.0, scene=scene)
    starts = search.starts(SYSTEM, 2 * 24, jax.random.key(1)).reshape(2, 24, -1)
    params = _targets()
    return ap, starts, params, ap(starts, params)


def test_valid_targets_satisfy_the_pose_to_tolerance_and_the_limits_exactly():
    ap, starts, (pos, quat), r = pose_search()
    assert r.q.shape == starts.shape and r.valid.shape == starts.shape[:2]
    assert np.asarray(r.valid[0]).sum() >= 3  # a reachable pose: several starts reach it
    for k in range(2):
        for i in np.flatnonzero(np.asarray(r.valid[k])):
            q = np.asarray(r.q[k, i])
            p, qu = kin.frame_pose(ROBOT, q, TCP)
            assert np.linalg.norm(np.asarray(p) - np.asarray(pos[k])) < 2 * TOL
            assert (
                min(
                    np.linalg.norm(np.asarray(qu) - np.asarray(quat[k])),
                    np.linalg.norm(np.asarray(qu) + np.asarray(quat[k])),
                )
                < 4 * TOL
            )
    assert np.all(np.asarray(r.q) >= ROBOT.q_min) and np.all(np.asarray(r.q) <= ROBOT.q_max)
    assert np.all(np.asarray(r.in_limits)) and np.all(np.asarray(r.limit_margin) >= 0)
    conv = np.asarray(r.converged)
    assert np.all(np.asarray(r.error)[conv] < TOL) and np.all(np.asarray(r.error)[~conv] >= TOL)
    assert np.all(np.asarray(r.iterations)[~conv] == 150) and np.all(np.asarray(r.iterations)[conv] <= 150)
    # manipulability √det(J Jᵀ) of the 6 pose rows, checked against numpy at one valid target
    i = int(np.flatnonzero(np.asarray(r.valid[0]))[0])
    J = np.asarray(task.linearise(SYSTEM, pose_levels((pos[0], quat[0]))[0], r.q[0, i], 0.0).J_c)
    assert float(r.manipulability[0, i]) == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-8)
    np.testing.assert_allclose(r.distance, np.linalg.norm(np.asarray(r.q) - kin.home(ROBOT), axis=-1), atol=1e-12)


def test_a_target_in_collision_is_never_valid():
    _, _, _, r = pose_search()
    conv1 = np.asarray(r.converged[1])
    assert conv1.any()  # the tip reaches the ball's centre …
    assert not np.asarray(r.valid[1]).any() and not np.asarray(r.collision_free[1])[conv1].any()  # … inside the ball
    assert np.all(np.asarray(r.min_distance[1])[conv1] < 0)
    assert np.all(np.asarray(r.min_distance[0])[np.asarray(r.valid[0])] > 0)


def test_the_batch_is_exact_a_permuted_batch_gives_the_permuted_answers():
    """(A single start equals its row of the batch: the subprocess of the sharding test checks it.)"""
    ap, starts, params, r = pose_search()
    perm = np.random.default_rng(0).permutation(starts.shape[1])
    swapped = jax.tree_util.tree_map(lambda x: x[::-1], params)
    r2 = ap(starts[::-1][:, perm], swapped)
    for a, b in zip(jax.tree_util.tree_leaves(r), jax.tree_util.tree_leaves(r2)):
        np.testing.assert_array_equal(np.asarray(a)[::-1][:, perm], np.asarray(b))


def test_starts_are_deterministic_for_a_key_inside_the_box_and_low_discrepancy():
    np.testing.assert_allclose(search.halton(4, 2), [[0.5, 1 / 3], [0.25, 2 / 3], [0.75, 1 / 9], [0.125, 4 / 9]])
    r = search.roberts(1000, 3)
    assert r.min() >= 0 and r.max() < 1
    lo, hi = search.joint_box(SYSTEM)
    for sampler in search.SAMPLERS:
        kw = dict(seed=kin.home(ROBOT)) if sampler == "gaussian" else {}
        a = np.asarray(search.starts(SYSTEM, 200, jax.random.key(3), sampler, **kw))
        b = np.asarray(search.starts(SYSTEM, 200, jax.random.key(3), sampler, **kw))
        c = np.asarray(search.starts(SYSTEM, 200, jax.random.key(4), sampler, **kw))
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c) and np.all(a >= lo) and np.all(a <= hi)
    # quasi-random starts cover the box more evenly than uniform ones (1-D bin counts of 2000 starts)
    spread = lambda x: np.std(np.histogram(x[:, 0], bins=20, range=(lo[0], hi[0]))[0])  # noqa: E731
    assert spread(np.asarray(search.starts(SYSTEM, 2000, jax.random.key(0), "halton"))) < spread(
        np.asarray(search.starts(SYSTEM, 2000, jax.random.key(0), "uniform"))
    )


def test_bad_input_is_rejected():
    ap, starts, params, _ = pose_search()
    with pytest.raises(ValueError, match="starts must have shape"):
        ap(starts[0], params)
    with pytest.raises(ValueError, match="leading size"):
        ap(starts, jax.tree_util.tree_map(lambda x: x[:1], params))
    with pytest.raises(ValueError, match="finite"):
        ap(starts.at[0, 0, 0].set(jnp.nan), params)
    with pytest.raises(ValueError, match="out of range"):
        search.Approach(SYSTEM, pose_levels, gain=2.0)
    with pytest.raises(ValueError, match="sampler"):
        search.starts(SYSTEM, 4, jax.random.key(0), "sobol")
    with pytest.raises(ValueError, match="seed"):
        search.starts(SYSTEM, 4, jax.random.key(0), "gaussian")


def _fake(q, valid, distance, margin=None):
    n = len(valid)
    z = np.zeros(n)
    return search.ApproachResult(
        q=np.asarray(q, float),
        start=np.asarray(q, float),
        converged=np.asarray(valid),
        error=z,
        iterations=z,
        in_limits=np.ones(n, bool),
        limit_margin=np.asarray(margin if margin is not None else z),
        manipulability=z,
        distance=np.asarray(distance, float),
        min_distance=z + 1,
        collision_free=np.ones(n, bool),
        valid=np.asarray(valid),
    )


def test_selection_ranks_valid_targets_counts_near_duplicates_once_and_retries_planning():
    q = [[0.0, 0.0], [0.005, 0.0], [1.0, 1.0], [0.5, 0.5], [2.0, 2.0]]
    r = _fake(q, [True, True, True, True, False], [0.3, 0.1, 0.5, 0.2, 0.0], margin=[0.1, 0.1, 0.4, 0.2, 0.9])
    np.testing.assert_array_equal(search.select(r, "distance", tol=0.01), [1, 3, 2])  # 0 duplicates 1; 4 invalid
    np.testing.assert_array_equal(search.select(r, "distance", tol=0.0), [1, 3, 0, 2])
    np.testing.assert_array_equal(search.select(r, "margin", tol=0.01, k=2), [2, 3])
    tried = []

    def plan(qc, target):
        tried.append(tuple(target))
        return None if len(tried) < 2 else ["path"]

    i, target, path = search.first_plannable(np.zeros(2), search.targets(r, tol=0.01), plan)
    assert i == 1 and tuple(target) == (0.5, 0.5) and path == ["path"] and len(tried) == 2
    assert search.first_plannable(np.zeros(2), search.targets(r), lambda a, b: None) is None
    with pytest.raises(ValueError, match="criterion"):
        search.select(r, "nearest")


def test_welding_approach_finds_configurations_on_the_seam_start_with_the_torch_tilted():
    """The welding t = 0 constraints (tip on the moving table's seam start, torch ≥ 60° from the
    plate; 4 of 8 DoF constrained): every valid target meets them and the limits."""
    sys_ = welding.system()
    levels, _, _ = welding.process_task(sys_)
    ap = search.Approach(sys_, levels, iters=150, gain=1.0, check_collision=False)
    r = ap(search.starts(sys_, 32, jax.random.key(2)))
    valid = np.asarray(r.valid)
    assert valid.sum() >= 4
    cons = [c for c in levels[0] if c.bound_on == "value"]
    for q in np.asarray(r.q)[valid]:
        e = np.asarray(task.evaluate(sys_, cons, q, 0.0))
        assert np.max(np.abs(e[:3])) < TOL and e[3] >= -TOL  # coincident rows, then the angle row
        assert np.all(q >= sys_.limits("q_min")) and np.all(q <= sys_.limits("q_max"))
    assert len(search.select(r, tol=1e-2)) >= 2  # distinct targets


SHARDED = textwrap.dedent("""
    import os, sys
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    from jcbp import kin, search, task
    robot = kin.load("iiwa7"); system = kin.System((robot,))
    p = np.array([0.4, 0.2, 0.6])
    levels = [[task.signed_distance(task.Point(np.zeros(3), poc=("iiwa7", robot.frame_names[-1])),
                                    task.Plane(p, [0.0, 0.0, 1.0]), 0.0, 0.0)]]
    ap = search.Approach(system, levels, iters=60, check_collision=False)
    s = search.starts(system, 10, jax.random.key(0))
    assert len(jax.devices()) == 4
    a, b = ap(s), ap(s, devices=jax.devices())
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert np.asarray(a.converged).sum() >= 5
    one = ap(s[3:4])  # a single start: the same answer as its row of the batch
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(one)):
        np.testing.assert_allclose(np.asarray(x)[3:4], np.asarray(y), rtol=1e-12, atol=1e-12)
    print("SHARDED-OK", len(b.q.sharding.device_set) if hasattr(b.q, "sharding") else 0)
""")


def test_sharded_search_equals_unsharded_on_four_cpu_devices_and_a_single_start_its_batch_row():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SHARDED], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "SHARDED-OK" in out.stdout
