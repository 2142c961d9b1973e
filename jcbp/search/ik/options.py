"""IK's options, statuses and result (`IKOptions`, `IKStatus`, `IKResult`, `IKError`)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import jax
import numpy as np


class IKStatus(enum.IntEnum):
    """Why a problem ended as it did (`IKResult.status`), decided in this order:

    INVALID: the target holds a non-finite number (nothing solved; q is NaN).
    CONVERGED: within tol_pos and tol_rot.
    UNREACHABLE: not converged, and the target is farther from the chain's base point than
      `kin.reach`'s bound, so no configuration reaches it (e.g. a target given in millimetres).
    LIMIT_BLOCKED: not converged, and the best start ends with a joint on its bound (the box stops
      the task; another start, or wider limits, may do).
    LOCAL_MINIMUM: not converged, every joint of the best start inside its box.
    IN_COLLISION (with a scene): no answer found that reaches the pose with every pair of the
      scene at least d_safe apart; q is the last collision-avoiding iterate (see `IK.explain`).
    """

    CONVERGED = 0
    LOCAL_MINIMUM = 1
    LIMIT_BLOCKED = 2
    UNREACHABLE = 3
    INVALID = 4
    IN_COLLISION = 5


class IKError(RuntimeError):
    """`solve_ik(..., throw=True)` when a problem did not converge; the message says why, per problem."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class IKResult:
    """Per problem (leading axes as the targets given): q (…, dof) the chosen start's configuration
    (the converged one nearest to the current state with prefer="nearest", else the lowest cost),
    pos_error [m], rot_error [rad], converged, iterations (that start's), `start_converged` (…,)
    the fraction of the refined starts that converged, `status` (…,) an `IKStatus` code, and with
    a scene `min_distance` (…,) [m], the smallest signed distance over the scene's pairs at q
    (None without a scene)."""

    q: jax.Array
    pos_error: jax.Array
    rot_error: jax.Array
    converged: jax.Array
    iterations: jax.Array
    start_converged: jax.Array
    status: jax.Array
    min_distance: jax.Array | None = None

    @property
    def statuses(self) -> tuple:
        """The status of each problem as `IKStatus` members (reads the array back)."""
        return tuple(IKStatus(int(x)) for x in np.asarray(self.status).reshape(-1))


# Caps on the integer options: the starts are held per problem in memory and the iterations run as
# fixed trip counts, so 2**31 starts or 10**9 iterations would exhaust memory or run for hours.
IK_CAPS = dict(starts=100_000, keep=100_000, iters=100_000, first_iters=100_000, chunk=100_000, sns_passes=100,
               block=4096, num_warps=32)  # fmt: skip


IK_CAPS_WHY = "starts are held in memory per problem and iterations are fixed trip counts"


@dataclass(frozen=True)
class IKOptions:
    """Solver settings (all static). See the module docstring. backend: "xla" (the reference path:
    fused XLA loops), "pallas" (one GPU kernel per phase, one start per lane; `interpret` runs it
    on the CPU), or "auto" (pallas on a GPU, xla elsewhere)."""

    starts: int = 64
    keep: int = 4
    first_iters: int = 8
    iters: int = 64
    chunk: int = 8
    tol_pos: float = 1e-4  # [m]
    tol_rot: float = 1e-3  # [rad]
    rot_weight: float = 0.3  # [m/rad]
    lam0: float = 1e-2
    down: float = 0.3
    up: float = 4.0
    lam_min: float = 1e-7
    lam_max: float = 1e4
    max_step: float = 1.0  # [rad | m] per iteration, ∞-norm
    restart_lam: float | None = 10.0  # a refined start whose λ reached this restarts from a fresh uniform start
    sns_passes: int = 2
    position_only: bool = False
    prune: bool = True  # False: no pruning, every start iterates until its problem is solved (one GPU kernel)
    backend: str = "auto"
    prefer: str = "auto"  # which converged start is returned: "nearest" (to the current state), "cost", "auto"
    posture_gain: float = 0.5  # from the current state: gain of the posture level toward it (0: none)
    block: int = 128
    num_warps: int = 4
    interpret: bool = False

    def __post_init__(self):
        nonneg = ("first_iters", "sns_passes")
        ints = dict(
            starts=self.starts,
            keep=self.keep,
            first_iters=self.first_iters,
            iters=self.iters,
            chunk=self.chunk,
            sns_passes=self.sns_passes,
            block=self.block,
            num_warps=self.num_warps,
        )
        for k, v in ints.items():
            if isinstance(v, bool) or not (isinstance(v, (int, np.integer)) and v >= (0 if k in nonneg else 1)):
                raise ValueError(
                    f"IK option {k} must be a {'non-negative' if k in nonneg else 'positive'} integer, got {v!r}"
                )
        for k, cap in IK_CAPS.items():
            if ints[k] > cap:
                raise ValueError(f"IK option {k} = {ints[k]} is beyond its cap of {cap} ({IK_CAPS_WHY})")
        if self.keep > self.starts:
            raise ValueError(f"IK option keep ({self.keep}) cannot exceed starts ({self.starts})")
        if self.first_iters > self.iters:
            raise ValueError(f"IK option first_iters ({self.first_iters}) cannot exceed iters ({self.iters})")
        pos = dict(
            tol_pos=self.tol_pos,
            tol_rot=self.tol_rot,
            rot_weight=self.rot_weight,
            lam0=self.lam0,
            lam_min=self.lam_min,
            lam_max=self.lam_max,
            max_step=self.max_step,
        )
        for k, v in pos.items():
            if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v > 0):
                raise ValueError(f"IK option {k} must be finite and > 0, got {v!r}")
        if not (isinstance(self.posture_gain, (int, float, np.floating)) and 0 <= self.posture_gain <= 1):
            raise ValueError(f"IK option posture_gain must be in [0, 1], got {self.posture_gain!r}")
        if not self.tol_rot < np.pi:
            raise ValueError(f"IK option tol_rot must be below π, got {self.tol_rot!r}")
        if not (0 < self.down < 1 < self.up and np.isfinite(self.up)):
            raise ValueError(f"IK options need 0 < down < 1 < up, got down={self.down!r}, up={self.up!r}")
        if self.restart_lam is not None and not (np.isfinite(self.restart_lam) and self.restart_lam > self.lam0):
            raise ValueError(f"IK option restart_lam must be None or finite and > lam0, got {self.restart_lam!r}")
        if not self.lam_min <= self.lam0 <= self.lam_max:
            raise ValueError(
                f"IK options need lam_min ≤ lam0 ≤ lam_max, got {self.lam_min}, {self.lam0}, {self.lam_max}"
            )
        for k in ("prune", "position_only", "interpret"):
            if not isinstance(getattr(self, k), (bool, np.bool_)):
                raise ValueError(f"IK option {k} must be True or False, got {getattr(self, k)!r}")
        if self.prefer not in PREFER:
            raise ValueError(f"IK option prefer must be one of {PREFER}, got {self.prefer!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"IK option backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.block & (self.block - 1):
            raise ValueError(f"IK option block must be a power of two, got {self.block}")


BACKENDS = ("auto", "xla", "pallas")


PREFER = ("auto", "nearest", "cost")  # auto: nearest when a current state q0 (dof,) / (P, dof) is given


LIMIT_TOL = 1e-6  # [of the joint's range] a joint this close to its bound counts as on it (LIMIT_BLOCKED)


POSTURE_EPS = 1e-6  # [m²] regularisation of the pose level's null-space projector (posture level)


POSTURE_FADE = 100.0  # the posture level fades out below this many tol_pos of ‖W e‖
