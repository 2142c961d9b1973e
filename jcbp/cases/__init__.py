"""The thesis's scenarios as data + builders, one module per case study. Each case module has KEY,
TITLE and `build(short=False, method="fast") → Scenario`; `run` and `report` (from `_base`) execute
it and compute the numbers `jcbp reproduce` writes."""

from . import deburring, drop_order, equal_distances, iiwa_star, laser, mobile_dual, opt_vs_qp, sphere, star, welding
from ._base import Phase, Result, Scenario, limit_violation, report, run

_MODULES = {
    m.KEY: m
    for m in (
        sphere,
        equal_distances,
        laser.agilus,
        laser.iiwa,
        welding,
        deburring,
        star.velocity,
        star.acceleration,
        star.torque,
        opt_vs_qp,
        mobile_dual,
        drop_order,
    )
}
KEYS = tuple(_MODULES)


def get(key: str):
    """The case module for a key such as '3.4.2-B'; KeyError listing the known keys."""
    try:
        return _MODULES[key]
    except KeyError:
        raise KeyError(f"unknown case {key!r}; known: {list(KEYS)}") from None


__all__ = [
    "KEYS",
    "deburring",
    "drop_order",
    "laser",
    "Phase",
    "Result",
    "Scenario",
    "equal_distances",
    "get",
    "iiwa_star",
    "limit_violation",
    "mobile_dual",
    "opt_vs_qp",
    "report",
    "run",
    "sphere",
    "star",
    "welding",
]
