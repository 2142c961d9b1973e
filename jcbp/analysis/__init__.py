"""jcbp.analysis — discrete-time studies of thesis Sec. 4.4: Euler vs RK4 CLIK (4.58)-(4.60) for any
equality task, the 4.4.1 case studies on the iiwa7, Theorem 1's constants and admissible sets
(4.62)-(4.75) against vmapped rollouts, gain sweeps over any case and gradient-based tuning."""

from . import clik, reproduce, studies, sweep, theorem1
from .clik import INTEGRATORS, Clik, ClikLog, amplification, diverged, iterations_to_converge, stable_gamma_T

__all__ = ["INTEGRATORS", "Clik", "ClikLog", "amplification", "clik", "diverged", "iterations_to_converge",
           "stable_gamma_T", "studies", "reproduce", "sweep", "theorem1"]
