"""Issue 16: Alg. 3 as the paper writes it, the switches of QConfig, the MBRLC baseline's setpoint law,
and one test per defect fixed (each fails on the code before its fix)."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp.phrc import (
    cem,
    experiments,
    human,
    mbrlc,
    models,
    qlmpvic,
    session,
    sontag,
    testbed,
)

EXACT = 1e-12
SMALL = qlmpvic.QConfig().small(cem=cem.CEMConfig(horizon=3))


@functools.cache
def _projected():
    return dataclasses.replace(SMALL, project_applied=True)


@functools.cache
def _agent(seed=0):
    return qlmpvic.init(jax.random.PRNGKey(seed), SMALL)


def test_default_config_is_the_papers():
    """Tab. 1 / Sec. 3.4 / (79): CEM 16 samples × 3 iterations × 4 elites, horizon 7, α = 0.9; critic
    target undiscounted; Tab. 1's γ = 0.9 on the CEM horizon; bounds (87) on; actor output applied."""
    c = qlmpvic.QConfig()
    agent = jax.eval_shape(lambda: qlmpvic.init(jax.random.PRNGKey(0), c))  # shapes only
    # (67): A₁ 64×3, A₂ 64×64, A₃ 2×64; (77): C₁ 128×5, C₂ 128×128, C₃ 1×128 (weights stored transposed)
    assert [w.shape for w, _ in agent.actor] == [(3, 64), (64, 64), (64, 2)]
    assert [w.shape for w, _ in agent.critic] == [(5, 128), (128, 128), (128, 1)]
    assert (c.cem.samples, c.cem.iterations, c.cem.elites, c.cem.horizon, c.cem.smoothing) == (16, 3, 4, 7, 0.9)
    assert c.gamma == 1.0 and c.cem_gamma == 0.9
    assert c.lyapunov and not c.project_applied and c.sontag_band is None
    assert (c.model_hidden, c.ensemble, c.actor_hidden, c.critic_hidden, c.n_h) == (
        (512,) * 5,
        2,
        (64, 64),
        (128, 128),
        5,
    )
    with pytest.raises(ValueError):
        qlmpvic.QConfig(sontag_band=((0.5, 3.0), (0.4, 2.0)))  # lo > hi


def test_critic_target_is_the_undiscounted_bellman_equation_79():
    agent = _agent()
    z1 = jnp.array([0.2, 0.5, 7.0])
    u1 = qlmpvic.act(agent, z1, SMALL)
    q1 = qlmpvic.critic_value(agent.critic, agent.norm, z1, u1, SMALL)
    target = qlmpvic.critic_target(agent, agent.critic, z1, SMALL)
    np.testing.assert_allclose(target, (7.0 / SMALL.force_scale) ** 2 + q1, rtol=1e-12)
    assert abs(float(q1)) > 1e-3  # the bootstrap term is present, so a discount would show
    half = dataclasses.replace(SMALL, gamma=0.5)
    np.testing.assert_allclose(qlmpvic.critic_target(agent, agent.critic, z1, half), (0.7) ** 2 + 0.5 * q1, rtol=1e-12)


def _active_projection_state(agent, cfg):
    """A state where the actor's output lies outside Ū(z) (the projection changes it)."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        z = jnp.array([rng.normal(0, 0.4), rng.uniform(0.3, 0.7), rng.normal(0, 15)])
        if float(jnp.abs(qlmpvic.act(agent, z, cfg) - qlmpvic.actor(agent, z, cfg)).max()) > 1e-6:
            return z
    raise AssertionError("no state with an active projection found")


def test_sarsa_target_uses_the_applied_projected_action():
    """With projection on, Alg. 3 line 13's ū_{n+1} is the action the system gets (projected), not the raw actor's."""
    agent = _agent()
    PROJECTED = _projected()
    z1 = _active_projection_state(agent, PROJECTED)
    u_applied = qlmpvic.act(agent, z1, PROJECTED)
    expect = qlmpvic.stage_cost(z1, PROJECTED) + qlmpvic.critic_value(
        agent.critic, agent.norm, z1, u_applied, PROJECTED
    )
    raw = qlmpvic.stage_cost(z1, PROJECTED) + qlmpvic.critic_value(
        agent.critic, agent.norm, z1, qlmpvic.actor(agent, z1, PROJECTED), PROJECTED
    )
    got = qlmpvic.critic_target(agent, agent.critic, z1, PROJECTED)
    np.testing.assert_allclose(got, expect, rtol=1e-12)
    assert abs(float(got - raw)) > 1e-9


def test_actor_learning_rate_treats_any_dead_banded_force_as_interaction():
    """z's f_h is already dead-banded (2 N): 1 N measured is 3 N raw, an interaction (lr 1e-4); only
    0 N (inside the deadband) is 'no interaction' (5e-5). The old test |f_h| > 2 N needed > 4 N raw."""
    for f, lr in ((1.0, 1e-4), (-0.5, 1e-4), (3.0, 1e-4), (0.0, 5e-5)):
        assert float(qlmpvic.actor_learning_rate(jnp.asarray(f), SMALL)) == pytest.approx(lr)
    tb = testbed.Testbed()
    assert float(testbed.deadband(jnp.asarray(3.0), tb.deadband)) == pytest.approx(1.0)


def test_sontag_band_clips_h_before_the_bounds():
    agent = _agent()
    z = jnp.array([0.3, 0.5, 9.0])
    _, _, h, _ = qlmpvic.lyapunov_box(agent, z, SMALL)
    banded = dataclasses.replace(SMALL, sontag_band=experiments.AUTHORS_BAND)
    lo, hi, hb, b = qlmpvic.lyapunov_box(agent, z, banded)
    np.testing.assert_allclose(hb, np.clip(np.asarray(h), *map(np.asarray, experiments.AUTHORS_BAND)), atol=EXACT)
    assert not np.allclose(h, hb)  # the band was active (|h| ≫ U with the paper's P₁, P₂)
    np.testing.assert_allclose(np.where(np.asarray(b) > 0, hi, lo), hb, atol=EXACT)  # the band edge is a bound of Ū


def test_fused_rollout_equals_each_member_alone():
    """models.ensemble_rollout (members × samples in one product) = each member's own rollout."""
    agent = _agent()
    seqs = jax.random.uniform(
        jax.random.PRNGKey(1), (6, 3, 2), minval=jnp.array([0.3, 0.1]), maxval=jnp.array([0.7, 5.0])
    )
    z0 = jnp.array([0.1, 0.45, 4.0])
    zs = models.ensemble_rollout(agent.model, agent.norm, z0, seqs)
    for e in range(SMALL.ensemble):
        p = jax.tree_util.tree_map(lambda l, e=e: l[e : e + 1], agent.model)
        z = jnp.broadcast_to(z0, (6, 3))
        for k in range(3):
            z = z + models.model_delta(p, agent.norm, z, seqs[:, k])[0]
            np.testing.assert_allclose(zs[k, e], z, rtol=1e-12, atol=1e-12)


def test_analytic_g2_is_the_derivative_in_the_damping_ratio():
    """sontag_fields' model (6) takes u₂ as the damping ratio ζ of the testbed: g₂ = ∂ẍ/∂ζ with
    D = 2 ζ √(K M) (the old g₂ = -ẋ/M was the derivative in D [N s/m])."""
    tb = testbed.Testbed()
    K_h, D_h, M_h = 300.0, 15.0, 1.5
    z = jnp.array([0.4, 0.02, 5.0])
    _, _, g2 = experiments.analytic_fields(z, K_h, D_h, M_h, tb)
    acc = lambda zeta: -testbed.damping_from_ratio(zeta, tb.stiffness, tb.mass) * z[0] / (tb.mass + M_h)
    np.testing.assert_allclose(g2[0], jax.grad(acc)(1.0), rtol=1e-12)
    np.testing.assert_allclose(g2[1:], 0.0)


def test_mbrlc_setpoint_law_sign_and_gain():
    """Default (the authors' controller): x_d = x - 0.1 f_h / K, the spring takes 0.1 f_h off the
    human's push. `held()` (the former law): x_d = x. Assist variant: K (x_d - x) = f_h for c_sp = 1
    (upwards for f_h > 0)."""
    code, held, assist = mbrlc.MConfig(), mbrlc.MConfig().held(), mbrlc.MConfig().assist()
    assert code.setpoint_gain == -0.1 and held.setpoint_gain == 0.0 and assist.setpoint_gain == 1.0
    for f in (-12.0, -3.0, 0.0, 4.0, 12.0):
        z = jnp.array([0.1, 0.5, f])
        for K in (200.0, 500.0, 1000.0):
            assert float(mbrlc.setpoint(z, K, held)) == pytest.approx(0.5)
            assert K * (float(mbrlc.setpoint(z, K, code)) - 0.5) == pytest.approx(-0.1 * f, rel=1e-9, abs=1e-9)
            x_d = float(mbrlc.setpoint(z, K, assist))
            assert K * (x_d - 0.5) == pytest.approx(f, rel=1e-9, abs=1e-9)
            assert np.sign(x_d - 0.5) == np.sign(f)
    # the walls clip the setpoint
    assert float(mbrlc.setpoint(jnp.array([0.0, 0.69, 50.0]), 200.0, assist)) == pytest.approx(0.7)


def test_session_logs_the_box_from_the_model_in_use():
    """SessionLog.box is Ū of (87) from the controller's own model at each step: at step 0 the
    pre-session agent's; after training blocks the updated model's (not the pre-trained one's)."""
    tb = testbed.Testbed()
    cfg = dataclasses.replace(SMALL, lyapunov=False)  # the ablation logs its own model's box too
    ctrl = session.qlmpvic_controller(cfg)
    agent = _agent()
    _, log, _ = jax.jit(lambda a, k: session.run(tb, ctrl, a, human.nominal(), k, 3, True, 1))(
        agent, jax.random.PRNGKey(0)
    )
    box = jax.vmap(lambda a, z: jnp.concatenate(qlmpvic.lyapunov_box(a, z, cfg)[:2]), in_axes=(None, 0))
    n_h = cfg.n_h
    np.testing.assert_allclose(log.box[:n_h], box(agent, log.z[:n_h]), atol=1e-9)
    # block 2 runs on the model after block 1's training (same key split as session.run)
    k2 = jax.random.split(jax.random.split(jax.random.PRNGKey(0), 3)[0])[1]
    agent1, _ = qlmpvic.train(agent, qlmpvic.Batch(log.z[:n_h], log.u[:n_h], log.z_next[:n_h]), k2, cfg)
    np.testing.assert_allclose(log.box[n_h : 2 * n_h], box(agent1, log.z[n_h : 2 * n_h]), atol=1e-9)
    assert experiments.box_collapsed_fraction(log.box)[0] == pytest.approx(
        float(np.mean(np.isclose(log.box[:, 0], log.box[:, 2])))
    )


def test_ci95_and_win_fraction():
    ci = experiments._ci95([1.0, 2.0, 3.0])
    assert ci["mean"] == pytest.approx(2.0) and ci["ci95"] == pytest.approx(4.302652729911275 / np.sqrt(3))
    seed = lambda a, b: {
        "scenarios": {
            "s": {
                "mbrlc": {i: {"per_user": b} for i in experiments.INDICATORS},
                "q": {i: {"per_user": a} for i in experiments.INDICATORS},
            }
        }
    }
    st = experiments.statistics([seed([1.0, 5.0], [2.0, 2.0]), seed([1.0, 1.0], [2.0, 2.0])])
    w = st["s"]["q"]["mean_abs_force"]["win_frac_vs_mbrlc"]
    assert w["per_seed"] == [0.5, 1.0]
    assert st["s"]["q"]["mean_abs_force"]["diff_vs_mbrlc"]["per_seed"] == [1.0, -1.0]


def test_sontag_h_depends_on_the_ratio_p2_over_p1_not_on_their_scale():
    """At the published P₁, P₂ the term β² q(β) of (31) is negligible against a², so h ≈ −2ab/β for
    a > 0 (0 for a < 0): unchanged when P₁ and P₂ are scaled together, changed when their ratio is."""
    rng = np.random.default_rng(0)
    z = jnp.asarray(
        np.stack([rng.uniform(-0.6, 0.6, 200), rng.uniform(-0.05, 0.05, 200), rng.uniform(-20, 20, 200)], -1)
    )
    f, g1, g2 = experiments.analytic_fields(z, 300.0, 15.0, 1.5)

    def h(p1, p2):
        a, b, _ = sontag.lie_derivatives(sontag.lyapunov_gradient(z, p1, p2), f, g1, g2)
        return np.asarray(sontag.sontag(a, b))

    base = h(sontag.P1, sontag.P2)
    np.testing.assert_allclose(h(10 * sontag.P1, 10 * sontag.P2), base, rtol=1e-3, atol=1e-6)
    assert np.median(np.abs(h(sontag.P1, 10 * sontag.P2) - base)) > 1e-2 * np.median(np.abs(base))


def test_statistics_pairs_with_every_reference_and_merge_checks_shared_variants():
    def seed(vals):
        return {"scenarios": {"s": {n: {i: {"per_user": v} for i in experiments.INDICATORS} for n, v in vals.items()}}}

    st = experiments.statistics([seed({"mbrlc": [2.0, 2.0], "fixed": [1.0, 3.0], "q": [1.0, 1.0]})] * 2)
    assert st["s"]["q"]["mean_abs_force"]["diff_vs_fixed"]["mean"] == pytest.approx(-1.0)
    assert st["s"]["q"]["mean_abs_force"]["diff_vs_mbrlc"]["mean"] == pytest.approx(-1.0)
    assert "diff_vs_fixed" not in st["s"]["fixed"]["mean_abs_force"]
    old = [seed({"mbrlc": [2.0, 2.0], "q_old": [5.0, 6.0]})]
    new = [seed({"mbrlc": [2.0, 2.0], "fixed": [1.0, 3.0]})]
    merged = experiments.merge_seed_results(old, new)
    assert set(merged[0]["scenarios"]["s"]) == {"mbrlc", "q_old", "fixed"}
    with pytest.raises(ValueError, match="differs"):
        experiments.merge_seed_results(old, [seed({"mbrlc": [2.0, 2.1]})])


def test_merge_runs_renames_checks_and_writes(tmp_path):
    import json

    def run(vals):
        scen = {n: {i: {"per_user": v} for i in experiments.INDICATORS} for n, v in vals.items()}
        return {"per_seed": [{"scenarios": {"no_payload": scen, "payload": scen}}] * 2}

    (tmp_path / "a.json").write_text(json.dumps(run({"mbrlc": [9.0, 9.0], "fixed": [1.0, 3.0], "q": [1.0, 2.0]})))
    (tmp_path / "b.json").write_text(json.dumps(run({"mbrlc": [2.0, 2.0], "fixed": [1.0, 3.0]})))
    st = experiments.merge_runs(tmp_path, [(tmp_path / "a.json", {"mbrlc": "mbrlc_old"}), (tmp_path / "b.json", None)])
    assert set(st["no_payload"]) == {"mbrlc_old", "fixed", "q", "mbrlc"}
    assert st["no_payload"]["q"]["mean_abs_force"]["diff_vs_mbrlc"]["mean"] == pytest.approx(-0.5)
    assert (tmp_path / "phrc_merged.json").exists() and (tmp_path / "fig8_11_indicators.png").exists()
    with pytest.raises(ValueError, match="differs"):  # without the rename the two "mbrlc" disagree
        experiments.merge_runs(tmp_path, [(tmp_path / "a.json", None), (tmp_path / "b.json", None)])
