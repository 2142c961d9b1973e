"""Closed-loop inverse kinematics (CLIK) in discrete time, explicit Euler vs RK4 (thesis 4.51, 4.58-4.60).

For any equality task built with `jcbp.task` (a sequence of `task.Constraint`s stacked into one
e(q, t) (m,)), the continuous law (4.51) is

    q̇ = J_c^#(q, t) (−f e_t(q, t) − γ e(q, t)),                     J_c = ∂e/∂q, e_t = ∂e/∂t,

with f = 1 (feedforward, the thesis's v_d) or f = 0 (no feedforward, v_d = 0) and J^# the classic
Moore-Penrose pseudo-inverse (as in the thesis's simulations: the full-row-rank formula J^T (J J^T)^{-1}). Euler (4.58)-(4.59): q_{k+1} = q_k + T q̇(q_k, t_k). RK4 (4.60): the
four slopes at (q_k, t_k), (q_k + T/2 r₁, t_k + T/2), (q_k + T/2 r₂, t_k + T/2), (q_k + T r₃, t_k + T);
the references of the middle two at t_k + T/2 (the thesis generates its trajectory at half the
sampling time for them; here p_d(t) is a function, so it is evaluated there).

For the pose task (4.54)-(4.55) J_c is the Jacobian of jcbp's e (position error and −e_o, see
`kin.pose_error`), not the geometric J of (4.56): the law is the same for every task, and e
converges at rate γ in all six rows.

γ and T are traced arguments (vmap over γ, T, q0 grids without recompiling); the number of steps
is static. Runs of different T share one step count: rows with k T past the horizon of interest
are masked by the caller (`within`).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin, task

INTEGRATORS = ("euler", "rk4")
# explicit Runge-Kutta rules as (nodes c, weights w) with a_{i,i-1} = c_i: (4.59) and (4.60)
TABLEAU = {"euler": ((0.0,), (1.0,)), "rk4": ((0.0, 0.5, 0.5, 1.0), (1 / 6, 1 / 3, 1 / 3, 1 / 6))}
DIVERGED = 1e3  # ‖e‖ above this (or non-finite) counts as diverged [units of e]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ClikLog:
    """Per step k (leading axis S, after any batch axes): t (S,) [s]; q (S, n) q_k; qd (S, n) the
    applied velocity (q_{k+1} − q_k)/T; e (S, m) e(q_k, t_k); e_norm (S,) ‖e_k‖₂."""

    t: jax.Array
    q: jax.Array
    qd: jax.Array
    e: jax.Array
    e_norm: jax.Array


class Clik:
    """Discrete-time CLIK of a task on a system. Build once; `run` / `batch` are jitted.

    constraints: equality `task.Constraint`s (stacked in order); integrator: 'euler' | 'rk4'.
    `feedforward` (run/batch): 1 includes −e_t (the thesis's v_d), 0 drops it (v_d = 0).
    """

    def __init__(self, system: kin.System, constraints, *, integrator: str = "euler"):
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        self.constraints = tuple(constraints)
        if not self.constraints:
            raise ValueError("Clik needs at least one constraint")
        for c in self.constraints:
            if c.kind != task.EQUALITY:
                raise ValueError(f"{c.name}: CLIK (4.51) is for equality tasks, got kind {c.kind!r}")
        task.check_against(system, self.constraints)
        self.system, self.integrator = system, integrator
        self.dim = sum(c.dim for c in self.constraints)
        self._run = jax.jit(self._scan, static_argnames=("steps",))
        self._batch = jax.jit(jax.vmap(self._scan, in_axes=(0, 0, 0, 0, None, None)), static_argnames=("steps",))

    # (4.51) ---------------------------------------------------------------------------------
    def linearise(self, q, t):
        """(e (m,), J_c (m, n), e_t (m,)) at (q, t)."""
        lin = task.linearise(self.system, self.constraints, q, t)
        return lin.e, lin.J_c, lin.e_t

    def velocity(self, q, t, gamma, f=1.0):
        """q̇ = J_c^# (−f e_t − γ e) (4.51) with the classic Moore-Penrose J_c^# = J_cᵀ(J_c J_cᵀ)⁻¹
        (full row rank; at an exact singularity the solve is non-finite and the run is marked
        diverged); f = 1 with feedforward, 0 without."""
        e, J, et = self.linearise(q, t)
        return J.T @ spd_solve(J @ J.T, -gamma * e - f * et)

    # (4.58)-(4.60) --------------------------------------------------------------------------
    def step(self, q, t, gamma, T, f=1.0):
        """One sample: the applied velocity q̇_k^Eul (4.59) or q̇_k^RK4 (4.60). Both are the explicit
        Runge-Kutta rule with stage nodes c and weights w (`TABLEAU`): r_i = q̇(q_k + c_i T r_{i−1},
        t_k + c_i T), q̇_k = Σ w_i r_i; the stages are a `lax.scan`, so q̇ is traced once (RK4 compiles
        as fast as Euler)."""
        c, w = (jnp.asarray(x, q.dtype) for x in TABLEAU[self.integrator])

        def stage(carry, cw):
            r_prev, acc = carry
            ci, wi = cw
            r = self.velocity(q + ci * T * r_prev, t + ci * T, gamma, f)
            return (r, acc + wi * r), None

        (_, qd), _ = jax.lax.scan(stage, (jnp.zeros_like(q), jnp.zeros_like(q)), (c, w))
        return qd

    def _scan(self, q0, gamma, T, f, t0, steps):
        dtype = q0.dtype
        gamma, T, f, t0 = (jnp.asarray(x, dtype) for x in (gamma, T, f, t0))

        def body(carry, _):
            q, t = carry
            e = task.evaluate(self.system, self.constraints, q, t)
            qd = self.step(q, t, gamma, T, f)
            bad = ~jnp.all(jnp.isfinite(qd)) | (jnp.linalg.norm(e) > DIVERGED)
            q_next = jnp.where(bad, q, q + T * qd)  # a diverged run stops moving (no inf/NaN in the logs)
            e_norm = jnp.where(jnp.all(jnp.isfinite(e)), jnp.linalg.norm(e), jnp.inf)
            return (q_next, t + T), ClikLog(t=t, q=q, qd=jnp.where(bad, 0.0, qd), e=e,
                                            e_norm=jnp.where(bad, jnp.maximum(e_norm, DIVERGED), e_norm))

        _, log = jax.lax.scan(body, (q0, t0), None, length=steps)
        return log

    # public entry points ------------------------------------------------------------------
    def _check(self, q0, steps):
        q0 = jnp.asarray(q0, dtype=jnp.result_type(float))
        if q0.shape[-1:] != (self.system.dof,):
            raise ValueError(f"q0 must end in ({self.system.dof},) (the system's DoF), got shape {q0.shape}")
        if int(steps) != steps or steps < 1:
            raise ValueError(f"steps must be a positive integer, got {steps!r}")
        return q0

    def run(self, q0, gamma, T, *, steps: int, feedforward=True, t0: float = 0.0) -> ClikLog:
        """One run of `steps` samples from q0 at t0 with gain γ [1/s] and sampling time T [s]."""
        q0 = self._check(q0, steps)
        if not (np.isfinite(T) and T > 0 and np.isfinite(gamma) and gamma >= 0):
            raise ValueError(f"need T > 0 and γ ≥ 0 finite, got T = {T}, γ = {gamma}")
        return self._run(q0, gamma, T, float(feedforward), t0, steps=int(steps))

    def batch(self, q0, gamma, T, *, steps: int, feedforward=True, t0: float = 0.0) -> ClikLog:
        """Vmapped runs: q0 (B, n) or (n,), γ, T and feedforward (B,) or scalars, broadcast to one batch B.
        The log's arrays lead with B."""
        q0 = self._check(q0, steps)
        g, Ts, ff = np.asarray(gamma, float), np.asarray(T, float), np.asarray(feedforward, float)
        if np.any(~np.isfinite(Ts)) or np.any(Ts <= 0) or np.any(~np.isfinite(g)) or np.any(g < 0):
            raise ValueError("need every T > 0 and every γ ≥ 0, finite")
        B = np.broadcast_shapes(q0.shape[:-1], g.shape, Ts.shape, ff.shape)
        if len(B) != 1:
            raise ValueError(f"batch takes one batch axis; q0 {q0.shape}, γ {g.shape}, T {Ts.shape} broadcast to {B}")
        q0 = jnp.broadcast_to(q0, B + (self.system.dof,))
        g, Ts, ff = (jnp.broadcast_to(jnp.asarray(x), B) for x in (g, Ts, ff))
        return self._batch(q0, g, Ts, ff, t0, int(steps))


def spd_solve(A, b):
    """x = A⁻¹ b for a small SPD A (m, m) by an unrolled Cholesky in plain jnp ops (m static).
    No LAPACK custom call: those inside a vmapped lax.scan deadlocked the XLA CPU runtime
    (jaxlib 0.10.2; see esns.solver._gs_pinv) — seen here with batched CLIK rollouts."""
    m = A.shape[0]
    L = [[None] * m for _ in range(m)]
    for j in range(m):
        d = A[j, j] - sum(L[j][k] ** 2 for k in range(j))
        L[j][j] = jnp.sqrt(d)
        for i in range(j + 1, m):
            L[i][j] = (A[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    y = [None] * m
    for i in range(m):
        y[i] = (b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i]
    x = [None] * m
    for i in reversed(range(m)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, m))) / L[i][i]
    return jnp.stack(x)


def iterations_to_converge(e_norm, tol):
    """First k with ‖e_k‖ < tol along the last axis, or −1 where it never gets there
    (e_norm (..., S) → (...,) int)."""
    e_norm = np.asarray(e_norm)
    ok = e_norm < tol
    first = np.argmax(ok, axis=-1)
    return np.where(ok.any(axis=-1), first, -1)


def diverged(e_norm):
    """True where a run diverged (‖e‖ reached DIVERGED or became non-finite) — (..., S) → (...,)."""
    e_norm = np.asarray(e_norm)
    return np.any(~np.isfinite(e_norm) | (e_norm >= DIVERGED), axis=-1)


def amplification(integrator: str, gamma_T):
    """Per-step factor of the linear error recursion e⁺ = a e for ė = −γ e: Euler 1 − x,
    RK4 Σ_{i≤4} (−x)^i / i! (x = γT)."""
    x = np.asarray(gamma_T, float)
    if integrator == "euler":
        return 1 - x
    if integrator == "rk4":
        return 1 - x + x**2 / 2 - x**3 / 6 + x**4 / 24
    raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")


def stable_gamma_T(integrator: str) -> float:
    """Upper end of the stable γT range (0, x̄) of the linear recursion, |a(x)| < 1: Euler 2,
    RK4 the real root of x³ − 4x² + 12x − 24 = 0 (≈ 2.7853)."""
    if integrator == "euler":
        return 2.0
    if integrator == "rk4":
        roots = np.roots([1.0, -4.0, 12.0, -24.0])
        return float(roots[np.argmin(np.abs(roots.imag))].real)
    raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
