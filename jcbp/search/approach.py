"""Approach-motion search (thesis 5.2): from many starts at once, an eSNS closed-loop inverse
kinematics on the task's t = 0 constraints until every robot satisfies them.

Each start runs the velocity-level eSNS of `task.to_problem` with the time frozen at t = 0 and a
virtual cycle of 1: q ← clip(q + α u), u the eSNS solution with the task's equalities as tasks
(reference −γ e), the task's inequalities and the joint position limits as hard constraints of the
first level (shaped with K = 1, so one step never leaves the box), optional joint centring at the
lowest priority, and α = min(1, step/‖u‖∞) a trust region (0 is feasible for every shaped bound,
so scaling u down keeps them). One `lax.while_loop` per problem steps its starts together with a
done mask: a converged start stops moving; the loop stops when all are done (or, with
until="any", when one is) or after `iters`.

Per start: converged flag, task error (max |e| of equalities and inequality violation), iterations,
joint-limit margin (normalised), manipulability √det(J Jᵀ) of the equality rows, distance to the
current configuration, minimum signed distance over the scene's collision pairs and the collision
status. `valid` = converged ∧ within limits ∧ collision-free.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import _lanes, _shard, esns, kin, task
from ..task.levels import Gains
from .ik.step import _inward

CENTRING = "approach_centring"


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ApproachResult:
    """Per start (leading axes as the starts given): q (…, dof) the final configuration, start,
    converged, error [m|rad], iterations, in_limits, limit_margin (min over joints of the distance
    to the nearer limit over the range, ≥ 0 inside), manipulability, distance ‖q − q_current‖,
    min_distance [m] (inf without a scene), collision_free, valid."""

    q: jnp.ndarray
    start: jnp.ndarray
    converged: jnp.ndarray
    error: jnp.ndarray
    iterations: jnp.ndarray
    in_limits: jnp.ndarray
    limit_margin: jnp.ndarray
    manipulability: jnp.ndarray
    distance: jnp.ndarray
    min_distance: jnp.ndarray
    collision_free: jnp.ndarray
    valid: jnp.ndarray


def _frozen(c: task.Constraint) -> task.Constraint:
    """The constraint at t = 0 whatever t it is asked at (so e_t = 0: no feed-forward)."""
    return dataclasses.replace(c, fn=lambda poses, q, t, f=c.fn: f(poses, q, jnp.zeros_like(t)))


def _rows(constraints):
    """Static per-row masks: equality rows, and the bounds of inequality rows."""
    eq, lo, hi = [], [], []
    for c in constraints:
        is_eq = c.kind == task.EQUALITY
        eq += [is_eq] * c.dim
        lo.append(np.full(c.dim, -np.inf) if is_eq else np.broadcast_to(c.lower, (c.dim,)))
        hi.append(np.full(c.dim, np.inf) if is_eq else np.broadcast_to(c.upper, (c.dim,)))
    return np.array(eq, bool), np.concatenate(lo), np.concatenate(hi)


class Approach:
    """The approach search for a task on a system; build once, call on many batches.

    levels: the task (levels of `task.Constraint`, highest priority first), or a function
    params → levels, so a batch of problems (e.g. pose targets) shares one compiled solver; only
    constraints with bounds on the value take part (velocity-bound rows are dropped, they say
    nothing about a configuration). gain γ: reference −γ e per iteration. step: trust region
    [rad|m] per iteration. tol: convergence tolerance on the task error. secondary: joint centring
    at the lowest priority (gain `centring` · γ, faded out as the error falls below 100·tol). scene: a `kin.Scene` on the same System for the
    collision status (default: the System alone — robot–robot and self pairs); `collision_rows`
    also adds the scene's distances ≥ d_safe as hard rows of the first level (costly: MJX
    collision every iteration). collision_check: "mjx" (in the compiled search, on the device) or
    "mujoco" (MuJoCo C on the host after it: exact for every pair type, nothing to compile). until: "all" — every start runs until it converges or `iters`
    (each start's answer is independent of the others in the batch); "any" — a problem's loop
    stops as soon as one of its starts converged (IK: one solution per problem is enough; the
    others report what they reached by then). backend: "xla" (the reference: one loop per problem,
    its starts vmapped) or "pallas" (until="all", no collision rows): every start's whole loop,
    CLIK and eSNS, as one Pallas kernel with one start per lane (`jcbp._lanes` replays the same
    one-start function; Triton on a GPU, Pallas's interpreter elsewhere, which compiles slowly);
    the same answers (tests/search/test_approach_kernel.py).
    """

    def __init__(
        self,
        system: kin.System,
        levels,
        *,
        iters: int = 200,
        gain: float = 1.0,
        step: float = 0.3,
        tol: float = 1e-6,
        method: str = "fast",
        secondary: bool = True,
        centring: float = 0.1,
        limit_gain: float = 1.0,
        until: str = "all",
        collision_check: str = "mjx",
        scene: kin.Scene | None = None,
        check_collision: bool = True,
        collision_rows: bool = False,
        d_safe: float = 0.0,
        q_current=None,
        max_iter: int | None = None,
        backend: str = "xla",
    ):
        if backend not in ("xla", "pallas"):
            raise ValueError(f"backend must be 'xla' or 'pallas', got {backend!r}")
        if backend == "pallas" and (until != "all" or collision_rows):
            raise ValueError(
                "backend='pallas' runs each start on its own (until='all') and has no collision rows; "
                f"got until={until!r}, collision_rows={collision_rows!r}"
            )
        self.backend = backend
        if method not in esns.METHODS:
            raise ValueError(f"method must be one of {esns.METHODS}, got {method!r}")
        if isinstance(iters, (bool, np.bool_)) or not isinstance(iters, (int, np.integer)) or iters < 1:
            raise ValueError(f"iters must be a whole number ≥ 1, got {iters!r}")
        for name, v, ok, rng in (
            ("gain", gain, lambda x: 0 < x <= 1, "0 < gain ≤ 1"),
            ("step", step, lambda x: x > 0, "step > 0 [rad]"),
            ("tol", tol, lambda x: x > 0, "tol > 0"),
            ("centring", centring, lambda x: x >= 0, "centring ≥ 0"),
            ("limit_gain", limit_gain, lambda x: x > 0, "limit_gain > 0"),
            (
                "d_safe",
                d_safe,
                lambda x: x >= 0,
                "d_safe ≥ 0 [m] (a negative one would switch collision avoidance off)",
            ),
        ):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise TypeError(f"{name} must be a number, got {v!r}")
            if not (np.isfinite(v) and ok(v)):
                raise ValueError(f"{name} = {v!r} is out of range: {rng}, finite")
        if max_iter is not None and (
            isinstance(max_iter, (bool, np.bool_))
            or not isinstance(max_iter, (int, np.integer))
            or not 1 <= max_iter <= esns.MAX_ITER
        ):
            raise ValueError(f"max_iter must be a whole number in 1..{esns.MAX_ITER} (or None), got {max_iter!r}")
        if scene is not None and scene.system.names != system.names:
            raise ValueError(f"scene robots {list(scene.system.names)} differ from the system's {list(system.names)}")
        self.system, self.iters, self.gain, self.step, self.tol = (
            system,
            int(iters),
            float(gain),
            float(step),
            float(tol),
        )
        self.method, self.secondary, self.centring, self.max_iter = method, secondary, float(centring), max_iter
        self.limit_gain = float(limit_gain)
        if until not in ("all", "any"):
            raise ValueError(f"until must be 'all' or 'any', got {until!r}")
        self.until = until
        if collision_check not in ("mjx", "mujoco"):
            raise ValueError(f"collision_check must be 'mjx' or 'mujoco', got {collision_check!r}")
        self.collision_check = collision_check
        self.scene = scene if scene is not None else (kin.Scene(system) if check_collision else None)
        self.collision_rows, self.d_safe = collision_rows, float(d_safe)
        self._levels = levels if callable(levels) else (lambda _p, lv=levels: lv)
        if not callable(levels):
            self._check(levels)
        home = np.concatenate([kin.home(r) for r in system.robots])
        try:
            qc = np.asarray(home if q_current is None else q_current, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"q_current must be {system.dof} numbers, got {q_current!r}") from None
        if qc.shape != (system.dof,) or not np.all(np.isfinite(qc)):
            raise ValueError(
                f"q_current must be {system.dof} finite numbers, shape ({system.dof},), got {qc.shape}"
                f"{'' if qc.shape != (system.dof,) else ' with non-finite entries'}"
            )
        self.q_current = jnp.asarray(qc, dtype=jnp.result_type(float))
        self.box = (system.limits("q_min"), system.limits("q_max"))
        self._run = jax.jit(self._batch)
        self._sharded = {}  # mesh → the compiled shard_map over problems

    def _check(self, levels):
        levels = [tuple(lv) for lv in levels]
        if not levels or not all(levels):
            raise ValueError("a task needs at least one level, and every level at least one constraint")
        for lv in levels:
            task.check_against(self.system, lv)

    def _task(self, params):
        """(solver levels, the task's own constraints) for one problem."""
        levels = [tuple(_frozen(c) for c in lv if c.bound_on == "value") for lv in self._levels(params)]
        levels = [lv for lv in levels if lv]
        if not levels:
            raise ValueError("the task has no constraint with bounds on its value at t = 0")
        own = tuple(c for lv in levels for c in lv)
        limits = tuple(task.joint_position_limits(self.system, r) for r in self.system.names)
        top = levels[0] + limits
        if self.collision_rows:
            top = top + (task.collision(self.scene, self.d_safe),)
        solver = [top] + levels[1:]
        if self.secondary:
            lo, hi = self.box
            mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), np.asarray(self.q_current))
            solver.append(
                tuple(
                    dataclasses.replace(
                        task.joint_target(self.system, r, lambda t, m=mid[self.system.slice(r)]: m), name=CENTRING
                    )
                    for r in self.system.names
                )
            )
        return solver, own

    def _error(self, own, rows, q):
        eq, lo, hi = rows
        e = task.evaluate(self.system, own, q, 0.0)
        viol = jnp.where(eq, jnp.abs(e), jnp.maximum(jnp.maximum(lo - e, e - hi), 0.0))
        return jnp.max(viol)

    def _problem(self, q0s, params):
        """All starts (S, dof) of one problem: a start is frozen once its error is below tol; it
        ends after `iters`, or (until="any") as soon as one start has converged. until="all":
        every start's own loop (`_one_start`), vmapped or as one Pallas kernel."""
        solver, own = self._task(params)
        lo, hi = map(jnp.asarray, _inward(*self.box, q0s.dtype))
        if self.backend == "pallas":
            q, err, it = self._kernel(q0s, params)
        elif self.until == "all":
            q, err, it = jax.vmap(lambda q0: self._one_start(q0, params))(q0s)
        else:
            q, err, it = self._until_any(q0s, solver, own, lo, hi)
        eq_cons = tuple(c for c in own if c.kind == task.EQUALITY)
        return jax.vmap(lambda a, b, c, d: self._report(a, b, c, d, eq_cons, lo, hi))(q0s, q, err, it)

    def _until_any(self, q0s, solver, own, lo, hi):
        """One loop over a problem's starts, stepped together, until one of them has converged."""
        rows = _rows(own)
        error = jax.vmap(lambda q: self._error(own, rows, q))
        step = self._stepper(solver, lo, hi, jnp.zeros_like(q0s[0]))

        def cond(c):
            q, err, it, k = c
            return (k < self.iters) & ~jnp.any(err < self.tol)

        def body(c):
            q, err, it, k = c
            done = err < self.tol
            q = jnp.where(done[:, None], q, jax.vmap(step)(q, err))
            return q, jnp.where(done, err, error(q)), it + (~done).astype(it.dtype), k + 1

        q0c = jnp.clip(q0s, lo, hi)
        S = q0s.shape[0]
        init = (q0c, error(q0c), jnp.zeros(S, jnp.int32), jnp.zeros((), jnp.int32))
        q, err, it, _ = jax.lax.while_loop(cond, body, init)
        return q, err, it

    def _stepper(self, solver, lo, hi, zeros):
        """One CLIK iteration of one start: q, its task error → the next q."""
        names = {c.name for lvl in solver for c in lvl}  # to_problem refuses gains for absent constraints
        overrides = {"joint_position_limits": Gains(K=self.limit_gain), "collision": Gains(K=1.0)}
        overrides = {k: g for k, g in overrides.items() if k in names}

        def step(q, err):
            # the centring fades out below 100·tol: its null-space motion drifts the task at second
            # order, which would otherwise hold the error above tol for as long as it moves
            fade = jnp.minimum(1.0, err / (100.0 * self.tol))
            ov = dict(overrides, **({CENTRING: Gains(K=self.centring * self.gain * fade)} if CENTRING in names else {}))
            prob = task.to_problem(
                self.system, solver, q, zeros, 0.0, control="velocity", gains=Gains(K=self.gain), overrides=ov
            )
            u = esns.solve(prob, method=self.method, max_iter=self.max_iter).u
            u = jnp.where(jnp.all(jnp.isfinite(u)), u, 0.0)
            alpha = jnp.minimum(1.0, self.step / jnp.maximum(jnp.max(jnp.abs(u)), 1e-300))
            return jnp.clip(q + alpha * u, lo, hi)

        return step

    def _one_start(self, q0, params):
        """One start's whole loop (until="all": a start stops on its own, so a vmapped batch of these
        is the batched loop with a done mask): q, error, iterations."""
        solver, own = self._task(params)
        rows = _rows(own)
        lo, hi = map(jnp.asarray, _inward(*self.box, q0.dtype))
        step = self._stepper(solver, lo, hi, jnp.zeros_like(q0))

        def cond(c):
            q, err, k = c
            return (k < self.iters) & ~(err < self.tol)  # a NaN error keeps iterating, as a start not done

        def body(c):
            q, err, k = c
            q = step(q, err)
            return q, self._error(own, rows, q), k + 1

        q0c = jnp.clip(q0, lo, hi)
        return jax.lax.while_loop(cond, body, (q0c, self._error(own, rows, q0c), jnp.zeros((), jnp.int32)))

    def _kernel(self, q0s, params):
        """`_one_start` for every start as one Pallas kernel, one start per lane (`_lanes`)."""
        p_leaves, p_tree = jax.tree.flatten(params)

        def one(q, *leaves):
            return list(self._one_start(q, jax.tree.unflatten(p_tree, leaves)))

        closed = jax.make_jaxpr(one)(q0s[0], *p_leaves)
        S = q0s.shape[0]
        per_start = [jnp.broadcast_to(x, (S,) + jnp.shape(x)) for x in p_leaves]
        return _lanes.pallas_map(closed, [q0s, *per_start], 1, q0s.dtype)

    def _report(self, q0, q, err, it, eq_cons, lo, hi):
        converged = err < self.tol
        in_limits = jnp.all((q >= lo) & (q <= hi))
        rng = jnp.where(jnp.isfinite(hi - lo), hi - lo, 1.0)
        margin = jnp.min(jnp.where(jnp.isfinite(hi - lo), jnp.minimum(q - lo, hi - q) / rng, jnp.inf))
        if eq_cons:
            J = task.linearise(self.system, eq_cons, q, 0.0).J_c
            G = J @ J.T if J.shape[0] <= J.shape[1] else J.T @ J
            manip = jnp.sqrt(jnp.prod(jnp.clip(jnp.linalg.eigvalsh(G), 0.0)))
        else:
            manip = jnp.asarray(jnp.nan, q.dtype)
        dist = jnp.linalg.norm(q - self.q_current)
        if self.scene is not None and self.collision_check == "mjx":
            dmin = jnp.min(kin.scene_distances(self.scene, q))
        else:
            dmin = jnp.asarray(jnp.inf, q.dtype)
        free = dmin > self.d_safe
        return ApproachResult(
            q=q,
            start=q0,
            converged=converged,
            error=err,
            iterations=it,
            in_limits=in_limits,
            limit_margin=margin,
            manipulability=manip,
            distance=dist,
            min_distance=dmin,
            collision_free=free,
            valid=converged & in_limits & free,
        )

    def _batch(self, q0s, params):
        if params is None:
            return self._problem(q0s, None)
        return jax.vmap(self._problem)(q0s, params)

    def __call__(self, q0s, params=None, devices=None) -> ApproachResult:
        """Solve from starts q0s (N, dof) — or (P, N, dof) with params a pytree of P problems'
        parameters for a levels function. devices: a `jax.sharding.Mesh` or a list of JAX devices
        (across processes after `jcbp.configure_distributed`) to shard over — with params, the
        problems (`shard_map`: each device loops over its own problems, nothing is exchanged);
        without, the starts (the jitted search partitioned by XLA: the loop's stop test stays
        global, so until="any" keeps its meaning). Batches are padded to a multiple of the device
        count; the answers are the one-device run's, returned as NumPy arrays."""
        q0s = jnp.asarray(q0s, dtype=jnp.result_type(float))
        n = self.system.dof
        lead = 1 if params is None else 2
        if q0s.ndim != lead + 1 or q0s.shape[-1] != n:
            want = "(N, dof)" if params is None else "(P, N, dof) with params of P problems"
            raise ValueError(f"starts must have shape {want}, dof = {n}; got {q0s.shape}")
        if params is not None:
            P = {x.shape[0] if np.ndim(x) else None for x in jax.tree_util.tree_leaves(params)}
            if P != {q0s.shape[0]}:
                raise ValueError(f"params leaves must all have leading size P = {q0s.shape[0]}, got {P}")
        if not bool(jnp.all(jnp.isfinite(q0s))):
            raise ValueError("starts must be finite")
        mesh = _shard.mesh_of(devices)
        if mesh is None:
            out = self._run(q0s, params)
        elif params is None:
            out = _shard.fetch(self._run(_shard.put(mesh, q0s, q0s.shape[0]), None), q0s.shape[0])
        else:
            if mesh not in self._sharded:
                self._sharded[mesh] = _shard.sharded(jax.vmap(self._problem), mesh, 2)
            out = _shard.run(self._sharded[mesh], mesh, (q0s, params))
        if self.scene is not None and self.collision_check == "mujoco":
            out = self._host_collision(out)
        return out

    def _host_collision(self, out: ApproachResult) -> ApproachResult:
        """Minimum distance and collision status through MuJoCo C on the host (mj_geomDistance over
        the scene's pairs, capped at d_safe + 1 m): no MJX collision to compile."""
        from .planning import _Checker

        checker = _Checker(self.scene, max(self.d_safe, 0.0))
        q = np.asarray(out.q)
        dmin = np.array([checker.closest(x)[0] for x in q.reshape(-1, q.shape[-1])]).reshape(q.shape[:-1])
        dmin = jnp.asarray(dmin, dtype=out.error.dtype)
        free = dmin > self.d_safe
        return dataclasses.replace(
            out, min_distance=dmin, collision_free=free, valid=out.converged & out.in_limits & free
        )


def approach(system: kin.System, levels, starts, **options) -> ApproachResult:
    """One-shot `Approach(system, levels, **options)(starts)` (build an `Approach` to reuse the compiled search)."""
    devices = options.pop("devices", None)
    params = options.pop("params", None)
    return Approach(system, levels, **options)(starts, params=params, devices=devices)
