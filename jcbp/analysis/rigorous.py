"""Theorem 1's constants certified in outward-rounded interval arithmetic (`interval`).

`RigorousCertifier` is `certify.Certifier`'s branch-and-bound with every number of a cell bound
enclosed: the centre's f, J, H, D³f by `interval.pose_jets` (closed forms, arb for cos/sin), the
global K3, K4 by `derivative_bounds` (segment lengths from the enclosed FK, sums and roots rounded
up), the vertex matrices J + DJ[s∘h], M + DM[s∘h], H_i + D³f_i[s∘h] as interval matrices, and
their eigenvalue bounds verified: λ_min(B) ≥ s is proved by an interval Cholesky factorisation of
B − sI (if it runs with positive pivots, every symmetric matrix in the interval matrix is positive
definite: the exact factor of each lies in the computed intervals), λ_max(B) ≤ s by one of sI − B;
s is the float estimate of the midpoint's eigenvalue moved by the radius's Frobenius norm. Where a
verification fails the bound falls back to ±‖B‖_F (rigorous, loose) and the cell is split again.
The Taylor-model inequalities themselves are `certify`'s (its docstring); nothing of a cell's bound
comes from float arithmetic that is not enclosed. What is not covered: the model is the float
model's numbers taken as exact (normalised quaternions and axes, see `interval`), and the reference's
bounds ω, sup |p̈_d| are still the caller's (`ref_speed`, `ref_accel`).
"""

from __future__ import annotations

import itertools

import numpy as np

from . import interval as iv
from .certify import Certifier, DerivativeBounds
from .clik import PoseTarget


def derivative_bounds(system, target: PoseTarget) -> DerivativeBounds:
    """`certify.derivative_bounds` with outward rounding: K3, K4 as upper bounds."""
    robot_name, frame = target.poc
    r = system.robot(robot_name)
    fi = r.frame_index(frame)
    _, _, kin = iv.pose_jets(r, frame, np.asarray(target.quat_d(0.0)), np.asarray(r.qpos0)[None], order=1)
    pts = [kin["anchors"][j] for j in range(r.dof)] + [kin["p"]]
    seg = [(pts[i + 1] - pts[i]).sqr().sum(-1).sqrt() for i in range(r.dof)]  # (1,) each
    rho, acc = [], iv.Interval.point(np.zeros(1))
    for s in seg[::-1]:
        acc = acc + s
        rho.append(acc)
    rho = rho[::-1]
    rr = r.dof

    def frob(k):
        tot = iv.Interval.point(np.zeros(1))
        for i in range(rr):
            tot = tot + rho[i].sqr() * float((i + 1) ** k - i**k)  # counts are exact small integers
        return tot.sqrt()

    P3, P4 = frob(3), frob(4)
    rrI = iv.Interval.point(np.array([float(rr)]))
    O3 = rrI * rrI.sqrt() * 0.125
    O4 = rrI * rrI * 0.0625
    K3 = (P3.sqr() + O3.sqr()).sqrt()
    K4 = (P4.sqr() + O4.sqr()).sqrt()
    del fi
    return DerivativeBounds(
        K3=float(K3.hi[0]),
        K4=float(K4.hi[0]),
        rho=tuple(float(x.hi[0]) for x in rho),
        P3=float(P3.hi[0]),
        P4=float(P4.hi[0]),
        O3=float(O3.hi[0]),
        O4=float(O4.hi[0]),
    )


def cholesky_ok(A: iv.Interval) -> np.ndarray:
    """True where the interval Cholesky of the symmetric interval matrices A (…, k, k) runs with
    positive pivots: then every symmetric matrix in A is positive definite."""
    k = A.shape[-1]
    L = {}
    ok = np.ones(A.shape[:-2], bool)
    for j in range(k):
        d = A[..., j, j]
        for m in range(j):
            d = d - L[j, m].sqr()
        ok &= d.lo > 0
        d = iv.Interval(np.where(ok, d.lo, 1.0), np.where(ok, d.hi, 1.0))  # failed ones: continue harmlessly
        L[j, j] = d.sqrt()
        for i in range(j + 1, k):
            x = A[..., i, j]
            for m in range(j):
                x = x - L[i, m] * L[j, m]
            L[i, j] = x / L[j, j]
    return ok


def _shift(B: iv.Interval, s, sign):
    """sign = +1: B − sI; −1: sI − B (s (…,) floats)."""
    k = B.shape[-1]
    eye = np.eye(k)
    S = iv.Interval.point(s[..., None, None] * eye)
    return B - S if sign > 0 else S - B


def frobenius_upper(B: iv.Interval) -> np.ndarray:
    return iv.Interval.point(B.mag()).sqr().sum(-1).sum(-1).sqrt().hi


def eig_bounds(B: iv.Interval, want: str) -> np.ndarray:
    """Verified λ_min lower bound (want "min") or λ_max upper bound ("max") of symmetric interval
    matrices B (…, k, k)."""
    mid, rad = B.mid, B.rad
    lam = np.linalg.eigvalsh(0.5 * (mid + np.swapaxes(mid, -1, -2)))
    r = np.sqrt(np.sum(rad**2, axis=(-1, -2)))
    fro = frobenius_upper(B)
    if want == "min":
        s = lam[..., 0] - 1.001 * r - 1e-13 * (1 + np.abs(lam).max(-1))
        ok = cholesky_ok(_shift(B, s, +1))
        return np.where(ok, s, -fro)
    s = lam[..., -1] + 1.001 * r + 1e-13 * (1 + np.abs(lam).max(-1))
    ok = cholesky_ok(_shift(B, s, -1))
    return np.where(ok, s, fro)


class RigorousCertifier(Certifier):
    """`certify.Certifier` with every cell bound enclosed in interval arithmetic (module docstring).
    Same `constants(region, …)` interface and search; `chunk` cells are evaluated per numpy batch."""

    def __init__(self, system, target: PoseTarget, *, chunk: int = 16):
        if not isinstance(target, PoseTarget):
            raise TypeError(f"RigorousCertifier needs a clik.PoseTarget, got {type(target).__name__}")
        self.system, self.target = system, target
        self.m, self.n = 6, system.dof
        self.chunk = int(chunk)
        robot_name, self.frame = target.poc
        self.robot = system.robot(robot_name)
        if system.dof != self.robot.dof:
            raise ValueError("RigorousCertifier: one-robot systems only")
        self._quat_d = np.asarray(target.quat_d(0.0), float)
        self._pos_d = np.asarray(target.pos_d(0.0), float)
        self.derivs = derivative_bounds(system, target)
        self._S = np.array(list(itertools.product((-1.0, 1.0), repeat=self.n)))
        self._quat = self._quat_margin
        self._bar = None

    def _quat_margin(self, c):
        """Lower bounds of |⟨p_o(c), p_o,d⟩| (rigorous) at points c (N, n)."""
        (_,), po, _ = iv.pose_jets(self.robot, self.frame, self._quat_d, np.asarray(c), order=0)
        return (po * iv.Interval.point(np.broadcast_to(self._quat_d, po.shape))).sum(-1).lo

    def jets(self, c):
        return iv.pose_jets(self.robot, self.frame, self._quat_d, c, pos_d=self._pos_d, order=3)[0]

    def _cells(self, c, h):
        """(centre values (N, 3) floats, bounds (N, 3): σ* lower, δ upper, μ_q upper — rigorous)."""
        parts = self.cell_parts(c, h)
        return parts["centre"], np.stack([parts["sigma"], parts["delta"], parts["mu"]], -1)

    def cell_parts(self, c, h) -> dict:
        """The cell bounds of `_cells` (sigma, delta, mu (N,), rigorous) with two more, for
        `attraction`: sigma_weyl (N,) a second lower bound of λ_min(J Jᵀ) on the cell, (σ_min(J(c)) −
        sup ‖J(c + d) − J(c)‖₂)², the sup ≤ max_s ‖DJ(c)[s ∘ h]‖₂ + ½ D₂ (Weyl for singular values);
        centre (N, 3) the float values at c."""
        _, J, H, D3 = self.jets(c)
        d = self.derivs
        P = iv.Interval.point
        hI = P(h)
        r2 = hI.sqr().sum(-1)
        r3 = r2 * r2.sqrt()
        V = P(self._S[None] * h[:, None, :])  # (N, V, n) exact: ±h
        # ‖D²J(ξ)[d, d]‖_F ≤ min(ℓ1 form of |D³f(c)|, ‖D³f(c)‖_F ‖h‖²) + K4 ‖h‖³
        A = P(D3.mag())  # (N, m, n, n, n)
        hh = hI.expand(-1) * hI.expand(-2)  # (N, n, n)
        l1 = (A * hh[:, None, None]).sum(-1).sum(-1).sqr().sum(-1).sum(-1).sqrt()
        F3 = A.sqr().sum(-1).sum(-1).sum(-1).sum(-1).sqrt() * r2
        d2J_hi = np.minimum(l1.hi, F3.hi)
        d2J = iv.Interval(0.0 * d2J_hi, d2J_hi) + r3 * d.K4
        # vertex Jacobians: DJ(c)[v] = Σ_b v_b H[:, :, b]
        Hb = H.expand(1)  # (N, 1, m, n, n)
        DJv = (V.expand(2).expand(2) * Hb).sum(-1)  # (N, V, m, n)
        Jv = J.expand(1) + DJv
        top = eig_bounds(iv.matmul(Jv, Jv.swap()), "max").max(-1)
        delta = iv.Interval.point(top).sqrt() + d2J * 0.5
        gmax = eig_bounds(iv.matmul(DJv, DJv.swap()), "max").max(-1)
        g = iv.Interval.point(gmax).sqrt() + r2 * d.K3
        M = iv.matmul(J, J.swap())
        dM = iv.matmul(DJv, J.expand(1).swap())
        Mv = M.expand(1) + dM + dM.swap()
        lam_min = eig_bounds(Mv, "min").min(-1)
        sigma = iv.Interval.point(lam_min) - (delta * d2J + g.sqr())
        Hv = H.expand(1) + (V.expand(2).expand(2).expand(2) * D3.expand(1)).sum(-1)  # (N, V, m, n, n)
        Hv = (Hv + Hv.swap()) * 0.5
        hmax = np.maximum(eig_bounds(Hv, "max"), -eig_bounds(Hv, "min")).max(-1).max(-1)
        mu = iv.Interval.point(hmax) + r2 * d.K4 * 0.5
        Jm, Hm = J.mid, H.mid
        lam = np.linalg.eigvalsh(Jm @ np.swapaxes(Jm, -1, -2))
        ev = np.linalg.eigvalsh(0.5 * (Hm + np.swapaxes(Hm, -1, -2)))
        centre = np.stack([lam[:, 0], np.sqrt(lam[:, -1]), np.abs(ev).max(-1).max(-1)], -1)
        s_c = iv.Interval.point(np.maximum(eig_bounds(M, "min"), 0.0)).sqrt()  # σ_min(J(c)) ≥ this
        move = iv.Interval.point(gmax).sqrt() + d2J * 0.5  # ≥ sup_d ‖J(c + d) − J(c)‖₂
        weyl = s_c - move
        sigma_weyl = np.where(weyl.lo > 0, weyl.sqr().lo, -np.inf)
        return dict(centre=centre, sigma=sigma.lo, delta=delta.hi, mu=mu.hi, sigma_weyl=sigma_weyl)

    def _evaluate(self, C, Hw):
        cen, bnd = [], []
        for s in range(0, len(C), self.chunk):
            a, b = self._cells(np.asarray(C[s : s + self.chunk]), np.asarray(Hw[s : s + self.chunk]))
            cen.append(a)
            bnd.append(b)
            if self._bar is not None:
                self._bar.update(len(a))
        return np.concatenate(cen), np.concatenate(bnd)

    def constants(self, region, *, progress: bool = False, **kw):
        """`certify.Certifier.constants` (same arguments), rigorous; progress: a tqdm bar over the
        cells evaluated (up to max_cells)."""
        self._bar = None
        if progress:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=kw.get("max_cells", 20000), desc="cells", unit="cell")
        try:
            return self._finish(super().constants(region, **kw))
        finally:
            if self._bar is not None:
                self._bar.close()
            self._bar = None

    def _finish(self, cert):
        """δ′ = δ/σ* and ν = √m μ / 2 rounded up (the base class computes them in float)."""
        from .theorem1 import OK

        c = cert.constants
        if c.status == OK:
            dp = (iv.Interval.point(np.array([c.delta])) / iv.Interval.point(np.array([c.sigma_star]))).hi[0]
            c.delta_prime = float(dp)
        m = iv.Interval.point(np.array([float(c.m)]))
        c.nu = float((m.sqrt() * c.mu * 0.5).hi[0])
        return cert

    def refuted(self, points, *, sigma_star=None, delta=None, mu_q=None) -> dict:
        """Which claimed constants the enclosures at the points (N, n) prove false: σ* claimed ≤
        σ_min(J Jᵀ)(c) fails where the upper bound of λ_min(J Jᵀ)(c) (a Rayleigh quotient of the
        float eigenvector, in intervals) is below the claim; δ fails where the lower bound of
        ‖J(c)‖₂ (Rayleigh quotient of the top eigenvector) is above the claim; μ_q likewise with the
        rows' Hessians. Returns {name: True if refuted at some point} for the claims given."""
        _, J, H, _ = self.jets(np.atleast_2d(points))
        out = {}

        def rayleigh(B, which):
            lam, vec = np.linalg.eigh(B.mid)
            v = iv.Interval.point(vec[..., :, which])  # (…, k)
            num = (iv.matmul(B, v.expand(-1))[..., 0] * v).sum(-1)
            return num / (v.sqr().sum(-1)), lam

        M = iv.matmul(J, J.swap())
        if sigma_star is not None:
            r, _ = rayleigh(M, 0)
            out["sigma_star"] = bool(np.any(r.hi < sigma_star))
        if delta is not None:
            r, _ = rayleigh(M, -1)
            out["delta"] = bool(np.any(r.sqrt().lo > delta))
        if mu_q is not None:
            Hs = (H + H.swap()) * 0.5
            top, _ = rayleigh(Hs, -1)
            bot, _ = rayleigh(Hs, 0)
            low = np.maximum(top.lo, -bot.hi)  # |λ| ≥ these, rigorously
            out["mu_q"] = bool(np.any(low > mu_q))
        return out


def priority_constants(c, dims):
    """`theorem1.priority_constants` with outward rounding: A = η (1 + δη)^{L−1} (η = 1/√σ*),
    Ω/A and ν̄ = Σ_l √m_l μ / 2 as upper bounds (σ* of c a certified lower bound, δ, μ, ω upper)."""
    from . import theorem1

    out = theorem1.priority_constants(c, dims)
    if out.status != theorem1.OK:
        return out
    P = iv.Interval.point
    eta = P(np.array([1.0])) / P(np.array([c.sigma_star])).sqrt()
    L = len(dims)
    a = []
    for j in range(L):
        x = eta
        for _ in range(L - 1 - j):
            x = x * (P(np.array([1.0])) + eta * c.delta)
        a.append(x)
    A = max(float(x.hi[0]) for x in a)
    tot = a[0]
    for x in a[1:]:
        tot = tot + x
    nu = P(np.array([0.0]))
    for m in dims:
        nu = nu + P(np.array([float(m)])).sqrt()
    out.delta_prime = A
    out.omega = float((tot * c.omega / P(np.array([A]))).hi[0]) if c.omega > 0 else 0.0
    out.nu = float((nu * c.mu * 0.5).hi[0])
    out.sampled = dict(levels=list(dims), a=[float(x.hi[0]) for x in a])
    return out


def sinusoid_reference_bounds(amplitude: float, period: float):
    """Upper bounds (sup_t ‖ṗ_d‖, sup_t max_i |p̈_d,i|) of p_d(t) = p* + A sin(2πt/P) u (u a unit
    vector): A·2π/P and A·(2π/P)², evaluated in arb and rounded up (the closed form's bound, not the
    enclosure of an arbitrary reference function)."""
    from flint import arb

    w = 2 * arb.pi() / arb(float(period))
    v, acc = arb(float(amplitude)) * w, arb(float(amplitude)) * w * w
    return float(np.nextafter(float(v.upper()), np.inf)), float(np.nextafter(float(acc.upper()), np.inf))
