"""The batched eSNS solve as one Pallas kernel: one problem per lane (issue 15, item 4).

The kernel is not a second transcription of the solver. `solver._solve` is traced once for one
problem of the batch's shapes, and its jaxpr is replayed lane-wise by `jcbp._lanes` inside the
kernel: every array element of the problem becomes a (block,) vector, so each program solves
`block` problems with elementwise arithmetic only (the saturation loop runs while any of its
lanes is not done; a lane that is done keeps its state, as under `vmap`). The pure-JAX path
(`esns.solve(..., backend="xla")`) stays the reference; tests/esns/test_kernel.py checks the
kernel (interpret mode on the CPU) against it, statuses, saturation sets, scales and u.

Layout (`_lanes.pallas_map`): the problem's leaves in rows of the solver's float dtype, one
problem per column; statuses and counts come back as small integers, exact in either float dtype.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .. import _lanes
from .problem import Problem, Solution, WarmStart, _dtype


@functools.lru_cache(maxsize=32)
def _program(treedef, avals, w_treedef, w_avals, method, max_iter, reduce, pass_saturation, per_level_qp=False):
    """The one-problem jaxpr of `_solve` for these leaf shapes, and its output tree."""
    from .solver import _solve

    tree = []

    def one(leaves, w_leaves):
        p = jax.tree.unflatten(treedef, leaves)
        w = None if w_treedef is None else jax.tree.unflatten(w_treedef, w_leaves)
        sol = _solve(
            p,
            w,
            method=method,
            max_iter=max_iter,
            reduce=reduce,
            pass_saturation=pass_saturation,
            per_level_qp=per_level_qp,
        )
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
    per_level_qp: bool = False,
    block: int | None = None,
    num_warps: int | None = None,
    interpret: bool | None = None,
) -> Solution:
    """`esns.solve` of a batch of problems as one Pallas kernel (arguments as there; validated
    there). block: problems per program (a power of two, default 128); interpret: run the kernel
    in Pallas's interpreter (default: on any backend but a GPU)."""
    nb = len(problem.batch_shape)
    if nb == 0:
        raise ValueError(
            "backend='pallas' solves a batch of problems, one per lane: give the problem a leading batch "
            "dimension (or use backend='xla' for one problem)"
        )

    leaves, treedef = jax.tree.flatten(problem)
    w_leaves, w_treedef = ([], None) if warm is None else jax.tree.flatten(warm)
    avals = tuple((tuple(x.shape[nb:]), np.dtype(x.dtype)) for x in leaves)
    w_avals = tuple((tuple(x.shape[nb:]), np.dtype(x.dtype)) for x in w_leaves)
    closed, out_tree = _program(
        treedef, avals, w_treedef, w_avals, method, max_iter, reduce, pass_saturation, per_level_qp
    )
    F = np.dtype(jnp.result_type(_dtype(problem.levels, problem.metric, problem.u_ref), jnp.float32))

    outs = _lanes.pallas_map(
        closed, list(leaves) + list(w_leaves), nb, F, block=block, num_warps=num_warps, interpret=interpret
    )
    return jax.tree.unflatten(out_tree, outs)
