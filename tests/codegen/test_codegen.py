"""jcbp.codegen: gcc builds the generated C, and on random inputs it returns what the JAX function
returns — a small function with a loop and a branch, the bare eSNS solve (every method, with
non-finite inputs), and the whole iiwa7 control step (FK, autodiff Jacobians, Tab. 4.1, eSNS) at
velocity and acceleration level — to 1e-10 relative in float64; unknown primitives are refused by
name."""

import ctypes
import functools
import shutil
import subprocess

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import codegen, esns, kin, task

GCC = shutil.which("gcc")
pytestmark = pytest.mark.skipif(GCC is None, reason="needs gcc")
FLAGS = ("-O2", "-std=c99", "-Wall", "-Werror", "-fno-fast-math", "-ffp-contract=off", "-shared", "-fPIC")
REL = 1e-10
P = ctypes.POINTER(ctypes.c_double)


def _build(fn, example, name, tmp):
    h, c = codegen.c_function(fn, example, name, out_dir=tmp)
    so = tmp / f"{name}.so"
    subprocess.run([GCC, *FLAGS, "-o", str(so), str(c), "-lm"], check=True, capture_output=True)
    f = getattr(ctypes.CDLL(str(so)), name)
    n_out = int(next(l for l in h.read_text().splitlines() if "_OUT " in l).split()[-1])

    def call(x):
        x = np.ascontiguousarray(x, np.float64)
        out = np.zeros(n_out)
        f(x.ctypes.data_as(P), out.ctypes.data_as(P))
        return out

    return call


def _close(c_out, ref):
    """Equal to REL relative, NaN where the reference is NaN."""
    ref = np.asarray(ref, np.float64)
    assert np.array_equal(np.isnan(c_out), np.isnan(ref))
    ok = ~np.isnan(ref)
    err = np.abs(c_out[ok] - ref[ok]) / (1.0 + np.abs(ref[ok]))
    assert err.size == 0 or err.max() < REL, f"worst relative difference {err.max():.3g}"


def test_a_loop_and_a_branch_in_c_equal_jax(tmp_path):
    def f(x, y):
        def body(c):
            z, k = c
            return 0.5 * (z + x[0] / z), k + 1

        z, k = jax.lax.while_loop(
            lambda c: (jnp.abs(c[0] * c[0] - x[0]) > 1e-12) & (c[1] < 50), body, (jnp.maximum(x[0], 1.0), 0)
        )
        w = jax.lax.cond(y > 0, lambda: jnp.sin(y) * x[1], lambda: jnp.exp(y) - x[1])
        return jnp.stack([z, w, jnp.arctan2(x[1], y), jnp.maximum(x[1], y)]), k

    call = _build(f, (np.array([2.0, 3.0]), np.array(0.5)), "loop_branch", tmp_path)
    rng = np.random.default_rng(0)
    jf = jax.jit(f)
    for i in range(200):
        x, y = rng.uniform(0.1, 10.0, 2), rng.normal()
        if i == 7:
            y = np.nan  # NaN takes the else branch and propagates through max, as in XLA
        z, k = jf(jnp.asarray(x), jnp.asarray(y))
        _close(call(np.concatenate([x, [y]])), np.concatenate([np.asarray(z), [int(k)]]))


N, M = 7, 6


def _bare(method):
    def solve(A, b, lo, hi):
        sol = esns.solve(esns.Problem((esns.Level(A=A, b=b, C=jnp.eye(N), lower=lo, upper=hi),)), method=method)
        return sol.u, sol.scales, sol.status

    return solve


@pytest.mark.parametrize("method", esns.METHODS)
def test_the_bare_esns_solve_in_c_equals_jax_for_every_method(method, tmp_path):
    rng = np.random.default_rng(1)
    example = (rng.normal(size=(M, N)), rng.normal(size=M), -np.ones(N), np.ones(N))
    call = _build(_bare(method), example, f"solve_{method}", tmp_path)
    K = 1000
    A = rng.normal(size=(K, M, N))
    b = rng.normal(size=(K, M)) * np.where(np.arange(K) % 2, 3.0, 0.3)[:, None]  # scaled and unscaled
    lo, hi = -rng.uniform(0.1, 1.0, (K, N)), rng.uniform(0.1, 1.0, (K, N))
    A[5, 2, 3], b[6, 1], lo[7, 0] = np.nan, np.inf, np.nan  # non-finite inputs: status INVALID, u NaN
    u, s, st = jax.jit(jax.vmap(_bare(method)))(A, b, lo, hi)
    ref = np.concatenate([np.asarray(u), np.asarray(s), np.asarray(st)], axis=1)
    assert np.mean(ref[:, N] < 1) > 0.2 and np.mean(ref[:, N] == 1) > 0.2  # both regimes present
    for k in range(K):
        _close(call(np.concatenate([A[k].ravel(), b[k], lo[k], hi[k]])), ref[k])
    assert all(ref[k, N + 1] == int(esns.Status.INVALID) for k in (5, 6, 7))


@functools.cache
def _iiwa_step(control):
    from jcbp.cases import iiwa_star

    sys_ = iiwa_star.system()
    levels, overrides = iiwa_star.task_levels(sys_, np.asarray(kin.home(sys_.robots[0])))
    ts = np.linspace(0.0, 8.0, 1000)
    states = [iiwa_star.state(sys_, t, seed=i) for i, t in enumerate(ts)]
    X = np.array([np.concatenate([q, qd, [t]]) for (q, qd, *_), t in zip(states, ts)])

    def build(q, qd, t):
        return task.to_problem(sys_, levels, q, qd, t, control=control, overrides=overrides)

    step = esns.compile_step(build, (X[0, :7], X[0, 7:14], 0.0), method="fast", names=("q", "qd", "t"))
    return step, X


@pytest.mark.parametrize("control", ["velocity", "acceleration"])
def test_the_whole_iiwa7_control_step_in_c_equals_jax_on_1000_states(control, tmp_path):
    step, X = _iiwa_step(control)
    call = _build(step.fn, (np.zeros(step.layout.size),), f"iiwa_{control}", tmp_path)
    X = X.copy()
    X[3, 2], X[4, 9], X[5, 14] = np.nan, np.inf, -np.inf  # non-finite q, q̇ and t: the same answers
    ref = np.asarray(jax.jit(jax.vmap(step.fn))(X))
    assert 0.2 < np.mean(ref[:, step.layout.n] < 1) < 1.0  # scaled and unscaled states
    for x, r in zip(X, ref):
        _close(call(x), r)


def test_an_unknown_primitive_is_refused_by_name(tmp_path):
    with pytest.raises(codegen.CodegenError, match="cumsum"):
        codegen.c_function(lambda x: jnp.cumsum(x), (np.ones(4),), "nope", out_dir=tmp_path)
    with pytest.raises(ValueError, match="C identifier"):
        codegen.c_function(lambda x: x, (np.ones(1),), "not a name", out_dir=tmp_path)
    with pytest.raises(ValueError, match="float64 or float32"):
        codegen.c_function(lambda x: x, (np.ones(1),), "f", dtype=np.int32, out_dir=tmp_path)


def test_the_17_dof_three_level_step_in_c_equals_jax_within_its_own_rounding(tmp_path):
    """The 4.3.5-C mobile dual-arm step (17 DoF, three levels, Fast-eSNS) on 1000 states: 1e-10
    relative, except at states where JAX's own answer moves by more than 1e-11 when the input moves
    by one ulp (ill-conditioned scaled levels: a few in a hundred; the largest move over four
    one-ulp perturbations); there the C answer is within 10× that sensitivity (libm's sin/cos and
    XLA's differ in the last bits). The statuses are the same at every state."""
    from jcbp.cases import mobile_dual

    sys_ = mobile_dual.system()
    levels, overrides = mobile_dual.task_levels(sys_, np.asarray(np.concatenate([kin.home(r) for r in sys_.robots])))
    ts = np.linspace(0.0, 8.0, 1000)
    X = np.array(
        [
            np.concatenate([q, qd, [t]])
            for (q, qd, *_), t in ((mobile_dual.state(sys_, t, seed=i), t) for i, t in enumerate(ts))
        ]
    )
    n = sys_.dof

    def build(q, qd, t):
        return task.to_problem(sys_, levels, q, qd, t, control="velocity", overrides=overrides)

    step = esns.compile_step(build, (X[0, :n], X[0, n : 2 * n], 0.0), method="fast", names=("q", "qd", "t"))
    call = _build(step.fn, (np.zeros(step.layout.size),), "dual_velocity", tmp_path)
    fn = jax.jit(jax.vmap(step.fn))
    ref = np.asarray(fn(X))
    # JAX's own sensitivity: the largest change of its answer over four one-ulp moves of the input
    # (all up, all down, two random sign patterns)
    signs = np.random.default_rng(5).choice([-1.0, 1.0], size=(2,) + X.shape)
    sens = np.zeros(len(X))
    for to in (np.full(X.shape, np.inf), np.full(X.shape, -np.inf), *(sg * np.inf for sg in signs)):
        moved = np.asarray(fn(np.nextafter(X, to)))
        sens = np.maximum(sens, np.max(np.abs(moved - ref) / (1.0 + np.abs(ref)), axis=1))
    assert np.mean(ref[:, step.layout.n : step.layout.n + 3] < 1) > 0.1  # scaled levels present
    N = len(levels)
    within = 0
    for x, r, s in zip(X, ref, sens):
        c = call(x)
        err = np.max(np.abs(c - r) / (1.0 + np.abs(r)))
        assert err < max(REL, 10.0 * s)
        np.testing.assert_array_equal(c[n + N : n + 2 * N], r[n + N : n + 2 * N])  # statuses
        within += err < REL
    print(f"17-DoF step: {within} of {len(X)} states within {REL:g}")
    assert within >= 0.9 * len(X)


def test_c_step_returns_the_saturation_set_and_writes_its_layout(tmp_path):
    import json

    from jcbp.cases import iiwa_star

    sys_ = iiwa_star.system()
    levels, overrides = iiwa_star.task_levels(sys_, np.asarray(kin.home(sys_.robots[0])))
    _, X = _iiwa_step("velocity")

    def build(q, qd, t):
        return task.to_problem(sys_, levels, q, qd, t, control="velocity", overrides=overrides)

    h, c, j = codegen.c_step(
        build, (X[0, :7], X[0, 7:14], 0.0), "iiwa_opt", method="opt", names=("q", "qd", "t"), out_dir=tmp_path
    )
    spec = json.loads(j.read_text())
    assert [o["name"] for o in spec["outputs"]] == ["u", "scales", "status", "converged", "saturated", "side"]
    so = tmp_path / "iiwa_opt.so"
    subprocess.run([GCC, *FLAGS, "-o", str(so), str(c), "-lm"], check=True, capture_output=True)
    f = ctypes.CDLL(str(so)).iiwa_opt
    sol = jax.jit(jax.vmap(lambda x: esns.solve(build(x[:7], x[7:14], x[14]), method="opt")))(X[:200])
    L = spec["outputs"][4]["shape"][1]
    n_out = 7 + 1 + 1 + 1 + 2 * L
    assert np.any(np.asarray(sol.saturated))  # some rows saturate
    for k in range(200):
        out = np.zeros(n_out)
        f(np.ascontiguousarray(X[k]).ctypes.data_as(P), out.ctypes.data_as(P))
        _close(out[:7], sol.u[k])
        np.testing.assert_array_equal(out[10 : 10 + L], np.asarray(sol.saturated[k]).ravel())
        np.testing.assert_array_equal(out[10 + L :], np.asarray(sol.side[k]).ravel())
        assert out[8] == int(sol.status[k][0]) and out[9] == float(sol.converged[k])


def test_float32_code_of_the_bare_solve_follows_jax_in_float32(tmp_path):
    """dtype=float32: T = float throughout the function's own float32 arithmetic; against JAX in
    float32 on 500 problems the largest relative difference was 5e-5 (bounded here by 1e-3)."""
    f32 = np.float32
    rng = np.random.default_rng(3)

    def solve(A, b, lo, hi):
        lvl = esns.Level(A=A, b=b, C=jnp.eye(N, dtype=A.dtype), lower=lo, upper=hi)
        sol = esns.solve(esns.Problem((lvl,)), method="fast")
        return sol.u, sol.scales, sol.status

    example = (rng.normal(size=(M, N)).astype(f32), rng.normal(size=M).astype(f32), -np.ones(N, f32), np.ones(N, f32))
    h, c = codegen.c_function(solve, example, "solve32", dtype=np.float32, out_dir=tmp_path)
    assert "void solve32(const float *in, float *out)" in c.read_text()
    so = tmp_path / "solve32.so"
    subprocess.run([GCC, *FLAGS, "-o", str(so), str(c), "-lm"], check=True, capture_output=True)
    f = ctypes.CDLL(str(so)).solve32
    PF = ctypes.POINTER(ctypes.c_float)
    K = 500
    A, b = rng.normal(size=(K, M, N)).astype(f32), (2.0 * rng.normal(size=(K, M))).astype(f32)
    lo, hi = -rng.uniform(0.1, 1.0, (K, N)).astype(f32), rng.uniform(0.1, 1.0, (K, N)).astype(f32)
    u, s, st = jax.jit(jax.vmap(solve))(A, b, lo, hi)
    ref = np.concatenate([np.asarray(u), np.asarray(s), np.asarray(st, f32)], axis=1)
    for k in range(K):
        x = np.ascontiguousarray(np.concatenate([A[k].ravel(), b[k], lo[k], hi[k]]), f32)
        out = np.zeros(N + 2, f32)
        f(x.ctypes.data_as(PF), out.ctypes.data_as(PF))
        assert np.max(np.abs(out - ref[k]) / (1.0 + np.abs(ref[k]))) < 1e-3
        assert out[N + 1] == ref[k, N + 1]  # the same status


def test_integer_and_signed_zero_edge_cases_follow_xla(tmp_path):
    """Where C is undefined or differs and XLA is not: shifts by ≥ the width, signed shifts,
    division and remainder by 0 and INT_MIN / −1, signed overflow, max/min of ±0, integer_pow's
    multiplication order."""
    from jax import lax

    def f(i, j, x, y):
        ints = [
            lax.shift_left(i, j),
            lax.shift_right_logical(i, j),
            lax.shift_right_arithmetic(i, j),
            lax.div(i, j),
            lax.rem(i, j),
            i * i + j,
            -i,
        ]
        floats = [
            jnp.maximum(x, y),
            jnp.minimum(x, y),
            jnp.maximum(y, x),
            jnp.minimum(y, x),
            lax.integer_pow(x + 1.1, 5),
        ]
        return jnp.stack(ints).astype(jnp.float64), jnp.stack(floats)

    i32, f64 = np.int32, np.float64
    call = _build(f, (i32(1), i32(1), f64(0.0), f64(0.0)), "edges", tmp_path)
    jf = jax.jit(f)
    big = np.iinfo(i32)
    for i, j in [(-8, 1), (1, 40), (-8, 40), (7, 0), (big.min, -1), (big.max, 3), (-7, 2), (123456, 31)]:
        for x, y in [(0.0, -0.0), (-0.0, 0.0), (1.5, -2.0)]:
            a, b = jf(i32(i), i32(j), f64(x), f64(y))
            ref = np.concatenate([np.asarray(a), np.asarray(b)])
            out = call(np.array([i, j, x, y], f64))
            np.testing.assert_array_equal(out[:7], ref[:7])
            np.testing.assert_array_equal(np.signbit(out[7:11]), np.signbit(ref[7:11]))
            np.testing.assert_array_equal(out[7:], ref[7:])


def test_constant_only_equations_are_folded_and_device_put_passes_through(tmp_path):
    """An equation whose inputs are all constants (a sort of static ids, as MJX does) is computed by
    XLA at generation time, whatever its primitive; device_put is placement only."""

    def f(x):
        order = jnp.argsort(jnp.array([3, 1, 2]))  # constants: folded, no sort in the C
        return jax.device_put(x)[order] * jnp.sort(jnp.array([2.0, 0.5, 1.0]))

    call = _build(f, (np.zeros(3),), "folded", tmp_path)
    assert "sort" not in (tmp_path / "folded.c").read_text()
    x = np.array([0.3, -1.2, 2.5])
    np.testing.assert_array_equal(call(x), np.asarray(jax.jit(f)(x)))
    with pytest.raises(codegen.CodegenError, match="sort"):  # a sort of variables is still refused by name
        codegen.c_function(lambda x: jnp.sort(x), (np.ones(3),), "nosort", out_dir=tmp_path)


def test_c_solve_writes_the_bare_solve_of_a_problem_shape_with_named_inputs(tmp_path):
    import json

    n = 5

    def problem(k):
        r = np.random.default_rng(k)
        box = esns.Level(C=np.eye(n), lower=-r.uniform(0.1, 1, n), upper=r.uniform(0.1, 1, n))
        task_ = esns.Level(A=r.normal(size=(3, n)), b=r.normal(size=3) * (3.0 if k % 2 else 0.3))
        return esns.Problem((box, task_), metric=np.diag(r.uniform(0.5, 2.0, n)), u_ref=r.normal(size=n))

    h, c, j = codegen.c_solve(problem(0), "bare", method="opt", out_dir=tmp_path)
    spec = json.loads(j.read_text())
    names = [x["name"] for x in spec["inputs"]]
    assert "levels[1].A" in names and "metric" in names
    so = tmp_path / "bare.so"
    subprocess.run([GCC, *FLAGS, "-o", str(so), str(c), "-lm"], check=True, capture_output=True)
    f = ctypes.CDLL(str(so)).bare
    solve = jax.jit(lambda p: esns.solve(p, method="opt"))
    scaled = 0
    for k in range(200):
        p = problem(k)
        x = np.concatenate([np.ravel(np.asarray(a, np.float64)) for a in jax.tree.leaves(p)])
        out = np.zeros(int(next(line for line in h.read_text().splitlines() if "_OUT " in line).split()[-1]))
        f(np.ascontiguousarray(x).ctypes.data_as(P), out.ctypes.data_as(P))
        sol = solve(p)
        _close(out[: n + 4], np.concatenate([sol.u, sol.scales, sol.status]))
        scaled += int(sol.scales[1] < 1)
    assert 0 < scaled < 200
    with pytest.raises(TypeError, match="esns.Problem"):
        codegen.c_solve({"A": np.ones(2)}, "bad", out_dir=tmp_path)
