"""The region-of-attraction certificate (analysis.attraction): its enclosures against arb and jax,
its cell bounds against the CLIK map at random points of random cells, wrong claims refused, and
certified starts converging in rollouts without leaving the box.

Oracles: python-flint's arb (the iiwa7 forward kinematics with rotation matrices at 128 bits, as in
test_rigorous); jax's float64 J_c, J and `Clik.step` (the map the certificate is about; its rounding,
~1e-16 relative, is far below every margin checked); rollouts of `Clik`. Small sizes: a few cells,
one Clik per integrator (the full study: `jcbp reproduce region`).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import task
from jcbp.analysis import attraction as A
from jcbp.analysis import studies
from jcbp.analysis.clik import Clik

flint = pytest.importorskip("flint")
from tests.analysis.test_rigorous import _arb_fk  # noqa: E402  (the arb FK oracle, one copy)

A_T = 0.5  # γT of the cell checks
RADIUS = 0.02  # [rad] the certified box in the end-to-end test


@pytest.fixture(scope="module")
def reg():
    return A._Region(studies.system(), studies.case1_task(), chunk=8)


@functools.cache
def clik(integrator):
    return Clik(studies.system(), studies.case1_task(), integrator=integrator)


@functools.cache
def _lin_jit():
    c = clik("euler")
    return jax.jit(lambda q: (lambda lin: (lin.e, lin.J_c, lin.J))(task.linearise(c.system, c.constraints, q, 0.0)))


def _lin(q):
    return tuple(np.asarray(x) for x in _lin_jit()(jnp.asarray(q, float)))


@functools.cache
def _step(integrator):
    c = clik(integrator)
    return jax.jit(lambda q: q + c.step(q, 0.0, A_T / 0.01, 0.01) * 0.01)


def test_norm_e_encloses_arb_fk(reg):
    rng = np.random.default_rng(0)
    qs = studies.q_star()[None] + 0.05 * rng.normal(size=(2, 7))
    enc = reg.norm_e(qs)
    flint.ctx.prec = 128
    try:
        for k, q in enumerate(qs):
            f = _arb_fk(reg.rc.robot, reg.rc.frame, [flint.arb(float(x)) for x in q], reg.qd, reg.pd)
            n = sum((x * x for x in f), flint.arb(0)).sqrt()
            assert enc.lo[k] <= n.lower() and n.upper() <= enc.hi[k]
            assert enc.hi[k] - enc.lo[k] < 1e-13
    finally:
        flint.ctx.prec = 53


def test_L_o_encloses_Jc_times_the_geometric_pseudo_inverse_over_a_cell(reg):
    """J_c J^# = Λ = diag(I, L_o) (the module docstring's fact (i)), inside the cell's enclosure."""
    rng = np.random.default_rng(1)
    c, h = studies.q_star() + 0.1 * rng.normal(size=7), np.full(7, 0.01)
    _, po = reg._jets0(c[None])
    h1 = 0.5 * h.sum() * (1 + 1e-12)
    Lo = reg.L_o(type(po)(po.lo - h1, po.hi + h1))
    for q in c + h * rng.uniform(-1, 1, size=(6, 7)):
        _, Jc, J = _lin(q)
        Lam = Jc @ np.linalg.pinv(J)
        np.testing.assert_allclose(Lam[:3], np.eye(6)[:3], atol=1e-12)
        np.testing.assert_allclose(Lam[3:, :3], 0.0, atol=1e-12)
        assert np.all(Lo.contains(Lam[None, 3:, 3:], atol=1e-13))
        assert np.linalg.norm(Lam[3:, 3:], 2) <= 0.5 + 1e-12  # ‖L_o‖ ≤ ½
    assert np.all(Lo.hi - Lo.lo < 0.1)  # and the enclosure is not vacuous


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_cell_bounds_hold_for_the_clik_map_at_random_points(reg, integrator):
    rng = np.random.default_rng(2)
    qs, level = studies.q_star(), 0.004
    C = qs + np.array([[0.0] * 7, [0.004, -0.003, 0.002, 0.0, 0.003, -0.002, 0.001]])
    H = np.full((2, 7), 0.002)
    st, s_lo, s_hi, rho, tau, need = reg.cell_bounds(C, H, A_T, integrator, level, np.full(2, 0.015))
    assert np.all(st == A.CERTIFIED) and np.all(rho < 1)
    worst = 0.0
    for k in range(2):
        for q in C[k] + H[k] * rng.uniform(-1, 1, size=(12, 7)):
            e0 = np.linalg.norm(_lin(q)[0])
            assert s_lo[k] <= e0 and (e0 <= s_hi[k] or s_hi[k] == level)
            if e0 > level:
                continue
            q1 = np.asarray(_step(integrator)(jnp.asarray(q)))
            e1 = np.linalg.norm(_lin(q1)[0])
            assert e1 <= rho[k] * e0 * (1 + 1e-12) + 1e-15
            assert np.linalg.norm(q1 - q) <= tau[k] * e0 * (1 + 1e-12) + 1e-15
            worst = max(worst, e1 / e0)
    assert rho.max() - worst < 0.25  # the bound is near what the map attains


def test_wrong_claims_are_refused(reg):
    qs = studies.q_star()
    kw = dict(integrator="euler", gamma_T=A_T, centre=qs, radius=0.01, max_cells=16, _region=reg)
    ok = A.certify_region(None, None, level=0.0005, **kw)
    assert ok.certified and ok.rho < 1
    # a ρ below the linear rate 1 − γT/2 cannot hold near the goal: no cell is certified
    assert not A.certify_region(None, None, level=0.0005, rho_max=1 - A_T / 2 - 0.01, **kw).certified
    # a cell budget too small to resolve the box: open cells remain, nothing is claimed
    assert not A.certify_region(None, None, level=0.0005, **{**kw, "radius": 0.05, "max_cells": 2}).certified
    # membership: q* is in S; a point near the box's face with ‖e‖ > d/κ is not, nor one outside
    assert ok.contains(qs[None])[0]
    near_face = qs.copy()
    near_face[1] += 0.0099
    out = qs.copy()
    out[1] += 0.011
    assert not ok.contains(np.stack([near_face, out])).any()
    assert 0 < ok.half_width(qs) < 0.01


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_certified_starts_converge_and_stay_in_the_box(reg, integrator):
    qs = studies.q_star()
    lev, kap = A.guess_level(integrator, A_T, RADIUS, 5.25)
    cert = A.certify_region(None, None, integrator=integrator, gamma_T=A_T, centre=qs, radius=RADIUS, level=lev,
                            kappa_max=kap, max_cells=64, h_split=RADIUS, _region=reg)  # fmt: skip
    assert cert.certified and cert.rho < 1
    Q, _ = A.slice_grid(qs, RADIUS, 41)
    inside = cert.contains(Q)
    assert inside.sum() >= 3  # q* and its neighbours on the grid
    steps = 60
    log = clik(integrator).batch(jnp.asarray(Q[inside]), A_T / 0.01, 0.01, steps=steps)
    q, e = np.asarray(log.q), np.asarray(log.e_norm)
    assert np.all((q >= cert.box_lo - 1e-12) & (q <= cert.box_hi + 1e-12))  # the runs never leave the box
    k = np.arange(steps)
    assert np.all(e <= e[:, :1] * cert.rho**k * (1 + 1e-9) + 1e-14)  # ‖e_k‖ ≤ ρᵏ ‖e_0‖
    assert np.all(e[:, -1] < 1e-6 + e[:, 0] * cert.rho ** (steps - 1))
