"""Core claims of jcbp.phrc: Sontag (31), the control-affine split (11)-(13), CEM (Alg. 2), the bounds
(87) on the returned action, determinism, energy conservation of the 1-DoF testbed, the population."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp.phrc import cem, human, qlmpvic, session, sontag, testbed

EXACT = 1e-12  # float64 rounding-level agreement
SMALL = qlmpvic.QConfig().small(cem=cem.CEMConfig(horizon=3))


@functools.cache
def small_jitted():
    return qlmpvic.jitted(SMALL)


def test_sontag_hand_computed_cases():
    q = lambda beta: beta**2  # noqa: E731
    # a = 1, b = (1, 0): β = 1, h₁ = -(1 + √2), h₂ = 0
    h = sontag.sontag(jnp.array(1.0), jnp.array([1.0, 0.0]), q)
    np.testing.assert_allclose(h, [-(1 + np.sqrt(2.0)), 0.0], atol=EXACT)
    # a = -3, b = (0, 2): β = 4, β² q(β) = 256, h₂ = -2 (-3 + √265) / 4
    h = sontag.sontag(jnp.array(-3.0), jnp.array([0.0, 2.0]), q)
    np.testing.assert_allclose(h, [0.0, -2 * (-3 + np.sqrt(265.0)) / 4], atol=EXACT)
    # a = 2, b = (3, -4): β = 25, h = -b (2 + √(4 + 25⁴)) / 25
    s = (2 + np.sqrt(4 + 25.0**4)) / 25
    np.testing.assert_allclose(sontag.sontag(jnp.array(2.0), jnp.array([3.0, -4.0])), [-3 * s, 4 * s], atol=EXACT)


def test_sontag_is_zero_and_nan_free_at_beta_zero():
    for a in (0.0, 1.0, -1.0):
        h = sontag.sontag(jnp.array(a), jnp.zeros(2))
        assert np.all(np.asarray(h) == 0.0)
    g = jax.grad(lambda b: sontag.sontag(jnp.array(1.0), b).sum())(jnp.zeros(2))
    assert np.all(np.isfinite(g))


def test_sontag_makes_lyapunov_derivative_negative():
    """V̇ = a + b·h = -√(a² + β² q(β)) (44) for any a, b ≠ 0."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        a, b = rng.normal() * 10 ** rng.uniform(-3, 3), rng.normal(size=2) * 10 ** rng.uniform(-3, 1)
        h = np.asarray(sontag.sontag(jnp.array(a), jnp.array(b)))
        beta = b @ b
        np.testing.assert_allclose(a + b @ h, -np.sqrt(a**2 + beta**4), rtol=1e-9, atol=1e-12)


def test_lie_derivatives_match_the_papers_closed_form_on_model_6():
    """(33)-(36) for the analytic 1-DoF model (6): f = [-(D_h ẋ + K_tot x - f_h)/M, ẋ, -K_h ẋ], g₁ = [K_tot/M, 0, 0], g₂ = [-ẋ/M, 0, 0]."""
    M, Dh, Kt, Kh = 11.0, 12.0, 800.0, 300.0
    z = jnp.array([0.3, 0.05, 7.0])
    xd, x, fh = z
    f = jnp.array([-(Dh * xd + Kt * x - fh) / M, xd, -Kh * xd])
    g1 = jnp.array([Kt / M, 0.0, 0.0])
    g2 = jnp.array([-xd / M, 0.0, 0.0])
    a, b, beta = sontag.lie_derivatives(sontag.lyapunov_gradient(z), f, g1, g2)
    P1, P2 = sontag.P1, sontag.P2
    np.testing.assert_allclose(a, P1 * xd * (-Dh / M * xd - Kt / M * x + fh / M) - P2 * fh * Kh * xd, rtol=EXACT)
    np.testing.assert_allclose(b, [P1 * xd * Kt / M, P1 * xd * (-xd / M)], rtol=EXACT)
    np.testing.assert_allclose(beta, P1**2 * xd**2 * (Kt**2 / M**2 + xd**2 / M**2), rtol=EXACT)


def test_control_affine_split_is_exact_on_a_synthetic_affine_model():
    f = lambda z: jnp.stack([jnp.sin(z[..., 0]) * z[..., 2], z[..., 1] ** 2, jnp.exp(-z[..., 0])], -1)  # noqa: E731
    g1 = lambda z: jnp.stack([z[..., 1], jnp.cos(z[..., 2]), 3.0 + 0 * z[..., 0]], -1)  # noqa: E731
    g2 = lambda z: jnp.stack([-z[..., 0], z[..., 2] * z[..., 1], jnp.tanh(z[..., 1])], -1)  # noqa: E731
    delta = lambda z, u: f(z) + g1(z) * u[..., :1] + g2(z) * u[..., 1:]  # noqa: E731
    z = jax.random.normal(jax.random.PRNGKey(3), (20, 3))
    for dt in (1.0, 0.167):
        F, G1, G2 = sontag.control_affine_split(delta, z, dt)
        np.testing.assert_allclose(F, f(z) / dt, atol=EXACT)
        np.testing.assert_allclose(G1, g1(z) / dt, atol=EXACT)
        np.testing.assert_allclose(G2, g2(z) / dt, atol=EXACT)


def test_control_affine_split_of_a_nonaffine_model_is_not_exact():
    """The split is only exact for affine models: u₁² breaks it (the test can fail)."""
    delta = lambda z, u: z + jnp.stack([u[..., 0] ** 2, u[..., 1], 0 * u[..., 0]], -1)  # noqa: E731
    z = jnp.ones((1, 3))
    F, G1, _ = sontag.control_affine_split(delta, z)
    u = jnp.array([[0.5, 0.0]])
    assert float(jnp.abs(F + G1 * 0.5 - delta(z, u)).max()) > 0.1


def test_lyapunov_bounds_follow_87():
    b = jnp.array([1.0, -1.0])
    h = jnp.array([0.5, 2.0])
    lo, hi = sontag.lyapunov_bounds(b, h, jnp.array([0.3, 0.1]), jnp.array([0.7, 5.0]))
    np.testing.assert_allclose(lo, [0.3, 2.0])
    np.testing.assert_allclose(hi, [0.5, 5.0])
    # b = 0: whole box; empty (87) (h below u_min with b > 0): the nearest point u_min
    lo, hi = sontag.lyapunov_bounds(
        jnp.array([0.0, 2.0]), jnp.array([9.0, -4.0]), jnp.array([0.3, 0.1]), jnp.array([0.7, 5.0])
    )
    np.testing.assert_allclose(lo, [0.3, 0.1])
    np.testing.assert_allclose(hi, [0.7, 0.1])


def _quadratic(center, weights):
    return lambda s: jnp.sum(weights * (s - center) ** 2, axis=(-2, -1))


def test_cem_finds_the_minimum_of_a_known_quadratic():
    cfg = cem.CEMConfig(samples=200, iterations=40, elites=20, smoothing=0.9, horizon=3)
    center = jnp.array([[0.45, 2.0], [0.6, 1.0], [0.35, 4.0]])
    w = jnp.array([[100.0, 1.0]])
    lo, hi = jnp.array([0.3, 0.1]), jnp.array([0.7, 5.0])
    best, cost, _ = cem.cem(
        _quadratic(center, w),
        jnp.full((3, 2), 0.5) * jnp.array([1.0, 5.0]),
        jnp.full((3, 2), 1.0) * jnp.array([0.2, 2.5]),
        lo,
        hi,
        jax.random.PRNGKey(0),
        cfg,
    )
    np.testing.assert_allclose(best, center, atol=2e-3)
    assert float(cost) < 1e-4
    # minimum outside the box: the box's nearest corner
    far = jnp.array([[0.9, -1.0]] * 3)
    best, _, _ = cem.cem(
        _quadratic(far, w), jnp.full((3, 2), 0.5), jnp.full((3, 2), 0.2), lo, hi, jax.random.PRNGKey(1), cfg
    )
    np.testing.assert_allclose(best, [[0.7, 0.1]] * 3, atol=1e-6)


def test_cem_with_the_papers_settings_improves_on_its_initial_mean():
    cfg = cem.CEMConfig()
    center = jnp.full((7, 2), 0.4)
    fn = _quadratic(center, jnp.ones((1, 2)))
    mean = jnp.full((7, 2), 0.6)
    best, cost, _ = cem.cem(fn, mean, jnp.full((7, 2), 0.1), 0.0, 1.0, jax.random.PRNGKey(0), cfg)
    assert float(cost) < 0.5 * float(fn(mean[None])[0])


def test_cem_config_rejects_bad_values():
    with pytest.raises(ValueError):
        cem.CEMConfig(elites=20, samples=15)
    with pytest.raises(ValueError):
        cem.CEMConfig(smoothing=0.0)


def _independent_bounds(agent, z, cfg):
    """(87) recomputed without jcbp.phrc.sontag: split at true inputs, Lie derivatives, Sontag, cases."""

    def d(u):
        return np.asarray(qlmpvic.mean_delta(agent, z, jnp.asarray(u, z.dtype))) / cfg.dt_hl

    f, g1, g2 = d([0, 0]), d([1, 0]) - d([0, 0]), d([0, 1]) - d([0, 0])
    zz = np.asarray(z)
    grad = np.array([cfg.p1 * zz[0], 0.0, cfg.p2 * zz[2]])
    a, b = grad @ f, np.array([grad @ g1, grad @ g2])
    beta = b @ b
    h = np.zeros(2) if beta == 0 else -b * (a + np.sqrt(a**2 + beta**4)) / beta
    umin, umax = np.array(cfg.u_min), np.array(cfg.u_max)
    lo, hi = umin.copy(), umax.copy()
    for i in range(2):
        hc = min(max(h[i], umin[i]), umax[i])
        if b[i] > 0:
            hi[i] = hc
        elif b[i] < 0:
            lo[i] = hc
    return lo, hi


def test_projected_action_always_satisfies_the_lyapunov_bounds_87():
    """With the project_applied switch (not in Alg. 3) the applied action lies in Ū(z)."""
    cfg = dataclasses.replace(SMALL, project_applied=True)
    act = jax.jit(lambda a, z: qlmpvic.act(a, z, cfg))
    rng = np.random.default_rng(1)
    n_active = 0
    for seed in range(4):
        agent = qlmpvic.init(jax.random.PRNGKey(seed), cfg)
        for _ in range(10):
            z = jnp.array([rng.normal(0, 0.4), rng.uniform(0.3, 0.7), rng.normal(0, 15)])
            u = np.asarray(act(agent, z))
            u_free = np.asarray(qlmpvic.actor(agent, z, cfg))
            lo, hi = _independent_bounds(agent, z, cfg)
            assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9), (z, u, lo, hi)
            n_active += int(np.any(np.abs(u - u_free) > 1e-9))
            # Alg. 3 lines 6-7 (the default): the actor's output is applied as it is
            np.testing.assert_array_equal(np.asarray(small_jitted()[0](agent, z)), u_free)
    assert n_active > 0  # the projection was exercised, not vacuous
    # and at ẋ = f_h = 0 the box is all of U (88)
    lo, hi, _, _ = qlmpvic.lyapunov_box(agent, jnp.array([0.0, 0.5, 0.0]), SMALL)
    np.testing.assert_allclose(lo, SMALL.u_min)
    np.testing.assert_allclose(hi, SMALL.u_max)


def test_cem_action_lies_in_the_lyapunov_box():
    agent = qlmpvic.init(jax.random.PRNGKey(5), SMALL)
    z = jnp.array([0.3, 0.5, 9.0])
    u = np.asarray(jax.jit(lambda a, z, k: qlmpvic.cem_action(a, z, k, SMALL))(agent, z, jax.random.PRNGKey(0)))
    lo, hi = _independent_bounds(agent, z, SMALL)
    assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)


def _batch():
    z = jnp.array([[0.1, 0.4, 5.0], [0.2, 0.42, 8.0], [0.25, 0.45, 6.0], [0.2, 0.5, 3.0], [0.1, 0.52, 0.0]])
    u = jnp.array([[0.5, 1.0]] * 5)
    # ẋ = f_h = 0 at z_{n+1}: Ū = U by (88), so the CEM targets depend on its draws
    z_next = jnp.stack([jnp.zeros(5), jnp.linspace(0.4, 0.6, 5), jnp.zeros(5)], -1)
    return qlmpvic.Batch(z, u, z_next)


def test_training_step_is_deterministic_for_a_key_and_changes_with_it():
    _, train = small_jitted()
    agent = qlmpvic.init(jax.random.PRNGKey(0), SMALL)
    a1, i1 = train(agent, _batch(), jax.random.PRNGKey(7))
    a2, i2 = train(agent, _batch(), jax.random.PRNGKey(7))
    a3, _ = train(agent, _batch(), jax.random.PRNGKey(8))
    same = jax.tree_util.tree_map(lambda x, y: bool(jnp.all(x == y)), a1, a2)
    assert all(jax.tree_util.tree_leaves(same))
    assert not bool(jnp.all(a1.actor[0][0] == a3.actor[0][0]))  # the CEM draws differ → actor targets differ
    for v in i1.values():
        assert np.all(np.isfinite(np.asarray(v)))
    assert np.all(np.asarray(i1["finite"]))  # no update was dropped as non-finite
    # the model, critic and actor all moved
    for new, old in ((a1.model, agent.model), (a1.critic, agent.critic), (a1.actor, agent.actor)):
        assert float(jnp.abs(new[0][0] - old[0][0]).max()) > 0


def test_nonfinite_updates_are_dropped_and_reported():
    """A NaN in the data must not reach the weights silently: the update is dropped, info says so."""
    _, train = small_jitted()
    agent = qlmpvic.init(jax.random.PRNGKey(0), SMALL)
    b = _batch()
    bad = b._replace(z_next=b.z_next.at[0, 2].set(jnp.nan))
    a1, info = train(agent, bad, jax.random.PRNGKey(7))
    assert not bool(np.all(np.asarray(info["finite"])))
    for leaf in jax.tree_util.tree_leaves((a1.model, a1.critic, a1.actor)):
        assert np.all(np.isfinite(np.asarray(leaf)))


def test_session_is_deterministic_for_a_key():
    tb = testbed.Testbed()
    h = human.nominal()
    ctrl = session.fixed_controller()
    run = jax.jit(lambda k: session.run(tb, ctrl, None, h, k, 4, learn=False)[1])
    l1, l2, l3 = run(jax.random.PRNGKey(0)), run(jax.random.PRNGKey(0)), run(jax.random.PRNGKey(1))
    np.testing.assert_array_equal(l1.ticks.x, l2.ticks.x)
    assert not np.array_equal(np.asarray(l1.ticks.f_meas), np.asarray(l3.ticks.f_meas))


def test_testbed_conserves_energy_without_human_and_damping():
    """Undamped impedance, no human: symplectic Euler keeps H̃ = ½M v_k² + ½K e_{k-1} e_k exactly and the
    true energy within ω dt of its initial value, with no drift over 20 periods."""
    tb = testbed.Testbed(substeps=20000)  # 20 s ≈ 22 periods of ω = √50 rad/s
    h = human.make(stiffness=0.0, damping=0.0, mass=0.0, noise_std=0.0)
    x0, xd = 0.5, 0.45
    s, log = testbed.interval(tb, h, testbed.initial_state(x0), xd, 500.0, 0.0, jax.random.PRNGKey(0))
    x, v = np.asarray(log.x), np.asarray(log.v)
    x_prev = np.concatenate([[x0], x[:-1]])
    Hm = np.asarray(testbed.modified_energy(tb, x_prev, v, xd))
    E = np.asarray(testbed.energy(tb, x, v, xd))
    E0 = 0.5 * tb.stiffness * (x0 - xd) ** 2
    assert np.ptp(Hm) / Hm[0] < 1e-10
    omega = np.sqrt(tb.stiffness / tb.mass)
    assert np.max(np.abs(E - E0)) / E0 < omega * tb.dt
    assert abs(E[-2000:].mean() - E[:2000].mean()) / E0 < 1e-3  # no secular drift
    # with damping the energy must fall (the check can fail)
    _, logd = testbed.interval(tb, h, testbed.initial_state(x0), xd, 500.0, 0.1, jax.random.PRNGKey(0))
    Ed = np.asarray(testbed.energy(tb, logd.x, logd.v, xd))
    assert Ed[-1] < 0.05 * E0


def test_population_is_seeded_and_within_documented_ranges():
    p1 = human.sample_population(jax.random.PRNGKey(0), 20)
    p2 = human.sample_population(jax.random.PRNGKey(0), 20)
    p3 = human.sample_population(jax.random.PRNGKey(1), 20, payload=True)
    np.testing.assert_array_equal(p1.stiffness, p2.stiffness)
    assert not np.array_equal(p1.stiffness, p3.stiffness)
    for k, (lo, hi) in human.RANGES.items():
        vals = np.asarray(getattr(p1, k))
        assert vals.shape == (20,) and vals.min() >= lo and vals.max() <= hi
    assert np.all(np.asarray(p3.payload) == human.PAYLOAD_KG) and np.all(np.asarray(p1.payload) == 0)
    with pytest.raises(ValueError):
        human.sample_population(jax.random.PRNGKey(0), 0)
    with pytest.raises(ValueError):
        human.make(stiffness=-1.0)
    with pytest.raises(ValueError):
        testbed.Testbed(wall_low=0.8)
    with pytest.raises(ValueError):
        qlmpvic.QConfig(u_min=(0.7, 0.1), u_max=(0.3, 5.0))


def test_minimum_jerk_reference_visits_both_walls_ten_times():
    h = human.make(stroke_time=2.0, dwell_time=0.5)
    t = jnp.arange(0.0, 60.0, 1e-3)
    x = np.asarray(human.reference(h, t))
    assert x.min() == pytest.approx(0.3) and x.max() == pytest.approx(0.7)
    # mid-stroke: the min-jerk profile is at half-way with peak speed 1.875 · 0.4 / T
    assert float(human.reference(h, jnp.array(0.5 + 1.0))) == pytest.approx(0.5, abs=1e-12)
    v = np.diff(x) / 1e-3
    assert v.max() == pytest.approx(1.875 * 0.4 / 2.0, rel=1e-3)
    ups = np.sum((x[1:] >= 0.5) & (x[:-1] < 0.5))
    assert ups == 10
    assert np.all(x[t >= float(human.session_duration(h))] == 0.3)


def test_act_and_train_are_single_jitted_functions_compiled_once():
    act, train = small_jitted()
    agent = qlmpvic.init(jax.random.PRNGKey(0), SMALL)
    for z in (jnp.array([0.1, 0.5, 3.0]), jnp.array([-0.2, 0.4, -7.0])):
        act(agent, z)
    for k in (1, 2):
        train(agent, _batch(), jax.random.PRNGKey(k))
    assert act._cache_size() == 1 and train._cache_size() == 1
