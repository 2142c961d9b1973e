# examples/docs/ik_current_state.py
import jax.numpy as jnp
import numpy as np
import jcbp
from jcbp import kin, search

robot = kin.load("panda")
q_now = np.asarray(kin.home(robot))                              # where the robot is
p, quat = (np.asarray(x) for x in kin.frame_pose(robot, jnp.asarray(q_now), "flange"))
out = search.solve_ik(robot, "flange", p + [0.05, 0, 0], quat, q0=q_now)   # 5 cm ahead, from q_now
print(out.statuses, np.round(np.asarray(out.q) - q_now, 3))      # (CONVERGED,): the nearest answer
bad = search.solve_ik(robot, "flange", 1000 * p, quat, q0=q_now)   # a target in millimetres
assert bad.statuses == (search.IKStatus.UNREACHABLE,)
try:
    search.solve_ik(robot, "flange", 1000 * p, quat, q0=q_now, throw=True)
except search.IKError as err:
    print(err)          # problem 0: unreachable: the target is … m from the chain's base point, beyond its reach bound … m
