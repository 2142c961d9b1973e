"""Random corruptions of a valid prioritised problem (hypothesis): a field replaced by NaN/inf,
huge or tiny values, complex, strings, another shape, 1-D, a ragged list, integers, float32. The
only allowed outcomes are a Solution whose statuses are defined (u finite unless INVALID), or a
TypeError/ValueError from Problem/solve naming a field; never another exception. (Concrete arrays
are promoted to the problem's dtype at construction, so every problem here compiles once.)"""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jcbp import esns

N = 4
BASE = dict(
    l1=dict(C=np.eye(N), lower=-0.3 * np.ones(N), upper=0.3 * np.ones(N)),
    l2=dict(
        A=np.array([[1.0, 2.0, 0.0, -1.0], [0.0, 1.0, 1.0, 0.0]]),
        b=np.array([1.0, -0.5]),
        drift=np.array([0.0, 0.1]),
        C=np.array([[1.0, 1.0, 1.0, 1.0]]),
        lower=np.array([-0.5]),
        upper=np.array([0.5]),
    ),
    top=dict(metric=np.diag([1.0, 2.0, 1.0, 0.5]), u_ref=np.array([0.1, 0.0, -0.2, 0.3])),
)


def _bad_value(draw, x):
    x = np.asarray(x)
    kind = draw(
        st.sampled_from(
            (
                "nan",
                "inf",
                "huge",
                "tiny",
                "complex",
                "string",
                "shape",
                "flat",
                "ragged",
                "int",
                "float32",
                "negate",
                "zero",
                "scalar",
            )
        )
    )
    if kind == "nan":
        return np.where(np.arange(x.size).reshape(x.shape) == 0, np.nan, x)
    if kind == "inf":
        return np.full(x.shape, np.inf)
    if kind == "huge":
        return x * 10.0 ** draw(st.sampled_from((100, 200, 300)))
    if kind == "tiny":
        return x * 10.0 ** -draw(st.sampled_from((12, 100, 300)))
    if kind == "complex":
        return x + 1j
    if kind == "string":
        return np.full(x.shape, "a")
    if kind == "shape":
        return np.ones(tuple(s + 1 for s in x.shape))
    if kind == "flat":
        return x.reshape(-1)
    if kind == "ragged":
        return [[1.0, 2.0], [3.0]]
    if kind == "int":
        return np.round(x).astype(int)
    if kind == "float32":
        return x.astype(np.float32)
    if kind == "negate":
        return -x
    if kind == "zero":
        return np.zeros_like(x)
    return 1.0


@st.composite
def corrupted(draw):
    spec = {k: dict(v) for k, v in BASE.items()}
    for _ in range(draw(st.integers(1, 2))):
        part = draw(st.sampled_from(sorted(spec)))
        key = draw(st.sampled_from(sorted(spec[part])))
        spec[part][key] = _bad_value(draw, BASE[part][key])
    return spec


@settings(max_examples=80, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(corrupted())
def test_corrupted_problems_are_solved_with_a_defined_status_or_refused_by_name(case):
    try:  # one method: every other value of a static argument (method, max_iter) is one more compile
        prob = esns.Problem(levels=(esns.Level(**case["l1"]), esns.Level(**case["l2"])), **case["top"])
        sol = esns.solve(prob, method="fast")
    except (TypeError, ValueError) as err:
        assert any(w in str(err) for w in ("Level", "metric", "u_ref", "levels", "max_iter")), err
        return
    statuses = sol.statuses
    assert all(isinstance(s, esns.Status) for s in statuses)
    if esns.Status.INVALID not in statuses:
        assert np.all(np.isfinite(np.asarray(sol.u)))
        assert np.all((np.asarray(sol.scales) >= 0) & (np.asarray(sol.scales) <= 1))
