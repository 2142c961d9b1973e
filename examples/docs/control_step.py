# examples/docs/control_step.py
import tempfile
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np
import jcbp
from jcbp import esns, kin, task
from jcbp.cases import iiwa_star

system = iiwa_star.system()
levels, gains = iiwa_star.task_levels(system, kin.home(system.robots[0]))
q0, qd0, _ = iiwa_star.state(system, 0.0)
build = lambda q, qd, t: task.to_problem(system, levels, q, qd, t, control="velocity", overrides=gains)
step = esns.compile_step(build, (q0, qd0, 0.0), method="fast", names=("q", "qd", "t"))
res = step(q0, qd0, 0.5)               # NumPy in, StepResult(u, scales, status, converged) out
path = str(Path(tempfile.mkdtemp()) / "iiwa.step")
step.export(path, mlir=True)           # iiwa.step (jax.export), iiwa.step.json (layout), iiwa.step.mlir
assert np.allclose(esns.load_step(path)(q0, qd0, 0.5).u, res.u)   # the artifact gives the same answer
