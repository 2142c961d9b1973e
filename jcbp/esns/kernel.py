"""The batched eSNS solve as one Pallas kernel: one problem per lane (issue 15, item 4).

The kernel is not a second transcription of the solver. `solver._solve` is traced once for one
problem of the batch's shapes, and its jaxpr is replayed lane-wise by `jcbp._lanes` inside the
kernel: every array element of the problem becomes a (block,) vector, so each program solves
`block` problems with elementwise arithmetic only (the saturation loop runs while any of its
lanes is not done; a lane that is done keeps its state, as under `vmap`). The pure-JAX path
(`esns.solve(..., backend="xla")`) stays the reference; tests/esns/test_kernel.py checks the
kernel (interpret mode on the CPU) against it, statuses, saturation sets, scales and u.

Layout: every input leaf of the problem is flattened to rows and stacked into one (rows, N) array
of the solver's float dtype (masks as 0/1), rows padded to a power of two, N padded to a multiple
of `block` with copies of the last problem; the outputs come back the same way (statuses and
counts are small integers, exact in either float dtype).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .. import _lanes
from .problem import Problem, Solution, WarmStart, _dtype

BLOCK = 128  # lanes (problems) per program
NUM_WARPS = 4


def _pow2(n: int) -> int:
    return 1 << max(n - 1, 0).bit_length()


@functools.lru_cache(maxsize=32)
def _program(treedef, avals, w_treedef, w_avals, method, max_iter, reduce, pass_saturation):
    """The one-problem jaxpr of `_solve` for these leaf shapes, and its output tree."""
    from .solver import _solve

    tree = []

    def one(leaves, w_leaves):
        p = jax.tree.unflatten(treedef, leaves)
        w = None if w_treedef is None else jax.tree.unflatten(w_treedef, w_leaves)
        sol = _solve(p, w, method=method, max_iter=max_iter, reduce=reduce, pass_saturation=pass_saturation)
        out, t = jax.tree.flatten(sol)
        tree.append(t)
        return out

    specs = [jax.ShapeDtypeStruct(s, d) for s, d in avals]
    w_specs = [jax.ShapeDtypeStruct(s, d) for s, d in w_avals]
    closed = jax.make_jaxpr(one)(specs, w_specs)
    out_tree = tree[0]
    return closed, out_tree


def solve(
    problem: Problem,
    warm: WarmStart | None = None,
    *,
    method: str = "fast",
    max_iter: int | None = None,
    reduce: str = "gs",
    pass_saturation: bool = False,
    block: int | None = None,
    num_warps: int | None = None,
    interpret: bool | None = None,
) -> Solution:
    """`esns.solve` of a batch of problems as one Pallas kernel (arguments as there; validated
    there). block: problems per program (a power of two, default 128); interpret: run the kernel
    in Pallas's interpreter (default: on any backend but a GPU)."""
    from jax.experimental import pallas as pl

    nb = len(problem.batch_shape)
    if nb == 0:
        raise ValueError("the Pallas eSNS kernel solves a batch: give the problem a leading batch dimension")
    batch = problem.batch_shape
    N = int(np.prod(batch))
    block = BLOCK if block is None else int(block)
    if block < 1 or block & (block - 1):
        raise ValueError(f"block must be a power of two, got {block}")
    block = min(block, _pow2(N))
    if interpret is None:
        interpret = jax.default_backend() != "gpu"

    leaves, treedef = jax.tree.flatten(problem)
    w_leaves, w_treedef = ([], None) if warm is None else jax.tree.flatten(warm)
    avals = tuple((tuple(x.shape[nb:]), np.dtype(x.dtype)) for x in leaves)
    w_avals = tuple((tuple(x.shape[nb:]), np.dtype(x.dtype)) for x in w_leaves)
    closed, out_tree = _program(treedef, avals, w_treedef, w_avals, method, max_iter, reduce, pass_saturation)
    F = np.dtype(jnp.result_type(_dtype(problem.levels, problem.metric, problem.u_ref), jnp.float32))

    ins = list(leaves) + list(w_leaves)
    in_avals = list(avals) + list(w_avals)
    rows = [jnp.reshape(jnp.asarray(x), (N, -1)).T.astype(F) for x in ins]
    sizes = [r.shape[0] for r in rows]
    R = sum(sizes)
    Rp = _pow2(max(R, 1))
    X = jnp.concatenate(rows + [jnp.zeros((Rp - R, N), F)])
    Np = -(-N // block) * block
    if Np != N:
        X = jnp.concatenate([X, jnp.repeat(X[:, -1:], Np - N, axis=1)], axis=1)
    out_avals = [(tuple(a.shape), np.dtype(a.dtype)) for a in closed.out_avals]
    out_sizes = [int(np.prod(s, dtype=int)) for s, _ in out_avals]
    Ro = _pow2(max(sum(out_sizes), 1))

    def kernel(x_ref, o_ref):
        args, r = [], 0
        for (shape, dt), n in zip(in_avals, sizes):
            obj = np.empty(shape, dtype=object)
            for k, idx in enumerate(np.ndindex(shape)):
                v = x_ref[r + k, :]
                obj[idx] = (v != 0) if dt == np.bool_ else v.astype(dt)
            args.append(obj)
            r += n
        outs = _lanes.evaluate(closed, args, block)
        r = 0
        for o in outs:
            for e in o.ravel():
                o_ref[r, :] = e.astype(F) if not isinstance(e, np.generic) else jnp.full((block,), e, F)
                r += 1
        for k in range(r, Ro):
            o_ref[k, :] = jnp.zeros((block,), F)

    kw = {}
    if not interpret:
        from jax.experimental.pallas import triton as plgpu

        warps = NUM_WARPS if num_warps is None else int(num_warps)
        kw["compiler_params"] = plgpu.CompilerParams(num_warps=max(1, min(warps, block // 32)), num_stages=1)
    Y = pl.pallas_call(
        kernel,
        out_shape=jax.ShapeDtypeStruct((Ro, Np), F),
        grid=(Np // block,),
        in_specs=[pl.BlockSpec((Rp, block), lambda i: (0, i))],
        out_specs=pl.BlockSpec((Ro, block), lambda i: (0, i)),
        interpret=interpret,
        **kw,
    )(X)
    outs, r = [], 0
    for (shape, dt), n in zip(out_avals, out_sizes):
        y = Y[r : r + n, :N].T.reshape(batch + shape)
        if dt == np.bool_:
            y = y != 0
        elif np.issubdtype(dt, np.integer):
            y = jnp.round(y).astype(dt)
        else:
            y = y.astype(dt)
        outs.append(y)
        r += n
    return jax.tree.unflatten(out_tree, outs)
