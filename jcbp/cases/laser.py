"""Sec. 3.4.2-A: laser tracing. A laser beam L fixed to the robot must pass through a target P_d
that traces a segment AB from A to B and back in 7 s with trapezoidal profiles: (3.45)-(3.46)
e = null(dᵀ)(P_d − O) = 0 (2 rows per beam), H = I, reference (3.13) with K = 25 I, T = 1 ms.

- "3.4.2-A": the KR 6 R900 AGILUS with one beam along its tool axis, AB on the floor.
- "3.4.2-A-iiwa": the LBR iiwa 7 with three beams on its flange (tool axis, and tilted 20° about
  the flange's y and x axes) tracing three segments at once: 6 rows, one redundant DoF.

The thesis gives no segments or placements. Ours: AGILUS at the origin, AB from (0.55, −0.25, 0) to
(0.55, 0.25, 0) m. For the iiwa the three segments are where the beams hit the floor while the
flange (home orientation) translates 0.3 m along y, so one rigid motion traces all three (with
segments drawn otherwise the six rows need not be consistent). Both robots start at home, with
the beams off their targets (the thesis also starts with an error and recovers).
"""

from __future__ import annotations

import numpy as np

from .. import kin, sim, task
from ._base import Phase, Scenario, variant

K = 25.0
CYCLE = 0.001
DURATION = 7.0
VEL = 0.15  # [m/s] cruise; the acceleration follows from the segment's length (`_profile`)
AGILUS_AB = np.array([[0.55, -0.25, 0.0], [0.55, 0.25, 0.0]])
IIWA_SHIFT = np.array([0.0, 0.3, 0.0])
IIWA_START = np.array([0.55, -0.15, 0.36])  # flange start position [m], home orientation
TILT = np.deg2rad(20.0)
IIWA_BEAMS = np.array([[0.0, 0.0, 1.0], [np.sin(TILT), 0.0, np.cos(TILT)], [0.0, np.sin(TILT), np.cos(TILT)]])


VARIANTS = {  # key, title, assumptions
    "agilus": (
        "3.4.2-A",
        "laser tracing: AGILUS beam through a target tracing AB and back",
        ("AB from (0.55, −0.25, 0) to (0.55, 0.25, 0) m, AGILUS at the origin, start at home",),
    ),
    "iiwa": (
        "3.4.2-A-iiwa",
        "laser tracing: iiwa with three beams tracing three segments",
        (
            "three beams on the flange: tool axis, tilted 20° about flange y and x",
            "segments: the beams' floor hits while the flange translates 0.3 m along y; start at home",
        ),
    ),
}


def _profile(length):
    """(acc, vel) for out and back along a segment of `length` in DURATION s, trapezoidal each way:
    length/vel + vel/acc = DURATION/2."""
    t_cruise = DURATION / 2 - length / VEL
    if t_cruise <= 0:
        raise ValueError(f"a {length:.3g} m segment cannot be traced out and back in {DURATION} s at {VEL} m/s")
    return VEL / t_cruise, VEL


def _floor_hit(origin, direction):
    return origin - origin[2] / direction[2] * direction


def _beam_task(robot, frame, beams_local, segments):
    """One point_on_line per beam: the target on its segment (out and back), the beam on the PoC."""
    cons = []
    for i, (d, (a, b)) in enumerate(zip(beams_local, segments)):
        acc, vel = _profile(float(np.linalg.norm(b - a)))
        path = task.polyline_path(np.stack([a, b, a]), acc, vel)
        target = task.Point(np.zeros(3), motion=lambda t, path=path: path(t)[0])
        beam = task.Line(np.zeros(3), d, poc=(robot, frame))
        c = task.point_on_line(target, beam)
        cons.append(task.Constraint(c.fn, c.dim, c.pocs, name=f"laser_{i + 1}"))
    return cons


def iiwa_segments():
    robot = kin.load("iiwa7")
    _, quat = kin.frame_pose(robot, kin.home(robot), "flange")
    R = np.asarray(kin.quat_to_mat(quat))
    return [(_floor_hit(IIWA_START, R @ d), _floor_hit(IIWA_START + IIWA_SHIFT, R @ d)) for d in IIWA_BEAMS]


def _claims(res):
    log = res.log
    ro = res.scenario.phases[0].rollout
    rows = np.concatenate([np.arange(sl.start, sl.stop) for _, name, sl in ro.rows if name.startswith("laser_")])
    err = np.abs(log.e[:, rows]).max(axis=1)
    after = log.t >= 1.0
    return dict(
        e_initial=float(err[0]),
        max_abs_e_after_1s=float(err[after].max()),
        t_within_1mm=float(log.t[np.nonzero(err < 1e-3)[0][0]]) if (err < 1e-3).any() else None,
    )


def build_variant(which: str, short: bool = False, method: str = "fast") -> Scenario:
    key, title, notes = VARIANTS[which]
    if which == "agilus":
        sys_ = kin.System((kin.load("kr6r900"),))
        cons = _beam_task("kr6r900", "tcp", [np.array([0.0, 0.0, 1.0])], [tuple(AGILUS_AB)])
    else:
        sys_ = kin.System((kin.load("iiwa7"),))
        cons = _beam_task("iiwa7", "flange", IIWA_BEAMS, iiwa_segments())
    cons += [task.joint_position_limits(sys_, sys_.names[0])]
    r = sys_.robots[0]
    ro = sim.Rollout(
        sys_,
        [cons],
        T=CYCLE,
        method=method,
        gains=task.Gains(K=K),
        overrides={"joint_position_limits": task.Gains(K=10.0, v_max=r.qd_max)},
    )
    return Scenario(
        key,
        title,
        sys_,
        [Phase("process", ro, 2.0 if short else DURATION)],
        kin.home(r),
        claims=_claims,
        assumptions=notes + ("joint position limits (4.9) with K = 10 on the same level",),
    )


agilus = variant(*VARIANTS["agilus"][:2], build_variant, "agilus")
iiwa = variant(*VARIANTS["iiwa"][:2], build_variant, "iiwa")
