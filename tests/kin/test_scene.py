"""kin.Scene: robots + obstacles in one MuJoCo model; distances against MuJoCo C, autodiff
Jacobians against finite differences, q ↔ qpos order, and bad input."""

from pathlib import Path

import jax
import mujoco
import numpy as np
import pytest

from jcbp import kin, task

from .helpers import random_configurations
from .test_system_dynamics import check_against_mujoco


def _scene():
    system = kin.System((kin.load("kr6r900"), kin.load("dkp400", base_pos=(1.0, 0.0, 0.0))))
    obstacles = (
        kin.Obstacle("cube", "box", (0.15, 0.15, 0.15), pos=(0.5, 0.4, 0.4), quat=(0.9, 0.1, 0.2, 0.3)),
        kin.Obstacle("ball", "sphere", (0.1,), pos=(0.4, -0.4, 0.6)),
        kin.Obstacle("post", "capsule", (0.05, 0.3), pos=(-0.5, 0.3, 0.3)),
        kin.Obstacle("floor", "plane", (2.0, 2.0), pos=(0.0, 0.0, -0.01)),
    )
    return kin.Scene(system, obstacles)


SCENE = _scene()
DIST = jax.jit(jax.vmap(lambda q: kin.scene_distances(SCENE, q)))


def _qs(n, seed):
    return np.concatenate(
        [random_configurations(r, n, seed=seed + i) for i, r in enumerate(SCENE.system.robots)], axis=1
    )


def test_scene_model_qpos_is_the_system_q_and_robots_stand_at_their_bases():
    m = SCENE.model
    assert m.nq == SCENE.system.dof
    d = mujoco.MjData(m)
    for q in _qs(3, 1):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for r, qr in zip(SCENE.system.robots, SCENE.system.split(q)):
            frame = r.frame_names[-1]
            p, _ = kin.frame_pose(r, qr, frame)
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{r.name}/{frame}")
            ref = (
                d.site_xpos[sid]
                if sid >= 0
                else d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{r.name}/{frame}")]
            )
            np.testing.assert_allclose(p, ref, atol=1e-12)


def test_scene_distances_match_mujoco_for_robot_obstacle_robot_robot_and_self_pairs():
    pairs, names = SCENE.pairs
    groups = {tuple(sorted((a.split("/")[0], b.split("/")[0]))) for a, b in names}
    assert {("kr6r900", "obstacle"), ("dkp400", "kr6r900"), ("kr6r900", "kr6r900")} <= groups, groups
    qs = _qs(2 * SCENE.system.dof, 5)  # the batch size of the finite differences below: one compile
    seen = check_against_mujoco(SCENE, qs, np.asarray(DIST(qs)))
    assert {("mjx", "sep"), ("box", "sep"), ("box", "pen")} <= seen, seen


def test_collision_constraint_rows_are_scene_distances_with_jacobians_equal_to_central_differences():
    c = task.collision(SCENE, d_min=0.03)
    assert c.kind == task.INEQUALITY and c.dim == len(SCENE.pairs[0]) and np.all(c.lower == 0.03)
    q = _qs(1, 9)[0]
    lin = task.linearise(SCENE.system, [c], q, 0.0)
    h, E = 1e-6, np.eye(len(q))
    D = np.asarray(DIST(np.concatenate([q + h * E, q - h * E])))
    np.testing.assert_allclose(lin.e, np.asarray(DIST(np.tile(q, (len(D), 1))))[0], atol=1e-12)
    fd = ((D[: len(q)] - D[len(q) :]) / (2 * h)).T
    live = np.array(SCENE.pair_kinds) != "contact-only"
    np.testing.assert_allclose(np.asarray(lin.J_c)[live], fd[live], atol=1e-6)


def test_primitive_box_distance_is_exact_on_hand_cases():
    I, c, h = np.eye(3), np.zeros(3), np.array([0.1, 0.2, 0.3])
    seg = lambda a, b, r: float(kin.primitive_box_distance(np.asarray(a, float), np.asarray(b, float), r, c, I, h))  # noqa: E731
    assert seg([0.5, 0, 0], [0.5, 0, 0], 0.1) == pytest.approx(0.3, abs=1e-12)  # sphere beside a face
    assert seg([0.4, 0.5, 0], [0.4, 0.5, 0], 0.0) == pytest.approx(np.hypot(0.3, 0.3), abs=1e-12)  # off an edge
    assert seg([-1, 0.7, 0], [1, 0.7, 0], 0.1) == pytest.approx(0.4, abs=1e-9)  # segment passing a face
    assert seg([0, 0, 0], [0, 0, 0], 0.0) == pytest.approx(-0.1, abs=1e-12)  # centre: depth to nearest face


def test_bad_scenes_are_rejected():
    with pytest.raises(ValueError, match="type must be one of"):
        kin.Obstacle("x", "cone", (0.1,))
    with pytest.raises(ValueError, match="positive finite"):
        kin.Obstacle("x", "box", (0.1, 0.2))
    with pytest.raises(ValueError, match="positive finite"):
        kin.Obstacle("x", "sphere", (np.nan,))
    with pytest.raises(ValueError, match="quat"):
        kin.Obstacle("x", "sphere", (0.1,), quat=(0, 0, 0, 0))
    with pytest.raises(ValueError, match="unique"):
        kin.Scene(SCENE.system, (kin.Obstacle("a", "sphere", (0.1,)), kin.Obstacle("a", "sphere", (0.2,))))
    with pytest.raises(ValueError, match="must have shape"):
        kin.scene_distances(SCENE, np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        task.collision(SCENE, d_min=np.nan)


@pytest.mark.slow
def test_the_static_contact_layout_equals_the_one_mjx_collision_produces():
    """scene.py reads MJX's contact slots from its static grouping (fast); running MJX's collision
    gives the same slots (here on a small scene, incl. plane, sphere, capsule and box geoms). Slow
    (op-by-op MJX, ~1 min); a wrong layout would also fail the MuJoCo C comparisons above."""
    from jcbp.kin import scene as sc

    small = kin.Scene(
        kin.System((kin.load("dkp400"),)),
        (
            kin.Obstacle("b", "box", (0.1, 0.1, 0.1), pos=(0.5, 0, 0.3)),
            kin.Obstacle("s", "sphere", (0.1,), pos=(0, 0.6, 0.4)),
            kin.Obstacle("f", "plane", (1.0, 1.0), pos=(0, 0, -0.05)),
        ),
    )
    static = sc._static_contact_geoms(sc._compile(small._key, kin.dynamics.DISTANCE_MARGIN))
    assert static is not None and len(static) > 0
    np.testing.assert_array_equal(static, sc._traced_contact_geoms(small._key))


THREE_LINK = Path(__file__).resolve().parents[2] / "examples" / "own_robot" / "three_link.urdf"


def test_urdf_geoms_get_stable_names_and_the_root_link_is_excluded_against_its_child():
    """Unnamed URDF collision elements are named <robot>/<body>/<k>; the root link (welded to the
    world, which MuJoCo's parent filter skips) does not collide with link1, but still with link2."""
    robot = kin.from_file(THREE_LINK)
    scene = kin.Scene(
        kin.System((robot,)),
        (kin.Obstacle("ball", "sphere", (0.05,), pos=(0.5, 0.0, 0.3)),),
        allow=(("three_link/link3/0", "obstacle/ball"),),
    )
    names = {n for pair in scene.pairs[1] for n in pair}
    assert {"three_link/base_link/0", "three_link/link1/0", "three_link/link2/0", "obstacle/ball"} <= names
    pairs = {tuple(sorted(p)) for p in scene.pairs[1]}
    assert ("three_link/base_link/0", "three_link/link1/0") not in pairs
    assert ("three_link/base_link/0", "three_link/link2/0") in pairs
    assert ("obstacle/ball", "three_link/link3/0") not in pairs  # allowed by its stable name
    assert kin.collision_pairs(robot)[1] == [
        ("three_link/base_link/0", "three_link/link2/0"),
        ("three_link/base_link/0", "three_link/link3/0"),
        ("three_link/link1/0", "three_link/link3/0"),
    ]
