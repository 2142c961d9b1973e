"""Issue 35: what a full closed-loop session applies and at which rate.
- Q-LMPVIC (Alg. 3 lines 6-7): the plant gets the actor's output, block after block (the actor trained
  in between), and the actor's training step moves it towards its CEM targets (line 19);
- MBRLC: the CEM runs once per high-level step from that step's state; the setpoint is recomputed at
  every 1 kHz tick (x_d = x - 0.1 f/K, the authors' controller) or held over Δ (`held()`); the optimised
  K, ζ act on z only with impedance_axis = "z"."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp.phrc import cem, human, mbrlc, qlmpvic, session, testbed

EXACT = 1e-12
TB = testbed.Testbed()
Q = qlmpvic.QConfig().small(cem=cem.CEMConfig(horizon=3))
M = mbrlc.MConfig().small(cem=cem.CEMConfig(horizon=3))
N_BLOCKS = 2


def _step_keys(key, n_blocks, n_h):
    """The keys session.run hands to act (ka) at each high-level step, in order."""
    out = []
    for kb in jax.random.split(key, n_blocks):
        k1, _ = jax.random.split(kb)
        out += [jax.random.split(k)[0] for k in jax.random.split(k1, n_h)]
    return out


@functools.cache
def _session(kind: str):
    """One short session (2 training blocks, 1 motion, nominal user) of a controller; its log and agent."""
    if kind == "qlmpvic":
        ctrl, agent = session.qlmpvic_controller(Q, TB.stiffness), qlmpvic.init(jax.random.PRNGKey(0), Q)
    else:
        cfg = {"mbrlc": M, "mbrlc_z": dataclasses.replace(M, impedance_axis="z"), "mbrlc_hold": M.held()}[kind]
        ctrl, agent = session.mbrlc_controller(cfg), mbrlc.init(jax.random.PRNGKey(0), cfg)
    _, log, _ = jax.jit(lambda a, k: session.run(TB, ctrl, a, human.nominal(), k, N_BLOCKS, True, 1))(
        agent, jax.random.PRNGKey(3)
    )
    return jax.tree_util.tree_map(np.asarray, log), agent


def test_full_session_applies_the_actors_output():
    """Every high-level step's (x_d, ζ) is the actor's output for the measured z — from the initial
    actor in block 1 and from the actor trained on block 1 in block 2 — and the plant runs on it
    (every tick of the step holds that x_d, K = 500 N/m)."""
    log, agent = _session("qlmpvic")
    n_h = Q.n_h
    blocks = [agent]
    k2 = jax.random.split(jax.random.split(jax.random.PRNGKey(3), N_BLOCKS)[0])[1]
    b = slice(0, n_h)
    blocks.append(qlmpvic.train(agent, qlmpvic.Batch(log.z[b], log.u[b], log.z_next[b]), k2, Q)[0])
    for i, a in enumerate(blocks):
        s = slice(i * n_h, (i + 1) * n_h)
        u = np.asarray(jax.vmap(lambda z, a=a: qlmpvic.actor(a, z, Q))(jnp.asarray(log.z[s])))
        np.testing.assert_allclose(log.u[s], u, atol=EXACT)
        np.testing.assert_allclose(log.x_d[s], u[:, 0], atol=EXACT)
        np.testing.assert_allclose(log.zeta[s], u[:, 1], atol=EXACT)
    # the trained actor differs from the initial one on block 2's states (the check can fail)
    u0 = jax.vmap(lambda z: qlmpvic.actor(agent, z, Q))(jnp.asarray(log.z[n_h:]))
    assert np.abs(np.asarray(u0) - log.u[n_h:]).max() > 1e-9
    np.testing.assert_array_equal(log.ticks.x_d, np.repeat(log.x_d, TB.substeps))
    np.testing.assert_array_equal(log.stiffness, TB.stiffness)


def test_actor_training_moves_towards_its_cem_targets():
    """Alg. 3 line 19 inside `train`: after the block the actor's output is closer to the CEM targets
    (computed, as train does, from the model and critic updated in lines 10-16) than before; a sign
    error in E_a (73) would move it away."""
    log, agent = _session("qlmpvic")
    s = slice(0, Q.n_h)
    b = qlmpvic.Batch(jnp.asarray(log.z[s]), jnp.asarray(log.u[s]), jnp.asarray(log.z_next[s]))
    key = jax.random.PRNGKey(11)
    opt_m = qlmpvic._opts(Q)[0]
    model, model_opt, _, _ = qlmpvic.model_steps(agent.model, agent.model_opt, agent.norm, b, opt_m, Q.model_epochs)
    mid, _, _ = qlmpvic.critic_steps(agent._replace(model=model, model_opt=model_opt), b, Q)
    targets, _ = qlmpvic.cem_targets(mid, b.z_next, key, Q)
    after, _ = qlmpvic.train(agent, b, key, Q)
    np.testing.assert_allclose(after.model[0][0], mid.model[0][0], atol=EXACT)  # the same lines 10-16
    half = (np.array(Q.u_max) - np.array(Q.u_min)) / 2

    def err(a):
        u = jax.vmap(lambda z: qlmpvic.actor(a, z, Q))(b.z_next)
        return np.sum(((np.asarray(u) - np.asarray(targets)) / half) ** 2, -1)

    e0, e1 = err(agent), err(after)
    assert e1.sum() < e0.sum() - 1e-6 * e0.sum(), (e0, e1)
    assert np.mean(e1 < e0) >= 0.6, (e0, e1)


def test_mbrlc_default_is_the_papers_ensemble_and_the_authors_setpoint_law():
    c = mbrlc.MConfig()
    assert c.ensemble == 5  # Sec. 1: five ANNs
    assert (c.setpoint_rate, c.setpoint_gain, c.impedance_axis) == ("tick", -0.1, "rotation")
    assert c.tick_gain == -0.1 and c.held().tick_gain is None
    h = c.held()
    assert (h.setpoint_rate, h.setpoint_gain, h.impedance_axis, h.ensemble) == ("hold", 0.0, "z", 5)
    assert c.assist().setpoint_gain == 1.0 and c.assist().setpoint_rate == "hold"
    for bad in (dict(setpoint_rate="1kHz"), dict(impedance_axis="x"), dict(ensemble=0)):
        with pytest.raises(ValueError, match="MBRLC"):
            mbrlc.MConfig(**bad)


@pytest.mark.parametrize("kind", ["mbrlc", "mbrlc_z"])
def test_mbrlc_setpoint_is_recomputed_at_every_tick(kind):
    """x_d = clip(x + c f_meas / K_z, walls) from each 1 kHz tick's own x and measured force (c = -0.1),
    so it moves within a high-level step; K_z = 500 N/m unless the CEM's K acts on z."""
    log, _ = _session(kind)
    K = np.repeat(log.stiffness, TB.substeps)
    x_prev = np.concatenate([[human.WALL_LOW], log.ticks.x[:-1]])
    expect = np.clip(x_prev + M.setpoint_gain * log.ticks.f_meas / K, TB.wall_low, TB.wall_high)
    np.testing.assert_allclose(log.ticks.x_d, expect, atol=EXACT)
    within = log.ticks.x_d.reshape(-1, TB.substeps)
    assert np.ptp(within, axis=1).max() > 1e-3  # [m]: the setpoint moves inside a step
    assert np.abs(log.ticks.f_meas).max() > 1.0  # [N]: the force term was exercised


def test_mbrlc_hold_variant_holds_the_setpoint_over_the_step():
    log, _ = _session("mbrlc_hold")
    np.testing.assert_array_equal(log.ticks.x_d, np.repeat(log.x_d, TB.substeps))
    np.testing.assert_allclose(log.x_d, np.clip(log.z[:, 1], TB.wall_low, TB.wall_high), atol=EXACT)


@pytest.mark.parametrize("kind", ["mbrlc", "mbrlc_z"])
def test_mbrlc_cem_runs_once_per_high_level_step_and_acts_on_its_axis(kind):
    """u at each high-level step of block 1 is the CEM (`mbrlc.act`) from that step's z with that step's
    key — a new optimisation per step, not one held over the block; K, ζ on z only for "mbrlc_z"."""
    log, agent = _session(kind)
    cfg = dataclasses.replace(M, impedance_axis="z") if kind == "mbrlc_z" else M
    keys = _step_keys(jax.random.PRNGKey(3), N_BLOCKS, cfg.n_h)
    act = jax.jit(lambda z, k: mbrlc.act(agent, z, k, cfg))
    for n in range(cfg.n_h):
        np.testing.assert_allclose(log.u[n], act(jnp.asarray(log.z[n]), keys[n]), rtol=1e-10)
    assert len(log.u) == N_BLOCKS * cfg.n_h and np.abs(np.diff(log.u[:, 0])).min() > 1e-6
    if kind == "mbrlc_z":
        np.testing.assert_allclose(log.stiffness, log.u[:, 0], atol=EXACT)
        np.testing.assert_allclose(log.zeta, log.u[:, 1], atol=EXACT)
    else:  # the rotation axis: z keeps K = 500 N/m, ζ = 0.7
        np.testing.assert_array_equal(log.stiffness, cfg.z_stiffness)
        np.testing.assert_array_equal(log.zeta, cfg.z_damping_ratio)


def test_fixed_tick_controller_cancels_the_spring():
    """x_d = x at every tick: the impedance spring never acts (ẍ M = f_meas - D ẋ away from the walls)."""
    ctrl = session.fixed_controller(tick=True)
    _, log, _ = jax.jit(lambda k: session.run(TB, ctrl, None, human.nominal(), k, 2, False, 1))(jax.random.PRNGKey(0))
    x_prev = np.concatenate([[human.WALL_LOW], np.asarray(log.ticks.x[:-1])])
    np.testing.assert_allclose(log.ticks.x_d, np.clip(x_prev, TB.wall_low, TB.wall_high), atol=EXACT)
    assert np.ptp(log.ticks.x_d) > 0.01  # [m] it moved


def test_variant_names_select_the_controllers():
    from jcbp.phrc import experiments

    size = dataclasses.replace(
        experiments.SIZES["small"], variants=("mbrlc", "mbrlc_z", "mbrlc_hold", "fixed", "fixed_tick@0.3")
    )
    v = experiments.variant_controllers(size, TB)
    assert v["mbrlc"][2].impedance_axis == "rotation" and v["mbrlc_z"][2].impedance_axis == "z"
    assert v["mbrlc_hold"][2].setpoint_rate == "hold" and v["mbrlc"][1].tick_gain == -0.1
    assert v["fixed"][1].tick_gain is None and v["fixed_tick@0.3"][1].tick_gain == 0.0
    z = jnp.array([0.0, 0.4, 3.0])
    assert float(v["fixed_tick@0.3"][1].act(None, z, None)[1]) == pytest.approx(0.3)
    for bad in ("fixed@x", "fixed@-1", "mbrlc_fast"):
        with pytest.raises(ValueError, match="variant"):
            experiments.variant_controllers(dataclasses.replace(size, variants=(bad,)), TB)
