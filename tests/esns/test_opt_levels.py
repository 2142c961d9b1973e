"""Opt-eSNS over several levels against quadprog's per-level QP (4.46) (issue 37, item 1).

Every hypothesis-drawn multi-level problem is cut after each of its levels k (the levels below
masked, so level k is the last active one and pursues u_r), and each cut is solved by Opt as the
thesis writes it and with the correction `per_level_qp=True` (Opt and Fast-Opt). Where every level
down to k ends unscaled, the answer is compared with (4.46) of level k, all scales 1:

* corrected (Opt and Fast-Opt): = QP on every such cut;
* Alg. 4.3 as written: = QP wherever every row saturated at a level above is saturated at level k
  too (the corollary of Proposition 1, `esns.algorithms`), and the cuts where it costs more than
  the QP all have a row saturated above and released at k (the condition is not vacuous: the draw
  has such cuts, checked);
* where Alg. 4.3 is optimal, the corrected method gives its u.
"""

import dataclasses

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from jcbp import esns
from jcbp.esns import reference as ref

from . import problems as pr

SHAPE = (6, 3, 3, 4)  # DoF, levels, equality and inequality rows per level (padded)
N_PROBLEMS = 250
OPT_QP_RTOL = 1e-8  # as tests/esns/test_random_problems.py


def _draw(n):
    out = []

    @settings(max_examples=n, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(pr.specs(shape=SHAPE).filter(lambda s: len(s.levels) >= 2))
    def collect(spec):
        out.append(spec)

    collect()
    return out


@pytest.fixture(scope="module")
def cuts():
    """(spec cut after level k, k) for every drawn problem and level, and their solutions."""
    specs = _draw(N_PROBLEMS)
    cut = [(dataclasses.replace(s, levels=s.levels[: k + 1]), k) for s in specs for k in range(len(s.levels))]
    P = pr.stacked_problem([c for c, _ in cut], SHAPE)
    sols = {
        name: jax.tree.map(np.asarray, esns.solve(P, method=m, per_level_qp=q))
        for name, m, q in (("thesis", "opt", False), ("opt", "opt", True), ("fast_opt", "fast_opt", True))
    }
    return cut, sols


def _unscaled_qp(cut, sol):
    """{cut index: QP (4.46) answer} for the cuts whose levels all end OK, uncapped, with
    independent stacked equalities (quadprog needs them)."""
    out = {}
    for i, (spec, k) in enumerate(cut):
        if not (sol.status[i, : k + 1] == esns.OK).all() or sol.cap_hit[i].any():
            continue
        raw = pr.build(spec)
        A = np.concatenate([lv["A"] for lv in raw["levels"]])
        if len(A) and np.linalg.matrix_rank(A, tol=1e-8 * np.abs(A).max()) < len(A):
            continue
        u, _ = ref.level_qp(pr.problem_of(raw), k, [1.0] * k, scale=1.0)
        if u is not None:
            out[i] = u
    return out


def _cost(raw, u):
    du = u - raw["u_ref"]
    return 0.5 * du @ raw["H"] @ du


def _close(u, u_qp):
    return np.abs(u - u_qp).max() <= OPT_QP_RTOL * (1 + np.abs(u_qp).max())


@pytest.mark.parametrize("name", ["opt", "fast_opt"])
def test_per_level_qp_opt_equals_quadprog_on_every_unscaled_level(cuts, name):
    cut, sols = cuts
    sol = sols[name]
    qp = _unscaled_qp(cut, sol)
    multi = [i for i in qp if cut[i][1] > 0]
    assert len(multi) >= 100, len(multi)
    bad = [i for i, u in qp.items() if not _close(sol.u[i, : cut[i][0].n], u)]
    print(f"{name}: {len(qp)} unscaled cuts, {len(multi)} below the first level, {len(bad)} off the QP")
    assert not bad, bad[:5]


def test_thesis_opt_equals_quadprog_where_no_row_saturated_above_is_released(cuts):
    cut, sols = cuts
    sol = sols["thesis"]
    qp = _unscaled_qp(cut, sol)
    kept = released = higher = 0
    for i, u_qp in qp.items():
        spec, k = cut[i]
        S = sol.saturated[i]
        released_here = any((S[j] & ~S[k]).any() for j in range(k))
        u = sol.u[i, : spec.n]
        if not released_here:
            kept += 1
            assert _close(u, u_qp), (i, spec)  # Proposition 1's corollary
        else:
            released += 1
            if not _close(u, u_qp):
                higher += 1
                assert _cost(pr.build(spec), u) > _cost(pr.build(spec), u_qp), i  # suboptimal, not cheaper
    print(f"kept {kept}, released {released}, of which above the QP {higher}")
    assert kept >= 100 and higher >= 1, (kept, released, higher)


def test_per_level_qp_keeps_the_thesis_answer_where_it_is_optimal(cuts):
    cut, sols = cuts
    thesis, corrected = sols["thesis"], sols["opt"]
    qp = _unscaled_qp(cut, thesis)
    same = [i for i, u in qp.items() if _close(thesis.u[i, : cut[i][0].n], u)]
    assert len(same) >= 100
    for i in same:
        assert (corrected.status[i] == thesis.status[i]).all(), i
        assert _close(corrected.u[i], thesis.u[i]), i
