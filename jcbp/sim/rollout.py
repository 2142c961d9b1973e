"""Closed-loop rollouts: one jitted `lax.scan` over the horizon (thesis Sec. 3.4, 4.3.5, 4.4.1).

Each control cycle builds the Tab. 4.1 problem of the task at the current state (`task.to_problem`),
solves it with eSNS (warm start carried across cycles for Opt-eSNS and Fast-Opt) and integrates:

| control | state x | u | ẋ |
|---|---|---|---|
| velocity | q | q̇ | u |
| acceleration | (q, q̇) | q̈ | (q̇, u) |
| torque | (q, q̇) | τ' = τ − h | (q̇, M_p⁻¹(u + h − h_p)) |

At torque level the controller's model gives M, h; the plant (`plant=`, e.g. the same system
with masses +10 % via `Robot.with_mass_scale`) gives M_p, h_p through MJX. Euler: x⁺ = x + T ẋ(x, t).
RK4 (4.60): four controller evaluations at (x, t), (x + T/2 k₁, t + T/2), (x + T/2 k₂, t + T/2),
(x + T k₃, t + T), the references of the middle two at t + T/2 as in 4.4.1; the log holds the
first evaluation. At velocity level the logged q̈ is the backward difference (q̇_k − q̇_{k−1})/T
(what Fig. 4.3 plots), with q̇_{−1} = q̇0.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import esns, kin, task
from ..task.levels import CONTROLS, Gains, system_dynamics

INTEGRATORS = ("euler", "rk4")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Log:
    """Per-cycle record, leading axis = cycles (S). t (S,); q, qd, qdd (S, n) the state at t and
    the acceleration applied over the cycle; u (S, n) the solver's variable (q̇, q̈ or τ');
    tau (S, n) the joint torques (zeros below torque level); e (S, m) all constraint values
    stacked in task order (`Rollout.rows` names them); scales, status, iterations (S, N);
    saturated (S, N, L); cap_hit (S, N); cost (S,) ½(u − u_r)ᵀH(u − u_r)."""

    t: jax.Array
    q: jax.Array
    qd: jax.Array
    qdd: jax.Array
    u: jax.Array
    tau: jax.Array
    e: jax.Array
    scales: jax.Array
    status: jax.Array
    iterations: jax.Array
    saturated: jax.Array
    cap_hit: jax.Array
    cost: jax.Array


def _metric_fn(metric):
    if metric is None or (isinstance(metric, str) and metric == "identity"):
        return lambda q, qd, M: None  # H = I known before tracing: the solver skips the whitening
    if isinstance(metric, str):
        if metric == "mass":
            return lambda q, qd, M: M
        if metric == "inverse_mass":
            return lambda q, qd, M: jnp.linalg.inv(M)
        raise ValueError(
            f"metric must be None, 'identity', 'mass', 'inverse_mass', an (n, n) array or a "
            f"function (q, qd, M) → H; got {metric!r}"
        )
    if callable(metric):
        return metric
    H = jnp.asarray(metric)
    return lambda q, qd, M: H


def _u_ref_fn(u_ref):
    if u_ref is None:
        return lambda q, qd, M: jnp.zeros_like(q)
    if callable(u_ref):
        return u_ref
    r = jnp.asarray(u_ref)
    return lambda q, qd, M: r


def damping_reference(k: float, control: str):
    """u_r that damps the joint motion at rate k [1/s]: −k q̇ at acceleration level, −M k q̇ (τ') at
    torque level (4.3.5-A uses k = 20)."""
    if control == "acceleration":
        return lambda q, qd, M: -k * qd
    if control == "torque":
        return lambda q, qd, M: -k * (M @ qd)
    raise ValueError(f"damping_reference is for 'acceleration' or 'torque', got {control!r}")


MAX_STEPS = 10_000_000  # cycles per call: the whole log is held in memory


class Rollout:
    """A closed loop for a task on a system; build once, call many times (compiled once per horizon).

    levels: the task, a sequence of levels of `task.Constraint`s, highest priority first.
    T: cycle time [s]. control: velocity / acceleration / torque. integrator: euler / rk4.
    method: eSNS method. gains, overrides: shaping (`task.Gains`, {constraint name: Gains}).
    metric: None/'identity', 'mass', 'inverse_mass', an array or f(q, q̇, M) → H, in u's space.
    u_ref: None, an array or f(q, q̇, M) → u_r. plant: a System with the same joints whose
    dynamics move the robots at torque level (default: the controller's own model).
    """

    def __init__(
        self,
        system: kin.System,
        levels,
        *,
        T: float,
        control: str = "velocity",
        integrator: str = "euler",
        method: str = "fast",
        gains: Gains = Gains(),
        overrides=None,
        metric=None,
        u_ref=None,
        plant: kin.System | None = None,
        torque_limits: bool = True,
        max_iter: int | None = None,
    ):
        if control not in CONTROLS:
            raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if method not in esns.METHODS:
            raise ValueError(f"method must be one of {esns.METHODS}, got {method!r}")
        if (
            isinstance(T, bool)
            or not isinstance(T, (int, float, np.integer, np.floating))
            or not (np.isfinite(T) and T > 0)
        ):
            raise ValueError(f"cycle time T must be finite and > 0 [s], got {T!r}")
        if not isinstance(gains, Gains) or not all(isinstance(g, Gains) for g in (overrides or {}).values()):
            raise TypeError(
                f"gains must be a task.Gains and overrides a {{constraint name: task.Gains}}, got {gains!r}"
            )
        if max_iter is not None and (
            isinstance(max_iter, (bool, np.bool_))
            or not isinstance(max_iter, (int, np.integer))
            or not 1 <= max_iter <= esns.MAX_ITER
        ):
            raise ValueError(f"max_iter must be a whole number in 1..{esns.MAX_ITER} (or None), got {max_iter!r}")
        if plant is not None and (control != "torque" or plant.dof != system.dof):
            raise ValueError("plant= is a torque-level option and needs the same DoF as the system")
        self.levels = [tuple(lvl) for lvl in levels]
        if not self.levels or not all(self.levels):
            raise ValueError("a task needs at least one level, and every level at least one constraint")
        for lvl in self.levels:
            task.check_against(system, lvl)
        self.system, self.T, self.control, self.integrator, self.method = system, float(T), control, integrator, method
        self.gains, self.overrides, self.torque_limits, self.max_iter = gains, overrides, torque_limits, max_iter
        self.plant = plant
        self._metric, self._u_ref = _metric_fn(metric), _u_ref_fn(u_ref)
        # at velocity level M is computed only for a metric or u_ref that reads it ('mass',
        # 'inverse_mass', a function of (q, q̇, M)); XLA drops it where a function ignores it
        self._needs_mass = (isinstance(metric, str) and metric != "identity") or callable(metric) or callable(u_ref)
        self.constraints = tuple(c for lvl in self.levels for c in lvl)
        rows, r = [], 0
        for k, lvl in enumerate(self.levels):
            for c in lvl:
                rows.append((k, c.name, slice(r, r + c.dim)))
                r += c.dim
        self.rows = tuple(rows)  # (level, constraint name, slice into Log.e)
        self._run = jax.jit(self._scan, static_argnames=("steps",))

    # one controller evaluation ------------------------------------------------------------
    def _dynamics(self, q, qd):
        if self.control != "velocity" or self._needs_mass:
            return system_dynamics(self.system, q, qd)
        return None, None

    def problem(self, q, qd, t, dynamics=None) -> esns.Problem:
        """The Tab. 4.1 problem this loop solves at state (q, q̇, t): what `controller` passes to
        `esns.solve` (e.g. for `esns.compile_step` or `codegen.c_step`). dynamics: (M, h) if the
        caller has them, else computed here where the control level or the metric needs them."""
        M, h = self._dynamics(q, qd) if dynamics is None else dynamics
        return task.to_problem(
            self.system,
            self.levels,
            q,
            qd,
            t,
            control=self.control,
            gains=self.gains,
            overrides=self.overrides,
            metric=self._metric(q, qd, M),
            u_ref=self._u_ref(q, qd, M),
            torque_limits=self.torque_limits,
            dynamics=None if M is None else (M, h),
        )

    def controller(self, q, qd, t, warm=None):
        """(u, q̈ applied, τ, Solution) at state (q, q̇, t)."""
        M, h = self._dynamics(q, qd)
        prob = self.problem(q, qd, t, dynamics=(M, h))
        sol = esns.solve(
            prob, method=self.method, max_iter=self.max_iter, warm=warm if self.method in esns.WARM_METHODS else None
        )
        u = sol.u
        if self.control == "velocity":
            return u, jnp.zeros_like(u), jnp.zeros_like(u), sol
        if self.control == "acceleration":
            return u, u, jnp.zeros_like(u), sol
        tau = u + h
        if self.plant is None:
            qdd = jnp.linalg.solve(M, u)
        else:
            Mp, hp = system_dynamics(self.plant, q, qd)
            qdd = jnp.linalg.solve(Mp, tau - hp)
        return u, qdd, tau, sol

    def _deriv(self, x, t, warm):
        q, qd = x
        u, qdd, _, _ = self.controller(q, qd, t, warm)
        return (u, qd) if self.control == "velocity" else (qd, qdd)

    def _step(self, carry, _):
        q, qd_prev, t, warm = carry
        T = self.T
        qd = qd_prev
        u, qdd, tau, sol = self.controller(q, qd, t, warm)
        k1 = (u, qd) if self.control == "velocity" else (qd, qdd)
        x = (q, qd)
        if self.integrator == "euler":
            dq, dqd = k1
        else:
            add = lambda x, k, a: (x[0] + a * k[0], x[1] + a * k[1])  # noqa: E731
            k2 = self._deriv(add(x, k1, T / 2), t + T / 2, sol.warm)
            k3 = self._deriv(add(x, k2, T / 2), t + T / 2, sol.warm)
            k4 = self._deriv(add(x, k3, T), t + T, sol.warm)
            dq, dqd = ((a + 2 * b + 2 * c + d) / 6 for a, b, c, d in zip(k1, k2, k3, k4))
        if self.control == "velocity":  # the applied velocity is dq (= u for Euler)
            q_next, qd_next, qd_log, qdd_log = q + T * dq, dq, dq, (dq - qd_prev) / T
        else:
            q_next, qd_next, qd_log, qdd_log = q + T * dq, qd + T * dqd, qd, dqd
        e = task.evaluate(self.system, self.constraints, q, t)
        log = Log(
            t=t,
            q=q,
            qd=qd_log,
            qdd=qdd_log,
            u=u,
            tau=tau,
            e=e,
            scales=sol.scales,
            status=sol.status,
            iterations=sol.iterations,
            saturated=sol.saturated,
            cap_hit=sol.cap_hit,
            cost=sol.cost,
        )
        return (q_next, qd_next, t + T, sol.warm), log

    def _scan(self, q0, qd0, t0, steps):
        # an empty saturation set of the shape the solver returns (a cold start for Opt-eSNS)
        shape = jax.eval_shape(lambda: self.controller(q0, qd0, t0)[3].warm)
        warm = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), shape)
        carry = (q0, qd0, t0, warm)
        (q, qd, t, _), log = jax.lax.scan(self._step, carry, None, length=steps)
        return log, (q, qd, t)

    def __call__(self, q0, qd0=None, *, steps: int, t0: float = 0.0):
        """Run `steps` cycles from (q0, q̇0) at t0. Returns (Log, final (q, q̇, t))."""
        n = self.system.dof
        try:
            q0 = jnp.asarray(np.asarray(q0, dtype=np.float64), dtype=jnp.result_type(float))
            qd0 = jnp.zeros_like(q0) if qd0 is None else jnp.asarray(np.asarray(qd0, dtype=np.float64), dtype=q0.dtype)
        except (TypeError, ValueError):
            raise TypeError(f"q0 must be {n} numbers and qd0 {n} numbers or None") from None
        if q0.shape != (n,):
            raise ValueError(f"q0 must have shape ({n},), got {q0.shape}")
        if qd0.shape != (n,):
            raise ValueError(f"qd0 must have shape ({n},), got {qd0.shape}")
        if not (bool(jnp.all(jnp.isfinite(q0))) and bool(jnp.all(jnp.isfinite(qd0)))):
            raise ValueError("q0 and qd0 must be finite")
        if (
            isinstance(steps, (bool, np.bool_))
            or not isinstance(steps, (int, float, np.integer, np.floating))
            or not (1 <= steps <= MAX_STEPS and float(steps).is_integer())
        ):
            raise ValueError(f"steps must be a whole number in 1..{MAX_STEPS}, got {steps!r}")
        if not (isinstance(t0, (int, float, np.integer, np.floating)) and np.isfinite(t0)):
            raise ValueError(f"t0 must be finite [s], got {t0!r}")
        return self._run(q0, qd0, jnp.asarray(t0, dtype=q0.dtype), steps=int(steps))
