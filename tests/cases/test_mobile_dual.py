"""4.3.5-C (Tab. 4.6) with Fast-Opt eSNS: the same statuses, scales and u as Opt-eSNS along two
windows of the 17-DoF, three-level closed loop where levels 2 and 3 are scaled or dropped.

Slow: the two rollouts compile for 1.5-2 min on 2 cores (96-110 s measured for this file), so the
test is excluded from `make test` (-m "not slow"); `make test-all` or `pytest tests/cases/test_mobile_dual.py`
runs it."""

import numpy as np
import pytest

from jcbp import esns, kin
from jcbp.cases import _base, mobile_dual

# Fast-Opt and Opt pick the same rows and differ only in how the projections are formed (whitened
# CGS2 bases vs pseudo-inverses): rounding, amplified where a level runs at a small scale (down to
# 0.015 in the 8 s run). Measured over the 8 s loops: |Δs| ≤ 1.9e-7, |Δu| ≤ 3.2e-6; over these
# 150-cycle windows far less. A different saturation set or status moves s or u by ≥ 1e-2.
SCALE_TOL = 1e-6
U_TOL = 1e-5  # [rad/s] and [m/s]
WINDOW = 150  # cycles, 1 ms each
# (q, q̇ seen by the controller, t [s]) logged by an 8 s Opt-eSNS run from home, rounded to 10
# digits: at 3.17 s level 3 starts to switch between ok and scaled (where basic and Opt part);
# at 7.13 s level 2 becomes scaled while level 3 is dropped.
STARTS = {
    "3.17 s": (
        [0.1499276437, 0.1836, 0.1322634369, -1.378151768, -0.8383881068, -0.08930454523, 0.8840417042,
         -0.0002892345107, -0.03332717426, 0.0, -2.253245774, 0.1665580098, -0.2860681536, -0.515575248,
         1.609350445, -0.800705891, 0.0],
        [0.0007308719016, 0.08, -0.2450701708, -0.4898806555, -0.7959496054, -0.2331319462, -0.922035541,
         -0.00363144833, 0.3658424173, 0.0, -0.2573192455, 0.6853902932, -0.08441181391, 0.4319174963,
         -0.1252257337, 0.9781404775, 0.0],
        3.17,
    ),
    "7.13 s": (
        [-0.07517560119, 0.4826996571, -0.3302411122, -1.107157157, -0.7687408921, -0.2301822963, 0.6122382379,
         -0.0102693804, -0.04743640877, 0.0, -2.923395065, 0.2368645049, 0.625183828, -0.484900775, 1.569706805,
         0.1123175276, 0.0],
        [-0.2507515031, 0.03979428571, 0.4906598266, 0.1368872406, -0.9931773019, 0.2619774478, -1.10836654,
         0.007468595272, 0.3269166253, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        7.13,
    ),
}  # fmt: skip


@pytest.fixture(scope="module")
def window_logs():
    """{start: {method: log}}: one rollout per method, compiled once and run from each start."""
    sys_ = mobile_dual.system()
    levels, overrides = mobile_dual.task_levels(sys_, np.asarray(kin.home(sys_.robot(mobile_dual.ROBOT))))
    ros = {m: mobile_dual.rollout(sys_, levels, overrides, m) for m in ("opt", "fast_opt")}
    return {
        name: {m: _base.timed_rollout(ro, np.array(q), WINDOW, qd0=np.array(qd), t0=t)[0] for m, ro in ros.items()}
        for name, (q, qd, t) in STARTS.items()
    }


@pytest.mark.slow
@pytest.mark.parametrize("start", list(STARTS))
def test_fast_opt_esns_gives_opts_statuses_scales_and_u_along_the_435c_loop(window_logs, start):
    opt, fast_opt = window_logs[start]["opt"], window_logs[start]["fast_opt"]
    # the window is one where the lower levels are not simply met: the comparison covers scaling
    assert ((opt.status[:, 1:] == esns.SCALED) | (opt.status[:, 1:] == esns.INFEASIBLE)).any(), start
    assert (opt.scales[:, 1:] < 1.0).any(), start
    np.testing.assert_array_equal(fast_opt.status, opt.status, err_msg=start)
    agree = _base.trajectory_agreement(fast_opt, opt)
    assert agree["cycles_status_differ"] == 0
    assert agree["max_abs_d_scale"] <= SCALE_TOL, agree
    assert agree["max_abs_du"] <= U_TOL, agree
