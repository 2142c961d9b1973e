"""esns.compile_step: the compiled control step gives esns.solve's answers, NumPy in and out, and
its jax.export artifact reproduces them in a fresh process that imports only JAX."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from jcbp import esns, kin, task
from jcbp.cases import iiwa_star

STEP_ATOL = 1e-12  # the same compiled computation: equal to rounding
EXPORT_ATOL = 1e-12


def _two_level(A1, b1, C1, lo1, hi1, A2, b2):
    return esns.Problem(levels=(esns.Level(A=A1, b=b1, C=C1, lower=lo1, upper=hi1), esns.Level(A=A2, b=b2)))


def _random_state(seed, n=5):
    rng = np.random.default_rng(seed)
    return (
        rng.normal(size=(2, n)),
        rng.normal(size=2) * 3.0,
        np.eye(n),
        -rng.uniform(0.1, 1.0, n),
        rng.uniform(0.1, 1.0, n),
        rng.normal(size=(2, n)),
        rng.normal(size=2),
    )


@pytest.fixture(scope="module")
def small_step():
    return esns.compile_step(_two_level, _random_state(0), method="fast")


@pytest.fixture(scope="module")
def iiwa():
    sys_ = iiwa_star.system()
    levels, overrides = iiwa_star.task_levels(sys_, np.asarray(kin.home(sys_.robots[0])))

    def build(q, qd, t):
        return task.to_problem(sys_, levels, q, qd, t, control="velocity", overrides=overrides)

    states = [iiwa_star.state(sys_, t, seed=i) for i, t in enumerate(np.linspace(0.0, 8.0, 6))]
    step = esns.compile_step(build, states[0], names=("q", "qd", "t"))
    return build, states, step


def test_compiled_step_equals_solve_on_random_problems(small_step):
    for seed in range(1, 9):
        state = _random_state(seed)
        ref = esns.solve(_two_level(*state), method="fast")
        got = small_step(*state)
        assert isinstance(got.u, np.ndarray) and got.u.shape == (5,)
        np.testing.assert_allclose(got.u, np.asarray(ref.u), atol=STEP_ATOL)
        np.testing.assert_allclose(got.scales, np.asarray(ref.scales), atol=STEP_ATOL)
        np.testing.assert_array_equal(got.status, np.asarray(ref.status))
        assert got.converged == bool(ref.converged)


def test_step_result_survives_the_next_call(small_step):
    """The input buffer is reused; a returned result must not change with the next call."""
    first = small_step(*_random_state(11))
    kept = first.u.copy()
    small_step(*_random_state(12))
    np.testing.assert_array_equal(first.u, kept)


def test_step_refuses_bad_builders_and_arguments(small_step):
    with pytest.raises(ValueError, match="method"):
        esns.compile_step(_two_level, _random_state(0), method="nope")
    batched = tuple(np.stack([x, x]) for x in _random_state(0))
    with pytest.raises(ValueError, match="batched"):
        esns.compile_step(_two_level, batched)
    with pytest.raises(TypeError, match="esns.Problem"):
        esns.compile_step(lambda x: x, (np.zeros(3),))
    with pytest.raises(TypeError, match="7 state arrays"):
        small_step(np.zeros(3))


def test_iiwa_step_equals_solve_of_the_task_problem(iiwa):
    build, states, step = iiwa
    for q, qd, t in states:
        ref = esns.solve(jax.jit(build)(q, qd, t), method="fast")
        got = step(q, qd, t)
        np.testing.assert_allclose(got.u, np.asarray(ref.u), atol=STEP_ATOL)
        np.testing.assert_array_equal(got.status, np.asarray(ref.status))


_FRESH = """
import json, sys
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
path = sys.argv[1]
exp = jax.export.deserialize(bytearray(open(path, "rb").read()))
layout = json.load(open(path + ".json"))
X = np.load(path + ".in.npy")
call = jax.jit(exp.call)
np.save(path + ".out.npy", np.stack([np.asarray(call(x)) for x in X]))
print("jcbp" in sys.modules)
"""


def test_exported_step_reproduces_answers_in_a_fresh_process(iiwa, tmp_path):
    """The artifact needs JAX only: the fresh process never imports jcbp."""
    _, states, step = iiwa
    path = str(tmp_path / "iiwa_star.step")
    step.export(path, mlir=True)
    X = np.stack([np.concatenate([np.ravel(q), np.ravel(qd), [t]]) for q, qd, t in states])
    np.save(path + ".in.npy", X)
    out = subprocess.run(
        [sys.executable, "-c", _FRESH, path],
        capture_output=True,
        text=True,
        timeout=600,
        env=dict(os.environ, JAX_PLATFORMS="cpu"),
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
    Y = np.load(path + ".out.npy")
    text = Path(path + ".json").read_text()
    layout = esns.Layout.from_json(text)
    assert json.loads(text)["inputs"][0] == {"name": "q", "shape": [7]}
    for x, y in zip(X, Y):
        want = step.call_packed(x)
        np.testing.assert_allclose(y, want, atol=EXPORT_ATOL)
        np.testing.assert_array_equal(layout.unpack(y).status, step.layout.unpack(want).status)
    mlir = Path(path + ".mlir").read_text()
    assert "func.func public @main" in mlir  # the StableHLO module a PJRT client compiles
    assert "custom_call" not in mlir  # no LAPACK kernel: plain StableHLO, any PJRT backend compiles it
    reloaded = esns.load_step(path)
    np.testing.assert_allclose(reloaded(*states[2]).u, step(*states[2]).u, atol=EXPORT_ATOL)
