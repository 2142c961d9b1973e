"""The restructured solver (issue 34: one step function per algorithm over `esns.level`) gives the
answers the solver gave before, on the configurations of `tests/esns/answers.py` (every method on
250 hypothesis-suite problems of the full shape and on the kernel tests' 200 small problems; Opt
and Fast-Opt also warm-started and with pass_saturation; Fast with reduce="svd"; capped runs).

Bit for bit, every field, for basic, fast and opt: their step functions apply the same operations
to the same operands as the single `run_level` they replace (the compiled HLO is the same text,
`python -m tests.esns.answers hlo`). Fast-Opt since issue 37 forms its multipliers from carried
inverse factors instead of pseudo-inverses from scratch: the same statuses, saturation sets,
sides, iterations and flags, and u, scales and cost to FAST_OPT_RTOL.

The recording is made from the commit before the restructuring (`python -m tests.esns.answers
record build/esns_answers.npz`, build/ is git-ignored); set JCBP_ESNS_ANSWERS to its path. Without
it the test is skipped: a recording is only meaningful against the code it was made from.
"""

import os

import numpy as np
import pytest

from . import answers

PATH = os.environ.get("JCBP_ESNS_ANSWERS", "build/esns_answers.npz")
FAST_OPT_RTOL = 1e-9  # as tests/esns/test_random_problems.py (Fast-Opt against Opt)
ROUNDED = ("u", "scales", "cost")


@pytest.fixture(scope="module")
def recorded():
    if not os.path.exists(PATH):
        pytest.skip(f"no recording at {PATH} (python -m tests.esns.answers record {PATH} on the base commit)")
    return dict(np.load(PATH))


@pytest.fixture(scope="module")
def sets():
    return answers.problem_sets()


@pytest.mark.parametrize("cfg", answers.CONFIGS, ids=answers.key)
def test_answers_are_those_recorded(recorded, sets, cfg):
    sol = answers.solve(sets[cfg[0]], cfg[1], cfg[2])
    for f in answers.FIELDS:
        want = recorded[f"{answers.key(cfg)}/{f}"]
        got = getattr(sol, f)
        assert got.dtype == want.dtype and got.shape == want.shape, f
        if cfg[1] == "fast_opt" and f in ROUNDED:
            np.testing.assert_array_equal(np.isnan(got), np.isnan(want), err_msg=f)
            ok = ~np.isnan(want)
            np.testing.assert_allclose(got[ok], want[ok], rtol=FAST_OPT_RTOL, atol=FAST_OPT_RTOL, err_msg=f)
        else:  # bit for bit, NaN where NaN (the byte images are compared)
            assert np.array_equal(got.view(np.uint8), want.view(np.uint8)), (f, np.argwhere(got != want)[:5])
