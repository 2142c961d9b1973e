"""Rollouts against closed-form discrete-time oracles, and their errors.

A joint target e = q − q_d (constant q_d, no limits) makes the closed loop linear, so each
integrator has an exact recursion: velocity level ė = −k e gives e⁺ = (1 − kT) e with Euler and
e⁺ = Σ_{i≤4} (−kT)^i/i! e with RK4 (4.60); acceleration level ë = −D ė − K e gives
(e, ė)⁺ = [[1, T], [−KT, 1 − DT]] (e, ė) with Euler.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin, sim, task

T = 0.01
STEPS = 30


@pytest.fixture(scope="module")
def setup():
    system = kin.System((kin.load("kr6r900"),))
    q_d = np.array([0.3, -1.2, 1.4, 0.2, 0.9, -0.4])
    target = task.joint_target(system, "kr6r900", lambda t: jnp.asarray(q_d))
    q0 = q_d + np.array([0.1, -0.05, 0.08, 0.2, -0.1, 0.05])
    return system, target, q_d, q0


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_velocity_level_joint_target_follows_the_discrete_recursion(setup, integrator):
    system, target, q_d, q0 = setup
    k = 5.0
    ro = sim.Rollout(system, [[target]], T=T, integrator=integrator, gains=task.Gains(K=k))
    log, (q_end, _, t_end) = ro(q0, steps=STEPS)
    x = -k * T
    factor = 1 + x if integrator == "euler" else 1 + x + x**2 / 2 + x**3 / 6 + x**4 / 24
    want = (q0 - q_d)[None] * factor ** np.arange(STEPS)[:, None]
    np.testing.assert_allclose(log.e, want, atol=1e-12)
    np.testing.assert_allclose(log.q[1:], log.q[:-1] + T * log.qd[:-1], atol=1e-14)
    np.testing.assert_allclose(q_end, q_d + (q0 - q_d) * factor**STEPS, atol=1e-12)
    np.testing.assert_allclose(log.t, T * np.arange(STEPS), atol=1e-12)
    assert float(t_end) == pytest.approx(T * STEPS)
    np.testing.assert_allclose(log.qdd[1:], np.diff(log.qd, axis=0) / T, atol=1e-10)
    assert np.all(log.status == 0) and np.all(log.scales == 1.0)


def test_acceleration_level_joint_target_follows_the_euler_double_integrator(setup):
    system, target, q_d, q0 = setup
    K, D = 100.0, 20.0
    ro = sim.Rollout(system, [[target]], T=T, control="acceleration", gains=task.Gains(K=K, D=D))
    qd0 = np.linspace(-0.2, 0.3, 6)
    log, _ = ro(q0, qd0, steps=STEPS)
    A = np.array([[1.0, T], [-K * T, 1.0 - D * T]])
    x = np.stack([q0 - q_d, qd0])  # (2, n)
    for s in range(STEPS):
        np.testing.assert_allclose(log.e[s], x[0], atol=1e-11)
        np.testing.assert_allclose(log.qd[s], x[1], atol=1e-11)
        x = A @ x


def test_torque_level_with_the_exact_plant_equals_acceleration_level_and_a_heavier_plant_lags(setup):
    """H = M⁻¹, u_r = −M k q̇ at torque level gives the acceleration-level motion with H = M,
    u_r = −k q̇ (Tab. 4.1); a plant 10 % heavier than the model accelerates 1/1.1 as much."""
    system, target, q_d, q0 = setup
    g = task.Gains(K=100.0, D=20.0)
    acc = sim.Rollout(
        system,
        [[target]],
        T=T,
        control="acceleration",
        gains=g,
        metric="mass",
        u_ref=sim.damping_reference(20.0, "acceleration"),
    )
    tor = sim.Rollout(
        system,
        [[target]],
        T=T,
        control="torque",
        gains=g,
        metric="inverse_mass",
        u_ref=sim.damping_reference(20.0, "torque"),
        torque_limits=False,
    )
    la, _ = acc(q0, steps=STEPS)
    lt, _ = tor(q0, steps=STEPS)
    np.testing.assert_allclose(lt.q, la.q, atol=1e-9)
    np.testing.assert_allclose(lt.qdd, la.u, atol=1e-7)
    M0, h0 = kin.mass_matrix_and_bias(system.robots[0], lt.q[3], lt.qd[3])
    np.testing.assert_allclose(lt.tau[3], np.asarray(M0) @ lt.qdd[3] + np.asarray(h0), atol=1e-8)
    heavy = kin.System((system.robots[0].with_mass_scale(1.1),))
    plant = sim.Rollout(
        system,
        [[target]],
        T=T,
        control="torque",
        gains=g,
        metric="inverse_mass",
        u_ref=sim.damping_reference(20.0, "torque"),
        torque_limits=False,
        plant=heavy,
    )
    lp, _ = plant(q0, steps=2)
    # first cycle from rest: M_p = 1.1 M and h_p = 1.1 h, so q̈_p = (τ − 1.1 h)/(1.1 M) = (u − 0.1 h)/1.1 M
    M, h = kin.mass_matrix_and_bias(system.robots[0], q0, np.zeros(6))
    np.testing.assert_allclose(
        lp.qdd[0], np.linalg.solve(1.1 * np.asarray(M), lp.u[0] - 0.1 * np.asarray(h)), atol=1e-9
    )


def test_mass_scale_scales_mass_matrix_and_bias_forces():
    r = kin.load("iiwa7")
    q, qd = np.linspace(-0.5, 0.7, 7), np.linspace(0.3, -0.2, 7)
    M, h = kin.mass_matrix_and_bias(r, q, qd)
    Ms, hs = kin.mass_matrix_and_bias(r.with_mass_scale(1.25), q, qd)
    np.testing.assert_allclose(Ms, 1.25 * np.asarray(M), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(hs, 1.25 * np.asarray(h), rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="mass scale"):
        r.with_mass_scale(-1.0)


def test_limits_hold_at_velocity_level_while_a_target_pulls_outside(setup):
    """A target beyond the joint limits: the shaped bounds (4.9) keep q inside, the task is scaled."""
    system, _, _, q0 = setup
    r = system.robots[0]
    far = np.asarray(r.q_max) + 0.5
    pull = task.joint_target(system, "kr6r900", lambda t: jnp.asarray(far))
    ro = sim.Rollout(system, [[task.joint_position_limits(system, "kr6r900")], [pull]], T=T, gains=task.Gains(K=10.0))
    log, _ = ro(np.clip(q0, r.q_min, r.q_max), steps=200)
    assert np.all(log.q <= np.asarray(r.q_max) + 1e-9)
    assert log.scales[-1, 1] < 1.0 and np.all(log.scales[:, 0] == 1.0)


def test_rollout_rejects_bad_input(setup):
    system, target, _, q0 = setup
    with pytest.raises(ValueError, match="control"):
        sim.Rollout(system, [[target]], T=T, control="jerk")
    with pytest.raises(ValueError, match="integrator"):
        sim.Rollout(system, [[target]], T=T, integrator="rk2")
    with pytest.raises(ValueError, match="cycle time"):
        sim.Rollout(system, [[target]], T=0.0)
    with pytest.raises(ValueError, match="plant"):
        sim.Rollout(system, [[target]], T=T, plant=system)
    with pytest.raises(ValueError, match="at least one"):
        sim.Rollout(system, [[]], T=T)
    with pytest.raises(ValueError, match="metric"):
        sim.Rollout(system, [[target]], T=T, metric="euclid")
    other = task.coincident(task.Point(np.zeros(3), poc=("iiwa7", "tcp")), task.Point(np.zeros(3)))
    with pytest.raises(ValueError, match="iiwa7"):
        sim.Rollout(system, [[other]], T=T)
    ro = sim.Rollout(system, [[target]], T=T)
    with pytest.raises(ValueError, match="shape"):
        ro(np.zeros(5), steps=3)
    with pytest.raises(ValueError, match="finite"):
        ro(np.full(6, np.nan), steps=3)
    with pytest.raises(ValueError, match="steps"):
        ro(q0, steps=0)


def test_velocity_level_mass_metric_weights_the_solution_by_m():
    """metric='mass' at velocity level minimises q̇ᵀ M q̇ (4.3.5-A's H = M): the solution meets the
    task rows and M q̇ lies in the row space of the task Jacobian (the optimality condition of the
    M-weighted least-norm step); H = I gives another, Euclidean, least-norm step."""
    system = kin.System((kin.load("kr6r900"),))
    q0 = np.array([0.3, -1.2, 1.4, 0.2, 0.9, -0.4])
    p0, _ = kin.system_frame_pose(system, jnp.asarray(q0), "kr6r900", "tcp")
    goal = np.asarray(p0) + np.array([0.05, -0.03, 0.02])
    tcp = task.Point(np.zeros(3), ("kr6r900", "tcp"))
    target = task.coincident(tcp, task.Point(goal))
    us = {}
    for metric in ("mass", None):
        ro = sim.Rollout(system, [[target]], T=T, gains=task.Gains(K=5.0), metric=metric)
        log, _ = ro(q0, steps=1)
        us[metric] = np.asarray(log.u[0])
    J = np.asarray(task.linearise(system, (target,), jnp.asarray(q0), 0.0).J_c)
    M, _ = kin.mass_matrix_and_bias(system.robots[0], q0, np.zeros(6))
    for u in us.values():
        np.testing.assert_allclose(J @ u, J @ us[None], atol=1e-12)  # both meet the 3 task rows
    Mu = np.asarray(M) @ us["mass"]
    in_rows = J.T @ np.linalg.lstsq(J.T, Mu, rcond=None)[0]
    np.testing.assert_allclose(in_rows, Mu, atol=1e-10 * np.abs(Mu).max())
    assert np.abs(us["mass"] - us[None]).max() > 1e-3 * np.abs(us[None]).max()
