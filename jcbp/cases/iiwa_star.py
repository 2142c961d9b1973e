"""Sec. 4.3.5-A: the LBR iiwa 7 follows the 24 cm star of Fig. 4.2 with its tool centre point,
keeping the initial orientation (6 equality rows, one redundant DoF), under joint position limits
shaped by (4.9)/(4.16) with the Tab. 4.3 velocity and acceleration limits and the elbow
y-velocity bound of 0.35 m/s, all on one priority level."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .. import kin, task

ELBOW_VY_MAX = 0.35  # [m/s], 4.3.5-A
TCP = ("iiwa7", "tcp")


def system():
    return kin.System((kin.load("iiwa7"),))


def task_levels(sys_: kin.System, q0):
    """One level: pose along the star (centre = the TCP at q0, orientation held), joint position limits,
    elbow y-velocity ≤ 0.35 m/s. Returns (levels, overrides for the joint rows)."""
    pos0, quat0 = kin.system_frame_pose(sys_, jnp.asarray(q0), *TCP)
    star = task.star_path(np.asarray(pos0))
    pose = task.cartesian_pose(TCP, lambda t: star(t)[0], lambda t: quat0)
    r = sys_.robot("iiwa7")
    joints = task.joint_position_limits(sys_, "iiwa7")
    elbow = task.link_velocity(("iiwa7", "elbow"), [0.0, 1.0, 0.0], ELBOW_VY_MAX, -ELBOW_VY_MAX)
    overrides = {joints.name: task.Gains(K=10.0, D=20.0, v_max=np.asarray(r.qd_max), a_max=np.asarray(r.qdd_max))}
    return [(pose, joints, elbow)], overrides


def state(sys_: kin.System, t: float, seed: int = 0):
    """A plausible state on the star at time t: q near home, q̇ small and random (seeded)."""
    rng = np.random.default_rng(seed)
    q0 = np.asarray(kin.home(sys_.robot("iiwa7")))
    return q0 + 0.05 * rng.normal(size=q0.shape), 0.2 * rng.normal(size=q0.shape), t
