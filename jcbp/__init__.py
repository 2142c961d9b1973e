"""jcbp — JAX constraint-based robot programming with the extended Saturation in the Null Space.

Subpackages: `kin` (models, kinematics, scenes, dynamics), `task` (constraints, linearisation,
bounds, Tab. 4.1 mapping), `esns` (the eSNS solver family), `sim` (closed-loop rollouts), `search`
(approach search, target selection, OMPL paths), `cases` (the thesis scenarios), `analysis`
(Euler/RK4, Theorem 1, sweeps; `import jcbp.analysis`), `phrc` (Q-LMPVIC; `import jcbp.phrc`), `viewer`
(the `jcbp view` web viewer on viser; `import jcbp.viewer`, the `view` extra).
"""

from . import _xla

_xla.configure()
_xla.configure_gl()

from . import esns, kin, search, sim, task  # noqa: E402

__version__ = "0.1.0"
__all__ = ["esns", "kin", "search", "sim", "task"]
