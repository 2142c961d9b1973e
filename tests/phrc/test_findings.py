"""What the exact testbed says about two of the paper's modelling steps (findings, see README/report):
(1) the control-affine split (11)-(13) taken at the true inputs u = (0, 0), (1, 0), (0, 1) is far from
    exact for the real one-step map: x̃_d = 0 m drives the robot into the 0.3 m virtual wall, and ζ
    acts on the velocity over a whole Δ, so (10) does not hold there;
(2) with P₁ = 1e-5, P₂ = 4e-4 Sontag's h (31) lies outside U for most moving states, so Ū of (87)
    collapses to a vertex of U and the Lyapunov constraint, not the MPC, picks the setpoint."""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jcbp.phrc import human, sontag, testbed

TB = testbed.Testbed()
H = human.make(noise_std=0.0)
U_MIN, U_MAX = jnp.array([0.3, 0.1]), jnp.array([0.7, 5.0])


@functools.cache
def _delta():
    def delta(s, u):
        s1, _ = testbed.interval(TB, H, s, u[0], TB.stiffness, u[1], jax.random.PRNGKey(0))
        return testbed.observe(TB, s1) - testbed.observe(TB, s)

    return jax.jit(delta)


def _moving_states():
    """Mid-up-stroke states with the hand 5-15 N ahead of the robot."""
    T, w = float(H.stroke_time), float(H.dwell_time)
    out = []
    for frac in (0.3, 0.5, 0.7):
        t = w + frac * T
        xr = float(human.reference(H, t))
        vr = float(human.reference(H, t + 1e-4) - human.reference(H, t - 1e-4)) / 2e-4
        for f in (5.0, 10.0, 15.0):
            x = xr - f / float(H.stiffness)
            out.append(
                testbed.LowLevel(
                    jnp.array(t),
                    jnp.array(x),
                    jnp.array(0.8 * vr),
                    jnp.array(0.0),
                    jnp.array(f - float(H.damping) * 0.8 * vr),
                )
            )
    return out


def test_finding_true_one_step_map_is_not_affine_through_true_zero_inputs():
    delta = _delta()
    rel = []
    for s in _moving_states():
        z0 = testbed.observe(TB, s)
        f, g1, g2 = sontag.control_affine_split(lambda z, u: delta(s, u), z0)
        for u in ([0.5, 0.7], [0.65, 2.0]):
            u = jnp.array(u)
            err = delta(s, u) - (f + g1 * u[0] + g2 * u[1])
            rel.append(float(jnp.abs(err[2]) / (jnp.abs(delta(s, u)[2]) + 1.0)))
    assert np.median(rel) > 0.3, rel  # Δf_h off by more than 30 % in the operating box


def test_finding_lyapunov_box_collapses_to_a_vertex_on_the_exact_model():
    delta = _delta()
    collapsed = []
    for s in _moving_states():
        z0 = testbed.observe(TB, s)
        lo, hi, h, b = sontag.lyapunov_box(lambda z, u: delta(s, u), z0, U_MIN, U_MAX, TB.hl_dt)
        collapsed.append(bool(jnp.isclose(lo[0], hi[0])))
    assert np.mean(collapsed) >= 0.5, collapsed
