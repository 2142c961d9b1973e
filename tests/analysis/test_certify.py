"""Certified Theorem-1 constants (analysis.certify) and Theorem 1 for two priority levels.

Oracles: the analytic derivative bounds against autodiff third derivatives at random
configurations; the certified σ*, δ, μ against every sampled value (theorem1.Bounds, sampling +
refinement), every corner of the box and random points; the prioritised law against the levels it
must meet; the two-level condition against rollouts. One Certifier (studies.certifier) is compiled
once for the session (~35 s) and shared with test_cli's theorem1 run.
"""

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin, task
from jcbp.analysis import PriorityClik, certify, studies
from jcbp.analysis import theorem1 as T1

SAMPLES = 4096  # as test_theorem1: one sampling compile


@functools.lru_cache(maxsize=None)
def region():
    return T1.Region.around(studies.q_star(), studies.R_T1)


@pytest.fixture(scope="module")
def certified():
    return studies.certifier().constants(region(), tol=0.02, max_cells=256)  # as theorem1_study(short=True)


@pytest.fixture(scope="module")
def sampled():
    return T1.Bounds(studies.system(), studies.case1_task()).constants(region(), samples=SAMPLES, refine_steps=10)


def test_derivative_bounds_hold_at_random_configurations():
    """‖D³f(q)‖_F ≤ K3 (the whole third-derivative tensor of the pose error) anywhere in the joint range."""
    cf = studies.certifier()
    d = cf.derivs
    assert d.rho[0] == pytest.approx(1.116, abs=1e-3) and list(d.rho) == sorted(d.rho, reverse=True)
    r = studies.system().robots[0]
    qs = np.random.default_rng(0).uniform(np.maximum(r.q_min, -3), np.minimum(r.q_max, 3), size=(16, 7))
    D3 = np.asarray(jax.jit(jax.vmap(jax.jacfwd(jax.jacfwd(jax.jacfwd(cf._f)))))(jnp.asarray(qs)))
    fro = np.sqrt((D3**2).sum(axis=(1, 2, 3, 4)))
    assert np.all(fro <= d.K3) and fro.max() > 0.2 * d.K3  # holds, and not vacuous


def test_certified_constants_bound_every_sampled_and_corner_value(certified, sampled):
    c = certified.constants
    assert c.status == T1.OK and c.sigma_star > 0
    assert c.sigma_star <= sampled.sigma_star and c.delta >= sampled.delta and c.mu >= sampled.mu
    assert c.delta_prime >= sampled.delta_prime and c.nu >= sampled.nu
    reg = region()
    corners = np.array([np.where(s, reg.q_hi, reg.q_lo) for s in itertools.product((False, True), repeat=7)])
    inner = np.random.default_rng(5).uniform(reg.q_lo, reg.q_hi, size=(SAMPLES - len(corners), 7))
    th = np.concatenate([np.concatenate([corners, inner]), np.zeros((SAMPLES, 1))], axis=1)
    v = np.asarray(T1.Bounds(studies.system(), studies.case1_task())._batch(jnp.asarray(th)))  # (σ, δ, ‖e_t‖, μ)
    assert v[:, 0].min() >= c.sigma_star and v[:, 1].max() <= c.delta and v[:, 3].max() <= c.mu
    # the search's own attained values lie between, within its reported gap
    a = certified.attained
    assert c.sigma_star <= a["sigma_star"] and a["delta"] <= c.delta and a["mu_q"] <= c.mu
    assert certified.gap["sigma_star"] < 0.15 and certified.gap["delta"] < 0.01 and certified.gap["mu_q"] < 0.02


def test_certifier_rejects_what_it_cannot_bound():
    with pytest.raises(TypeError):
        certify.derivative_bounds(studies.system(), studies.case1_task().constraint())
    sys_ = kin.System((kin.load("omnibase"),))
    with pytest.raises(ValueError):  # a mobile base: prismatic joints
        certify.derivative_bounds(
            sys_,
            studies.PoseTarget(
                ("omnibase", sys_.robots[0].frame_names[0]), lambda t: jnp.zeros(3), lambda t: jnp.array([1.0, 0, 0, 0])
            ),
        )
    with pytest.raises(ValueError):
        studies.certifier().constants(T1.Region(np.zeros(6), np.ones(6)))


@functools.lru_cache(maxsize=None)
def priority_clik():
    return PriorityClik(studies.system(), studies.level_constraints(studies.case1_task()))


def test_priority_clik_meets_both_levels():
    """J_l q̇ = −γ e_l for both levels (constant goal) where the stacked J_c has full row rank."""
    pc = priority_clik()
    q, g = jnp.asarray(studies.q_star() + 0.01), 30.0
    e, Jc, _ = pc.linearise(q, 0.0)
    qd = jax.jit(pc.velocity)(q, 0.0, g)
    np.testing.assert_allclose(Jc @ qd, -g * e, atol=1e-10)
    assert pc.dims == (3, 3)
    with pytest.raises(ValueError):
        PriorityClik(studies.system(), [[], [task.joint_target(studies.system(), "iiwa7", lambda t: jnp.zeros(7))]])


def test_priority_constants_of_one_level_and_bad_levels(certified):
    c = certified.constants
    one = T1.priority_constants(c, (6,))
    assert one.delta_prime == pytest.approx(1 / np.sqrt(c.sigma_star)) and one.nu == pytest.approx(c.nu)
    two = T1.priority_constants(c, (3, 3))
    eta = 1 / np.sqrt(c.sigma_star)
    assert two.delta_prime == pytest.approx(eta * (1 + c.delta * eta)) and two.nu == pytest.approx(np.sqrt(3) * c.mu)
    with pytest.raises(ValueError):
        T1.priority_constants(c, (3, 2))


def test_two_level_condition_admits_only_converging_points(certified):
    """Every (γ, s₀) the two-level condition admits converges in its rollout and stays under the
    envelope (4.72); the rollouts converge on a larger set (conservative)."""
    r = T1.study_levels(
        priority_clik(),
        certified.constants,
        region(),
        studies.q_star(),
        np.random.default_rng(1).normal(size=7),
        np.geomspace(1e-5, 0.9 * studies.R_T1, 6),
        (0.05, 0.5, 0.9, 1.6),
        studies.T_T1,
        150,
    )
    n = r["counts"]
    assert n["admissible_in_Q"] > 0
    assert n["admitted_but_diverged"] == 0 and n["admitted_above_envelope"] == 0
    assert n["converged"] > n["admissible"]
