"""search.Approach(backend="pallas"): every start's loop as one Pallas kernel (interpret mode here)
against the vmapped reference, on the two-axis positioner (small enough for the interpreter to
compile in CI): a reachable joint target and one beyond joint 2's limit (the limit row saturates
and the task is scaled every iteration, the loop runs to `iters`), two problems through params."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin, search, task

ROBOT = kin.load("dkp400")
SYSTEM = kin.System((ROBOT,))


def levels(q_d):
    return [[task.joint_target(SYSTEM, "dkp400", lambda t: q_d)]]


def test_the_kernel_search_equals_the_reference():
    targets = jnp.array([[0.5, 1.0], [0.5, 3.5]])  # joint 2's limit is ±190° = ±3.32 rad
    starts = search.starts(SYSTEM, 2 * 16, jax.random.key(0)).reshape(2, 16, -1)
    kw = dict(iters=25, check_collision=False)
    ref = search.Approach(SYSTEM, levels, **kw)(starts, targets)
    got = search.Approach(SYSTEM, levels, backend="pallas", **kw)(starts, targets)
    conv = np.asarray(ref.converged)
    assert conv[0].all() and not conv[1].any()  # both regimes present
    assert (np.asarray(ref.iterations)[1] == 25).all()
    for name in ("converged", "iterations", "in_limits", "valid"):
        np.testing.assert_array_equal(np.asarray(getattr(got, name)), np.asarray(getattr(ref, name)), err_msg=name)
    for name in ("q", "error", "limit_margin", "distance"):
        np.testing.assert_allclose(
            np.asarray(getattr(got, name)), np.asarray(getattr(ref, name)), rtol=1e-9, atol=1e-12, err_msg=name
        )


def test_the_kernel_search_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match="until='all'"):
        search.Approach(SYSTEM, levels(jnp.zeros(2)), backend="pallas", until="any")
    with pytest.raises(ValueError, match="backend must be"):
        search.Approach(SYSTEM, levels(jnp.zeros(2)), backend="triton")
