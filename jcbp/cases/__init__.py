"""The thesis's scenarios as data + builders (one module per case study). Work in progress (issue 5)."""

from . import iiwa_star, mobile_dual

__all__ = ["iiwa_star", "mobile_dual"]
