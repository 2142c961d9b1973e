"""The thesis's scenarios as data + builders (one module per case study). Work in progress (issue 5)."""

from . import equal_distances, iiwa_star, mobile_dual

__all__ = ["equal_distances", "iiwa_star", "mobile_dual"]
