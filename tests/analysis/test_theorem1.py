"""Theorem 1 (4.62)-(4.75): constants against analytic values and brute-force maxima, the
singular status, Lemma 2 against Jury's criterion, and soundness of the admissible sets against
Euler CLIK rollouts on the iiwa pose task and on a time-varying position task."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin, task
from jcbp.analysis import Clik, studies
from jcbp.analysis import theorem1 as T1

SAMPLES = 4096  # one chunk shape everywhere: one compile per task


@functools.lru_cache(maxsize=None)
def pose_bounds():
    return T1.Bounds(studies.system(), studies.case1_task())


@functools.lru_cache(maxsize=None)
def q_star():
    log = studies._clik("case1", "euler", law="task").run(studies.Q0_CASE1, 100.0, 0.01, steps=40)
    return np.asarray(log.q[-1])


A_TV, P_TV = 0.02, 2.0  # [m], [s]: p_d(t) = p(q0) + A sin(2πt/P) ŷ


@functools.lru_cache(maxsize=None)
def tv_task():
    p0, _ = studies.pose0(studies.Q0_CASE1)
    goal = task.Point(
        np.zeros(3),
        motion=lambda t: jnp.asarray(p0) + A_TV * jnp.sin(2 * jnp.pi * t / P_TV) * jnp.array([0.0, 1.0, 0.0]),
    )
    return (task.coincident(task.Point(np.zeros(3), poc=studies.POC), goal),)


def test_constants_of_an_analytic_time_varying_joint_task():
    """e = q − a sin(w t) (J_c = I): σ* = 1, δ = 1, ω = ‖a‖ w, μ = max|a_i| w² (t over a full period)."""
    sys_ = kin.System((kin.load("kr6r900"),))
    a, w = np.array([0.1, -0.3, 0.2, 0.05, 0.0, 0.15]), 2.0
    c = task.joint_target(sys_, "kr6r900", lambda t: jnp.asarray(a) * jnp.sin(w * t))
    b = T1.Bounds(sys_, [c])
    reg = T1.Region(np.full(6, -0.5), np.full(6, 0.5), 0.0, 2 * np.pi / w)
    k = b.constants(reg, samples=SAMPLES, refine_steps=20)
    assert k.status == T1.OK
    assert k.sigma_star == pytest.approx(1.0, abs=1e-9) and k.delta == pytest.approx(1.0, abs=1e-9)
    assert k.delta_prime == pytest.approx(1.0, abs=1e-9)
    assert k.omega == pytest.approx(np.linalg.norm(a) * w, rel=1e-4)  # sampling + refinement reach the max
    assert k.mu == pytest.approx(np.abs(a).max() * w**2, rel=1e-4)
    assert k.nu == pytest.approx(np.sqrt(6) * k.mu / 2)
    assert k.omega >= k.sampled["norm_e_t"] and k.mu >= k.sampled["max_hessian_norm"]


def test_pose_task_constants_match_a_brute_force_grid_over_two_joints():
    """Only q2, q4 free (others fixed): a 64 × 64 grid's extremes vs sampling + optax refinement."""
    b = pose_bounds()
    qs = q_star()
    lo, hi = qs.copy(), qs.copy()
    lo[[1, 3]] -= 0.3
    hi[[1, 3]] += 0.3
    reg = T1.Region(lo, hi)
    k = b.constants(reg, samples=SAMPLES, refine_steps=8, key=jax.random.PRNGKey(3))
    g = np.linspace(0, 1, 64)
    G1, G2 = np.meshgrid(g, g, indexing="ij")
    th = np.tile(np.concatenate([qs, [0.0]]), (64 * 64, 1))
    th[:, 1] = lo[1] + 0.6 * G1.ravel()
    th[:, 3] = lo[3] + 0.6 * G2.ravel()
    v = np.asarray(b._batch(jnp.asarray(th)))
    brute = dict(sigma=v[:, 0].min(), delta=v[:, 1].max(), mu=v[:, 3].max())
    # the estimate is a sampled extreme: never beyond the true one by more than the grid resolution
    # sampled σ* is an upper estimate of the true minimum (unsafe side): within 0.5 % of the grid here
    assert brute["sigma"] * 0.98 <= k.sigma_star <= brute["sigma"] * 1.005
    assert brute["delta"] * 0.995 <= k.delta <= brute["delta"] * 1.02
    assert (
        brute["mu"] * 0.995 <= k.mu <= brute["mu"] * 1.05
    )  # sampled μ: a lower estimate of the true max, 0.12 % below the grid here
    assert k.omega == 0.0  # constant reference


def test_pointwise_hessian_and_jacobian_match_finite_differences():
    b = pose_bounds()
    th = jnp.concatenate([jnp.asarray(q_star() + 0.05), jnp.zeros(1)])
    e = jax.jit(b.e_theta)
    h = 1e-4
    d = th.shape[0]
    I = np.eye(d) * h
    H = np.stack(
        [
            [
                (e(th + I[i] + I[j]) - e(th + I[i] - I[j]) - e(th - I[i] + I[j]) + e(th - I[i] - I[j])) / (4 * h * h)
                for j in range(d)
            ]
            for i in range(d)
        ]
    )  # (d, d, m)
    mu_fd = max(np.abs(np.linalg.eigvalsh(0.5 * (H[..., i] + H[..., i].T))).max() for i in range(6))
    J = np.stack([(e(th + I[i]) - e(th - I[i])) / (2 * h) for i in range(d)], axis=1)[:, :-1]
    v = np.asarray(b._batch(jnp.tile(th, (SAMPLES, 1))))[0]
    assert v[3] == pytest.approx(mu_fd, rel=1e-5)
    assert v[1] == pytest.approx(np.linalg.norm(J, 2), rel=1e-7)
    assert v[0] == pytest.approx(np.linalg.svd(J, compute_uv=False)[-1] ** 2, rel=1e-6)


def test_singular_region_gives_a_status_and_empty_sets_never_nan():
    b = pose_bounds()
    reg = T1.Region(np.zeros(7), np.zeros(7))  # the stretched arm: J_c loses rank
    k = b.constants(reg, samples=SAMPLES, refine_steps=0)
    assert k.status == T1.SINGULAR and k.delta_prime == np.inf
    adm = T1.admissible(np.linspace(1, 50, 5)[:, None], np.geomspace(1e-6, 1, 4)[None], 0.01, k)
    assert not adm["any"].any()
    assert not np.isnan(adm["alpha"]).any() and not np.isnan(adm["e_s"]).any()
    a1, a2 = T1.lemma2_roots(np.ones(3), 0.01, k.nu, k.delta_prime, k.omega)
    assert not np.isnan(a1).any() and not np.isnan(a2).any()
    assert T1.gamma_max_469(0.01, k.nu, k.delta_prime, k.omega) == 0.0
    assert k.as_dict()["delta_prime"] is None


def test_lemma2_roots_in_unit_interval_exactly_when_jury_holds():
    """Both roots of (4.67) in (0, 1) ⇔ γ below the bound of Lemma 2 (checked on a γ grid with numpy.roots)."""
    T, nu, dp, om = 0.01, 2.0, 5.0, 0.3
    gmax = T1.gamma_max_469(T, nu, dp, om)
    assert 0 < gmax <= 1 / T
    for g in np.linspace(0.5, 1.5 * gmax, 40):
        a1, a2 = T1.lemma2_roots(g, T, nu, dp, om)
        beta = T**2 * nu * (dp**2 * om**2 + 1)
        b = g * T - 2 - 2 * g * T**2 * nu * dp**2 * om
        c = 1 - g * T + 2 * g * T**2 * nu * dp**2 * om + g**2 * T**2 * nu * dp**2 * beta
        r = np.sort(np.roots([1, b, c]).real)
        np.testing.assert_allclose([a1, a2], r, rtol=1e-9)
        inside = (r > 0).all() and (r < 1).all()
        if g * T < 1:
            assert inside == (g < gmax), g


def test_region_and_bounds_reject_bad_input():
    with pytest.raises(ValueError):
        T1.Region(np.ones(7), np.zeros(7))
    with pytest.raises(ValueError):
        T1.Region(np.zeros(7), np.ones(7), 1.0, 0.0)
    with pytest.raises(ValueError):
        pose_bounds().constants(T1.Region(np.zeros(6), np.ones(6)))
    with pytest.raises(ValueError):
        T1.Bounds(studies.system(), [task.joint_position_limits(studies.system(), "iiwa7")])


def _direction(seed=1):
    return np.random.default_rng(seed).normal(size=7)


@pytest.fixture(scope="module")
def pose_study():
    qs = q_star()
    reg = T1.Region.around(qs, 0.1)
    return T1.study(
        studies._clik("case1", "euler", law="task"),
        pose_bounds(),
        reg,
        qs,
        _direction(),
        np.geomspace(1e-5, 0.08, 8),
        (0.05, 0.2, 0.5, 0.9, 1.5, 2.2),
        0.01,
        120,
        samples=SAMPLES,
    )


def test_bound_is_sound_on_the_iiwa_pose_task(pose_study):
    c = pose_study["counts"]
    assert c["admissible_in_Q"] > 0  # not vacuous
    assert c["admitted_but_diverged"] == 0 and c["admitted_above_envelope"] == 0
    # and conservative: the rollouts converge on a larger set than the theorem admits
    assert c["converged"] > c["admissible"]


@functools.lru_cache(maxsize=None)
def tv_clik():
    return Clik(studies.system(), tv_task(), integrator="euler")


def test_bound_is_sound_on_a_time_varying_position_task():
    reg = T1.Region.around(studies.Q0_CASE1, 0.15, 0.0, 1.0)
    out = T1.study(
        tv_clik(),
        T1.Bounds(studies.system(), tv_task()),
        reg,
        studies.Q0_CASE1,
        _direction(2),
        np.geomspace(1e-5, 0.08, 8),
        (0.05, 0.2, 0.5, 0.9, 1.5, 2.2),
        0.01,
        100,
        samples=SAMPLES,
        abs_tol=1e-4,
    )
    k = out["constants"]
    assert k.omega == pytest.approx(A_TV * 2 * np.pi / P_TV, rel=1e-3)  # max ‖e_t‖ = A 2π/P
    c = out["counts"]
    assert c["admissible_in_Q"] > 0
    assert c["admitted_but_diverged"] == 0 and c["admitted_above_envelope"] == 0
