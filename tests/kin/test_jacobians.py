"""Jacobians vs central finite differences and autodiff; T, T', T'' map quaternion rates correctly."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin

from .helpers import random_configurations

H_FD = 1e-6  # central-difference step [rad | m]
TOL_FD = 1e-8  # O(h²) truncation + rounding for h = 1e-6
TOL_AD = 1e-12

ROBOTS = ["iiwa7", "kr6r900", "panda", "dkp400", "omnibase", "mobile_dual_iiwa"]


def _fd_jacobian(robot, q, frame, point):
    """[dp/dq; ω columns] by central differences: ω_j = vee(dR/dq_j Rᵀ)."""
    R0, _ = kin.frame_transform(robot, q, frame)
    cols = []
    for j in range(robot.dof):
        e = np.zeros(robot.dof)
        e[j] = H_FD
        Rp, pp = kin.frame_transform(robot, q + e, frame)
        Rm, pm = kin.frame_transform(robot, q - e, frame)
        pp = pp + Rp @ point
        pm = pm + Rm @ point
        dR = (np.asarray(Rp) - np.asarray(Rm)) / (2 * H_FD)
        W = dR @ np.asarray(R0).T
        cols.append(np.concatenate([(pp - pm) / (2 * H_FD), [W[2, 1], W[0, 2], W[1, 0]]]))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobian_equals_finite_differences_and_autodiff(name):
    robot = kin.load(name)
    point = np.array([0.03, -0.02, 0.05])  # a point fixed on the frame [m]
    for q in random_configurations(robot, 3, seed=7):
        for frame in robot.frame_names[-3:]:
            J = np.asarray(kin.jacobian(robot, q, frame, point))
            np.testing.assert_allclose(J, _fd_jacobian(robot, q, frame, point), atol=TOL_FD)

            def pos(x):
                R, p = kin.frame_transform(robot, x, frame)
                return p + R @ point

            np.testing.assert_allclose(J[:3], jax.jacfwd(pos)(jnp.asarray(q)), atol=TOL_AD)


@pytest.mark.parametrize("name", ["iiwa7", "mobile_dual_iiwa"])
def test_analytic_jacobian_is_autodiff_of_pose(name):
    """J_a = ∂[p_p; p_o]/∂q (3.5) and J = T'' J_a (3.7)."""
    robot = kin.load(name)
    frame = robot.frame_names[-1]
    for q in random_configurations(robot, 3, seed=8):
        Ja = kin.analytic_jacobian(robot, q, frame)
        ad = jax.jacfwd(lambda x: jnp.concatenate(kin.frame_pose(robot, x, frame)))(jnp.asarray(q))
        np.testing.assert_allclose(Ja, ad, atol=TOL_AD)
        _, quat = kin.frame_pose(robot, q, frame)
        np.testing.assert_allclose(kin.T_double_prime(quat) @ Ja, kin.jacobian(robot, q, frame), atol=TOL_AD)


def test_T_maps_world_angular_velocity_to_quaternion_rate():
    """(3.6): integrating ṗ_o = ½ T ω for a short time equals the exact rotation exp(ω dt) applied in the world frame."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        omega = rng.normal(size=3)
        dt = 1e-6
        R_next = kin.quat_to_mat(quat)
        angle = np.linalg.norm(omega) * dt
        R_step = np.asarray(
            jnp.eye(3)
            + np.sin(angle) * kin.skew(omega / np.linalg.norm(omega))
            + (1 - np.cos(angle)) * kin.skew(omega / np.linalg.norm(omega)) @ kin.skew(omega / np.linalg.norm(omega))
        )
        q_next = np.array(kin.mat_to_quat(R_step @ np.asarray(R_next)))
        q_next *= np.sign(q_next @ quat)
        rate_fd = (q_next - quat) / dt
        np.testing.assert_allclose(rate_fd, 0.5 * kin.T(quat) @ omega, atol=1e-5 * (1 + np.linalg.norm(omega)))
        # T'' is the left inverse of T' for unit quaternions: v = T'' T' v.
        np.testing.assert_allclose(kin.T_double_prime(quat) @ kin.T_prime(quat), np.eye(6), atol=1e-14)


@pytest.mark.parametrize("name", ["iiwa7", "kr6r900", "mobile_dual_iiwa"])
def test_jdot_qdot_equals_finite_difference_of_jacobian_along_qdot(name):
    robot = kin.load(name)
    frame = robot.frame_names[-1]
    rng = np.random.default_rng(9)
    point = np.array([0.0, 0.01, 0.1])
    for q in random_configurations(robot, 3, seed=10):
        qd = rng.normal(size=robot.dof)
        Jp = np.asarray(kin.jacobian(robot, q + H_FD * qd, frame, point))
        Jm = np.asarray(kin.jacobian(robot, q - H_FD * qd, frame, point))
        ref = (Jp - Jm) / (2 * H_FD) @ qd
        np.testing.assert_allclose(kin.jdot_qdot(robot, q, qd, frame, point), ref, atol=1e-7)

        # and it is the second derivative of the point position along q(t) = q + t q̇ (q̈ = 0)
        def pos(t):
            R, p = kin.frame_transform(robot, q + t * qd, frame)
            return p + R @ point

        acc = jax.jacfwd(jax.jacfwd(pos))(0.0)
        np.testing.assert_allclose(kin.jdot_qdot(robot, q, qd, frame, point)[:3], acc, atol=1e-10)
