"""jcbp.esns — the extended Saturation in the Null Space solver family (thesis Sec. 4.3).

`Level`, `Problem` describe the generalised prioritised problem (4.22)-(4.23) built by Tab. 4.1;
`solve(problem, method="basic" | "fast" | "opt" | "fast_opt")` returns a `Solution` with status fields;
`solve(batch, backend="pallas")` solves a batch as one Pallas kernel, one problem per lane
(`jcbp.esns.kernel`, derived from the same solver by `jcbp._lanes`).
`sns_problem` builds Flacco's SNS as the special case H = I, u_r = 0, joint box at top priority.
`compile_step(builder, example_state)` compiles one control cycle (state → Problem → solve) ahead
of time, NumPy in and out, and exports it with `jax.export` (`load_step` reloads it).
The QP route used by tests and benchmarks lives in `jcbp.esns.reference` (needs the test extra).
"""

from .problem import (
    INCONSISTENT,
    INFEASIBLE,
    INVALID,
    OK,
    SCALED,
    STATUS_NAMES,
    TASK_DROPPED,
    Level,
    Problem,
    Solution,
    Status,
    WarmStart,
)
from .sns import sns_problem
from .solver import BACKENDS, MAX_ITER, METHODS, REDUCTIONS, WARM_METHODS, SolveError, Tolerances, solve, tolerances
from .step import ControlStep, Layout, LoadedStep, StepResult, compile_step, load_step

__all__ = [name for name in dir() if not name.startswith("_")]
