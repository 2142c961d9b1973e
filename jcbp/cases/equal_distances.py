"""Sec. 3.4.1-B: multi-robot, multi-PoC. The 17-DoF mobile dual arm (robot 1), the DKP-400 pan-tilt
table (robot 2) and the KR 6 R900 AGILUS (robot 3) keep their tool tips P11, P12, P3 at equal
distances from the table centre P2, while the table's first joint follows q_{2,1,d}(t) = π/4 cos t
(3.42)-(3.44); H = I, K = kI with k = 2, T = 5 ms, 7 s.

The thesis gives no placement of the robots: ours puts the table 1.3 m in front of the mobile base
and the AGILUS 0.9 m beyond the table, facing it.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .. import kin, sim, task
from ._base import Phase, Scenario, row_slice

KEY = "3.4.1-B"
TITLE = "mobile dual arm + DKP-400 + AGILUS: three tool tips equidistant from the table centre (3.42)-(3.44)"

DUAL, TABLE, AGILUS = "mobile_dual_iiwa", "dkp400", "kr6r900"
K = 2.0
CYCLE = 0.005  # [s]
DURATION = 7.0  # [s]
TABLE_POS = np.array([1.3, 0.0, 0.0])
AGILUS_POS = np.array([2.2, 0.0, 0.0])
AGILUS_QUAT = np.array([0.0, 0.0, 0.0, 1.0])  # turned by π about z, facing the table


def table_joint_target(t):
    """(3.44): q_{2,1,d}(t) = π/4 cos t [rad]."""
    return jnp.pi / 4 * jnp.cos(t)


def system():
    return kin.System(
        (
            kin.load(DUAL),
            kin.load(TABLE, base_pos=TABLE_POS),
            kin.load(AGILUS, base_pos=AGILUS_POS, base_quat=AGILUS_QUAT),
        )
    )


def constraints(sys_: kin.System):
    """[e1; e2; e3] of (3.42)-(3.43): e1 = q_{2,1} − q_{2,1,d}(t) (1 row), then the two equal-distance rows."""
    sl = sys_.slice(TABLE)
    e1 = task.Constraint(
        lambda poses, q, t: jnp.atleast_1d(q[sl.start] - table_joint_target(t)),
        1,
        (),
        name="table_joint_target",
        robots=(TABLE,),
    )
    tips = [
        task.Point(np.zeros(3), poc=(DUAL, "left_tcp")),
        task.Point(np.zeros(3), poc=(DUAL, "right_tcp")),
        task.Point(np.zeros(3), poc=(AGILUS, "tcp")),
    ]
    centre = task.Point(np.zeros(3), poc=(TABLE, "table_centre"))
    return [e1, task.equal_distances(tips, centre)]


def initial_state(sys_: kin.System):
    """q0: every robot at its home keyframe (the thesis starts with unequal distances, as this does)."""
    return np.concatenate([kin.home(r) for r in sys_.robots])


def _claims(res):
    log = res.log
    ph = res.scenario.phases[0]
    d = np.abs(log.e[:, row_slice(ph.rollout, "equal_distances")]).max(axis=1)

    def settled(tol):
        bad = np.nonzero(d >= tol)[0]
        return float(log.t[bad[-1] + 1]) if bad.size and bad[-1] + 1 < len(d) else (0.0 if not bad.size else None)

    j = np.abs(log.e[:, row_slice(ph.rollout, "table_joint_target")][:, 0])
    return dict(
        t_distances_equal_1cm=settled(1e-2),
        t_distances_equal_1mm=settled(1e-3),
        distance_mismatch_initial_m=float(d[0]),
        distance_mismatch_final_m=float(d[-1]),
        table_joint_error_final_rad=float(j[-1]),
        thesis=dict(t_distances_equal=2.0),
    )


def build(short: bool = False, method: str = "fast") -> Scenario:
    sys_ = system()
    ro = sim.Rollout(sys_, [constraints(sys_)], T=CYCLE, method=method, gains=task.Gains(K=K))
    return Scenario(
        KEY,
        TITLE,
        sys_,
        [Phase("process", ro, 3.0 if short else DURATION)],
        initial_state(sys_),
        claims=_claims,
        assumptions=(
            "placement: table 1.3 m in front of the mobile base, AGILUS 0.9 m beyond it facing it",
            "q0: every robot at its home keyframe",
        ),
    )
