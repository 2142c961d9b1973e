"""Closed-loop inverse kinematics (CLIK) in discrete time, explicit Euler vs RK4 (thesis 4.51, 4.56-4.60).

Two laws (`LAWS`), both q̇ = M^#(q, t) (f w(t) − γ e(q, t)) with the classic Moore-Penrose pseudo-inverse
(as in the thesis's simulations: the full-row-rank formula Mᵀ (M Mᵀ)⁻¹) and f = 1 (feedforward) or 0:

- "geometric", the thesis's law for a pose task (4.56)-(4.58), the default for a `PoseTarget`:
  M = J the PoC's geometric Jacobian [v; ω] (6, n), w = v_d = [ṗ_d; ω_d] the goal's twist (ω_d
  from the quaternion's derivative, ω_d = 2 Tᵀ(p_o,d) ṗ_o,d of (3.6)), e = [p_p − p_p,d; −e_o] with
  e_o the quaternion error of (4.55). The sign of e_o: (4.55) as printed points from the actual to
  the desired orientation, and with it (4.58) would turn the frame away from the goal; with −e_o
  the angular rows read ω = ω_d + γ e_o, the classic quaternion CLIK (see `kin.pose_error`). Near
  the goal ė_o ≈ −½ (ω − ω_d) (e_o is a half-angle), so the orientation error decays at rate γ/2
  and the position error at γ.
- "task", the general law (4.51) for any equality task built with `jcbp.task` (a sequence of
  `task.Constraint`s stacked into one e(q, t) (m,)): M = J_c = ∂e/∂q, w = −e_t = −∂e/∂t. Every row of
  e decays at rate γ — also the orientation rows of a pose task, whose J_c rows are half of J's
  angular rows near the goal: this variant drives the orientation twice as fast as (4.58). Theorem 1
  (4.62) is stated for this law.

Euler (4.58)-(4.59): q_{k+1} = q_k + T q̇(q_k, t_k). RK4 (4.60): the four slopes at (q_k, t_k),
(q_k + T/2 r₁, t_k + T/2), (q_k + T/2 r₂, t_k + T/2), (q_k + T r₃, t_k + T); the references of the
middle two at t_k + T/2 (the thesis generates its trajectory at half the sampling time for them;
here p_d(t) is a function, so it is evaluated there).

γ and T are traced arguments (vmap over γ, T, q0 grids without recompiling); the number of steps
is static. Runs of different T share one step count: rows with k T past the horizon of interest
are masked by the caller (`within`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin, task
from ..kin.quat import T_double_prime

INTEGRATORS = ("euler", "rk4")
GEOMETRIC, TASK = "geometric", "task"
LAWS = (GEOMETRIC, TASK)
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


@dataclass(frozen=True)
class PoseTarget:
    """The goal of a pose task (4.54)-(4.55) for one PoC (robot, frame): position p_p,d(t) (3,) [m]
    and unit quaternion p_o,d(t) (4,), both functions of t [s] (jnp-traceable)."""

    poc: tuple
    pos_d: Callable
    quat_d: Callable

    def constraint(self) -> task.Constraint:
        """e = [p_p − p_p,d; −e_o] (6,), `task.cartesian_pose`."""
        return task.cartesian_pose(self.poc, self.pos_d, self.quat_d)

    def twist(self, t):
        """v_d(t) = [ṗ_p,d; ω_d] (6,) of (4.56): T''(p_o,d) d/dt [p_p,d; p_o,d] (3.7)."""
        pose = lambda tt: jnp.concatenate([jnp.asarray(self.pos_d(tt)), jnp.asarray(self.quat_d(tt))])  # noqa: E731
        p, dp = jax.jvp(pose, (t,), (jnp.ones_like(t),))
        return T_double_prime(p[3:]) @ dp


class Clik:
    """Discrete-time CLIK of a task on a system. Build once; `run` / `batch` are jitted.

    target: a `PoseTarget` (law "geometric", the thesis's (4.58), by default; "task" selectable) or
    equality `task.Constraint`s stacked in order (law "task", (4.51)); integrator: 'euler' | 'rk4'.
    `feedforward` (run/batch): 1 includes the reference's motion (v_d, or −e_t), 0 drops it (v_d = 0).
    `constraints` is the stacked task e(q, t) in both cases (a pose target's `constraint()`).
    """

    def __init__(self, system: kin.System, target, *, integrator: str = "euler", law: str | None = None):
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        pose = isinstance(target, PoseTarget)
        law = (GEOMETRIC if pose else TASK) if law is None else law
        if law not in LAWS:
            raise ValueError(f"law must be one of {LAWS}, got {law!r}")
        if law == GEOMETRIC and not pose:
            raise ValueError(
                "law 'geometric' (4.58) needs a PoseTarget (its goal twist v_d); constraints take law 'task'"
            )
        self.target, self.law = (target if pose else None), law
        self.constraints = (target.constraint(),) if pose else tuple(target)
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

    # (4.51) and (4.56)-(4.58) ---------------------------------------------------------------
    def linearise(self, q, t):
        """(e (m,), M (m, n), w (m,)) of the law at (q, t): (e, J, v_d) for "geometric", (e, J_c, −e_t)
        for "task"."""
        lin = task.linearise(self.system, self.constraints, q, t)
        if self.law == GEOMETRIC:
            return lin.e, lin.J, self.target.twist(jnp.asarray(t, lin.e.dtype))
        return lin.e, lin.J_c, -lin.e_t

    def velocity(self, q, t, gamma, f=1.0):
        """q̇ = M^# (f w − γ e) with the classic Moore-Penrose M^# = Mᵀ(M Mᵀ)⁻¹ (full row rank; at an
        exact singularity the solve is non-finite and the run is marked diverged); f = 1 with
        feedforward, 0 without."""
        e, M, w = self.linearise(q, t)
        return M.T @ spd_solve(M @ M.T, f * w - gamma * e)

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
            return (q_next, t + T), ClikLog(
                t=t, q=q, qd=jnp.where(bad, 0.0, qd), e=e, e_norm=jnp.where(bad, jnp.maximum(e_norm, DIVERGED), e_norm)
            )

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


class PriorityClik(Clik):
    """Prioritised CLIK with the J_c law (4.51) per level (the extension of Theorem 1 in
    `theorem1.priority_constants`): levels = (constraints of level 1, of level 2, …), level 1 highest.

    q̇_0 = 0, N_0 = I; for level l: J̃_l = J_l N_{l−1}, q̇_l = q̇_{l−1} + J̃_l^# (f w_l − γ e_l − J_l q̇_{l−1}),
    N_l = N_{l−1} − J̃_l^# J̃_l (the augmented projector, Siciliano and Slotine 1991), with w_l = −e_{t,l}
    and J̃^# = N J_lᵀ (J_l N J_lᵀ)⁻¹. Where the stacked J_c has full row rank every level is met:
    J_l q̇ = f w_l − γ e_l. `constraints` / the log's e are the levels stacked in order; `dims` their sizes.
    """

    def __init__(self, system: kin.System, levels, *, integrator: str = "euler"):
        levels = tuple(tuple(lv) for lv in levels)
        if len(levels) < 1 or any(len(lv) == 0 for lv in levels):
            raise ValueError("PriorityClik needs one or more levels, each with at least one constraint")
        super().__init__(system, tuple(c for lv in levels for c in lv), integrator=integrator, law=TASK)
        self.dims = tuple(sum(c.dim for c in lv) for lv in levels)

    def velocity(self, q, t, gamma, f=1.0):
        e, Jc, w = self.linearise(q, t)
        n = Jc.shape[1]
        qd, N, k = jnp.zeros(n, e.dtype), jnp.eye(n, dtype=e.dtype), 0
        for m in self.dims:
            J, rhs = Jc[k : k + m], f * w[k : k + m] - gamma * e[k : k + m]
            Jt = J @ N
            pinv = (N @ J.T) @ jax.vmap(spd_solve, in_axes=(None, 1), out_axes=1)(Jt @ J.T, jnp.eye(m, dtype=e.dtype))
            qd = qd + pinv @ (rhs - J @ qd)
            N = N - pinv @ Jt
            k += m
        return qd


def spd_solve(A, b):
    """x = A⁻¹ b for a small SPD A (m, m) by an unrolled Cholesky in plain jnp ops (m static).
    No LAPACK custom call: those inside a vmapped lax.scan deadlocked the XLA CPU runtime
    (jaxlib 0.10.2; see esns.linalg._gs_pinv) — seen here with batched CLIK rollouts."""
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
