"""Gains, task.to_problem, sim.Rollout and search.Approach at their boundaries: a bad value is a
TypeError/ValueError naming it and its allowed range, before anything is traced."""

import numpy as np
import pytest

from jcbp import kin, search, sim, task

SYSTEM = kin.System((kin.load("iiwa7"),))
Q0 = np.asarray(kin.home(SYSTEM.robots[0]))
LEVELS = [[task.joint_position_limits(SYSTEM, "iiwa7")]]


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(K=-10.0), r"Gains.K must be finite and ≥ 0"),
        (dict(K=np.nan), "Gains.K"),
        (dict(K=np.inf), "Gains.K"),
        (dict(D=-1.0), "Gains.D"),
        (dict(v_max=0.0), r"Gains.v_max must be > 0 \(inf for no limit\)"),
        (dict(a_max=-np.inf), "Gains.a_max"),
        (dict(K=np.array([1.0, -2.0])), "Gains.K"),
    ],
)
def test_gains_out_of_range_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        task.Gains(**kw)


def test_gains_that_are_not_real_numbers_are_type_errors():
    with pytest.raises(TypeError, match="Gains.K must be a number"):
        task.Gains(K="ten")
    with pytest.raises(TypeError, match="Gains.K must be real"):
        task.Gains(K=1 + 2j)
    task.Gains(K=0.0, v_max=np.inf)  # the edges of the ranges are fine


@pytest.mark.parametrize(
    "q, qd, exc, match",
    [
        (["a"] * 7, None, TypeError, "q must hold real numbers"),
        (np.full(7, np.nan), None, ValueError, r"q has non-finite entries at \[0, 1, 2, 3, 4, 5, 6\]"),
        (np.zeros(6), None, ValueError, r"q has shape \(6,\); the system has 7 DoF"),
        (None, np.zeros(3), ValueError, r"qd has shape \(3,\); the system has 7 DoF"),
    ],
)
def test_to_problem_names_a_bad_state(q, qd, exc, match):
    q = Q0 if q is None else q
    qd = np.zeros(7) if qd is None else qd
    with pytest.raises(exc, match=match):
        task.to_problem(SYSTEM, LEVELS, q, qd, 0.0, control="acceleration")


@pytest.mark.parametrize(
    "kw, exc, match",
    [
        (dict(iters="many"), ValueError, "iters must be a whole number"),
        (dict(iters=0), ValueError, "iters"),
        (dict(d_safe=-1000.0), ValueError, r"d_safe = -1000.0 is out of range: d_safe ≥ 0"),
        (dict(gain=np.nan), ValueError, "gain = nan"),
        (dict(step="x"), TypeError, "step must be a number"),
        (dict(centring=-1.0), ValueError, "centring"),
        (dict(max_iter=2**31), ValueError, "max_iter must be"),
        (dict(q_current=["a"] * 7), TypeError, "q_current must be 7 numbers"),
        (dict(q_current=np.full(7, np.inf)), ValueError, "non-finite"),
    ],
)
def test_approach_constructor_refuses_bad_options(kw, exc, match):
    with pytest.raises(exc, match=match):
        search.Approach(SYSTEM, LEVELS, check_collision=False, **kw)


def test_rollout_refuses_a_bad_start_and_a_huge_horizon():
    ro = sim.Rollout(SYSTEM, LEVELS, T=0.01)
    with pytest.raises(TypeError, match="q0 must be 7 numbers"):
        ro(["a"] * 7, steps=1)
    with pytest.raises(ValueError, match="steps must be a whole number in 1..10000000"):
        ro(Q0, steps=10**9)
    with pytest.raises(ValueError, match="t0 must be finite"):
        ro(Q0, steps=1, t0=np.nan)
    with pytest.raises(TypeError, match="gains must be a task.Gains"):
        sim.Rollout(SYSTEM, LEVELS, T=0.01, gains=10.0)
    with pytest.raises(ValueError, match="cycle time T must be finite and > 0"):
        sim.Rollout(SYSTEM, LEVELS, T="fast")


def test_a_misspelt_override_name_is_refused_with_a_did_you_mean():
    with pytest.raises(
        ValueError,
        match=r"no constraint named 'joint_position_limit' in the task \(did you mean 'joint_position_limits'\?\)",
    ):
        task.to_problem(SYSTEM, LEVELS, Q0, np.zeros(7), 0.0, overrides={"joint_position_limit": task.Gains(K=3.0)})
    with pytest.raises(TypeError, match=r"overrides\['joint_position_limits'\] must be a task.Gains, got float"):
        task.to_problem(SYSTEM, LEVELS, Q0, np.zeros(7), 0.0, overrides={"joint_position_limits": 3.0})
    with pytest.raises(TypeError, match="overrides must be a dict"):
        task.to_problem(SYSTEM, LEVELS, Q0, np.zeros(7), 0.0, overrides=[task.Gains()])
    # the right name changes the problem: the override is not ignored
    a = task.to_problem(SYSTEM, LEVELS, Q0, np.zeros(7), 0.0, gains=task.Gains(K=1.0))
    b = task.to_problem(SYSTEM, LEVELS, Q0, np.zeros(7), 0.0, overrides={"joint_position_limits": task.Gains(K=3.0)})
    np.testing.assert_allclose(np.asarray(b.levels[0].upper), 3.0 * np.asarray(a.levels[0].upper))
