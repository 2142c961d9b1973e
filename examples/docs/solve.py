# examples/docs/solve.py
import jax

jax.config.update("jax_enable_x64", True)
import numpy as np
import jcbp
from jcbp import esns, kin, task
from jcbp.cases import iiwa_star

lvl = esns.Level(A=np.ones((1, 3)), b=np.array([2.0]),                 # A u = s·b' − b''
                 C=np.eye(3), lower=-0.5 * np.ones(3), upper=np.ones(3))  # d̲ ≤ C u ≤ d̄
sol = esns.solve(esns.Problem(levels=(lvl,)), method="fast")            # "basic" | "fast" | "opt"
sol.u, sol.scales, sol.saturated, sol.iterations                       # u = [2/3, 2/3, 2/3] (b = [4.0]: u = [1, 1, 1], s = 3/4)
print(sol.statuses)                                                     # (Status.OK,) — with b = [4.0]: (Status.SCALED,)
esns.solve(esns.Problem(levels=(lvl,)), throw=True)                     # eager: SolveError if a level failed
assert np.allclose(sol.u, 2 / 3)

sys_ = iiwa_star.system()                                              # 4.3.5-A: star path, joint + elbow limits
levels, gains = iiwa_star.task_levels(sys_, kin.home(sys_.robots[0]))
q, qd, t = iiwa_star.state(sys_, 0.5)
to_problem = jax.jit(lambda q, qd, t: task.to_problem(sys_, levels, q, qd, t, control="torque", overrides=gains))
prob = to_problem(q, qd, t)       # jit it: eager, every call re-traces the task (tens of s); jitted, ms ("velocity", "acceleration" too)
tau_prime = esns.solve(prob).u                                         # τ' = τ − c − g
assert tau_prime.shape == (7,) and np.all(np.isfinite(tau_prime))
