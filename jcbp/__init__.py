"""jcbp — JAX constraint-based robot programming with the extended Saturation in the Null Space.

Subpackages: `kin` (models, kinematics, dynamics), `task` (constraints, linearisation, bounds,
Tab. 4.1 mapping), `esns` (the eSNS solver family), `sim` (closed-loop rollouts). Search, analysis and pHRC layers
are being built (see the README's status table).
"""

from . import _xla

_xla.configure()
_xla.configure_gl()

from . import esns, kin, sim, task  # noqa: E402

__version__ = "0.1.0"
__all__ = ["esns", "kin", "sim", "task"]
