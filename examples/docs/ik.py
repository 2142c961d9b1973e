# examples/docs/ik.py
import time

import jax
import numpy as np
import jcbp
from jcbp import kin, search

robot = kin.load("panda")                        # or kin.from_file("my_robot.urdf")
rng = np.random.default_rng(0)
q_true = rng.uniform(robot.q_min, robot.q_max, size=(10_000, robot.dof))
pos, quat = jax.vmap(lambda q: kin.frame_pose(robot, q, "flange"))(q_true)   # 10,000 reachable poses

out = search.solve_ik(robot, "flange", pos, quat, key=0)   # 64 starts each, limits hard; compiles once
t0 = time.perf_counter()
out = search.solve_ik(robot, "flange", pos, quat, key=1)   # the same shapes: nothing recompiles
jax.block_until_ready(out.q)
print(f"{len(pos)} targets in {time.perf_counter() - t0:.2f} s, {np.mean(out.converged):.2%} converged "
      f"(< 0.1 mm, < 1e-3 rad), max error {np.max(out.pos_error) * 1e3:.3f} mm")
assert np.all((out.q >= robot.q_min) & (out.q <= robot.q_max))             # every answer inside the limits
