"""Several robots as one system (thesis Sec. 3.3.3): stacked q and the block-diagonal J of (3.33)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import fk
from .model import Robot
from .quat import mat_to_quat


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class System:
    """R robots, each with its own base placement; q = [q_1; …; q_R] (sum of DoFs,)."""

    robots: tuple

    def __post_init__(self):
        names = [r.name for r in self.robots]
        if len(set(names)) != len(names):
            raise ValueError(f"robot names in a System must be unique (use Robot.renamed), got {names}")
        if not self.robots:
            raise ValueError("a System needs at least one robot")

    @property
    def dof(self) -> int:
        return sum(r.dof for r in self.robots)

    @property
    def names(self) -> tuple:
        return tuple(r.name for r in self.robots)

    @property
    def offsets(self) -> tuple:
        """Start index of each robot's joints in the stacked q."""
        return tuple(int(x) for x in np.cumsum([0] + [r.dof for r in self.robots])[:-1])

    def index(self, robot) -> int:
        if isinstance(robot, int):
            return robot
        try:
            return self.names.index(robot)
        except ValueError:
            raise KeyError(f"no robot {robot!r} in the system; robots: {list(self.names)}") from None

    def robot(self, robot) -> Robot:
        return self.robots[self.index(robot)]

    def slice(self, robot) -> slice:
        i = self.index(robot)
        return slice(self.offsets[i], self.offsets[i] + self.robots[i].dof)

    def split(self, q):
        """Stacked q (dof,) → tuple of per-robot q_r."""
        q = jnp.asarray(q)
        if q.shape != (self.dof,):
            raise ValueError(
                f"system {list(self.names)} has {self.dof} DoF: q must have shape ({self.dof},), got {q.shape}"
            )
        return tuple(q[self.slice(i)] for i in range(len(self.robots)))

    def stack(self, qs):
        if len(qs) != len(self.robots):
            raise ValueError(f"expected {len(self.robots)} configurations, got {len(qs)}")
        return jnp.concatenate([fk.check_q(r, x) for r, x in zip(self.robots, qs)])

    def limits(self, name: str):
        """Stacked limit array, e.g. limits('q_min') (dof,)."""
        return np.concatenate([np.asarray(getattr(r, name)) for r in self.robots])


@partial(jax.jit, static_argnames=("robot", "frame"))
def system_frame_pose(
    system: System, q: Float[ArrayLike, " n"], robot, frame: str, point: Float[ArrayLike, " 3"] | None = None
) -> tuple[Float[Array, " 3"], Float[Array, " 4"]]:
    """Pose (position (3,), quaternion (4,)) of a frame of one robot of the system."""
    r = system.robot(robot)
    R, p = fk.frame_transform(r, system.split(q)[system.index(robot)], frame)
    if point is not None:
        p = p + R @ jnp.asarray(point)
    return p, mat_to_quat(R)


@partial(jax.jit, static_argnames=("pocs",))
def system_jacobian(system: System, q: Float[ArrayLike, " n"], pocs: tuple) -> Float[Array, "6*k n"]:
    """Block-diagonal J (6K, dof) of (3.33) for PoCs ((robot, frame), …), K = len(pocs).

    Rows 6k..6k+5 are [v; ω] of PoC k; its non-zero columns are those of its robot. PoCs are
    stacked in the given order (the thesis groups them by robot; any order gives the same J_c
    once E_p is built in the same order).
    """
    qs = system.split(q)
    blocks = []
    for robot, frame in pocs:
        i = system.index(robot)
        Ji = fk.jacobian(system.robots[i], qs[i], frame)
        row = [Ji if k == i else jnp.zeros((6, r.dof), Ji.dtype) for k, r in enumerate(system.robots)]
        blocks.append(jnp.concatenate(row, axis=1))
    return jnp.concatenate(blocks, axis=0)
