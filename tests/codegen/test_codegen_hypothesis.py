"""The hypothesis suite's problems (tests/esns/problems.py: rank-deficient and contradictory rows,
ill-conditioned metrics, drifts, tiny and large b) through the generated C of the bare eSNS
solve, with one entry of some problems replaced by NaN, ±inf, a huge or a subnormal value: C
returns JAX's u, scales, statuses and saturation set."""

import ctypes
import functools
import shutil
import subprocess
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jcbp import codegen, esns

from ..esns import problems

GCC = shutil.which("gcc")
pytestmark = pytest.mark.skipif(GCC is None, reason="needs gcc")
SHAPE = (6, 2, 3, 4)  # n, levels, equality rows, inequality rows per level
KEYS = ("A", "b", "drift", "eq_mask", "C", "lower", "upper", "iq_mask")
P = ctypes.POINTER(ctypes.c_double)
REL = 1e-10


def _flat(raw):
    return [raw["H"], raw["u_ref"]] + [np.asarray(lv[k], np.float64) for lv in raw["levels"] for k in KEYS]


def _solver(method):
    def solve(H, u_ref, *flat):
        levels = []
        for k in range(SHAPE[1]):
            d = dict(zip(KEYS, flat[8 * k : 8 * k + 8]))
            d["eq_mask"], d["iq_mask"] = d["eq_mask"] > 0.5, d["iq_mask"] > 0.5
            levels.append(esns.Level(**d))
        sol = esns.solve(esns.Problem(levels=tuple(levels), metric=H, u_ref=u_ref), method=method)
        return sol.u, sol.scales, sol.status, sol.saturated

    return solve


@functools.cache
def _compiled(method):
    """(C function, JAX function) of the bare solve at SHAPE, built once per method."""
    spec = problems.Spec(n=6, levels=((3, False, 4, ("random",) * 4),) * 2, metric="spd", u_ref=True,
                         b_exponent=0.0, drift=True, width=1.0, seed=0)  # fmt: skip
    example = _flat(problems.padded(spec, SHAPE))
    tmp = Path(tempfile.mkdtemp(prefix="jcbp_codegen_hyp_"))
    name = f"hyp_{method}"
    h, c = codegen.c_function(_solver(method), example, name, out_dir=tmp)
    so = tmp / f"{name}.so"
    flags = ("-O2", "-std=c99", "-Wall", "-Werror", "-fno-fast-math", "-ffp-contract=off", "-shared", "-fPIC")
    subprocess.run([GCC, *flags, "-o", str(so), str(c), "-lm"], check=True, capture_output=True)
    f = getattr(ctypes.CDLL(str(so)), name)
    n_out = int(next(line for line in h.read_text().splitlines() if "_OUT " in line).split()[-1])

    def call(args):
        x = np.ascontiguousarray(np.concatenate([np.ravel(a) for a in args]), np.float64)
        out = np.zeros(n_out)
        f(x.ctypes.data_as(P), out.ctypes.data_as(P))
        return out

    ref = jax.jit(lambda *a: jnp.concatenate([jnp.ravel(x).astype(jnp.float64) for x in _solver(method)(*a)]))
    return call, ref


@st.composite
def cases(draw):
    spec = draw(problems.specs(shape=SHAPE))
    args = _flat(problems.padded(spec, SHAPE))
    if draw(st.integers(0, 3)) == 0:  # one entry of one float array replaced
        k = draw(
            st.sampled_from([i for i, a in enumerate(args) if i < 2 or KEYS[(i - 2) % 8] not in ("eq_mask", "iq_mask")])
        )
        a = np.array(args[k])
        j = draw(st.integers(0, a.size - 1))
        a.flat[j] = draw(st.sampled_from((np.nan, np.inf, -np.inf, 1e300, -1e300, 5e-324, 0.0)))
        args[k] = a
    return args


@pytest.mark.parametrize("method", ["fast", "opt"])
def test_hypothesis_problems_through_c_equal_jax(method):
    call, ref = _compiled(method)
    n = SHAPE[0]
    stats = {"invalid": 0, "scaled": 0, "infeasible": 0}

    @settings(max_examples=300, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(cases())
    def check(args):
        r = np.asarray(ref(*args))
        c = call(args)
        st_c, st_j = c[n + SHAPE[1] : n + 2 * SHAPE[1]], r[n + SHAPE[1] : n + 2 * SHAPE[1]]
        np.testing.assert_array_equal(st_c, st_j)  # the same status per level
        np.testing.assert_array_equal(np.isnan(c), np.isnan(r))
        np.testing.assert_array_equal(c[n + 2 * SHAPE[1] :], r[n + 2 * SHAPE[1] :])  # the same saturation set
        ok = ~np.isnan(r)
        err = np.abs(c[ok] - r[ok]) / (1.0 + np.abs(r[ok]))
        assert err.size == 0 or err.max() < REL, f"worst relative difference {err.max():.3g}"
        stats["invalid"] += int(np.any(st_j == int(esns.Status.INVALID)))
        stats["scaled"] += int(np.any(st_j == int(esns.Status.SCALED)))
        stats["infeasible"] += int(np.any(st_j == int(esns.Status.INFEASIBLE)))

    check()
    assert all(v > 0 for v in stats.values()), stats  # every regime was drawn
