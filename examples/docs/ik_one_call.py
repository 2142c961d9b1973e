# examples/docs/ik_one_call.py
import jax
import numpy as np
import jcbp
from jcbp import kin, search

robot = kin.load("panda")                                      # or kin.from_file("my_robot.urdf")
q_true = np.random.default_rng(0).uniform(robot.q_min, robot.q_max, size=(100, robot.dof))
pos, quat = jax.vmap(lambda q: kin.frame_pose(robot, q, "flange"))(q_true)   # 100 reachable poses
out = search.solve_ik(robot, "flange", pos, quat, key=0)      # 64 starts each, joint limits hard
print(f"{np.mean(out.converged):.0%} converged, max error {np.max(out.pos_error) * 1e3:.3f} mm")
assert np.all((out.q >= robot.q_min) & (out.q <= robot.q_max))  # every answer inside the limits
