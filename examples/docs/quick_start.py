# examples/docs/quick_start.py
import jax

jax.config.update("jax_enable_x64", True)     # float64 (what the tests use); leave it out for float32, see *Precision*
import jax.numpy as jnp
import jcbp                                   # import jcbp before running any JAX computation
from jcbp import kin

robot = kin.load("iiwa7")                     # zoo: iiwa7 iiwa14 kr6r900 panda dkp400 omnibase mobile_dual_iiwa
q = jnp.asarray(kin.home(robot))
pos, quat = kin.frame_pose(robot, q, "flange")   # position [m], quaternion (η, εx, εy, εz)
J = kin.jacobian(robot, q, "flange")             # (6, 7) world frame, rows [v; ω]
Ja = kin.analytic_jacobian(robot, q, "flange")   # (7, 7) = T'(p_o) J, eq. (3.7)
M = kin.mass_matrix(robot, q)                    # MJX: M(q)
h = kin.bias_forces(robot, q, jnp.zeros(7))      # MJX: c(q, q̇) + g(q)
qs = jnp.tile(q, (10_000, 1))
Js = jax.vmap(lambda x: kin.jacobian(robot, x, "flange"))(qs)   # batched, same answers as the loop
P, Q, Jb = kin.batch_pose_and_jacobian(robot, qs, "flange")     # the batched entry point (faster layout on CPU)
cell = kin.System((kin.load("kr6r900"), kin.load("dkp400", base_pos=[1.2, 0, 0])))
Jsys = kin.system_jacobian(cell, jnp.zeros(8), (("kr6r900", "tcp"), ("dkp400", "table_centre")))  # (12, 8), eq. (3.33)
assert J.shape == (6, 7) and Js.shape == (10_000, 6, 7) and jnp.allclose(Jb[0], J) and Jsys.shape == (12, 8)
