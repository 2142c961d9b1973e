"""Gain sweeps and gradient-based gain tuning over closed-loop rollouts of any case (`sim.Rollout`).

Parameters (names of the grid / of `tune`'s dict), each a scalar applied to the rollout:

| name | what it sets |
|---|---|
| K (alias gamma) | the task gain K of (3.13)/(4.5)/(4.6) (`Rollout.gains.K`; γ of 4.4 at velocity level) |
| D | the damping D of (4.6)/(4.16) (`Rollout.gains.D` and every override's D) |
| K1 | the bound gain of every override (the inequality rows): K of (4.9) at velocity level, K = D K₁ (4.14)-(4.15) at second order |
| k_damp | u_r = −k q̇ (acceleration) / −M k q̇ (torque) of `sim.damping_reference` |
| T | the cycle time [s] (static: one compile per value; the horizon `duration` fixes the steps) |

A sweep runs the Cartesian grid in chunks of `chunk` rollouts, each chunk one vmapped jitted call
(the last padded, so every chunk reuses one compile), under a tqdm bar, and returns the metrics
(`METRICS`) as arrays shaped like the grid.

Differentiability. The rollout is differentiated in forward mode (`jax.jacfwd`): the eSNS saturation
loop is a `lax.while_loop`, which reverse mode cannot differentiate. The eSNS output is piecewise
smooth in the gains: between switches of the saturation set (a row entering or leaving it), of the
task-scale case (s reaching 1, a task dropped) and of the `min` in the bounds (4.9)/(4.16), u is a
smooth function of the problem data; at a switch u is continuous but its derivative jumps, and the
derivative computed is that of the branch the solver took (the active set held fixed). The
gradient of a rollout cost is therefore the derivative along the recorded sequence of
saturation sets — exact where that sequence does not change under a small gain change, a one-sided
derivative at a switch, and blind to switches a finite step would cause. `tune` works in log-gains
and keeps the best iterate it evaluated, and the comparison with the best grid point is reported.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import _shard, kin, sim, task

PARAMS = ("K", "gamma", "D", "K1", "k_damp", "T")
METRICS = ("max_e", "rms_e", "min_limit_margin", "max_velocity_ratio", "effort", "min_scale", "cost")


def _equality_rows(ro: sim.Rollout):
    idx = [
        np.arange(sl.start, sl.stop)
        for _, name, sl in ro.rows
        if next(c for c in ro.constraints if c.name == name).kind == task.EQUALITY
    ]
    return np.concatenate(idx) if idx else np.zeros(0, int)


def with_params(ro: sim.Rollout, params: dict, T=None) -> sim.Rollout:
    """A shallow copy of the rollout with the parameters set (values may be traced)."""
    bad = set(params) - set(PARAMS)
    if bad:
        raise ValueError(f"unknown sweep parameters {sorted(bad)}; known: {PARAMS}")
    r = copy.copy(ro)
    g = ro.gains
    K = params.get("K", params.get("gamma"))
    if K is not None:
        g = dataclasses.replace(g, K=K)
    if "D" in params:
        g = dataclasses.replace(g, D=params["D"])
    r.gains = g
    ov = dict(ro.overrides or {})
    if "D" in params or "K1" in params:
        for name, og in ov.items():
            D = params.get("D", og.D)
            og = dataclasses.replace(og, D=D)
            if "K1" in params:
                og = dataclasses.replace(og, K=params["K1"] if ro.control == "velocity" else params["K1"] * D)
            ov[name] = og
        r.overrides = ov
    if "k_damp" in params:
        if ro.control == "velocity":
            raise ValueError("k_damp is a second-order (acceleration/torque) parameter")
        r._u_ref = sim.damping_reference(params["k_damp"], ro.control)
    if T is not None:
        r.T = T
    # the copy's own compiled entry point: `ro._run` is bound to `ro` and would run the old parameters
    r._run = jax.jit(r._scan, static_argnames=("steps",))
    return r


def metrics(ro: sim.Rollout, log, weights=None):
    """Scalar metrics of one rollout log (traceable): max / RMS of the equality rows' |e|, the
    smallest joint-position margin normalised by the range (< 0: outside), the largest |q̇|/q̇_max,
    effort = mean ½‖u‖², the smallest task scale, and cost = Σ weights·(rms_e, −min margin, effort)."""
    eq = _equality_rows(ro)
    e = log.e[:, eq] if eq.size else jnp.zeros((log.e.shape[0], 1))
    lo = jnp.concatenate([jnp.asarray(r.q_min) for r in ro.system.robots])
    hi = jnp.concatenate([jnp.asarray(r.q_max) for r in ro.system.robots])
    vmax = jnp.concatenate([jnp.asarray(r.qd_max) for r in ro.system.robots])
    rng = jnp.where(jnp.isfinite(hi - lo), hi - lo, 1.0)
    margin = jnp.minimum(log.q - lo, hi - log.q) / rng
    margin = jnp.where(jnp.isfinite(margin), margin, 1.0)
    out = dict(
        max_e=jnp.max(jnp.abs(e)),
        rms_e=jnp.sqrt(jnp.mean(e**2)),
        min_limit_margin=jnp.min(margin),
        max_velocity_ratio=jnp.max(jnp.abs(log.qd) / vmax),
        effort=jnp.mean(0.5 * jnp.sum(log.u**2, axis=-1)),
        min_scale=jnp.min(log.scales),
    )
    w = (
        dict(rms_e=1.0, margin=0.0, effort=0.0)
        if weights is None
        else {**dict(rms_e=0.0, margin=0.0, effort=0.0), **weights}
    )
    out["cost"] = w["rms_e"] * out["rms_e"] - w["margin"] * out["min_limit_margin"] + w["effort"] * out["effort"]
    return out


def _runner(ro, names, T, steps, weights, q0, qd0):
    def one(vals):
        r = with_params(ro, dict(zip(names, vals)), T=T)
        log, _ = r._scan(q0, qd0, jnp.asarray(0.0, q0.dtype), steps)
        return metrics(r, log, weights)

    return one


def sweep(
    ro: sim.Rollout,
    q0,
    *,
    duration: float,
    grid: dict,
    qd0=None,
    chunk: int = 64,
    weights=None,
    progress: bool = True,
    devices=None,
) -> dict:
    """Rollouts of `ro` over the Cartesian product of `grid` ({name: values}); returns
    dict(names, axes, shape, metrics {name: array of the grid's shape}, best (index, params, cost)).

    devices: a `jax.sharding.Mesh` or a list of devices (across processes after
    `jcbp.configure_distributed`; every process then calls `sweep` with the same arguments and
    gets the whole result): each step runs `chunk` rollouts on every device (`shard_map`, the
    one-device program on each), so the metrics are those of the one-device sweep."""
    if not grid:
        raise ValueError("grid is empty")
    names = list(grid)
    bad = set(names) - set(PARAMS)
    if bad:
        raise ValueError(f"unknown sweep parameters {sorted(bad)}; known: {PARAMS}")
    axes = [np.atleast_1d(np.asarray(grid[k], float)) for k in names]
    for k, a in zip(names, axes):
        if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError(f"grid[{k!r}] must be a non-empty 1-D array of finite values ≥ 0")
    if "T" in names and np.any(axes[names.index("T")] <= 0):
        raise ValueError("grid['T'] must be > 0")
    shape = tuple(a.size for a in axes)
    q0 = jnp.asarray(q0, float)
    qd0 = jnp.zeros_like(q0) if qd0 is None else jnp.asarray(qd0, float)
    traced = [k for k in names if k != "T"]
    Ts = axes[names.index("T")] if "T" in names else np.array([ro.T])
    pts = np.array(list(itertools.product(*[axes[names.index(k)] for k in traced]))) if traced else np.zeros((1, 0))
    res = {m: np.empty((len(Ts), len(pts))) for m in METRICS}
    from tqdm.auto import tqdm

    mesh = _shard.mesh_of(devices)
    step = chunk * (mesh.size if mesh is not None else 1)  # rollouts per call
    total = len(Ts) * math.ceil(len(pts) / step)
    bar = tqdm(total=total, desc="gain sweep", unit="chunk", disable=not progress or jax.process_index() != 0)
    for iT, T in enumerate(Ts):
        steps = max(1, int(round(duration / T)))
        fn = _sweep_fn(ro, tuple(traced), float(T), steps, weights, q0, qd0, mesh)
        for s in range(0, len(pts), step):
            blk = pts[s : s + step]
            pad = np.concatenate([blk, np.repeat(blk[-1:], step - len(blk), axis=0)]) if len(blk) < step else blk
            out = jax.device_get(fn(jnp.asarray(pad))) if mesh is None else _shard.run(fn, mesh, (pad,))
            for m in METRICS:
                res[m][iT, s : s + len(blk)] = np.asarray(out[m])[: len(blk)]
            bar.update(1)
    bar.close()
    # back to the grid's axis order
    tshape = tuple(a.size for k, a in zip(names, axes) if k != "T")
    out = {}
    for m in METRICS:
        arr = res[m].reshape((len(Ts),) + tshape)
        if "T" in names:
            arr = np.moveaxis(arr, 0, names.index("T"))
        else:
            arr = arr[0]
        out[m] = arr.reshape(shape)
    cost = np.where(np.isfinite(out["cost"]), out["cost"], np.inf)
    ib = np.unravel_index(int(np.argmin(cost)), shape)
    best = dict(
        index=[int(i) for i in ib], params={k: float(axes[j][ib[j]]) for j, k in enumerate(names)}, cost=float(cost[ib])
    )
    return dict(names=names, axes=[a.tolist() for a in axes], shape=shape, metrics=out, best=best)


_SWEEP_CACHE = {}


def _sweep_fn(ro, names, T, steps, weights, q0, qd0, mesh):
    """The compiled chunk of rollouts (vmapped; shard_map over the mesh if any), kept per
    (rollout, names, T, steps, weights, q0, qd0, mesh) so a repeated sweep compiles nothing."""
    wkey = None if weights is None else tuple(sorted(weights.items()))
    key = (id(ro), names, T, steps, wkey, np.asarray(q0).tobytes(), np.asarray(qd0).tobytes(), mesh)
    if key not in _SWEEP_CACHE:
        one = jax.vmap(_runner(ro, list(names), T, steps, weights, q0, qd0))
        fn = jax.jit(one) if mesh is None else _shard.sharded(one, mesh, 1)
        _SWEEP_CACHE[key] = (ro, fn)  # keep ro alive so its id is not reused
    return _SWEEP_CACHE[key][1]


def cost_and_grad(ro: sim.Rollout, q0, params: dict, *, duration: float, qd0=None, weights=None):
    """(cost, d cost / d log params) by forward mode through the rollout and the eSNS (see the
    module docstring for what the derivative means at saturation-set switches). Jitted per call
    signature; returns NumPy."""
    names = list(params)
    if "T" in names:
        raise ValueError("T is not differentiable here (it sets the step count); sweep it instead")
    q0 = jnp.asarray(q0, float)
    qd0 = jnp.zeros_like(q0) if qd0 is None else jnp.asarray(qd0, float)
    steps = max(1, int(round(duration / ro.T)))
    fn = _cost_fn(ro, tuple(names), steps, None if weights is None else tuple(sorted(weights.items())), q0, qd0)
    x = jnp.log(jnp.asarray([params[k] for k in names], float))
    c, g = fn(x)
    return float(c), np.asarray(g)


_COST_CACHE = {}


def _cost_fn(ro, names, steps, weights, q0, qd0):
    key = (
        id(ro),
        names,
        steps,
        weights,
        q0.tobytes() if hasattr(q0, "tobytes") else bytes(np.asarray(q0)),
        bytes(np.asarray(qd0)),
    )
    if key in _COST_CACHE:
        return _COST_CACHE[key][1]
    w = None if weights is None else dict(weights)
    one = _runner(ro, list(names), None, steps, w, q0, qd0)

    def cost(x):
        return one(jnp.exp(x))["cost"]

    fn = jax.jit(lambda x: (cost(x), jax.jacfwd(cost)(x)))
    _COST_CACHE[key] = (ro, fn)  # keep ro alive so its id is not reused
    return fn


def tune(
    ro: sim.Rollout,
    q0,
    params0: dict,
    *,
    duration: float,
    qd0=None,
    weights=None,
    iters: int = 20,
    lr: float = 0.2,
    progress: bool = False,
) -> dict:
    """Gradient-based tuning of the gains in `params0` with optax Adam on log-gains. Returns
    dict(params (best evaluated), cost, history [(params, cost)])."""
    names = list(params0)
    x = jnp.log(jnp.asarray([params0[k] for k in names], float))
    opt = optax.adam(lr)
    state = opt.init(x)
    hist, best = [], (np.inf, None)
    for _ in range(iters):
        p = {k: float(v) for k, v in zip(names, np.exp(np.asarray(x)))}
        c, g = cost_and_grad(ro, q0, p, duration=duration, qd0=qd0, weights=weights)
        hist.append((p, c))
        if np.isfinite(c) and c < best[0]:
            best = (c, p)
        g = np.where(np.isfinite(g), g, 0.0)
        upd, state = opt.update(jnp.asarray(g), state, x)
        x = optax.apply_updates(x, upd)
    return dict(params=best[1], cost=best[0], history=hist)
