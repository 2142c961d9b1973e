"""jcbp — JAX constraint-based robot programming with the extended Saturation in the Null Space.

Subpackages: `kin` (models, kinematics, scenes, dynamics), `task` (constraints, linearisation,
bounds, Tab. 4.1 mapping), `esns` (the eSNS solver family), `sim` (closed-loop rollouts), `search`
(approach search, target selection, OMPL paths), `cases` (the thesis scenarios), `analysis`
(Euler/RK4, Theorem 1, sweeps; `import jcbp.analysis`), `phrc` (Q-LMPVIC; `import jcbp.phrc`), `viewer`
(the `jcbp view` web viewer on viser; `import jcbp.viewer`, the `view` extra).
`configure_distributed()` starts `jax.distributed` from JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES /
JAX_PROCESS_ID for a run over several hosts (importing jcbp does not).
"""

from . import _xla

_xla.configure()
_xla.configure_gl()

from . import esns, kin, search, sim, task  # noqa: E402
from ._shard import configure_distributed  # noqa: E402

__version__ = "0.1.0"
__all__ = ["configure_distributed", "esns", "kin", "search", "sim", "task"]
