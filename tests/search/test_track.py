"""search.track_ik: a path of poses solved in order from the previous answer, inside the joint
limits and the joint-velocity bounds between samples (hard); the answers checked with jcbp.kin's
FK (itself checked against MuJoCo C) and against the bounds themselves."""

import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin, search

N, DT = 60, 0.01


def _circle(robot, q0, radius=0.05):
    p0, quat = (np.asarray(x) for x in kin.frame_pose(robot, jnp.asarray(q0), "flange"))
    th = np.linspace(0.0, 2 * np.pi, N)
    pos = p0 + radius * np.stack([np.zeros(N), np.sin(th), 1 - np.cos(th)], axis=1)
    return pos, np.tile(quat, (N, 1))


def test_a_circle_is_tracked_inside_the_position_and_velocity_bounds():
    robot = kin.load("panda")
    q0 = np.asarray(kin.home(robot), np.float64)
    pos, quat = _circle(robot, q0)
    out = search.track_ik(robot, "flange", pos, quat, q0, dt=DT)
    q = np.asarray(out.q)
    assert q.shape == (N, robot.dof) and np.all(np.asarray(out.converged))
    assert out.statuses == (search.IKStatus.CONVERGED,) * N
    assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)
    dq = np.abs(np.diff(np.vstack([q0, q]), axis=0))
    assert np.all(dq <= robot.qd_max * DT * (1 + 1e-12))
    p = np.asarray([np.asarray(kin.frame_pose(robot, jnp.asarray(x), "flange")[0]) for x in q])
    assert np.max(np.linalg.norm(p - pos, axis=1)) < search.IKOptions().tol_pos


def test_a_velocity_bound_that_is_too_tight_holds_and_says_limit_blocked():
    robot = kin.load("panda")
    q0 = np.asarray(kin.home(robot), np.float64)
    pos, quat = _circle(robot, q0, radius=0.2)
    slow = 0.05  # [rad/s]: 0.5 mrad per sample, far too slow for a 20 cm circle in 0.6 s
    out = search.track_ik(robot, "flange", pos, quat, q0, dt=DT, qd_max=slow)
    q = np.asarray(out.q)
    dq = np.abs(np.diff(np.vstack([q0, q]), axis=0))
    assert np.all(dq <= slow * DT * (1 + 1e-9))  # hard, never traded for accuracy
    assert search.IKStatus.LIMIT_BLOCKED in out.statuses and not np.all(np.asarray(out.converged))


def test_track_ik_refuses_bad_input():
    robot = kin.load("panda")
    q0 = np.asarray(kin.home(robot), np.float64)
    pos, quat = _circle(robot, q0)
    with pytest.raises(ValueError, match="dt must be"):
        search.track_ik(robot, "flange", pos, quat, q0, dt=0.0)
    with pytest.raises(ValueError, match="quat must have shape"):
        search.track_ik(robot, "flange", pos, quat[:3], q0, dt=DT)
    with pytest.raises(ValueError, match="q0 must be"):
        search.track_ik(robot, "flange", pos, quat, q0[:3], dt=DT)
    with pytest.raises(ValueError, match="inside the joint limits"):
        search.track_ik(robot, "flange", pos, quat, robot.q_max + 0.1, dt=DT)
    with pytest.raises(ValueError, match="qd_max"):
        search.track_ik(robot, "flange", pos, quat, q0, dt=DT, qd_max=-1.0)
    with pytest.raises(ValueError, match="finite"):
        search.track_ik(robot, "flange", np.where(np.arange(3) == 0, np.nan, pos), quat, q0, dt=DT)
