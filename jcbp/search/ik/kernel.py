"""The Pallas backend of `search.ik`: the schedule's loops as GPU kernels, one start per lane, the
state and the target packed in rows."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .schedule import _refine, _run_iterations
from .step import _Spec, _State


# --- the Pallas kernel: one start per lane, the state packed in rows ------------------------------
def _rows(spec: _Spec) -> int:
    n = spec.robot.dof + 4
    return 1 << (n - 1).bit_length()


def _pack(st: _State, rows: int):
    """State → (rows, *batch): q, cost, lam, done, it, then zero padding (power-of-two rows)."""
    xs = list(st.q) + [st.cost, st.lam, st.done, st.it]
    xs += [jnp.zeros_like(st.cost)] * (rows - len(xs))
    return jnp.stack(xs)


def _unpack(x, dof: int) -> _State:
    return _State(q=[x[j] for j in range(dof)], cost=x[dof], lam=x[dof + 1], done=x[dof + 2], it=x[dof + 3])


def _target_rows(target):
    """Target → (rows, *batch): p, R (row-major), then the posture reference if any, zero-padded to
    a power of two rows."""
    p, R = target[0], target[1]
    xs = list(p) + [R[i][j] for i in range(3) for j in range(3)] + (list(target[2]) if len(target) > 2 else [])
    rows = 1 << (len(xs) - 1).bit_length()
    return jnp.stack(xs + [jnp.zeros_like(xs[0])] * (rows - len(xs)))


def _target_unpack(t, dof: int = 0):
    """`_target_rows`' rows back (dof > 0: with the posture reference)."""
    out = ([t[i] for i in range(3)], [[t[3 + 3 * i + j] for j in range(3)] for i in range(3)])
    return out + ([t[12 + j] for j in range(dof)],) if dof else out


def _pallas_launch(spec: _Spec, st: _State, target, run, block: int, seed=None) -> _State:
    """Run `run(spec, state, target[, seed])` (the SoA iterations) as one Pallas kernel over the flat
    starts, `block` lanes per program. Inputs in rows: the state, the target, the seeds (uint32)."""
    from jax.experimental import pallas as pl

    o = spec.options
    dof = spec.robot.dof
    rows = _rows(spec)
    shape = st.cost.shape
    t_rows = _target_rows(target)
    ins = [_pack(st, rows).reshape(rows, -1), t_rows.reshape(t_rows.shape[0], -1)]
    posture = dof if len(target) > 2 else 0
    if seed is not None:
        ins.append(jnp.stack(seed).reshape(2, -1))  # seeds of the starts' shape
    N = ins[0].shape[1]
    pad = (-N) % block
    if pad:
        ins = [jnp.concatenate([x, jnp.repeat(x[:, -1:], pad, axis=1)], axis=1) for x in ins]

    spec = spec._replace(in_kernel=True)

    def kernel(*refs):
        s_ref, t_ref, o_ref = refs[0], refs[1], refs[-1]
        s = _unpack([s_ref[r, :] for r in range(rows)], dof)
        t = _target_unpack([t_ref[r, :] for r in range(12 + posture)], posture)
        if seed is None:
            s = run(spec, s, t)
        else:
            s = run(spec, s, t, (refs[2][0, :], refs[2][1, :]))
        for r, x in enumerate(list(s.q) + [s.cost, s.lam, s.done, s.it]):
            o_ref[r, :] = x

    kw = {}
    if not o.interpret:
        from jax.experimental.pallas import triton as plgpu

        warps = max(1, min(o.num_warps, block // 32))
        kw["compiler_params"] = plgpu.CompilerParams(num_warps=warps, num_stages=1)
    out = pl.pallas_call(
        kernel,
        out_shape=jax.ShapeDtypeStruct(ins[0].shape, ins[0].dtype),
        grid=(ins[0].shape[1] // block,),
        in_specs=[pl.BlockSpec((x.shape[0], block), lambda i: (0, i)) for x in ins],
        out_specs=pl.BlockSpec((rows, block), lambda i: (0, i)),
        interpret=o.interpret,
        **kw,
    )(*ins)
    return _unpack(out[:, :N].reshape((rows,) + shape), dof)


def _pallas_iterations(spec: _Spec, st: _State, target, count: int) -> _State:
    """`_run_iterations` as one Pallas kernel over flat starts (each block stops when all its lanes
    are done)."""
    N = st.cost.size
    block = min(spec.options.block, 1 << max(N - 1, 0).bit_length())
    return _pallas_launch(spec, st, target, lambda sp, s, t: _run_iterations(sp, s, t, count), block)


def _pallas_refine(spec: _Spec, st: _State, target, seed, count: int) -> _State:
    """`_refine` as one Pallas kernel, one problem per block: its starts padded to a
    power of two with copies of its last start (which follow that start's path exactly, restart
    draws included, so they change nothing)."""
    P, S = st.cost.shape
    Sp = 1 << max(S - 1, 0).bit_length()
    if Sp != S:
        padf = lambda x: jnp.concatenate([x, jnp.repeat(x[:, -1:], Sp - S, axis=1)], axis=1)  # noqa: E731
        st = jax.tree.map(padf, st)
        target = jax.tree.map(padf, target)
        seed = tuple(padf(x) for x in seed)
    solved = lambda s: jnp.broadcast_to(jnp.max(s.done), s.done.shape)  # noqa: E731
    out = _pallas_launch(spec, st, target, lambda sp, s, t, sd: _refine(sp, s, t, sd, solved, count), Sp, seed=seed)
    return jax.tree.map(lambda x: x[:, :S], out)
