"""The Panda torque testbed (impedance through the acceleration-level eSNS with joint and torque
limits, MJX dynamics): along z it behaves like the 1-DoF testbed, the other DoFs hold, limits hold.
The MJX + eSNS tick compiles in 15-30 s on the shared 2-core VM (the folder stays inside its 150 s
CI budget with it: 132 s measured at load average 5)."""

import jax
import jax.numpy as jnp
import numpy as np

from jcbp.phrc import human, panda, session, testbed


def test_panda_z_motion_matches_the_1dof_testbed_and_limits_hold():
    q0 = panda.initial_configuration()
    # force feedback without deadband and filter: then the force the impedance does not see (which the
    # Panda's own inertia would feel, the 1-DoF model not) is only the one-tick delay of the hand's mass
    tb = testbed.Testbed(deadband=0.0, filter_hz=1e6)
    ptb = panda.PandaTestbed(base=tb)
    h = human.make(noise_std=0.0)
    ctrl = session.fixed_controller()
    n_hl = 12  # 2 s: dwell and most of the first up stroke
    z, u, log = jax.jit(lambda k: panda.run(ptb, ctrl.act, ctrl.impedance, None, h, k, n_hl, q0, 1))(
        jax.random.PRNGKey(0)
    )
    _, log1, _ = session.run(tb, ctrl, None, h, jax.random.PRNGKey(0), n_hl // 5 + 1, learn=False, n_motions=1)
    n = n_hl * ptb.base.substeps
    z_panda = np.asarray(log["z"])[:n]
    z_1dof = np.concatenate([[human.WALL_LOW], np.asarray(log1.ticks.x)[: n - 1]])
    assert np.ptp(z_panda) > 0.1  # it moved with the human
    assert np.max(np.abs(z_panda - z_1dof)) < 5e-3  # [m] same z dynamics
    assert float(np.max(log["xy_err"])) < 0.02  # the non-optimised DoFs hold
    r = panda.robot()
    q = np.asarray(log["q"])
    assert np.all(q >= np.asarray(r.q_min)) and np.all(q <= np.asarray(r.q_max))
    assert np.all(np.abs(np.asarray(log["tau"])) <= np.asarray(r.tau_max) + 1e-3)
    assert np.all(np.isfinite(np.asarray(z)))
