"""The eSNS solver's answers on fixed problem sets, recorded and compared (issue 34, item 1).

`python -m tests.esns.answers record PATH` solves every configuration of `CONFIGS` on the two
problem sets of `problem_sets()` and saves every field of each Solution to PATH (.npz);
tests/esns/test_answers_unchanged.py solves them again and compares with the recording. Used to
show that restructuring `esns/solver.py` changed no answer.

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


def problem_sets():
    return {"hyp": pr.stacked_problem(_draw(250)), "small": pr.stacked_problem(_draw(200, SMALL_SHAPE), SMALL_SHAPE)}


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


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    if sys.argv[1] == "hlo":
        compiled_hlo(sys.argv[2])
    else:
        record(sys.argv[2] if len(sys.argv) > 2 else "build/esns_answers.npz")
