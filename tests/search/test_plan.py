"""Joint-space planning with OMPL (jcbp.search.planning): validity in MuJoCo C equals scene_distances,
planned paths are collision-free, inside the limits and reproducible, failures are None or clear
errors, and the time parameterisation keeps every joint within its limits."""

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("ompl")

from jcbp import kin  # noqa: E402
from jcbp.search import planning as P  # noqa: E402

DIST_TOL = 1e-6  # [m] MJX vs MuJoCo C distances; configurations this close to d_safe are not compared
LIMIT_TOL = 1e-9  # relative slack on finite-difference velocities and accelerations
RESOLUTION = 0.01  # [rad] checking resolution
BATCH = 256  # scene_distances is compiled once for this batch size

IIWA = kin.load("iiwa7")
SCENE = kin.Scene(
    kin.System((IIWA,)),
    (
        kin.Obstacle("ball", "sphere", (0.12,), pos=(0.5, 0.0, 0.6)),
        kin.Obstacle("pole", "capsule", (0.06, 0.25), pos=(-0.45, 0.0, 0.35)),
    ),
)
HOME = np.asarray(kin.home(IIWA))
Q_START = HOME + np.array([-1.2, 0, 0, 0, 0, 0, 0])  # the arm turned to the right of the ball …
Q_GOAL = HOME + np.array([1.2, 0, 0, 0, 0, 0, 0])  # … and to its left; halfway it passes through it
Q_MIN, Q_MAX = SCENE.system.limits("q_min"), SCENE.system.limits("q_max")
QD_MAX, QDD_MAX = SCENE.system.limits("qd_max"), SCENE.system.limits("qdd_max")

_batched = jax.jit(jax.vmap(lambda q: kin.scene_distances(SCENE, q)))


def scene_distances(q):
    """kin.scene_distances of SCENE for q (N, dof) → (N, P), in batches of BATCH (one compilation)."""
    q = np.atleast_2d(q)
    out = []
    for i in range(0, len(q), BATCH):
        chunk = q[i : i + BATCH]
        pad = np.concatenate([chunk, np.repeat(chunk[-1:], BATCH - len(chunk), axis=0)])
        out.append(np.asarray(_batched(pad))[: len(chunk)])
    return np.concatenate(out)


@pytest.fixture(scope="module")
def path():
    return P.plan(SCENE, Q_START, Q_GOAL, seed=0, d_safe=0.01, resolution=RESOLUTION)


def test_pairs_from_mujoco_c_are_the_scene_pairs():
    pairs, names = P._pairs(SCENE)
    np.testing.assert_array_equal(pairs, SCENE.pairs[0])
    assert names == list(SCENE.pairs[1])


def _validity_matches(scene, q, d_min, at_least):
    """collision_free(q, d_safe) == (d_min > d_safe) away from the threshold, for d_safe 0 and 3 cm,
    with both outcomes occurring at least `at_least` times."""
    for d_safe in (0.0, 0.03):
        valid = P.collision_free(scene, q, d_safe)
        far = np.abs(d_min - d_safe) > DIST_TOL
        assert valid.sum() >= at_least and (~valid).sum() >= at_least  # both outcomes occur
        np.testing.assert_array_equal(valid[far], d_min[far] > d_safe)


def test_validity_in_mujoco_c_equals_scene_distances_above_d_safe():
    assert "contact-only" not in SCENE.pair_kinds  # every pair's scene_distances value is exact
    q = np.random.default_rng(0).uniform(Q_MIN, Q_MAX, (2 * BATCH, SCENE.system.dof))
    d_min = scene_distances(q).min(axis=1)
    _validity_matches(SCENE, q, d_min, at_least=50)


def test_straight_line_collides_so_the_planning_test_is_not_vacuous():
    assert P.collision_free(SCENE, np.stack([Q_START, Q_GOAL]), 0.01).all()
    assert P.check_path(SCENE, np.stack([Q_START, Q_GOAL]), RESOLUTION) < -0.05


def test_rrtconnect_path_is_collision_free_within_limits_from_start_to_goal(path):
    assert path is not None and path.planner == "rrtconnect"
    np.testing.assert_array_equal(path.q[0], Q_START)
    np.testing.assert_array_equal(path.q[-1], Q_GOAL)
    assert np.all(path.q >= Q_MIN) and np.all(path.q <= Q_MAX)
    assert P.check_path(SCENE, path.q, RESOLUTION / 2) > 0.01  # MuJoCo C, densely
    dense = P.densify(path.q, RESOLUTION)
    few = dense[np.linspace(0, len(dense) - 1, 40).astype(int)]
    assert scene_distances(few).min() > 0.01 - DIST_TOL  # MJX, a few samples


def test_time_parameterisation_respects_robot_limits_and_reaches_goal(path):
    dt = 0.01
    tr = P.time_parameterise(path, dt=dt)
    np.testing.assert_allclose(np.diff(tr.t), dt)
    np.testing.assert_array_equal(tr.q[0], Q_START)
    np.testing.assert_array_equal(tr.q[-1], Q_GOAL)
    np.testing.assert_array_equal(tr.qd[-1], 0.0)
    fd_v = np.diff(tr.q, axis=0) / dt
    fd_a = np.diff(tr.q, 2, axis=0) / dt**2
    assert np.all(np.abs(fd_v) <= QD_MAX * (1 + LIMIT_TOL))
    assert np.all(np.abs(fd_a) <= QDD_MAX * (1 + LIMIT_TOL))
    assert np.all(np.abs(tr.qd) <= QD_MAX * (1 + LIMIT_TOL))
    assert np.all(np.abs(tr.qdd) <= QDD_MAX * (1 + LIMIT_TOL))
    assert np.max(np.abs(fd_v) / QD_MAX) > 0.9  # some joint moves at nearly full speed: not just slow
    # the samples lie on the planned (checked) segments
    assert P.check_path(SCENE, tr.q, RESOLUTION) > 0.01


@settings(max_examples=40, deadline=None)
@given(
    st.integers(2, 6),
    st.integers(1, 4),
    st.floats(0.05, 3.0),
    st.floats(0.2, 20.0),
    st.integers(0, 2**31),
    st.sampled_from([0.004, 0.01, 0.05]),
)
def test_time_parameterisation_stays_within_limits_for_trapezoids_and_triangles(k, dof, v, a, seed, dt):
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(0, 0.5, (k, dof)) * (rng.random((k, dof)) < 0.8), axis=0)
    qd_max = v * rng.uniform(0.5, 1.5, dof)
    qdd_max = a * rng.uniform(0.5, 1.5, dof)
    tr = P.time_parameterise(q, qd_max, qdd_max, dt)
    np.testing.assert_array_equal(tr.q[0], q[0])
    np.testing.assert_array_equal(tr.q[-1], q[-1])
    assert np.all(np.abs(np.diff(tr.q, axis=0)) / dt <= qd_max * (1 + LIMIT_TOL) + 1e-12)
    assert np.all(np.abs(np.diff(tr.q, 2, axis=0)) / dt**2 <= qdd_max * (1 + LIMIT_TOL) + 1e-9)
    for w in q:  # every waypoint is a sample, reached at rest
        j = np.argmin(np.max(np.abs(tr.q - w), axis=1))
        np.testing.assert_allclose(tr.q[j], w, atol=1e-12)
        np.testing.assert_array_equal(tr.qd[j], 0.0)


def test_time_parameterisation_gives_unlimited_joints_the_documented_defaults():
    tr = P.time_parameterise(np.array([[0.0], [10.0]]), dt=0.001)  # long enough to cruise
    assert np.max(tr.qd) == pytest.approx(P.DEFAULT_QD_MAX)
    assert np.max(tr.qdd) == pytest.approx(P.DEFAULT_QDD_MAX)
    tr = P.time_parameterise(np.array([[1.0, 2.0], [1.0, 2.0]]))
    assert tr.t.shape == (1,)  # start = goal: one sample at rest


def test_invalid_start_or_goal_raises_naming_which_and_the_distance():
    with pytest.raises(ValueError, match=r"start configuration is not collision-free: minimum distance -0\.\d+ m"):
        P.plan(SCENE, HOME, Q_GOAL)  # at home the forearm is in the ball
    with pytest.raises(ValueError, match=r"goal configuration is not collision-free: .*obstacle/ball"):
        P.plan(SCENE, Q_START, HOME)
    with pytest.raises(ValueError, match=r"start configuration .* ≤ d_safe = 0\.2 m"):
        P.plan(SCENE, Q_START, Q_GOAL, d_safe=0.2)  # links 2 and 4 are 5.5 cm apart at any q
    with pytest.raises(ValueError, match=r"goal: joint iiwa7/\S+ \(q\[1\] = 2\.5\) lies outside"):
        P.plan(SCENE, Q_START, np.r_[Q_GOAL[0], 2.5, Q_GOAL[2:]])
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        P.plan(SCENE, Q_START[:6], Q_GOAL)


def cage_scene():
    """An omnibase (planar x, y, θ; its chassis a box (0.45, 0.32, 0.17) m at z = 0.23 m) with a
    closed ring of capsules around the chassis pose at (0, 0.75, 0), and a crate beside the start."""
    base = kin.load("omnibase")
    r, gap, cx, cy, z = 0.02, 0.02, 0.0, 0.75, 0.23
    hx, hy = 0.45 + gap + r, 0.32 + gap + r
    along_x, along_y = (0.7071068, 0.0, 0.7071068, 0.0), (0.7071068, 0.7071068, 0.0, 0.0)
    ring = (
        kin.Obstacle("south", "capsule", (r, hx), pos=(cx, cy - hy, z), quat=along_x),
        kin.Obstacle("north", "capsule", (r, hx), pos=(cx, cy + hy, z), quat=along_x),
        kin.Obstacle("west", "capsule", (r, hy), pos=(cx - hx, cy, z), quat=along_y),
        kin.Obstacle("east", "capsule", (r, hy), pos=(cx + hx, cy, z), quat=along_y),
        kin.Obstacle("crate", "box", (0.2, 0.1, 0.1), pos=(0.0, -0.55, z)),
    )
    return kin.Scene(kin.System((base,)), ring), np.zeros(3), np.array([cx, cy, 0.0])


def test_validity_in_mujoco_c_is_exact_for_box_pairs_too():
    cage, _, _ = cage_scene()
    # near the start, between the crate (box–box) and the ring's south wall (box–capsule)
    q = np.random.default_rng(1).uniform((-0.1, -0.1, -0.5), (0.15, 0.1, 0.5), (400, 3))
    d_min = np.array([P.check_path(cage, x[None]) for x in q])  # mj_geomDistance: box–box pairs exact
    _validity_matches(cage, q, d_min, at_least=20)


def test_enclosed_goal_or_tiny_time_limit_gives_none():
    cage, start, goal = cage_scene()
    assert P.collision_free(cage, np.stack([start, goal])).all()
    assert P.plan(cage, start, goal, time_limit=0.3, seed=0) is None
    assert P.plan(SCENE, Q_START, Q_GOAL, time_limit=1e-6, seed=0) is None


def test_aitstar_runs_where_the_bindings_have_it_and_names_bitstar_otherwise():
    from ompl import geometric as og

    if hasattr(og, "AITstar"):
        assert P.plan(SCENE, Q_START, Q_GOAL, planner="aitstar", time_limit=0.5, seed=0) is not None
    else:
        with pytest.raises(ValueError, match=r"no og\.AITstar.*'bitstar' \(BIT\*\)"):
            P.plan(SCENE, Q_START, Q_GOAL, planner="aitstar")
    with pytest.raises(ValueError, match="planner must be one of"):
        P.plan(SCENE, Q_START, Q_GOAL, planner="rrt")


def test_bitstar_refines_until_the_time_limit_and_stays_collision_free():
    p = P.plan(SCENE, Q_START, Q_GOAL, planner="bitstar", time_limit=0.5, seed=0, d_safe=0.01)
    assert p is not None and p.planning_time >= 0.45
    assert P.check_path(SCENE, p.q, RESOLUTION) > 0.01


def test_same_seed_gives_same_path_and_another_seed_another(path):
    again = P.plan(SCENE, Q_START, Q_GOAL, seed=0, d_safe=0.01, resolution=RESOLUTION)
    other = P.plan(SCENE, Q_START, Q_GOAL, seed=1, d_safe=0.01, resolution=RESOLUTION)
    np.testing.assert_array_equal(again.q, path.q)
    assert other.q.shape != path.q.shape or not np.array_equal(other.q, path.q)
