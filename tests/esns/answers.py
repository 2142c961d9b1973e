"""The eSNS solver's answers on fixed problem sets, recorded and compared (issue 34, item 1).

`python -m tests.esns.answers record PATH` solves every configuration of `CONFIGS` on the two
problem sets of `problem_sets()` and saves every field of each Solution to PATH (.npz);
`python -m tests.esns.answers compare PATH` (on another commit) solves them again and compares
with the recording: bit for bit, every field, except Fast-Opt's u, scales and cost, to
FAST_OPT_RTOL (since issue 37 it forms its multipliers from carried inverse factors). Used to show
that restructuring `esns/solver.py` (issue 34) changed no answer; a tool, not a CI test (a
recording is only meaningful against the commit it was made from).

The sets: "hyp", 250 problems of the hypothesis suite's strategy (`problems.specs()`, derandomized,
its full padded shape 17 DoF × 4 levels × 6 + 8 rows, as tests/esns/test_random_problems.py
draws them), and "small", tests/esns/test_kernel.py's 200 problems of shape (4, 2, 2, 3).

`python -m tests.esns.answers hlo PATH` saves the optimised HLO text XLA compiles `_solve` to, for
one problem of the small shape, every method (and pass_saturation), with source locations
stripped: equal texts of two commits mean the same operations, hence the same bits.
"""

from __future__ import annotations

import pickle
import re
import sys

import jax
import numpy as np
from hypothesis import HealthCheck, given, settings

from jcbp import esns

from . import problems as pr

FIELDS = ("u", "scales", "status", "saturated", "side", "iterations", "cap_hit", "converged", "cost")
SMALL_SHAPE = (4, 2, 2, 3)
# (set, method, options); warm=True: warm-started from the same configuration's cold solution
CONFIGS = (
    *(("hyp", m, {}) for m in esns.METHODS),
    *(("small", m, {}) for m in esns.METHODS),
    ("small", "opt", dict(pass_saturation=True)),
    ("small", "fast_opt", dict(pass_saturation=True)),
    ("small", "opt", dict(warm=True)),
    ("small", "fast_opt", dict(warm=True)),
    ("small", "fast", dict(reduce="svd")),
    ("small", "basic", dict(max_iter=2)),
    ("small", "opt", dict(max_iter=3)),
)


def _draw(n, shape=None):
    out = []

    @settings(max_examples=n, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(pr.specs(shape=shape))
    def collect(spec):
        out.append(spec)

    collect()
    return out


def problem_sets_small():
    return pr.stacked_problem(_draw(200, SMALL_SHAPE), SMALL_SHAPE)


def problem_sets():
    return {"hyp": pr.stacked_problem(_draw(250)), "small": problem_sets_small()}


def key(cfg) -> str:
    name, method, opts = cfg
    return "/".join([name, method, *(f"{k}={v}" for k, v in sorted(opts.items()))])


def solve(problem, method, opts):
    opts = dict(opts)
    warm = opts.pop("warm", False)
    sol = esns.solve(problem, method=method, **opts)
    if warm:
        sol = esns.solve(problem, method=method, warm=sol.warm, **opts)
    return jax.tree.map(np.asarray, sol)


def record(path, configs=CONFIGS):
    sets = problem_sets()
    out = {}
    for cfg in configs:
        sol = solve(sets[cfg[0]], cfg[1], cfg[2])
        for f in FIELDS:
            out[f"{key(cfg)}/{f}"] = getattr(sol, f)
        print(key(cfg), "recorded", flush=True)
    np.savez_compressed(path, **out)


def compiled_hlo(path):
    from jcbp.esns.solver import _solve

    one = jax.tree.map(lambda x: x[0], pr.stacked_problem(_draw(3, SMALL_SHAPE), SMALL_SHAPE))
    out = {}
    for m in esns.METHODS:
        for ps in (False, True) if m in esns.WARM_METHODS else (False,):
            f = jax.jit(lambda p, m=m, ps=ps: _solve.__wrapped__(p, None, method=m, max_iter=None, pass_saturation=ps))
            text = f.lower(one).compile().as_text()
            lines = [
                ln
                for ln in text.split("\n")
                if not re.match(r"^(\d+ |FileNames|FunctionNames|FileLocations|StackFrames)", ln)
            ]
            out[f"{m}/pass_saturation={ps}"] = re.sub(
                r",? ?(metadata=\{[^}]*\}|stack_frame_id=\d+)", "", "\n".join(lines)
            )
            print(m, ps, flush=True)
    with open(path, "wb") as fh:
        pickle.dump(out, fh)


FAST_OPT_RTOL = 1e-9  # as tests/esns/test_random_problems.py (Fast-Opt against Opt)
ROUNDED = ("u", "scales", "cost")


def compare(path, configs=CONFIGS) -> int:
    """Solve every configuration again and compare with the recording at path; prints one line per
    configuration and returns the number that differ."""
    recorded = dict(np.load(path))
    sets = problem_sets()
    bad = 0
    for cfg in configs:
        sol = solve(sets[cfg[0]], cfg[1], cfg[2])
        diff = []
        for f in FIELDS:
            want, got = recorded[f"{key(cfg)}/{f}"], getattr(sol, f)
            if got.dtype != want.dtype or got.shape != want.shape:
                diff.append(f"{f}: {got.dtype}{got.shape} vs {want.dtype}{want.shape}")
            elif cfg[1] == "fast_opt" and f in ROUNDED:
                ok = ~np.isnan(want)
                if not (
                    np.array_equal(np.isnan(got), np.isnan(want))
                    and np.allclose(got[ok], want[ok], rtol=FAST_OPT_RTOL, atol=FAST_OPT_RTOL)
                ):
                    diff.append(f)
            elif not np.array_equal(got.view(np.uint8), want.view(np.uint8)):  # bit for bit, NaN where NaN
                diff.append(f)
        bad += bool(diff)
        print(key(cfg), "equal" if not diff else f"DIFFERS: {diff}", flush=True)
    return bad


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    if sys.argv[1] == "hlo":
        compiled_hlo(sys.argv[2])
    elif sys.argv[1] == "compare":
        sys.exit(1 if compare(sys.argv[2] if len(sys.argv) > 2 else "build/esns_answers.npz") else 0)
    else:
        record(sys.argv[2] if len(sys.argv) > 2 else "build/esns_answers.npz")
