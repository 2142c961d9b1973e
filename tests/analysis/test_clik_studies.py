"""Euler vs RK4 CLIK (4.58)-(4.60) and the 4.4.1 claims on short runs (float64).

Oracles independent of the studies: a joint-space task e = q − q_d has J_c = I, so the CLIK is the
linear recursion e⁺ = a(γT) e exactly (Euler a = 1 − x, RK4 the degree-4 Taylor polynomial of
e^{−x}); and an RK4 step written out by hand from (4.60), with the references at t + T/2.
Short sizes share one compiled function per (case, integrator): every call of a case uses the
same batch size and step count.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import kin, task
from jcbp.analysis import Clik, PoseTarget, amplification, iterations_to_converge, stable_gamma_T, studies

GT1 = (0.25, 0.5, 1.0, 1.5, 2.0, 2.5)  # Fig. 4.24 grid (short)
STEPS1 = 150


@pytest.fixture(scope="module")
def fig424():
    return studies.fig4_24(gamma_T=GT1, steps=STEPS1)


def test_joint_target_clik_matches_the_linear_recursion_of_each_integrator():
    sys_ = kin.System((kin.load("kr6r900"),))
    qd_ = np.array([0.3, -1.2, 1.4, 0.2, 0.9, -0.4])
    c = task.joint_target(sys_, "kr6r900", lambda t: jnp.asarray(qd_) + 0.0 * t)
    e0 = np.array([0.1, -0.05, 0.08, 0.2, -0.1, 0.05])
    for integ in ("euler", "rk4"):
        log = Clik(sys_, [c], integrator=integ).batch(qd_ + e0, np.array([10.0, 150.0]), 0.01, steps=6)
        for b, x in enumerate((0.1, 1.5)):
            want = e0[None] * amplification(integ, x) ** np.arange(6)[:, None]
            np.testing.assert_allclose(np.asarray(log.e[b]), want, atol=1e-12)


def test_rk4_step_equals_the_hand_written_4_60_with_references_at_half_step():
    sys_ = studies.system()
    cl = studies._clik("case2", "rk4", 2.0, law="task")
    q, t, g, T = jnp.asarray(studies.Q0_CASE2 + 0.01), 0.37, 30.0, 0.02
    v = jax.jit(lambda qq, tt: cl.velocity(qq, tt, g, 1.0))
    r1 = v(q, t)
    r2 = v(q + T / 2 * r1, t + T / 2)
    r3 = v(q + T / 2 * r2, t + T / 2)
    r4 = v(q + T * r3, t + T)
    np.testing.assert_allclose(jax.jit(cl.step)(q, t, g, T), (r1 + 2 * r2 + 2 * r3 + r4) / 6, atol=1e-12)
    # and q̇ = J_c⁺(−e_t − γ e) against a finite-difference J_c
    ev = jax.jit(lambda qq, tt: task.evaluate(sys_, cl.constraints, qq, tt))
    e = lambda qq: ev(qq, t)  # noqa: E731
    h = 1e-6
    J = np.stack([(e(q + h * np.eye(7)[i]) - e(q - h * np.eye(7)[i])) / (2 * h) for i in range(7)], axis=1)
    et = (ev(q, t + h) - ev(q, t - h)) / (2 * h)
    np.testing.assert_allclose(
        v(q, t), np.linalg.pinv(J) @ (-et - g * e(q)), atol=1e-6
    )  # numpy SVD pinv: an independent J^#


def test_geometric_law_is_the_pseudo_inverse_of_J_with_the_goal_twist():
    """(4.58): q̇ = J^#(v_d − γ e) with the geometric J (kin.jacobian) and v_d = [ṗ_d; ω_d] — here for a
    goal turning about a fixed axis at a known rate (ω_d = w a) and moving along x, against
    finite differences and numpy's pinv."""
    sys_ = studies.system()
    a, w, v = np.array([0.0, 0.6, 0.8]), 0.7, np.array([0.03, 0.0, 0.0])
    p0, quat0 = studies.pose0(studies.Q0_CASE1)

    def quat_d(t):
        half = 0.5 * w * t
        return kin.quat_mul(jnp.concatenate([jnp.cos(half)[None], jnp.sin(half) * jnp.asarray(a)]), jnp.asarray(quat0))

    tg = PoseTarget(studies.POC, lambda t: jnp.asarray(p0) + t * jnp.asarray(v), quat_d)
    np.testing.assert_allclose(tg.twist(jnp.asarray(0.4)), np.concatenate([v, w * a]), atol=1e-12)
    cl = Clik(sys_, tg)
    assert cl.law == "geometric"
    q, t, g = jnp.asarray(studies.Q0_CASE1 + 0.05), 0.4, 20.0
    J = np.asarray(kin.jacobian(sys_.robots[0], q, studies.FRAME))
    e = np.asarray(task.evaluate(sys_, cl.constraints, q, t))
    np.testing.assert_allclose(
        jax.jit(cl.velocity)(q, t, g), np.linalg.pinv(J) @ (np.concatenate([v, w * a]) - g * e), atol=1e-9
    )
    with pytest.raises(ValueError):
        Clik(sys_, cl.constraints, law="geometric")  # constraints carry no goal twist
    with pytest.raises(ValueError):
        Clik(sys_, tg, law="jacobian")


def test_task_variant_drives_the_orientation_twice_as_fast():
    """The J_c variant (4.51) on case 1: every row at rate γ, so Euler at γT = 1 is deadbeat up to the
    quadratic remainder; the thesis's law leaves the orientation at half the rate (a(γT/2) = 0.5)."""
    geo = studies._clik("case1", "euler").batch(studies.Q0_CASE1, np.array([100.0]), 0.01, steps=20)
    tsk = studies._clik("case1", "euler", law="task").batch(studies.Q0_CASE1, np.array([100.0]), 0.01, steps=20)
    eo_geo, eo_tsk = (np.linalg.norm(np.asarray(x.e)[0, :, 3:], axis=-1) for x in (geo, tsk))
    np.testing.assert_allclose(eo_geo[4:8] / eo_geo[3:7], 0.5, atol=0.01)
    assert (
        iterations_to_converge(np.asarray(tsk.e_norm), studies.TOL)[0]
        <= 4
        < iterations_to_converge(np.asarray(geo.e_norm), studies.TOL)[0]
    )


def test_stable_gamma_T_of_the_linear_recursion():
    assert stable_gamma_T("euler") == 2.0
    x = stable_gamma_T("rk4")
    assert x == pytest.approx(2.7853, abs=1e-4)
    assert abs(amplification("rk4", x)) == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(ValueError):
        stable_gamma_T("midpoint")


def test_fig4_24_case1_starts_at_the_thesis_error(fig424):
    assert fig424["e0"] == pytest.approx(np.hypot(0.05, 0.0049), rel=0.02)


def test_fig4_24_euler_converges_in_fewer_iterations_at_small_gain(fig424):
    it = fig424["iterations"]
    for k, gT in enumerate(GT1):
        if gT <= 1.0:
            assert 0 <= it["euler"][k] < it["rk4"][k], (gT, it)


def test_fig4_24_rk4_converges_for_a_larger_gamma_T_range(fig424):
    it = fig424["iterations"]
    gT = np.asarray(GT1)
    assert it["euler"][list(gT).index(2.0)] == -1  # Euler never converges at γ = 2/T
    assert it["rk4"][list(gT).index(2.0)] >= 0 and it["rk4"][list(gT).index(2.5)] >= 0
    assert fig424["max_stable_gamma_T"]["rk4"] > fig424["max_stable_gamma_T"]["euler"]


def test_fig4_24_iterations_follow_the_orientation_rate_at_small_gain(fig424):
    """With the geometric law the orientation error (a half-angle) decays at γ/2 and outlasts the
    position error: e_o⁺ ≈ a(γT/2) e_o, so the count is log(tol/‖e_o0‖)/log|a(γT/2)| ± a few."""
    eo0 = np.linalg.norm(np.asarray(fig424["_e"]["euler"])[0, 0, 3:])
    assert eo0 == pytest.approx(0.0049, rel=0.01)
    for integ in ("euler", "rk4"):
        for k, gT in enumerate(GT1[:3]):
            want = np.log(studies.TOL / eo0) / np.log(abs(amplification(integ, gT / 2)))
            assert abs(fig424["iterations"][integ][k] - want) <= 3, (integ, gT)


def test_tab4_7_starts_match_the_thesis_rows_and_euler_is_faster_at_small_error():
    """Tab. 4.7 as the thesis sets it up: starts whose initial errors are a row's (‖e_p0‖, ‖e_o0‖);
    Euler needs fewer iterations than RK4 at the small errors (thesis 19 vs 25 at 0.100 m). Two rows,
    two starts each (the full 9 × 5 table: `jcbp reproduce tab4.7`)."""
    rows = (studies.TAB4_7_ROWS[0], studies.TAB4_7_ROWS[6])
    r = studies.tab4_7(per_row=2, steps=STEPS1, rows=rows)
    np.testing.assert_allclose(r["e_p0"], [[rows[0][0]] * 2, [rows[1][0]] * 2], atol=1e-9)
    np.testing.assert_allclose(r["e_o0"], [[rows[0][1]] * 2, [rows[1][1]] * 2], atol=1e-9)
    eu, rk = np.asarray(r["iterations"]["euler"]), np.asarray(r["iterations"]["rk4"])
    assert np.all(eu > 0) and np.all(rk > 0)  # every start converges within the cap
    assert np.all(eu[0] < rk[0]) and r["rk4_faster"][0] == 0
    assert np.all(rk[0] < rk[1])  # more iterations from the larger error


def test_matched_starts_raise_when_a_row_is_out_of_reach():
    with pytest.raises(RuntimeError, match="row 0"):
        studies.matched_configurations(rows=((3.0, 0.1, 0, 0),), per_row=1, chunk=4, max_rounds=1)


def test_tab4_7_rk4_is_sometimes_faster_at_large_q0_spread():
    """The thesis's "RK4 converges in some cases in less iterations at very large initial error":
    never at a spread of 0.2 rad, in some starts at 1.4 rad (‖e_p0‖ up to ≈ 1.4 m)."""
    r = studies.tab4_7_spread(spreads=(0.2, 1.4), n=6, steps=STEPS1)["spread"]  # n, steps as above: one compile
    assert r[0.2]["rk4_faster"] == 0 and r[0.2]["euler_never"] == r[0.2]["rk4_never"] == 0
    assert r[1.4]["rk4_faster"] >= 1 and max(r[1.4]["e_p0"]) > 0.7


def test_fig4_26_feedforward_rk4_error_orders_below_euler_and_gap_shrinks_without():
    r = studies.fig4_26(Ts=(0.01, 0.05), duration=2.0)
    ff_e, ff_r = np.asarray(r["feedforward"]["euler"]["max_e_p"]), np.asarray(r["feedforward"]["rk4"]["max_e_p"])
    no_e, no_r = np.asarray(r["no_feedforward"]["euler"]["max_e_p"]), np.asarray(r["no_feedforward"]["rk4"]["max_e_p"])
    assert np.all(ff_e / ff_r > 10)  # > one order of magnitude (ours ≈ 30×; thesis "two orders on average")
    assert np.all(no_e / no_r < 1.5)  # without feedforward both lag by ≈ e_t/γ
    assert np.all(ff_e < no_e)
    assert ff_e[1] > ff_e[0]  # grows with T


@pytest.fixture(scope="module")
def fig429():
    # the 5 s circle of the study: on a 2 s circle (faster through the singularity) RK4 had the
    # larger velocity jumps at γT ≤ 1.5 (2.8 vs 0.14 rad/s) — the smoothness claim depends on the path speed
    return studies.fig4_29(gamma_T=(0.5, 1.0, 1.5, 2.0, 2.5), duration=5.0)


def test_fig4_29_path_goes_through_the_elbow_singularity(fig429):
    assert fig429["radius"] == pytest.approx(0.05, abs=5e-4)
    assert fig429["feedforward"]["rk4"]["min_abs_q4"] < 0.01  # q4 = 0: stretched elbow


def test_fig4_29_euler_diverges_at_gamma_2_over_T_and_rk4_stays_stable(fig429):
    """Thesis: Euler starts diverging at γ = 2/T (Fig. 4.30 and 4.32). Ours: without feedforward it
    does; with feedforward the γT = 2 run stays marginally bounded (linear factor −1: the small
    tracking error oscillates without decaying, 3× RK4's) and diverges from γT = 2.5 on."""
    g = fig429["gamma_T"]
    assert fig429["no_feedforward"]["euler"]["unstable"][g.index(2.0)]
    assert fig429["feedforward"]["euler"]["unstable"][g.index(2.5)]
    ff = fig429["feedforward"]
    assert ff["euler"]["max_e_p"][g.index(2.0)] > 2 * ff["rk4"]["max_e_p"][g.index(2.0)]
    for key in ("feedforward", "no_feedforward"):
        assert not any(fig429[key]["rk4"]["unstable"])
        assert not any(fig429[key]["euler"]["unstable"][: g.index(2.0)])


def test_fig4_29_rk4_joint_velocities_are_smoother_through_the_singularity(fig429):
    g = fig429["gamma_T"]
    for key in ("feedforward", "no_feedforward"):
        eu, rk = np.asarray(fig429[key]["euler"]["max_dqd"]), np.asarray(fig429[key]["rk4"]["max_dqd"])
        assert np.all(rk <= eu * 1.001), (key, eu, rk)
    # without feedforward the difference grows with the gain (Fig. 4.31)
    eu, rk = (np.asarray(fig429["no_feedforward"][i]["max_dqd"]) for i in ("euler", "rk4"))
    ratio = eu / rk
    assert ratio[g.index(1.5)] > ratio[g.index(0.5)] and ratio[g.index(1.5)] > 1.2


def test_iterations_to_converge_marks_never_with_minus_one():
    np.testing.assert_array_equal(iterations_to_converge(np.array([[1, 0.1, 1e-9], [1, 1, 1]]), 1e-6), [2, -1])


def test_bad_input_raises():
    cl = studies._clik("case1", "euler")
    with pytest.raises(ValueError):
        cl.run(np.zeros(6), 1.0, 0.01, steps=3)
    with pytest.raises(ValueError):
        cl.run(np.zeros(7), 1.0, -0.01, steps=3)
    with pytest.raises(ValueError):
        Clik(studies.system(), [task.joint_position_limits(studies.system(), "iiwa7")])
    with pytest.raises(ValueError):
        Clik(studies.system(), studies.case1_task(), integrator="midpoint")
