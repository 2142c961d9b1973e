"""The C controller's summary (controller.c's JSON) beside the JAX closed loop's: the same case,
the same number of cycles, through `jcbp.cases` — what `jcbp reproduce 4.3.5-A-velocity` prints.

    python examples/c_controller/compare.py build/c_controller/summary.json
"""

from __future__ import annotations

import dataclasses
import json
import sys

import jax

jax.config.update("jax_enable_x64", True)

from generate import CASE  # noqa: E402

from jcbp import cases  # noqa: E402

KEYS = (
    "max_abs_e_final",
    "min_scale",
    "max_limit_violation",
    "cycles_by_status",
    "max_abs_elbow_vy",
    "acceleration_limit_violated",
    "any_nan",
    "solve_us_median",
)


def jax_report(duration_s: float, method: str) -> dict:
    """`cases.report` of the case run for duration_s [s] with `method`."""
    scen = cases.get(CASE).build(method=method)
    scen = dataclasses.replace(scen, phases=[dataclasses.replace(scen.phases[0], duration=duration_s)])
    return cases.report(cases.run(scen, repeats=1))


def main(path):
    c = json.loads(open(path).read())
    j = jax_report(c["duration_s"], c["method"])
    print(
        f"\n{CASE}, {c['method']}-eSNS, {c['duration_s']:g} s at {1 / c['cycle_s']:g} Hz: C program vs JAX (jcbp.cases)"
    )
    for k in KEYS:
        print(f"  {k}\n    C:   {json.dumps(c[k])}\n    JAX: {json.dumps(j[k])}")
    print(
        f"C step p99 {c['solve_us_p99']:.2f} µs, max {c['solve_us_max']:.1f} µs; M(q) by MuJoCo C "
        f"{c['mass_matrix_us_median']:.2f} µs; missed 1 kHz ticks: {c['missed_ticks']}"
        "\n(JAX's solve_us_median is the per-cycle time inside its jitted scan)"
    )


if __name__ == "__main__":
    main(sys.argv[1])
