"""The suite compiles with LLVM at -O0 (tests/conftest.py); users run XLA's default level. This
shows what that changes: a child process at the default level computes the eSNS answers of every
method on tests/esns/test_kernel.py's 200 small problems (every field of each Solution), iiwa7 poses and Jacobians, and MJX's mass matrix and bias forces at 64
configurations; this process (at -O0) computes the same.

Not bit for bit: LLVM's optimiser at the default level contracts multiply-adds and reorders some
sums (no fast-math), so values differ by rounding — measured (2-core VM, jaxlib 0.10.2,
2026-12-25) at most 239 ulps of a problem's largest |u| for eSNS (ill-conditioned levels amplify
one-ulp changes), ≤ 3 ulps for kinematics and MJX. Everything discrete is equal: statuses,
saturation sets and sides, iteration counts, cap flags, NaN patterns. So the suite's tolerances
(the tightest is 1e-12 · (1 + max|x|), ~4500 ulps) mean the same at both levels, and its discrete
claims are the default level's; CONT_RTOL below holds each float array to 1e-12 of its row's
scale. `make test-all` runs everything at the default level."""

import os
import pickle
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from jcbp import esns, kin

from . import answers

CONT_RTOL = 1e-12  # of 1 + a row's largest |value| (measured ≤ 239 ulps ≈ 5e-14)
REPO = Path(__file__).resolve().parents[2]
CHILD = (
    "import pickle, sys, numpy as np, jcbp, jax; jax.config.update('jax_enable_x64', True); "
    "from tests.esns.test_compile_level import fingerprint; "
    "np.savez(sys.argv[2], **fingerprint(pickle.load(open(sys.argv[1], 'rb'))))"
)


def fingerprint(small) -> dict:
    """The arrays compared, for the batch `small` (the parent's draw, handed to the child as it is:
    hypothesis's draws can differ between a fresh process and one that ran other tests)."""
    out = {}
    for cfg in [("small", m, {}) for m in esns.METHODS]:
        sol = answers.solve(small, cfg[1], cfg[2])
        for f in answers.FIELDS:
            out[f"{answers.key(cfg)}/{f}"] = getattr(sol, f)
    robot = kin.load("iiwa7")
    rng = np.random.default_rng(2026)
    qs = rng.uniform(robot.q_min, robot.q_max, size=(64, robot.dof))
    dq = rng.normal(size=(64, robot.dof))
    p, quat, J = jax.jit(jax.vmap(lambda q: kin.pose_and_jacobian(robot, q, "flange")))(qs)
    M = jax.jit(jax.vmap(lambda q: kin.mass_matrix(robot, q)))(qs)
    c = jax.jit(jax.vmap(lambda q, v: kin.bias_forces(robot, q, v)))(qs, dq)
    out.update({"kin/p": p, "kin/quat": quat, "kin/J": J, "mjx/M": M, "mjx/bias": c})
    return {k: np.asarray(v) for k, v in out.items()}


def differences(ours: dict, theirs: dict) -> tuple[list, int]:
    """(what differs beyond rounding, how many float arrays differ by rounding only)."""
    assert sorted(theirs) == sorted(ours)
    differ, rounded = [], 0
    for k, a in ours.items():
        b = theirs[k]
        if a.dtype != b.dtype or a.shape != b.shape:
            differ.append(f"{k}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}")
        elif a.dtype.kind != "f":
            if not np.array_equal(a, b):
                differ.append(f"{k}: {int((a != b).sum())} of {a.size} differ")
        elif not (np.array_equal(np.isnan(a), np.isnan(b)) and np.array_equal(np.isinf(a), np.isinf(b))):
            differ.append(f"{k}: NaN/inf pattern")
        else:
            rows_a, rows_b = a.reshape(len(a), -1), b.reshape(len(b), -1)
            fin = np.isfinite(rows_a)
            scale = 1.0 + np.max(np.abs(np.where(fin, rows_a, 0.0)), axis=1, keepdims=True)
            gap = np.abs(np.where(fin, rows_a - rows_b, 0.0)) / scale
            if gap.max() > CONT_RTOL:
                differ.append(f"{k}: {gap.max():.2e} of its row scale")
            rounded += not np.array_equal(a.view(np.uint8), b.view(np.uint8))
    return differ, rounded


@pytest.mark.skipif(
    "xla_backend_optimization_level=0" not in os.environ.get("XLA_FLAGS", ""),
    reason="the suite runs at XLA's default level here (JCBP_TEST_XLA_DEFAULT): nothing to compare",
)
def test_the_suites_o0_compile_gives_the_default_levels_answers_to_rounding(tmp_path):
    env = dict(os.environ, JCBP_TEST_XLA_DEFAULT="1")
    env["XLA_FLAGS"] = " ".join(f for f in env["XLA_FLAGS"].split() if "xla_backend_optimization_level" not in f)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    small = jax.tree.map(np.asarray, answers.problem_sets_small())
    problems, path = tmp_path / "problems.pkl", tmp_path / "default.npz"
    problems.write_bytes(pickle.dumps(small))
    subprocess.run([sys.executable, "-c", CHILD, str(problems), str(path)], cwd=REPO, env=env, check=True, timeout=900)
    theirs = dict(np.load(path))
    ours = fingerprint(small)
    differ, rounded = differences(ours, theirs)
    assert not differ, differ
    print(f"{rounded} of {len(ours)} float arrays differ by rounding, every discrete field is equal")
    assert len(np.unique(ours["small/opt/status"])) >= 4  # ok, scaled, infeasible, … : the discrete check bites
