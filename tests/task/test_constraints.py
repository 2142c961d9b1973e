"""Constraint Jacobians and time derivatives against finite differences and analytic oracles."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import cases, kin, task

H_Q = 1e-6  # central-difference step in q [rad | m]
H_T = 1e-5  # central-difference step in t [s]
TOL_FD = 1e-7


def _iiwa_system():
    return kin.System((kin.load("iiwa7"),))


def _welding_system():
    table = kin.load("dkp400", base_pos=[1.1, 0.0, 0.0])
    agilus = kin.load("kr6r900", base_pos=[0.0, 0.0, 0.3])
    return kin.System((agilus, table))


def _circle(t):
    return jnp.array([0.5 + 0.1 * jnp.cos(t), 0.1 * jnp.sin(t), 0.6 + 0.05 * t])


def _cases():
    iiwa = _iiwa_system()
    tcp = task.Point([0.0, 0.0, 0.0], poc=("iiwa7", "tcp"))
    beam = task.Line([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], poc=("iiwa7", "flange"))
    moving = task.Point(np.zeros(3), motion=_circle)
    plane = task.Plane([0.4, 0.0, 0.3], [0.2, 0.1, 1.0])
    yield (
        "iiwa7",
        iiwa,
        [
            task.coincident(tcp, moving),
            task.point_on_line(moving, beam),
            task.signed_distance(tcp, plane, 0.0, 0.5),
            task.signed_distance(tcp, plane, 0.1, 0.1),
            task.inside_sphere(
                tcp, task.Sphere(np.zeros(3), 0.1, motion=_circle), radius=lambda t: 0.1 + 0.05 * jnp.sin(t)
            ),
            task.angle_line_plane(beam, plane, np.pi / 3),
            task.cartesian_pose(
                ("iiwa7", "flange"),
                lambda t: jnp.array([0.5, 0.0, 0.5 + 0.1 * t]),
                lambda t: jnp.array([jnp.cos(0.3 * t), jnp.sin(0.3 * t), 0.0, 0.0]),
            ),
            task.joint_target(iiwa, "iiwa7", lambda t: jnp.sin(t) * jnp.ones(7)),
            task.link_position(("iiwa7", "elbow"), [0, 1, 0], -0.5, 0.5),
        ],
    )
    drill = task.Cylinder([0, 0, 0.02], [0, 0, 1], radius=0.005, height=0.04, poc=("iiwa7", "flange"))
    edge = task.Segment([0.5, -0.01, 0.3], [0.5, 0.01, 0.3])
    surface = task.Plane([0.5, 0.0, 0.3], [1.0, 0.0, 0.0])
    yield (
        "deburring",
        iiwa,
        [
            *task.tangent(drill, surface, edge),
            task.parallel(
                beam, task.Segment(np.zeros(3), np.ones(3), motion=lambda t: (jnp.zeros(3), jnp.array([1.0, t, 0.5])))
            ),
            task.link_velocity(("iiwa7", "elbow"), [0, 1, 0], 0.35),
            task.joint_velocity_limits(iiwa, "iiwa7"),
        ],
    )
    weld = _welding_system()
    torch_axis = task.Line([0, 0, 0], [0, 0, 1], poc=("kr6r900", "tcp"))
    seam_plane = task.Plane([0, 0, 0], [0, 0, 1], poc=("dkp400", "table_centre"))
    seam_point = task.Point(np.zeros(3), poc=("dkp400", "table_centre"))
    yield (
        "welding",
        weld,
        [
            task.coincident(task.Point([0, 0, 0], poc=("kr6r900", "tcp")), seam_point),
            task.angle_line_plane(torch_axis, seam_plane, np.pi / 3),
            task.joint_position_limits(weld, "dkp400"),
        ],
    )
    agilus = kin.System((kin.load("kr6r900"),))
    laser = task.Line([0, 0, 0], [0, 0, 1], poc=("kr6r900", "tcp"))
    yield (
        "kr6r900",
        agilus,
        [
            task.point_on_line(task.Point([0.6, 0.1, 0.2]), laser),
            task.coincident_frames(
                task.Frame([0.0, 0.0, 0.05], [0.9, 0.1, -0.2, 0.3], poc=("kr6r900", "flange")),
                task.Frame(
                    np.zeros(3),
                    np.array([1.0, 0, 0, 0]),
                    motion=lambda t: (_circle(t), jnp.array([jnp.cos(t), 0.0, jnp.sin(t), 0.0])),
                ),
            ),
            task.link_velocity(("kr6r900", "elbow"), [1, 0, 0], 0.5, -0.5),
            task.joint_acceleration_limits(agilus, "kr6r900"),
        ],
    )
    multi = cases.equal_distances.system()  # 3.4.1-B: 17 + 2 + 6 DoF
    yield (
        "3.4.1-B",
        multi,
        [
            *cases.equal_distances.constraints(multi),
            task.coincident_frames(
                task.Frame(np.zeros(3), [1.0, 0, 0, 0], poc=("mobile_dual_iiwa", "left_tcp")),
                task.Frame([0.0, 0.1, 0.0], [0.0, 1.0, 0, 0], poc=("kr6r900", "tcp")),
            ),
            task.joint_target(multi, "mobile_dual_iiwa", lambda t: jnp.full(17, jnp.sin(t))),
        ],
    )
    dual = kin.System((kin.load("mobile_dual_iiwa"), kin.load("dkp400", base_pos=[1.5, 0, 0]).renamed("table")))
    centre = task.Point(np.zeros(3), poc=("table", "table_centre"))
    yield (
        "mobile_dual",
        dual,
        [
            task.equal_distances(
                [
                    task.Point(np.zeros(3), poc=("mobile_dual_iiwa", "left_tcp")),
                    task.Point(np.zeros(3), poc=("mobile_dual_iiwa", "right_tcp")),
                ],
                centre,
            ),
            task.link_position(("mobile_dual_iiwa", "left_elbow"), [0, 1, 0], 0.6, 0.85),
        ],
    )


CASES = list(_cases())


BUILT_INS = {
    "coincident",
    "point_on_line",
    "signed_distance",
    "point_on_plane",
    "inside_sphere",
    "angle_line_plane",
    "equal_distances",
    "cartesian_pose",
    "coincident_frames",
    "joint_target",
    "joint_position_limits",
    "joint_velocity_limits",
    "joint_acceleration_limits",
    "link_velocity",
    "link_position",
    "parallel",
    "tangent_eq",
    "tangent_iq",
    "self_collision",
    "collision",
}


def test_the_finite_difference_cases_cover_every_built_in_constraint():
    covered = {c.name for _, _, cons in CASES for c in cons} | {
        "self_collision",
        "collision",
    }  # own tests (collision: tests/kin/test_scene.py)
    assert BUILT_INS <= covered, BUILT_INS - covered
    systems = {label: sys_.dof for label, sys_, _ in CASES}
    assert {"iiwa7": 7, "kr6r900": 6, "welding": 8, "3.4.1-B": 25}.items() <= systems.items()


@pytest.mark.parametrize("label,system,constraints", CASES, ids=[c[0] for c in CASES])
def test_constraint_jacobian_and_time_derivative_equal_finite_differences(label, system, constraints):
    rng = np.random.default_rng(3)
    lo = np.concatenate([r.q_min for r in system.robots])
    hi = np.concatenate([r.q_max for r in system.robots])
    lin_fn = jax.jit(lambda q, t: task.linearise(system, constraints, q, t))
    ev = jax.jit(lambda q, t: task.evaluate(system, constraints, q, t))
    for _ in range(2):
        q = rng.uniform(0.8 * lo, 0.8 * hi)
        t = 0.7
        lin = lin_fn(q, t)
        np.testing.assert_allclose(lin.e, ev(q, t), atol=1e-14)
        fd = np.stack([(ev(q + H_Q * e, t) - ev(q - H_Q * e, t)) / (2 * H_Q) for e in np.eye(system.dof)], axis=1)
        np.testing.assert_allclose(lin.J_c, fd, atol=TOL_FD)
        np.testing.assert_allclose(lin.J_c, jax.jacfwd(ev)(jnp.asarray(q), t), atol=1e-11)
        et_fd = (ev(q, t + H_T) - ev(q, t - H_T)) / (2 * H_T)
        np.testing.assert_allclose(lin.e_t, et_fd, atol=1e-7)


def test_second_order_terms_give_the_second_derivative_along_a_motion():
    """ë = J_c q̈ + J̇_c q̇ + ė_t along q(τ) = q + τ q̇ (q̈ = 0), checked against d²e/dτ²."""
    label, system, constraints = CASES[0]
    q = np.linspace(-0.5, 0.6, 7)
    qd = np.linspace(0.3, -0.4, 7)
    t = 0.4
    jdot_qd, et_dot, _ = task.second_order(system, constraints, q, qd, t)
    path = lambda tau: task.evaluate(system, constraints, q + tau * qd, t + tau)
    ref = jax.jacfwd(jax.jacfwd(path))(0.0)
    np.testing.assert_allclose(jdot_qd + et_dot, ref, atol=1e-9)


def test_self_collision_rows_are_mjx_distances_with_autodiff_jacobians():
    system = _iiwa_system()
    c = task.self_collision(system, "iiwa7", d_min=0.02)
    q = np.linspace(-0.6, 0.8, 7)
    lin = task.linearise(system, [c], q, 0.0)
    np.testing.assert_allclose(lin.e, kin.collision_distances(system.robots[0], q), atol=1e-15)
    ev = jax.jit(lambda x: task.evaluate(system, [c], x, 0.0))
    fd = np.stack([(ev(q + H_Q * e) - ev(q - H_Q * e)) / (2 * H_Q) for e in np.eye(7)], axis=1)
    np.testing.assert_allclose(lin.J_c, fd, atol=TOL_FD)
    assert (
        c.kind == task.INEQUALITY and np.all(c.lower == 0.02) and c.dim == len(kin.collision_pairs(system.robots[0])[0])
    )


def test_sphere_distance_matches_the_analytic_jacobian_341():
    """(3.41): J_c = (P − P_d)ᵀ/‖P − P_d‖ J_v and e_t = −(P − P_d)ᵀ Ṗ_d/‖P − P_d‖ − ḋ_d."""
    system = _iiwa_system()
    robot = system.robots[0]
    c = task.inside_sphere(
        task.Point(np.zeros(3), poc=("iiwa7", "tcp")),
        task.Sphere(np.zeros(3), 0.1, motion=_circle),
        radius=lambda t: 0.1 + 0.05 * jnp.sin(t),
    )
    q, t = np.linspace(-0.3, 0.9, 7), 0.5
    lin = task.linearise(system, [c], q, t)
    P, _ = kin.frame_pose(robot, q, "tcp")
    d = np.asarray(P - _circle(t))
    u = d / np.linalg.norm(d)
    Pd_dot = np.asarray(jax.jacfwd(_circle)(t))
    np.testing.assert_allclose(lin.J_c[0], u @ kin.jacobian(robot, q, "tcp")[:3], atol=1e-12)
    np.testing.assert_allclose(lin.e_t[0], -u @ Pd_dot - 0.05 * np.cos(t), atol=1e-12)


def test_multi_robot_equal_distances_match_the_analytic_terms_of_341b():
    """3.4.1-B: E_q2 = [1 0; 0 0; 0 0], E_p11 and E_p12 as printed after Fig. 3.8, and e_t.

    Two of the printed expressions do not hold as written:
    - E_p11's second row is printed as [x_p11 y_p11 z_p11]/‖P11 − P2‖; the derivative of
      ‖P11 − P2‖ is (P11 − P2)ᵀ/‖P11 − P2‖, which equals the printed row only when P2 is the world
      origin (likewise E_p12). Here P2 is not at the origin and the printed row is off.
    - e_t is printed as [q̇_{2,1,d}; 0; 0], but e1 = q_{2,1} − q_{2,1,d}(t) gives ∂e1/∂t = −q̇_{2,1,d}.
    """
    mod = cases.equal_distances
    system = mod.system()
    cons = mod.constraints(system)
    rng = np.random.default_rng(7)
    lo = np.concatenate([r.q_min for r in system.robots])
    hi = np.concatenate([r.q_max for r in system.robots])
    q, t = rng.uniform(0.5 * lo, 0.5 * hi), 0.9
    lin = task.linearise(system, cons, q, t)
    i_table = system.slice("dkp400").start
    E_q = np.zeros((3, system.dof))
    E_q[0, i_table] = 1.0
    np.testing.assert_allclose(lin.E_q, E_q, atol=1e-15)
    P = {
        f: np.asarray(kin.system_frame_pose(system, q, r, f)[0])
        for r, f in [("mobile_dual_iiwa", "left_tcp"), ("mobile_dual_iiwa", "right_tcp"), ("dkp400", "table_centre")]
    }
    d11, d12 = P["left_tcp"] - P["table_centre"], P["right_tcp"] - P["table_centre"]
    Ep11 = np.zeros((3, 6))
    Ep11[1, :3] = d11 / np.linalg.norm(d11)
    Ep12 = np.zeros((3, 6))
    Ep12[1, :3], Ep12[2, :3] = -d12 / np.linalg.norm(d12), d12 / np.linalg.norm(d12)
    np.testing.assert_allclose(lin.E_p[:, 0:6], Ep11, atol=1e-12)  # PoCs in first-seen order: p11, p12, p3, p2
    np.testing.assert_allclose(lin.E_p[:, 6:12], Ep12, atol=1e-12)
    printed_row = P["left_tcp"] / np.linalg.norm(d11)
    assert np.linalg.norm(printed_row - Ep11[1, :3]) > 0.1
    qd_d = float(jax.grad(mod.table_joint_target)(t))
    np.testing.assert_allclose(lin.e_t, [-qd_d, 0.0, 0.0], atol=1e-12)
    assert abs(qd_d) > 0.5  # so the printed sign is measurably wrong
    np.testing.assert_allclose(lin.J_c, lin.E_q + lin.E_p @ lin.J, atol=1e-15)


def test_frame_on_a_poc_composes_offset_and_rotation_and_rejects_bad_quaternions():
    system = _iiwa_system()
    robot = system.robots[0]
    q = np.linspace(-0.4, 0.7, 7)
    local_pos, local_quat = (
        np.array([0.01, -0.02, 0.1]),
        np.array([0.8, 0.2, -0.3, 0.1]) / np.linalg.norm([0.8, 0.2, -0.3, 0.1]),
    )
    pos, quat = kin.frame_pose(robot, q, "flange")
    R = np.asarray(kin.quat_to_mat(quat))
    want_pos = np.asarray(pos) + R @ local_pos
    want_R = R @ np.asarray(kin.quat_to_mat(local_quat))
    f = task.Frame(local_pos, local_quat, poc=("iiwa7", "flange"))
    got_pos, got_quat = task.resolve(f, {("iiwa7", "flange"): (pos, quat)}, 0.0)
    np.testing.assert_allclose(got_pos, want_pos, atol=1e-14)
    np.testing.assert_allclose(kin.quat_to_mat(got_quat), want_R, atol=1e-14)
    c = task.coincident_frames(f, task.Frame(want_pos, np.asarray(kin.mat_to_quat(want_R))))
    np.testing.assert_allclose(task.evaluate(system, [c], q, 0.0), 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="quaternion"):
        task.Frame(np.zeros(3), np.zeros(4))
    with pytest.raises(TypeError, match="Frame"):
        task.coincident_frames(task.Point(np.zeros(3)), f)


def test_cartesian_pose_gives_E_q_zero_and_E_p_identity_for_position_half_for_orientation():
    """3.3.2 claims J_c = J (E_p = I) for classic IK. With the error (4.55), E_p is I on the position
    rows but ½ I on the orientation rows at zero error (e_o is a half-angle), so J_c = diag(I, ½I) J there."""
    system = _iiwa_system()
    robot = system.robots[0]
    q = np.linspace(-0.4, 0.7, 7)
    pos, quat = kin.frame_pose(robot, q, "flange")
    c = task.cartesian_pose(("iiwa7", "flange"), lambda t: pos, lambda t: quat)
    lin = task.linearise(system, [c], q, 0.0)
    np.testing.assert_allclose(lin.E_q, 0.0, atol=1e-15)
    np.testing.assert_allclose(lin.E_p, np.diag([1, 1, 1, 0.5, 0.5, 0.5]), atol=1e-12)
    J = kin.jacobian(robot, q, "flange")
    np.testing.assert_allclose(lin.J_c[:3], J[:3], atol=1e-12)


def test_joint_target_gives_identity_constraint_jacobian():
    system = _welding_system()
    c = task.joint_target(system, "dkp400", lambda t: jnp.zeros(2))
    lin = task.linearise(system, [c], np.zeros(8), 0.0)
    np.testing.assert_allclose(lin.J_c, np.hstack([np.zeros((2, 6)), np.eye(2)]), atol=1e-15)


def test_velocity_bound_49_reduces_to_flacco_410_without_its_third_term():
    """(4.9) with e_t = 0, constant v̄, k = 1/T on e = −d (d the distance to the limit) is min(d/T, v̄),
    (4.10) with a_b → ∞."""
    T, v_max = 0.005, 2.0
    d = np.linspace(0.0, 0.05, 101)
    ours = task.velocity_upper_bound(-d, np.zeros_like(d), np.full_like(d, 1 / T), v_max)
    flacco = task.flacco_velocity_bound(d, T, v_max, a_brake=1e12)
    np.testing.assert_allclose(ours, flacco, atol=1e-12)


def test_acceleration_bound_416_reduces_to_flacco_2012_form():
    """(4.16) with e_t = 0, constant v̄ and d = 1/T: min((r̄_v − v)/T, ā)."""
    T, a_max = 0.001, 9.0
    v = np.linspace(-1.0, 1.0, 11)
    r_v = np.full_like(v, 0.5)
    ours = task.acceleration_upper_bound(v, r_v, np.zeros_like(v), np.full_like(v, 1 / T), a_max)
    np.testing.assert_allclose(ours, np.minimum((r_v - v) / T, a_max), atol=1e-12)


def test_bad_input_is_rejected_at_construction():
    p = task.Point(np.zeros(3))
    with pytest.raises(TypeError, match="Sphere"):
        task.coincident(p, task.Sphere(np.zeros(3), 0.1))
    with pytest.raises(ValueError, match="non-zero"):
        task.Line(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="lower"):
        task.signed_distance(p, task.Plane(np.zeros(3), [0, 0, 1]), 1.0, 0.0)
    system = _iiwa_system()
    c = task.coincident(task.Point(np.zeros(3), poc=("kr6r900", "tcp")), p)
    with pytest.raises(ValueError, match="kr6r900"):
        task.linearise(system, [c], np.zeros(7), 0.0)


def test_trapezoidal_profile_reaches_the_length_and_its_rates_are_derivatives():
    acc, vel, length = 0.5, 0.2, 0.24
    t_end = task.trapezoidal_duration(acc, vel, length)
    s, sd, sdd = task.trapezoidal(jnp.array([0.0, t_end, t_end + 1.0]), acc, vel, length)
    np.testing.assert_allclose(s, [0.0, length, length], atol=1e-12)
    ts = np.linspace(0.05, t_end - 0.05, 37)
    h = 1e-6
    fd = (task.trapezoidal(ts + h, acc, vel, length)[0] - task.trapezoidal(ts - h, acc, vel, length)[0]) / (2 * h)
    np.testing.assert_allclose(task.trapezoidal(ts, acc, vel, length)[1], fd, atol=1e-6)
    s, sd, sdd = task.sinusoidal(jnp.array([0.0, 1.0, 2.0]), 2.0)
    np.testing.assert_allclose(s, [0.0, 0.5, 1.0], atol=1e-12)


def test_bounds_on_velocity_need_an_inequality():
    with pytest.raises(ValueError, match="need kind 'inequality'"):
        task.Constraint(lambda poses, q, t: q, 7, kind=task.EQUALITY, bound_on="velocity")
    with pytest.raises(ValueError, match="bound_on"):
        task.Constraint(lambda poses, q, t: q, 7, kind=task.INEQUALITY, bound_on="jerk")
    with pytest.raises(TypeError, match="Sphere"):
        task.tangent(task.Cylinder(np.zeros(3), [0, 0, 1], 0.01, 0.1), task.Sphere(np.zeros(3), 1.0), None)
    with pytest.raises(ValueError, match="longer than the cylinder"):
        task.tangent(
            task.Cylinder(np.zeros(3), [0, 0, 1], 0.01, 0.1),
            task.Plane(np.zeros(3), [1, 0, 0]),
            task.Segment(np.zeros(3), [0, 0.2, 0]),
        )
    with pytest.raises(ValueError, match="zero length"):
        task.Segment(np.ones(3), np.ones(3))


def _check_path_derivatives(path, ts):
    h = 1e-6
    P, V, A = path(ts)
    Pp, Vp, _ = path(ts + h)
    Pm, Vm, _ = path(ts - h)
    np.testing.assert_allclose(V, (Pp - Pm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(A, (Vp - Vm) / (2 * h), atol=1e-4)


def test_star_path_of_fig_4_2_visits_eight_24cm_rays_and_its_rates_are_derivatives():
    centre = np.array([0.5, 0.0, 0.6])
    star = task.star_path(centre)
    assert star.duration == 12.0
    tips = np.asarray(star(jnp.arange(8) * 1.5 + 0.75)[0])
    np.testing.assert_allclose(np.linalg.norm(tips - centre, axis=1), 0.24, atol=1e-12)
    np.testing.assert_allclose(tips[:, 0], 0.5, atol=1e-12)  # in the YZ plane
    np.testing.assert_allclose(star(jnp.array([0.0, 1.5, 12.0]))[0], np.tile(centre, (3, 1)), atol=1e-12)
    ts = np.concatenate([np.linspace(0.01, 0.74, 9), np.linspace(0.76, 1.49, 9), np.linspace(3.01, 3.74, 5)])
    _check_path_derivatives(star, ts)


def test_circle_and_segment_paths_close_and_their_rates_are_derivatives():
    circle = task.circle_path([1.0496, -0.6635, 1.0690], 0.15, 8.0)
    P0, P1 = circle(jnp.array([0.0, 8.0]))[0]
    np.testing.assert_allclose(P0, P1, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(P0 - np.array([1.0496, -0.6635, 1.0690])), 0.15, atol=1e-12)
    _check_path_derivatives(circle, np.linspace(0.1, 7.9, 17))
    seg = task.segment_path([0, 0, 0], [0.3, 0.4, 0.0], acc=0.5, vel=0.2)
    np.testing.assert_allclose(seg(seg.duration)[0], [0.3, 0.4, 0.0], atol=1e-12)
    ts = np.linspace(0.05, seg.duration - 0.05, 11)
    ts = ts[np.min(np.abs(ts[:, None] - np.array([0.4, seg.duration - 0.4])), axis=1) > 1e-3]  # skip profile kinks
    _check_path_derivatives(seg, ts)
