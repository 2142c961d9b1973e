"""Quaternion utilities and the orientation error of (4.55)."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from jcbp import kin

unit_quats = (
    st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4)
    .filter(lambda v: np.linalg.norm(v) > 1e-3)
    .map(lambda v: np.asarray(v) / np.linalg.norm(v))
)


@settings(max_examples=200, deadline=None)
@given(unit_quats)
def test_mat_to_quat_inverts_quat_to_mat_with_positive_eta(q):
    back = np.asarray(kin.mat_to_quat(kin.quat_to_mat(q)))
    ref = q if q[0] >= 0 else -q
    if abs(q[0]) < 1e-12:  # η = 0: both signs are valid representatives
        ref = ref * np.sign(ref @ back)
    np.testing.assert_allclose(back, ref, atol=1e-12)


def test_mat_to_quat_near_half_turn_is_accurate():
    """Rotations by ≈ π (trace ≈ −1) are the singular case of the trace formula."""
    for axis in np.eye(3):
        for angle in (np.pi, np.pi - 1e-9, np.pi - 1e-5):
            q = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
            np.testing.assert_allclose(kin.mat_to_quat(kin.quat_to_mat(q)), q, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(unit_quats, unit_quats)
def test_orientation_error_does_not_depend_on_quaternion_sign(q, qd):
    e1 = kin.orientation_error(q, qd)
    e2 = kin.orientation_error(-q, qd)
    np.testing.assert_allclose(e1, e2, atol=1e-14)
    assert np.all(np.isfinite(e1))


def test_pose_error_sign_makes_clik_converge_and_printed_455_diverges():
    """Paper check: (4.55) as printed gives e_o pointing from actual to desired, opposite to its
    position row. With q̇ = J#(v_d − γ e) (4.57) on iiwa7, our pose_error (−e_o) converges in
    orientation, the literal (4.55) makes the orientation error grow."""
    robot = kin.load("iiwa7")
    q0 = np.array([0.3, 0.6, -0.2, -1.2, 0.4, 0.8, 0.1])
    qd_target = q0 + np.array([0.1, -0.1, 0.15, 0.1, -0.2, 0.1, 0.3])
    p_d, quat_d = kin.frame_pose(robot, qd_target, "flange")
    gamma, T = 20.0, 1e-3

    def step(sign):
        def f(q, _):
            p, quat, J = kin.pose_and_jacobian(robot, q, "flange")
            e = jnp.concatenate([p - p_d, sign * kin.orientation_error(quat, quat_d)])
            return q + T * jnp.linalg.pinv(J) @ (-gamma * e), jnp.linalg.norm(kin.orientation_error(quat, quat_d))

        return f

    _, err_ours = jax.lax.scan(step(-1.0), jnp.asarray(q0), None, length=1000)
    _, err_literal = jax.lax.scan(step(+1.0), jnp.asarray(q0), None, length=1000)
    assert err_ours[-1] < 1e-3 * err_ours[0]
    assert err_literal[-1] > err_literal[0]
