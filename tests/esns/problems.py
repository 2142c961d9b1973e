"""Random prioritised problems for the eSNS tests, drawn by hypothesis and padded to one shape.

Every problem (n ≤ N_MAX DoF, ≤ LEVELS_MAX levels, ≤ M_MAX equality and ≤ L_MAX inequality rows
per level) is embedded in the same static shape: unused DoFs are zero columns with H = I and
u_ref = 0 there (they stay exactly 0), unused rows are masked, missing levels are empty. So one
compiled solver serves all of them, batched with vmap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from jcbp import esns

N_MAX, LEVELS_MAX, M_MAX, L_MAX = 17, 4, 6, 8

CONSTRAINT_KINDS = ("random", "box", "dependent", "zero", "in_task_span", "contradictory")


@dataclass(frozen=True)
class Spec:
    n: int
    levels: tuple  # per level: (m, rank_deficient, l, kinds tuple)
    metric: str  # "identity" | "spd" | "ill"
    u_ref: bool
    b_exponent: float  # |b'| ~ 10**b_exponent
    drift: bool
    width: float  # bound half-width scale
    seed: int


@st.composite
def specs(draw, max_levels=LEVELS_MAX, shape=None):
    """shape: (n, levels, m, l) maxima, default (N_MAX, LEVELS_MAX, M_MAX, L_MAX)."""
    n_max, lv_max, m_max, l_max = shape or (N_MAX, LEVELS_MAX, M_MAX, L_MAX)
    n = draw(st.integers(min(3, n_max), n_max))
    nl = draw(st.integers(1, min(max_levels, lv_max)))
    levels = []
    for _ in range(nl):
        m = draw(st.integers(0, min(m_max, n)))
        l = draw(st.integers(0, l_max))
        kinds = tuple(
            draw(st.sampled_from(CONSTRAINT_KINDS[:5] if draw(st.integers(0, 9)) else CONSTRAINT_KINDS))
            for _ in range(l)
        )
        levels.append((m, m > 1 and draw(st.integers(0, 5)) == 0, l, kinds))
    return Spec(
        n=n,
        levels=tuple(levels),
        metric=draw(st.sampled_from(("identity", "spd", "ill"))),
        u_ref=draw(st.booleans()),
        b_exponent=draw(st.sampled_from((-9.0, -3.0, 0.0, 0.0, 0.5, 1.0))),
        drift=draw(st.booleans()),
        width=draw(st.sampled_from((0.05, 0.3, 1.0, 3.0))),
        seed=draw(st.integers(0, 2**31 - 1)),
    )


def build(spec: Spec):
    """Dense arrays of the problem in its own size (n, real levels): dict of lists."""
    rng = np.random.default_rng(spec.seed)
    n = spec.n
    if spec.metric == "identity":
        H = np.eye(n)
    else:
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        ev = np.exp(rng.uniform(0, np.log(10.0 if spec.metric == "spd" else 1e3), size=n))
        H = (Q * ev) @ Q.T
        H = 0.5 * (H + H.T)
    u_ref = rng.normal(size=n) if spec.u_ref else np.zeros(n)
    u_f = rng.normal(size=n)  # a point that meets every non-contradictory inequality
    levels = []
    A_prev = []
    for m, deficient, l, kinds in spec.levels:
        if m:
            if deficient:
                r = rng.integers(1, m)
                A = rng.normal(size=(m, r)) @ rng.normal(size=(r, n))
            else:
                A = rng.normal(size=(m, n))
            b = 10.0**spec.b_exponent * (A @ (3.0 * rng.normal(size=n)))
            drift = 0.3 * rng.normal(size=m) if spec.drift else np.zeros(m)
        else:
            A, b, drift = np.zeros((0, n)), np.zeros(0), np.zeros(0)
        C = np.zeros((l, n))
        lo = np.zeros(l)
        hi = np.zeros(l)
        for i, kind in enumerate(kinds):
            if kind == "box":
                C[i, rng.integers(n)] = 1.0
            elif kind == "dependent" and i:
                C[i] = rng.normal() * C[i - 1] + (0 if rng.integers(2) else rng.normal() * C[max(i - 2, 0)])
            elif kind == "zero":
                pass
            elif kind == "in_task_span" and A_prev:
                Ap = np.concatenate(A_prev)
                C[i] = rng.normal(size=Ap.shape[0]) @ Ap
            else:
                C[i] = rng.normal(size=n)
            c = C[i] @ u_f
            w1, w2 = spec.width * rng.uniform(0.1, 2.0, size=2)
            lo[i], hi[i] = c - w1, c + w2
            if rng.integers(6) == 0:
                lo[i] = -np.inf
            elif rng.integers(6) == 0:
                hi[i] = np.inf
            if kind == "contradictory" and i:
                C[i] = C[i - 1]
                finite_lo = lo[i - 1] if np.isfinite(lo[i - 1]) else hi[i - 1] - 1.0
                lo[i], hi[i] = finite_lo - 2.0, finite_lo - 1.0
            if kind == "zero" and not (lo[i] <= 0 <= hi[i]) and rng.integers(2):
                lo[i], hi[i] = min(lo[i], -0.1), max(hi[i], 0.1)  # mostly harmless zero rows
        levels.append(dict(A=A, b=b, drift=drift, C=C, lower=lo, upper=hi))
        if m:
            A_prev.append(A)
    return dict(H=H, u_ref=u_ref, levels=levels)


def padded(spec: Spec, shape=None):
    """The problem embedded in the common shape (N_MAX DoF, LEVELS_MAX levels, M_MAX/L_MAX rows,
    or the (n, levels, m, l) of `shape`)."""
    N_, LV_, M_, L_ = shape or (N_MAX, LEVELS_MAX, M_MAX, L_MAX)
    raw = build(spec)
    n = spec.n
    H = np.eye(N_)
    H[:n, :n] = raw["H"]
    u_ref = np.zeros(N_)
    u_ref[:n] = raw["u_ref"]
    levels = []
    for k in range(LV_):
        A = np.zeros((M_, N_))
        b = np.zeros(M_)
        drift = np.zeros(M_)
        em = np.zeros(M_, bool)
        C = np.zeros((L_, N_))
        lo = np.full(L_, -np.inf)
        hi = np.full(L_, np.inf)
        im = np.zeros(L_, bool)
        if k < len(raw["levels"]):
            lv = raw["levels"][k]
            m, l = lv["A"].shape[0], lv["C"].shape[0]
            A[:m, :n], b[:m], drift[:m], em[:m] = lv["A"], lv["b"], lv["drift"], True
            C[:l, :n], lo[:l], hi[:l], im[:l] = lv["C"], lv["lower"], lv["upper"], True
        levels.append(dict(A=A, b=b, drift=drift, eq_mask=em, C=C, lower=lo, upper=hi, iq_mask=im))
    return dict(H=H, u_ref=u_ref, levels=levels)


def problem_of(raw) -> esns.Problem:
    return esns.Problem(levels=tuple(esns.Level(**lv) for lv in raw["levels"]), metric=raw["H"], u_ref=raw["u_ref"])


def stacked_problem(specs_, shape=None) -> esns.Problem:
    """A batched Problem (leading axis) of padded problems."""
    raws = [padded(s, shape) for s in specs_]
    levels = []
    for k in range(len(raws[0]["levels"])):
        levels.append(
            esns.Level(**{key: np.stack([r["levels"][k][key] for r in raws]) for key in raws[0]["levels"][k]})
        )
    return esns.Problem(
        levels=tuple(levels), metric=np.stack([r["H"] for r in raws]), u_ref=np.stack([r["u_ref"] for r in raws])
    )


def unstack(sol, i):
    """Element i of a batched Solution as NumPy arrays."""
    import jax

    return jax.tree.map(lambda x: np.asarray(x[i]), sol)
