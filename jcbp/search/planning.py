"""Collision-free joint-space paths for the approach motion (thesis 5.2) with OMPL, and their time
parameterisation.

KSMG planned the approach from the current configuration to the selected target with AIT*; here
the planners of OMPL's PyPI bindings (2.0.1) are offered: RRT-Connect (default, stops at the first
solution), PRM (stops at the first solution), and the optimising BIT* and RRT*, which refine the
path length until `time_limit`. The bindings have no AIT*: BIT* is the closest informed planner.

State validity is MuJoCo C, not JAX (OMPL calls it one state at a time, some 10⁴–10⁵ times a
plan): a private copy of the scene model with every geom margin set to d_safe; after
`mj_kinematics` + `mj_collision` the contacts include every pair closer than the margin, among
the pairs MuJoCo's filters keep (= `scene.pairs`). A state is valid iff every contact has
distance > d_safe, i.e. min over pairs of `scene_distances` > d_safe (and exact also for the
box–box pairs that `scene_distances` resolves only in contact). The contacts are filtered by their
distance rather than trusted as they are because the pair margin is combined from the two geoms'
margins (MuJoCo 3 takes the larger; the 4.0.1 installed here reports contacts up to the sum): a
margin of d_safe per geom gives a superset under either rule, the filter the exact set. The BVH
midphase is switched off in the copy (see `_collision_model`). One call costs 3–4 µs for an iiwa7
and two obstacles, some 15× less than `mj_geomDistance` over every pair.

Motions are checked by OMPL's discrete motion validator: states along a straight segment in joint
space no farther than `resolution` apart (Euclidean norm, so no joint moves more than
`resolution` [rad | m] between two checked states); what lies between two checked states is not
checked, so leave d_safe > 0 as a margin for it.

Deterministic for a seed: OMPL's RNG seed generator is reseeded before the planner's samplers are
made, so RRT-Connect (whose run ends at its first solution, not on the clock) returns the same
path for the same seed. PRM's run ends when a solution-checking thread finds a path, BIT*'s and
RRT*'s on the clock, so their result also depends on timing.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .sampling import joint_box

PLANNERS = ("rrtconnect", "bitstar", "rrtstar", "prm", "aitstar")
_OMPL_CLASS = {
    "rrtconnect": "RRTConnect",
    "bitstar": "BITstar",
    "rrtstar": "RRTstar",
    "prm": "PRM",
    "aitstar": "AITstar",
}
DEFAULT_QD_MAX = 1.0  # [rad/s | m/s] for a joint whose velocity limit is infinite (not given)
DEFAULT_QDD_MAX = 2.0  # [rad/s² | m/s²] for a joint whose acceleration limit is infinite (not given)
_DISTMAX = 1.0  # [m] mj_geomDistance reports distances beyond this as this
_PAIR_MARGIN = 50.0  # [m] larger than any distance in a scene: every pair the filters keep collides


def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise ImportError(
            "jcbp.search.plan (jcbp.search.planning) needs OMPL's Python bindings: pip install 'jcbp[plan]' "
            "(ompl==2.0.1)"
        ) from e
    return ob, og, ou


@dataclass(frozen=True, eq=False)
class Path:
    """A collision-free joint-space path: straight segments between waypoints.

    q: (K, dof) waypoints [rad | m], q[0] the start and q[-1] the goal, K ≥ 2. qd_max, qdd_max:
    (dof,) the System's velocity [rad/s | m/s] and acceleration [rad/s² | m/s²] limits (inf where
    a joint has none), the defaults of `time_parameterise`. planner: the planner's name;
    planning_time [s]: OMPL's solve time (simplification excluded).
    """

    q: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    planner: str = ""
    planning_time: float = 0.0

    def __post_init__(self):
        q = np.array(self.q, dtype=np.float64)
        if q.ndim != 2 or q.shape[0] < 1:
            raise ValueError(f"Path.q must be (K, dof) waypoints, got shape {q.shape}")
        dof = q.shape[1]
        lims = []
        for name in ("qd_max", "qdd_max"):
            x = np.broadcast_to(np.asarray(getattr(self, name), dtype=np.float64), (dof,)).copy()
            x.setflags(write=False)
            lims.append(x)
        q.setflags(write=False)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "qd_max", lims[0])
        object.__setattr__(self, "qdd_max", lims[1])

    @property
    def length(self) -> float:
        """Joint-space length Σ_k ‖q_{k+1} − q_k‖₂ [rad | m] (what the optimising planners minimise)."""
        return float(np.sum(np.linalg.norm(np.diff(self.q, axis=0), axis=1)))


class Trajectory(NamedTuple):
    """Samples of a time-parameterised path at a fixed step: t (S,) [s], q (S, dof) [rad | m],
    qd (S, dof) [rad/s | m/s], qdd (S, dof) [rad/s² | m/s²]."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


def _collision_model(scene, margin: float):
    """A copy of the scene model (scene.model is cached and shared: never write into it) whose
    mj_collision reports every kept pair closer than `margin` [m]: every geom margin = margin, gaps
    0, contacts on, and the BVH midphase off (it culls the geoms of a multi-geom body, e.g. the
    iiwa's link 7 and tool, by their boxes without the margin: with it on and a margin of 50 m,
    18 of the iiwa7's 39 pairs are missing)."""
    import mujoco

    m = copy.deepcopy(scene.model)
    m.geom_margin[:] = margin
    m.geom_gap[:] = 0.0
    if m.npair:
        m.pair_margin[:] = margin
        m.pair_gap[:] = 0.0
    m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
    return m


class _Checker:
    """The collision status of a scene in MuJoCo C: a private model copy whose geom margins are
    d_safe and a private MjData (see the module docstring)."""

    def __init__(self, scene, d_safe: float):
        import mujoco

        self._mujoco = mujoco
        self.d_safe = float(d_safe)
        self.m = _collision_model(scene, self.d_safe)
        self.d = mujoco.MjData(self.m)
        self.scene = scene
        self.allowed = _allowed_ids(scene, self.m)

    def valid(self, q) -> bool:
        """min over the scene's pairs of the signed distance at q > d_safe."""
        d = self.d
        d.qpos[:] = q
        self._mujoco.mj_kinematics(self.m, d)
        self._mujoco.mj_collision(self.m, d)
        return _contacts_clear(d, self.allowed, self.d_safe)

    def closest(self, q):
        """(minimum signed distance [m] over the pairs, capped at d_safe + 1 m, and that pair's names)."""
        pairs, names = _pairs(self.scene)
        return _closest(self.m, self.d, pairs, names, q, self.d_safe + _DISTMAX)


def _contacts_clear(d, allowed, d_safe) -> bool:
    """After mj_collision: every contact, less the `allowed` geom pairs, farther than d_safe."""
    n = d.ncon
    if n == 0:
        return True
    if not allowed:
        return bool(np.min(d.contact.dist[:n]) > d_safe)
    geoms = np.asarray(d.contact.geom[:n]).tolist()
    return all(dist > d_safe or tuple(sorted(g)) in allowed for g, dist in zip(geoms, d.contact.dist[:n]))


def _allowed_ids(scene, m):
    """Geom-id pairs of `scene.allow` (the contacts the task intends), sorted."""
    import mujoco

    gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
    return {tuple(sorted((gid(a), gid(b)))) for a, b in scene.allow}


@functools.lru_cache(maxsize=16)
def _pairs(scene):
    """The geom pairs (P, 2) that MuJoCo's filters keep (contype/conaffinity, parent–child,
    excludes) less `scene.allow`, and their names, from MuJoCo C: `mj_collision` with a margin of 50 m makes every
    such pair a contact. Equals `scene.pairs` (tested), without its MJX cost."""
    import mujoco

    m = _collision_model(scene, _PAIR_MARGIN)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    pairs = np.unique(np.sort(np.asarray(d.contact.geom[: d.ncon]), axis=1), axis=0).reshape(-1, 2)
    allowed = _allowed_ids(scene, m)
    pairs = np.array([p for p in pairs.tolist() if tuple(p) not in allowed], dtype=int).reshape(-1, 2)
    name = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"geom{g}"  # noqa: E731
    return pairs, [(name(a), name(b)) for a, b in pairs]


def collision_free(scene, q, d_safe: float = 0.0) -> np.ndarray:
    """Whether configurations q (…, dof) [rad | m] are valid states of `plan`: every pair of
    `scene.pairs` farther apart than d_safe [m] (MuJoCo C, see the module docstring); bool (…).
    Equals `kin.scene_distances(scene, q).min() > d_safe` (the box–box and box–plane pairs, which
    `scene_distances` resolves only in contact, are exact here)."""
    if not (math.isfinite(d_safe) and d_safe >= 0):
        raise ValueError(f"d_safe must be a finite distance ≥ 0 [m], got {d_safe}")
    q = np.asarray(q, dtype=np.float64)
    if q.ndim < 1 or q.shape[-1] != scene.system.dof:
        raise ValueError(f"the scene has {scene.system.dof} DoF: q must be (…, {scene.system.dof}), got {q.shape}")
    checker = _Checker(scene, d_safe)
    flat = q.reshape(-1, q.shape[-1])
    return np.array([checker.valid(x) for x in flat], dtype=bool).reshape(q.shape[:-1])


def _closest(m, d, pairs, names, q, distmax: float = _DISTMAX):
    import mujoco

    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    best, which = distmax, None
    for (a, b), name in zip(pairs, names):
        dist = mujoco.mj_geomDistance(m, d, int(a), int(b), distmax, None)
        if dist < best:
            best, which = dist, name
    return best, which


def _joint_names(system):
    return [f"{r.name}/{j}" for r in system.robots for j in r.joint_names]


def _check_configuration(what, q, system, lo, hi):
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (system.dof,):
        raise ValueError(
            f"{what}: the scene of {list(system.names)} has {system.dof} DoF, so q must have shape "
            f"({system.dof},), got {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{what}: q must be finite, got {q}")
    out = np.flatnonzero((q < lo) | (q > hi))
    if len(out):
        j = int(out[0])
        raise ValueError(
            f"{what}: joint {_joint_names(system)[j]} (q[{j}] = {q[j]:.6g}) lies outside the planning "
            f"box [{lo[j]:.6g}, {hi[j]:.6g}] (the joint limits; home ± π for an unbounded joint)"
        )
    return q


def plan(
    scene,
    q_start,
    q_goal,
    *,
    planner: str = "rrtconnect",
    time_limit: float = 2.0,
    resolution: float = 0.01,
    d_safe: float = 0.0,
    seed: int | None = None,
    simplify: bool = True,
) -> Path | None:
    """A collision-free joint-space path from q_start to q_goal (dof,) [rad | m] in a `kin.Scene`,
    or None when the planner finds none within `time_limit` [s] (the KSMG retry policy,
    `select.first_plannable`, then takes the next target).

    The configuration space is the box of the joint limits (`sampling.joint_box`: home ± π for an
    unbounded joint). Valid: every pair of `scene.pairs` is farther apart than d_safe ≥ 0 [m],
    checked in MuJoCo C, along each straight motion at states ≤ `resolution` [rad | m] apart
    (Euclidean). planner: "rrtconnect" | "prm" (first solution) | "bitstar" | "rrtstar" (refine the
    length Σ‖Δq‖₂ until time_limit) | "aitstar" (KSMG's choice, absent from OMPL's PyPI bindings:
    ValueError). seed: an int ≥ 0 makes the OMPL sampling reproducible (OMPL's seed generator gets
    seed + 1, as it rejects 0); None leaves OMPL's clock-based seeds. simplify: OMPL's
    `simplifyMax` (shortcuts and vertex reduction, keeps validity).

    Raises ValueError when start or goal is outside the box or not valid (naming which, the
    minimum distance and its pair).
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
    ob, og, ou = _ompl()
    cls = getattr(og, _OMPL_CLASS[planner], None)
    if cls is None:
        raise ValueError(
            f"planner {planner!r}: OMPL's Python bindings (ompl 2.0.1 on PyPI) have no "
            f"og.{_OMPL_CLASS[planner]}; use 'bitstar' (BIT*), the closest available informed "
            f"(batch, heuristically ordered, asymptotically optimal) planner"
        )
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"time_limit must be a positive finite number of seconds, got {time_limit}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive finite joint-space step [rad | m], got {resolution}")
    if not (math.isfinite(d_safe) and d_safe >= 0):
        raise ValueError(f"d_safe must be a finite distance ≥ 0 [m], got {d_safe}")
    if seed is not None and not (int(seed) == seed and 0 <= seed < 2**32 - 1):
        raise ValueError(f"seed must be None or an integer in [0, 2³² − 1), got {seed!r}")

    system = scene.system
    lo, hi = (np.asarray(x, dtype=np.float64) for x in joint_box(system))
    q_start = _check_configuration("start", q_start, system, lo, hi)
    q_goal = _check_configuration("goal", q_goal, system, lo, hi)
    checker = _Checker(scene, d_safe)
    for what, q in (("start", q_start), ("goal", q_goal)):
        if not checker.valid(q):
            dist, pair = checker.closest(q)
            raise ValueError(
                f"{what} configuration is not collision-free: minimum distance {dist:.4g} m "
                f"({pair[0]} – {pair[1]}) ≤ d_safe = {d_safe:g} m"
            )

    dof = system.dof
    level = ou.getLogLevel()
    try:
        if seed is not None:
            # Reseeding after OMPL made RNGs logs an error, but the generator is reseeded all the
            # same; every RNG made from here on (samplers, planner, simplifier) is reproducible.
            ou.setLogLevel(ou.LOG_NONE)
            ou.RNG.setSeed(int(seed) + 1)
        ou.setLogLevel(ou.LOG_WARN)
        space = ob.RealVectorStateSpace(dof)
        bounds = ob.RealVectorBounds(dof)
        for i in range(dof):
            bounds.setLow(i, float(lo[i]))
            bounds.setHigh(i, float(hi[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        qpos = checker.d.qpos
        m, d, mj, d_min = checker.m, checker.d, checker._mujoco, checker.d_safe

        allowed = checker.allowed

        def valid(state) -> bool:  # the hot loop: inlined `_Checker.valid`
            for i in range(dof):
                qpos[i] = state[i]
            mj.mj_kinematics(m, d)
            mj.mj_collision(m, d)
            return _contacts_clear(d, allowed, d_min)

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        # OMPL's resolution is a fraction of the space's maximum extent (the box's diagonal).
        si.setStateValidityCheckingResolution(min(1.0, resolution / space.getMaximumExtent()))
        start, goal = space.allocState(), space.allocState()
        for i in range(dof):
            start[i], goal[i] = float(q_start[i]), float(q_goal[i])
        ss.setStartAndGoalStates(start, goal)
        ss.setPlanner(cls(si))
        status = ss.solve(float(time_limit))
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not ss.haveExactSolutionPath():
            return None
        planning_time = float(ss.getLastPlanComputationTime())
        if simplify:
            ss.simplifySolution()
        states = ss.getSolutionPath().getStates()
        q = np.array([[s[i] for i in range(dof)] for s in states], dtype=np.float64)
    finally:
        ou.setLogLevel(level)
    return Path(q, system.limits("qd_max"), system.limits("qdd_max"), planner, planning_time)


def _limits(x, default, dof, name):
    x = np.broadcast_to(np.asarray(x, dtype=np.float64), (dof,))
    if np.any(np.isnan(x)) or np.any(x <= 0):
        raise ValueError(f"{name} must be positive (inf = none given), got {x}")
    return np.where(np.isfinite(x), x, default)


def time_parameterise(path, qd_max=None, qdd_max=None, dt: float = 0.01) -> Trajectory:
    """Time-parameterise a path (a `Path` or waypoints (K, dof)) that stops at every waypoint,
    sampled every dt [s].

    Segment k, Δ = q_{k+1} − q_k, is q(t) = q_k + s(t) Δ with a rest-to-rest trapezoidal profile
    s: [0, T_k] → [0, 1], so all joints start and stop together and stay on the straight segment
    (the motion OMPL checked). Joint i bounds ṡ by V = min_i v_i/|Δ_i| and s̈ by
    A = min_i a_i/|Δ_i|; the fastest profile accelerates at A to the peak speed min(V, √A),
    cruises, and brakes at A: T = 1/V + V/A (trapezoid, when V² ≤ A) or T = 2/√A (triangle).
    T_k is rounded up to a multiple of dt by slowing the profile in time, s(t · T/T_k), which
    scales ṡ by T/T_k ≤ 1 and s̈ by (T/T_k)² ≤ 1, so every waypoint is a sample, the samples are
    uniform and the last one is the goal.

    qd_max, qdd_max: (dof,) or scalars [rad/s | m/s], [rad/s² | m/s²]; by default the path's
    (the robots' limits) for a `Path`, none for waypoints; a joint whose limit is infinite gets
    DEFAULT_QD_MAX = 1 rad/s, DEFAULT_QDD_MAX = 2 rad/s².
    Returns Trajectory(t (S,), q (S, dof), qd, qdd); at a waypoint qd = 0 and qdd is the
    following segment's (the last sample: the braking of the last segment).
    """
    if isinstance(path, Path):
        q = path.q
        qd_max = path.qd_max if qd_max is None else qd_max
        qdd_max = path.qdd_max if qdd_max is None else qdd_max
    else:
        q = np.asarray(path, dtype=np.float64)
        if q.ndim != 2 or q.shape[0] < 1:
            raise ValueError(f"waypoints must be (K, dof), got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("waypoints must be finite")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite step [s], got {dt}")
    dof = q.shape[1]
    v = _limits(np.inf if qd_max is None else qd_max, DEFAULT_QD_MAX, dof, "qd_max")
    a = _limits(np.inf if qdd_max is None else qdd_max, DEFAULT_QDD_MAX, dof, "qdd_max")

    keep = np.concatenate([[True], np.any(np.diff(q, axis=0) != 0, axis=1)])  # drop repeated waypoints
    q = q[keep]
    if len(q) == 1:  # start = goal
        return Trajectory(np.zeros(1), q.copy(), np.zeros((1, dof)), np.zeros((1, dof)))
    delta = np.diff(q, axis=0)  # (K−1, dof)
    absd = np.abs(delta)
    with np.errstate(divide="ignore"):
        V = np.min(np.where(absd > 0, v / absd, np.inf), axis=1)  # (K−1,) [1/s]
        A = np.min(np.where(absd > 0, a / absd, np.inf), axis=1)  # [1/s²]
    peak = np.minimum(V, np.sqrt(A))  # ṡ at the end of acceleration
    T = 1.0 / peak + peak / A  # = 2/√A for the triangle (peak = √A)
    steps = np.maximum(1, np.ceil(T / dt - 1e-9)).astype(int)
    lam = T / (steps * dt)  # time scaling ≤ 1

    n = int(np.sum(steps))
    idx = np.arange(n + 1)
    bounds = np.concatenate([[0], np.cumsum(steps)])
    seg = np.clip(np.searchsorted(bounds, idx, side="right") - 1, 0, len(steps) - 1)
    t = idx * dt
    # profile time τ ∈ [0, T] of each sample in its segment
    tau = np.minimum((idx - bounds[seg]) * dt * lam[seg], T[seg])
    Ak, Pk, Tk = A[seg], peak[seg], T[seg]
    ta = Pk / Ak  # acceleration phase [s of τ]
    acc, dec = tau < ta, tau > Tk - ta
    cruise = 0.5 * Pk * ta + Pk * (tau - ta)
    s = np.where(acc, 0.5 * Ak * tau**2, np.where(dec, 1.0 - 0.5 * Ak * (Tk - tau) ** 2, cruise))
    sd = np.where(acc, Ak * tau, np.where(dec, Ak * (Tk - tau), Pk)) * lam[seg]
    sdd = np.where(acc, Ak, np.where(dec, -Ak, 0.0)) * lam[seg] ** 2
    s[-1] = 1.0
    sd[-1] = 0.0
    qs = (1.0 - s)[:, None] * q[seg] + s[:, None] * q[seg + 1]  # exact at s = 0 and s = 1
    qd = sd[:, None] * delta[seg]
    qdd = sdd[:, None] * delta[seg]
    return Trajectory(t, qs, qd, qdd)


def densify(q, resolution: float = 0.01) -> np.ndarray:
    """The straight segments between waypoints q (K, dof) sampled so that no joint moves more than
    `resolution` [rad | m] between two samples; (S, dof), the waypoints included."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] < 1:
        raise ValueError(f"waypoints must be (K, dof), got shape {q.shape}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive finite step [rad | m], got {resolution}")
    out = [q[:1]]
    for a, b in zip(q[:-1], q[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
        s = np.arange(1, n + 1)[:, None] / n
        out.append((1.0 - s) * a + s * b)
    return np.concatenate(out)


def check_path(scene, q, resolution: float = 0.01) -> float:
    """Minimum signed distance [m] over `scene.pairs` (MuJoCo C `mj_geomDistance`, exact for every
    pair type, reported up to 1 m) along the straight segments between the waypoints q (K, dof),
    sampled with `densify` at `resolution` [rad | m]. A path is collision-free with margin d_safe
    at that resolution iff the value is > d_safe."""
    import mujoco

    q = densify(q, resolution)
    if q.shape[1] != scene.system.dof:
        raise ValueError(f"the scene has {scene.system.dof} DoF, the path {q.shape[1]}")
    m = scene.model  # read only; the data is private
    d = mujoco.MjData(m)
    pairs, names = _pairs(scene)
    return float(min(_closest(m, d, pairs, names, x)[0] for x in q))
