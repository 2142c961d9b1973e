# examples/docs/batched_solve.py
import jax

jax.config.update("jax_enable_x64", True)                      # float64: bounds hold to 1e-10 (float32: 5e-5)
import numpy as np
import jcbp
from jcbp import esns

rng = np.random.default_rng(0)
B, n = 10_000, 7                                               # 10 000 problems of 7 variables
level = esns.Level(A=rng.normal(size=(B, 3, n)), b=rng.normal(size=(B, 3)),   # A u = s·b (3 task rows)
                   C=np.broadcast_to(np.eye(n), (B, n, n)), lower=-np.ones((B, n)), upper=np.ones((B, n)))
solve = jax.jit(lambda p: esns.solve(p, method="fast"))       # one compiled solve for the whole batch
sol = solve(esns.Problem(levels=(level,)))
print(f"{np.mean(sol.scales[:, 0] < 1):.1%} of the tasks scaled to fit |u| ≤ 1")
assert np.all(np.abs(sol.u) <= 1 + 1e-9) and sol.u.shape == (B, n)
