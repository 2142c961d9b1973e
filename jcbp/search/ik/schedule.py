"""The schedule of `search.ik`: iterations until done, the refinement with restarts of stalled
starts (a counter-based hash, the same bits in the GPU kernel and outside), the restart keys."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .step import _cost, _iterate, _residual, _Spec, _State


def _run_iterations(spec: _Spec, st: _State, target, count: int) -> _State:
    """`count` iterations; stops early once every start is done (the whole batch, or one block)."""

    def cond(c):
        s, k = c
        return (k < count) & (jnp.min(s.done) < 0.5)

    def body(c):
        s, k = c
        return _iterate(spec, s, target), k + 1

    return jax.lax.while_loop(cond, body, (st, jnp.zeros((), jnp.int32)))[0]


def _mix32(x):
    """A bijective 32-bit integer finaliser (the "lowbias32" constants of C. Wellons' hash-prospector):
    uint32 in, uint32 out, wrapping arithmetic — the same bits in XLA and in a Triton kernel."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def _hash_uniform(seed, k, j, dtype):
    """Uniform [0, 1) numbers of a counter-based hash of (seed (2 × uint32 arrays: the problem's key
    and the start), counter k (scalar), joint j (Python int)): the restart draws of the refinement,
    which must be the same inside the GPU kernel (no jax.random there) and outside."""
    a, b = seed
    c = k.astype(jnp.uint32) * jnp.uint32(0x9E3779B9) + jnp.uint32((j * 0x85EBCA6B + 0x27D4EB2F) & 0xFFFFFFFF)
    h = _mix32(a ^ _mix32(b ^ _mix32(c)))
    return (h >> 8).astype(dtype) * dtype.type(2.0**-24)


def _restart_hashed(spec: _Spec, s: _State, target, seed, k) -> _State:
    """Starts stalled at a local minimum (λ driven up to restart_lam by rejected steps) begin again
    from a fresh uniform start drawn by `_hash_uniform` (counter k: the iteration)."""
    o = spec.options
    dt = s.cost.dtype
    stalled = (s.lam >= o.restart_lam) & (s.done < 0.5)
    fresh = [a + _hash_uniform(seed, k, j, dt) * (b - a) for j, (a, b) in enumerate(zip(spec.lo, spec.hi))]
    q = [jnp.where(stalled, f, x) for f, x in zip(fresh, s.q)]
    e, _ = _residual(spec, q, target)
    return s._replace(q=q, cost=jnp.where(stalled, _cost(spec, e), s.cost), lam=jnp.where(stalled, o.lam0, s.lam))


def _refine(spec: _Spec, st: _State, target, seed, solved, count: int) -> _State:
    """The refinement (of the kept starts, or of all with prune=False): every start iterates until
    one start of its problem has converged (`solved(state)`: per start, 1.0 once its problem is
    solved, else 0.0) or `count` iterations have passed; every `chunk` iterations the stalled starts
    restart (`_restart_hashed`). In the Pallas kernel a block is one problem, so `solved` is a block
    reduction and the block stops on its own."""
    o = spec.options

    def cond(c):
        s, k = c
        return (k < count) & (jnp.min(solved(s)) < 0.5)

    def body(c):
        s, k = c
        if o.restart_lam is not None:
            s = jax.lax.cond(
                (k > 0) & (k % o.chunk == 0), lambda x: _restart_hashed(spec, x, target, seed, k), lambda x: x, s
            )
        s = _iterate(spec, s, target)
        return s._replace(done=jnp.maximum(s.done, solved(s))), k + 1

    st = st._replace(done=jnp.maximum(st.done, solved(st)))
    return jax.lax.while_loop(cond, body, (st, jnp.zeros((), jnp.int32)))[0]


def _xla_refine(spec: _Spec, st: _State, target, seed, count: int) -> _State:
    """`_refine` over (P, S) arrays (the reference path)."""
    solved = lambda s: jnp.broadcast_to(jnp.max(s.done, axis=-1, keepdims=True), s.done.shape)  # noqa: E731
    return _refine(spec, st, target, seed, solved, count)


def _problem_keys(key, P):
    """One restart key per problem (P, 2) uint32, so a problem's answer does not depend on the sharding."""
    return jax.random.key_data(jax.random.split(jax.random.fold_in(key, 1), P))
