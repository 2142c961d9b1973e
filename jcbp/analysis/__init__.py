"""jcbp.analysis — discrete-time studies of thesis Sec. 4.4: Euler vs RK4 CLIK (4.58)-(4.60) with the
thesis's geometric law or the J_c law for any equality task, the 4.4.1 case studies on the iiwa7,
Theorem 1's constants (sampled, certified by branch-and-bound in float64 Taylor models (`certify`) or
in outward-rounded interval arithmetic (`rigorous`)) and admissible sets (4.62)-(4.75)
against vmapped rollouts, a certified invariant set of the CLIK map (`attraction.certify_region`),
Theorem 1 for prioritised levels, gain sweeps and gradient-based tuning."""

from . import attraction, certify, clik, interval, reproduce, rigorous, studies, sweep, theorem1
from .attraction import RegionCertificate, certify_region
from .clik import (
    INTEGRATORS,
    LAWS,
    Clik,
    ClikLog,
    PoseTarget,
    PriorityClik,
    amplification,
    diverged,
    iterations_to_converge,
    stable_gamma_T,
)

__all__ = [
    "INTEGRATORS",
    "LAWS",
    "Clik",
    "ClikLog",
    "PoseTarget",
    "PriorityClik",
    "RegionCertificate",
    "amplification",
    "attraction",
    "certify",
    "certify_region",
    "clik",
    "diverged",
    "interval",
    "iterations_to_converge",
    "stable_gamma_T",
    "studies",
    "reproduce",
    "rigorous",
    "sweep",
    "theorem1",
]
