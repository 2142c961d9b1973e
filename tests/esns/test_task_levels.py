"""Tab. 4.1: the star-path iiwa of 4.3.5-A as velocity, acceleration and torque problems."""

import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import esns, kin, task
from jcbp.cases import iiwa_star

TAB41_RTOL = 1e-9


@pytest.fixture(scope="module")
def star():
    sys_ = iiwa_star.system()
    q0 = np.asarray(kin.home(sys_.robot("iiwa7")))
    levels, overrides = iiwa_star.task_levels(sys_, q0)
    return sys_, levels, overrides


@pytest.mark.parametrize("control", task.CONTROLS)
def test_star_problem_solves_and_meets_its_bounds(star, control):
    sys_, levels, overrides = star
    q, qd, t = iiwa_star.state(sys_, 0.9)
    p = task.to_problem(sys_, levels, q, qd, t, control=control, overrides=overrides)
    assert p.levels[0].A.shape == (6, 7)
    assert p.levels[0].C.shape == ((8 if control != "torque" else 15), 7)
    for method in esns.METHODS:
        sol = esns.solve(p, method=method)
        assert int(sol.status[0]) in (esns.OK, esns.SCALED)
        lv = p.levels[0]
        Cu = np.asarray(lv.C @ sol.u)
        assert np.all(Cu >= np.asarray(lv.lower) - 1e-9) and np.all(Cu <= np.asarray(lv.upper) + 1e-9)
        r = np.asarray(lv.A @ sol.u - (sol.scales[0] * lv.b - lv.drift))
        assert np.abs(r).max() <= 1e-9


def test_torque_with_inverse_mass_metric_equals_acceleration_with_mass_metric(star):
    sys_, levels, overrides = star
    q, qd, t = iiwa_star.state(sys_, 2.3, seed=1)
    loose = {k: task.Gains(K=10.0, D=20.0, v_max=1e3, a_max=1e4) for k in overrides}
    M, h = task.system_dynamics(sys_, q, qd)
    M = np.asarray(M)
    u_r = np.linspace(-1, 1, 7)
    pa = task.to_problem(sys_, levels, q, qd, t, control="acceleration", overrides=loose, metric=M, u_ref=u_r)
    pt = task.to_problem(
        sys_,
        levels,
        q,
        qd,
        t,
        control="torque",
        overrides=loose,
        metric=np.linalg.inv(M),
        u_ref=M @ u_r,
        torque_limits=False,
        dynamics=(jnp.asarray(M), h),
    )
    sa, st = esns.solve(pa), esns.solve(pt)
    assert int(sa.status[0]) == esns.OK and int(st.status[0]) == esns.OK
    qdd_t = np.linalg.solve(M, np.asarray(st.u))
    np.testing.assert_allclose(qdd_t, np.asarray(sa.u), atol=TAB41_RTOL * (1 + np.abs(sa.u).max()))


def test_to_problem_rejects_unknown_control_and_empty_levels(star):
    sys_, levels, overrides = star
    q, qd, t = iiwa_star.state(sys_, 0.0)
    with pytest.raises(ValueError, match="control"):
        task.to_problem(sys_, levels, q, qd, t, control="jerk")
    with pytest.raises(ValueError, match="level"):
        task.to_problem(sys_, [()], q, qd, t)
