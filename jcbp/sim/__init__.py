"""jcbp.sim — closed-loop rollouts at velocity, acceleration and torque level (Euler / RK4)."""

from .rollout import INTEGRATORS, Log, Rollout, damping_reference

__all__ = ["INTEGRATORS", "Log", "Rollout", "damping_reference"]
