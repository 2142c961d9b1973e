"""The three case studies of thesis 4.4.1 (Euler vs RK4 CLIK on the LBR iiwa 7), vmapped over γ, T, q0.

All use the thesis's law (4.58) with the geometric Jacobian (`Clik` law "geometric"); `_clik(...,
law="task")` is the J_c variant (4.51). What the thesis gives and what we chose (it is silent or
inconsistent with our model on these):

- Frame: the iiwa7 flange (our model puts it 0.126 m past A6, the data sheet value; the thesis's
  p0 z = 0.2290 m implies 0.111 m, so our p0 z is 0.2140 m; x = 0.5657 m and the orientation
  (0, 0, 1, 0) match).
- Case 1: the thesis prints q0 with six entries; we use its case-2 q0 [0, π/4, 0, −π/2, 0, π/4, 0],
  which gives the thesis's p0 x and orientation. p̄_d = p0 + (0.05, 0, 0) m with the thesis's
  quaternion (0.0049, 0, 0.9999, 0) (normalised), so e0 = (−0.05, 0, 0) m and ‖e_o0‖ ≈ 0.0049 as printed.
  T (not given; γ is a multiple of 1/T so the iteration counts do not depend on it) = 0.01 s;
  Stopping rule (not given): "converged" at the first k with ‖e_k‖₂ < TOL = 1e-6 over the six rows
  (metres and the quaternion error's vector part together), at most 500 iterations as in Fig. 4.24.
- Tab. 4.7: the thesis samples q0 "randomly" for each row's initial error without saying how;
  `tab4_7` draws 5 starts per row whose (‖e_p0‖, ‖e_o0‖) equal the row's (`matched_configurations`:
  seeded random error directions reached by IK, seed 47), γ = 1/T. `tab4_7_random` is the earlier
  q0 = case-1 q0 + σ_i N(0, I) (σ_i log-spaced 0.05…1.2 rad) and `tab4_7_spread` repeats that at
  fixed σ over a sweep of spreads.
- Case 2: circle in the x-z plane through p0 (its top point, moving towards +x, as the thesis's
  p_d(t)), radius 0.1 m and duration 5 s with the trapezoidal profile of `task.circle_path`
  (neither is given), orientation held at (0, 0, 1, 0) turned so that e_o0 = (0, −0.0050, 0), the
  thesis's printed initial error (its orientation panels start from it). γ = 1/T.
- Case 3: the thesis's q0 [0, 1.2879, 0, −0.6988, 0, −0.4160, 0] puts our flange z-axis horizontal
  (quaternion (0.7071, 0, 0.7071, 0)), not along (0, 0, 1, 0): we hold the orientation of q0 turned
  so that e_o0 = (0, −0.4816·10⁻⁴, 0), the thesis's printed initial error. The
  circle starts at p0 (its bottom point, towards +x, as printed) with the radius at which the
  wrist centre just reaches the shoulder-wrist distance of the stretched arm (0.8 m) at the
  quarter turn: the path runs through the elbow singularity (q4 = 0) tangentially (r ≈ 0.0500 m).
  5 s, T = 0.01 s as in the thesis.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin, task
from .clik import INTEGRATORS, Clik, PoseTarget, diverged, iterations_to_converge, stable_gamma_T

ROBOT, FRAME = "iiwa7", "flange"
POC = (ROBOT, FRAME)
Q0_CASE1 = np.array([0.0, np.pi / 4, 0.0, -np.pi / 2, 0.0, np.pi / 4, 0.0])
Q0_CASE2 = Q0_CASE1
Q0_CASE3 = np.array([0.0, 1.2879, 0.0, -0.6988, 0.0, -0.4160, 0.0])
DP_CASE1 = np.array([0.05, 0.0, 0.0])  # [m] p̄_d − p0
QUAT_D_CASE1 = np.array([0.0049, 0.0, 0.9999, 0.0]) / np.linalg.norm([0.0049, 0.0, 0.9999, 0.0])
QUAT_DOWN = np.array([0.0, 0.0, 1.0, 0.0])
T_CASE1 = 0.01  # [s]
TOL = 1e-6  # convergence: ‖e‖₂ < TOL
MAX_ITER = 500  # Fig. 4.24
R_CASE2, DURATION = 0.1, 5.0  # [m], [s]
T_CASE3 = 0.01
GAMMA_T_FIG424 = (0.1, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 1.9, 2.0, 2.25, 2.5, 2.7, 2.9)
T_FIG426 = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05)
GAMMA_T_FIG429 = (0.1, 0.5, 1.0, 1.5, 2.0, 2.5)


@functools.lru_cache(maxsize=1)
def system():
    return kin.System((kin.load(ROBOT),))


def pose0(q0):
    p, quat = kin.system_frame_pose(system(), jnp.asarray(q0, float), *POC)
    return np.asarray(p), np.asarray(quat)


def _pose_task(pos_d, quat_d):
    return PoseTarget(POC, pos_d, quat_d)


# Case 1 -----------------------------------------------------------------------------------
def case1_task():
    p0, _ = pose0(Q0_CASE1)
    pd = p0 + DP_CASE1
    return _pose_task(lambda t: jnp.asarray(pd), lambda t: jnp.asarray(QUAT_D_CASE1))


@functools.lru_cache(maxsize=None)
def _clik(case: str, integrator: str, duration: float = DURATION, law: str | None = None) -> Clik:
    """The case's CLIK; law None = the thesis's geometric law (4.58), "task" = the J_c variant (4.51)."""
    target = case1_task() if case == "case1" else {"case2": case2_task, "case3": case3_task}[case](duration)
    return Clik(system(), target, integrator=integrator, law=law)


def fig4_24(gamma_T=GAMMA_T_FIG424, T=T_CASE1, steps=MAX_ITER, tol=TOL, q0=Q0_CASE1) -> dict:
    """Case 1: ‖e_k‖ (and e_k, `_e`) and iterations to ‖e‖ < tol for each γ = γT/T, Euler and RK4 (−1:
    none within `steps`). Also the largest γT of the grid that converged, per integrator."""
    gT = np.asarray(gamma_T, float)
    out = dict(
        gamma_T=gT.tolist(),
        T=T,
        tol=tol,
        steps=steps,
        iterations={},
        e_norm={},
        _e={},
        diverged={},
        max_stable_gamma_T={},
        linear_stable_gamma_T={i: stable_gamma_T(i) for i in INTEGRATORS},
    )
    for integ in INTEGRATORS:
        log = _clik("case1", integ).batch(q0, gT / T, T, steps=steps)
        en = np.asarray(log.e_norm)
        it = iterations_to_converge(en, tol)
        out["iterations"][integ] = it.tolist()
        out["e_norm"][integ] = en
        out["_e"][integ] = np.asarray(log.e)
        out["diverged"][integ] = diverged(en).tolist()
        ok = gT[it >= 0]
        out["max_stable_gamma_T"][integ] = float(ok.max()) if ok.size else None
    out["e0"] = float(out["e_norm"]["euler"][0, 0])
    return out


def random_configurations(n, seed=0, q0=Q0_CASE1, scales=(0.05, 1.2)):
    """n configurations q0 + σ_i N(0, I), σ_i log-spaced in `scales`, redrawn until inside the joint
    limits (seeded)."""
    r = system().robots[0]
    rng = np.random.default_rng(seed)
    sig = np.geomspace(scales[0], scales[1], n)
    out = []
    for s in sig:
        while True:
            q = q0 + s * rng.normal(size=q0.shape)
            if np.all(q > r.q_min) and np.all(q < r.q_max):
                out.append(q)
                break
    return np.stack(out)


# Tab. 4.7's rows: (‖e_p0‖ [m], ‖e_o0‖ [-]) and the thesis's iterations (Euler, RK4) at γ = 1/T
TAB4_7_ROWS = (
    (0.100, 0.010, 19, 25),
    (0.164, 0.026, 19, 26),
    (0.190, 0.036, 20, 27),
    (0.332, 0.497, 24, 29),
    (0.578, 0.567, 25, 30),
    (0.689, 0.620, 30, 31),
    (0.722, 0.665, 31, 27),
    (0.728, 0.608, 25, 33),
    (0.744, 0.580, 28, 29),
)
SEED_TAB4_7 = 47
IK_ITERS, IK_TOL = 200, 1e-10  # the matched starts: damped Newton steps and ‖e − e*‖ accepted


@functools.lru_cache(maxsize=1)
def _start_ik():
    """Vmapped damped Newton IK: q with pose(q) = (p_t, quat_t), from q_seed (`IK_ITERS` steps)."""
    sys_ = system()

    def err(q, p_t, quat_t):
        p, quat = kin.system_frame_pose(sys_, q, *POC)
        return kin.pose_error(p, quat, p_t, quat_t)

    jac = jax.jacfwd(err)

    def solve(q, p_t, quat_t):
        def body(_, q):
            e, J = err(q, p_t, quat_t), jac(q, p_t, quat_t)
            return q - J.T @ jnp.linalg.solve(J @ J.T + 1e-8 * jnp.eye(6), e)

        q = jax.lax.fori_loop(0, IK_ITERS, body, q)
        return q, jnp.linalg.norm(err(q, p_t, quat_t))

    return jax.jit(jax.vmap(solve))


def matched_configurations(rows=TAB4_7_ROWS, per_row=5, seed=SEED_TAB4_7, chunk=64, max_rounds=16):
    """Starts q0 whose initial error towards case 1's goal (p̄_d, quat_d) has exactly each row's
    (‖e_p0‖, ‖e_o0‖): per row and candidate a seeded random direction u of e_p0, axis a and the angle
    θ = 2 arcsin ‖e_o0‖ of the goal-relative rotation, the pose (p̄_d + ‖e_p0‖ u, quat_d ⊗ (cos θ/2,
    sin θ/2 a)) reached by damped Newton IK from a seeded random q_seed = case-1 q0 + N(0, 0.5² I)
    (the redundancy: the arm's elbow). Candidates come in rounds of `chunk` per row; the first
    `per_row` whose IK meets the pose to `IK_TOL` inside the joint limits are kept (the seed's order).
    Returns (q0 (R, per_row, n), e0 (R, per_row, 6), candidates tried per row); raises if a row has
    fewer than `per_row` after `max_rounds`."""
    r = system().robots[0]
    rng = np.random.default_rng(seed)
    rows = np.asarray([row[:2] for row in rows], float)
    R = len(rows)
    pd = pose0(Q0_CASE1)[0] + DP_CASE1
    half = np.arcsin(rows[:, 1])[:, None, None]
    found, tried = [[] for _ in range(R)], np.zeros(R, int)
    for rnd in range(max_rounds):
        u = rng.normal(size=(R, chunk, 3))
        u /= np.linalg.norm(u, axis=-1, keepdims=True)
        a = rng.normal(size=(R, chunk, 3))
        a /= np.linalg.norm(a, axis=-1, keepdims=True)
        seeds = Q0_CASE1 + 0.5 * rng.normal(size=(R, chunk, 7))
        rel = np.concatenate([np.cos(half) * np.ones((R, chunk, 1)), np.sin(half) * a], axis=-1)
        quat_t = np.asarray(jax.vmap(lambda x: kin.quat_mul(jnp.asarray(QUAT_D_CASE1), x))(rel.reshape(-1, 4)))
        p_t = pd + rows[:, 0, None, None] * u
        q, res = _start_ik()(jnp.asarray(seeds.reshape(-1, 7)), jnp.asarray(p_t.reshape(-1, 3)), jnp.asarray(quat_t))
        q, res = np.asarray(q).reshape(R, chunk, 7), np.asarray(res).reshape(R, chunk)
        ok = (res < IK_TOL) & np.all((q > r.q_min) & (q < r.q_max), axis=-1)
        for i in range(R):
            for k in np.flatnonzero(ok[i]):
                if len(found[i]) < per_row:
                    found[i].append(q[i, k])
                    tried[i] = rnd * chunk + k + 1
            if len(found[i]) < per_row:
                tried[i] = (rnd + 1) * chunk
        if all(len(f) == per_row for f in found):
            break
    for i in range(R):
        if len(found[i]) < per_row:
            raise RuntimeError(f"row {i} {tuple(rows[i])}: {len(found[i])} IK starts of {tried[i]}, need {per_row}")
    q0 = np.stack([np.stack(f) for f in found])
    ev = jax.vmap(lambda x: task.evaluate(system(), _clik("case1", "euler").constraints, x, 0.0))
    e0 = np.asarray(ev(jnp.asarray(q0.reshape(-1, 7)))).reshape(R, per_row, 6)
    return q0, e0, tried


def tab4_7(per_row=5, seed=SEED_TAB4_7, T=T_CASE1, steps=MAX_ITER, tol=TOL, rows=TAB4_7_ROWS) -> dict:
    """Tab. 4.7 as the thesis sets it up: per row `per_row` starts matched to the row's initial errors
    (`matched_configurations`), γ = 1/T, iterations to ‖e‖ < tol within `steps` (−1: not within the
    cap) for Euler and RK4, beside the thesis's; the pattern: where RK4 needs fewer iterations."""
    q0, e0, tried = matched_configurations(rows, per_row, seed)
    R = len(rows)
    out = dict(T=T, gamma=1 / T, tol=tol, steps=steps, seed=seed, per_row=per_row, iterations={})
    out["thesis"] = dict(
        e_p0=[x[0] for x in rows], e_o0=[x[1] for x in rows], euler=[x[2] for x in rows], rk4=[x[3] for x in rows]
    )
    out["e_p0"] = np.linalg.norm(e0[..., :3], axis=-1).tolist()
    out["e_o0"] = np.linalg.norm(e0[..., 3:], axis=-1).tolist()
    out["q0"] = q0.tolist()
    out["candidates_tried"] = tried.tolist()
    for integ in INTEGRATORS:
        log = _clik("case1", integ).batch(q0.reshape(-1, 7), 1 / T, T, steps=steps)
        out["iterations"][integ] = iterations_to_converge(np.asarray(log.e_norm), tol).reshape(R, per_row).tolist()
    eu, rk = (np.asarray(out["iterations"][i]) for i in INTEGRATORS)
    both = (eu >= 0) & (rk >= 0)
    out["rk4_faster"] = (both & (rk < eu)).sum(axis=1).tolist()
    out["tie"] = (both & (rk == eu)).sum(axis=1).tolist()
    out["never"] = dict(euler=(eu < 0).sum(axis=1).tolist(), rk4=(rk < 0).sum(axis=1).tolist())
    return out


def tab4_7_random(n=9, seed=0, T=T_CASE1, steps=MAX_ITER, tol=TOL) -> dict:
    """The package's earlier Tab. 4.7: iterations from n random q0 (`random_configurations`, not
    matched to the thesis's errors) towards p̄_d at γ = 1/T, sorted by ‖e_p0‖."""
    qs = random_configurations(n, seed)
    rows = None
    out = dict(T=T, gamma=1 / T, tol=tol, iterations={})
    for integ in INTEGRATORS:
        log = _clik("case1", integ).batch(qs, 1 / T, T, steps=steps)
        e0 = np.asarray(log.e[:, 0])
        if rows is None:
            order = np.argsort(np.linalg.norm(e0[:, :3], axis=1))
            rows = order
            out["e_p0"] = np.linalg.norm(e0[order, :3], axis=1).tolist()
            out["e_o0"] = np.linalg.norm(e0[order, 3:], axis=1).tolist()
            out["q0"] = qs[order].tolist()
        out["iterations"][integ] = iterations_to_converge(np.asarray(log.e_norm), tol)[rows].tolist()
    return out


SPREADS = (0.05, 0.1, 0.2, 0.4, 0.7, 1.0, 1.4, 2.0)  # [rad] σ of the q0 perturbation


def tab4_7_spread(spreads=SPREADS, n=32, seed=0, T=T_CASE1, steps=MAX_ITER, tol=TOL) -> dict:
    """Tab. 4.7 over the q0 spread: for each σ, n starts q0 = case-1 q0 + σ N(0, I) (inside the joint
    limits), γ = 1/T; per σ the ‖e_p0‖, ‖e_o0‖ ranges, the iterations of both integrators and how
    often RK4 needs fewer (rk4_faster), as many (tie) or never converges (−1 within `steps`)."""
    out = dict(T=T, gamma=1 / T, tol=tol, steps=steps, n=n, spread={})
    for k, sig in enumerate(spreads):
        qs = random_configurations(n, seed + k, scales=(sig, sig))
        its, e0 = {}, None
        for integ in INTEGRATORS:
            log = _clik("case1", integ).batch(qs, 1 / T, T, steps=steps)
            e0 = np.asarray(log.e[:, 0]) if e0 is None else e0
            its[integ] = iterations_to_converge(np.asarray(log.e_norm), tol)
        eu, rk = its["euler"], its["rk4"]
        both = (eu >= 0) & (rk >= 0)
        ep, eo = np.linalg.norm(e0[:, :3], axis=1), np.linalg.norm(e0[:, 3:], axis=1)
        out["spread"][float(sig)] = dict(
            e_p0=ep.tolist(),
            e_o0=eo.tolist(),
            euler=eu.tolist(),
            rk4=rk.tolist(),
            rk4_faster=int((both & (rk < eu)).sum()),
            tie=int((both & (rk == eu)).sum()),
            euler_never=int((eu < 0).sum()),
            rk4_never=int((rk < 0).sum()),
            rk4_converges_euler_not=int(((rk >= 0) & (eu < 0)).sum()),
        )
    return out


# Case 2 -----------------------------------------------------------------------------------
def _circle(p_start, radius, top: bool, duration=DURATION):
    """Circle in the world x-z plane starting at p_start, its top (towards +x, Case 2) or bottom
    (towards +x, Case 3) point."""
    if top:
        return task.circle_path(
            p_start - np.array([0, 0, radius]), radius, duration, normal=(0.0, 1.0, 0.0), start_angle=np.pi
        )
    return task.circle_path(
        p_start + np.array([0, 0, radius]), radius, duration, normal=(0.0, -1.0, 0.0), start_angle=np.pi
    )


E_O0_CASE2 = np.array([0.0, -0.0050, 0.0])  # the thesis's printed e_o0 of case 2 (and case 3 below)
E_O0_CASE3 = np.array([0.0, -0.4816e-4, 0.0])


def offset_orientation(quat0, e_o0):
    """The held goal orientation whose error rows at quat0 are e_o0: (√(1 − ‖e_o0‖²), −e_o0) ⊗ quat0
    (world frame; `kin.pose_error`'s −e_o convention)."""
    e_o0 = np.asarray(e_o0, float)
    r = np.concatenate([[np.sqrt(1 - e_o0 @ e_o0)], -e_o0])
    return np.asarray(kin.quat_mul(jnp.asarray(r), jnp.asarray(quat0)))


def case2_task(duration=DURATION):
    p0, _ = pose0(Q0_CASE2)
    path = _circle(p0, R_CASE2, top=True, duration=duration)
    quat_d = offset_orientation(QUAT_DOWN, E_O0_CASE2)
    return _pose_task(lambda t: path(t)[0], lambda t: jnp.asarray(quat_d))


def fig4_26(Ts=T_FIG426, duration=DURATION) -> dict:
    """Case 2: Cartesian position / orientation error over the circle for each T at γ = 1/T, with
    and without feedforward; max and mean over the horizon per T. All T share one step count
    (the smallest T's); samples past the horizon are masked."""
    Ts = np.asarray(Ts, float)
    steps = int(np.ceil(duration / Ts.min())) + 1
    out = dict(T=Ts.tolist(), gamma_T=1.0, duration=duration, feedforward={}, no_feedforward={})
    ff = np.repeat([1.0, 0.0], len(Ts))
    TT = np.tile(Ts, 2)
    for integ in INTEGRATORS:
        log = _clik("case2", integ, duration).batch(Q0_CASE2, 1.0 / TT, TT, steps=steps, feedforward=ff)
        within = np.asarray(log.t) <= duration + 1e-9  # (B, S): samples inside the horizon
        e = np.asarray(log.e)
        ep = np.where(within, np.linalg.norm(e[..., :3], axis=-1), 0.0)
        eo = np.where(within, np.linalg.norm(e[..., 3:], axis=-1), 0.0)
        n = within.sum(axis=1)
        div = diverged(np.asarray(log.e_norm))
        for key, sl in (("feedforward", slice(0, len(Ts))), ("no_feedforward", slice(len(Ts), None))):
            out[key][integ] = dict(
                max_e_p=ep.max(axis=1)[sl].tolist(),
                mean_e_p=(ep.sum(axis=1) / n)[sl].tolist(),
                max_e_o=eo.max(axis=1)[sl].tolist(),
                mean_e_o=(eo.sum(axis=1) / n)[sl].tolist(),
                diverged=div[sl].tolist(),
            )
    return out


# Case 3 -----------------------------------------------------------------------------------
def singular_radius(q0=Q0_CASE3):
    """Radius of the Case-3 circle (bottom point at p(q0), in the x-z plane) whose wrist-centre
    circle touches the sphere of the stretched arm about the shoulder: ‖w0 + r ẑ − s‖ + r = L."""
    sys_ = system()
    r = sys_.robots[0]
    q = jnp.asarray(q0, float)
    s = np.asarray(kin.frame_pose(r, q, "link2")[0])
    w0 = np.asarray(kin.frame_pose(r, q, "link6")[0])
    z = jnp.zeros(r.dof)
    L = float(
        np.linalg.norm(np.asarray(kin.frame_pose(r, z, "link6")[0]) - np.asarray(kin.frame_pose(r, z, "link2")[0]))
    )
    a, b = w0[0] - s[0], w0[2] - s[2]
    return (L**2 - a**2 - b**2) / (2 * (b + L)), L


def case3_task(duration=DURATION):
    p0, quat0 = pose0(Q0_CASE3)
    radius, _ = singular_radius()
    path = _circle(p0, radius, top=False, duration=duration)
    quat_d = offset_orientation(quat0, E_O0_CASE3)
    return _pose_task(lambda t: path(t)[0], lambda t: jnp.asarray(quat_d))


E_FAIL = 0.02  # [m | -] Case 3: a run whose tracking error exceeds this has lost the path (unstable)


def fig4_29(gamma_T=GAMMA_T_FIG429, T=T_CASE3, duration=DURATION) -> dict:
    """Case 3 (Fig. 4.29-4.32): joint velocity smoothness and tracking through the singularity for
    each γ = γT/T, with and without feedforward. Smoothness: max_k ‖q̇_{k+1} − q̇_k‖ [rad/s] and the total
    variation Σ_k ‖q̇_{k+1} − q̇_k‖; peak ‖q̇‖. unstable: max ‖e‖ > E_FAIL (or diverged)."""
    gT = np.asarray(gamma_T, float)
    steps = int(round(duration / T))
    radius, L = singular_radius()
    out = dict(
        gamma_T=gT.tolist(),
        T=T,
        duration=duration,
        radius=radius,
        stretched_length=L,
        e_fail=E_FAIL,
        feedforward={},
        no_feedforward={},
    )
    ff = np.repeat([1.0, 0.0], len(gT))
    gg = np.tile(gT, 2) / T
    for integ in INTEGRATORS:
        log = _clik("case3", integ, duration).batch(Q0_CASE3, gg, T, steps=steps, feedforward=ff)
        qd = np.asarray(log.qd)
        dq = np.linalg.norm(np.diff(qd, axis=1), axis=-1)
        e = np.asarray(log.e)
        en = np.asarray(log.e_norm)
        div = diverged(en) | (en.max(axis=1) > E_FAIL)
        for key, sl in (("feedforward", slice(0, len(gT))), ("no_feedforward", slice(len(gT), None))):
            out[key][integ] = dict(
                max_dqd=dq.max(axis=1)[sl].tolist(),
                tv_qd=dq.sum(axis=1)[sl].tolist(),
                max_qd=np.linalg.norm(qd, axis=-1).max(axis=1)[sl].tolist(),
                max_e_p=np.linalg.norm(e[..., :3], axis=-1).max(axis=1)[sl].tolist(),
                max_e_o=np.linalg.norm(e[..., 3:], axis=-1).max(axis=1)[sl].tolist(),
                final_e=en[sl, -1].tolist(),
                unstable=div[sl].tolist(),
                min_abs_q4=float(np.abs(np.asarray(log.q)[sl, :, 3]).min()),
                _qd=qd[sl],
                _t=np.asarray(log.t)[0],
                _e_p=np.linalg.norm(e[sl, :, :3], axis=-1),
                _e_o=np.linalg.norm(e[sl, :, 3:], axis=-1),
            )
    return out


# Theorem 1 (4.4.2): sampled vs certified constants, a moving goal, two priority levels ------------------
R_T1 = 0.02  # [rad] region q* ± R_T1 (at ± 0.1 rad the certificate of σ* stays far from the samples within minutes)
T_T1 = 0.005  # [s]
A_TV, P_TV = 0.002, 2.0  # [m], [s]: the moving goal p_d(t) = p* + A sin(2πt/P) ŷ (orientation held)
GAMMA_T_T1 = (0.05, 0.1, 0.2, 0.35, 0.5, 0.7, 0.9, 1.2, 1.6, 2.2)


@functools.lru_cache(maxsize=1)
def q_star():
    """The case-1 goal configuration (J_c CLIK from case-1 q0 to ‖e‖ ≈ 0)."""
    return np.asarray(_clik("case1", "euler", law="task").run(Q0_CASE1, 100.0, 0.01, steps=40).q[-1])


def moving_target(amplitude=A_TV, period=P_TV):
    """Case-1 goal moving along world y: p* + A sin(2πt/P) ŷ, orientation held; returns (target,
    sup‖ṗ_d‖ = A 2π/P, sup max_i |p̈_d,i| = A (2π/P)²)."""
    p_star, quat = pose0(q_star())
    w = 2 * np.pi / period
    tg = _pose_task(
        lambda t: jnp.asarray(p_star) + amplitude * jnp.sin(w * t) * jnp.array([0.0, 1.0, 0.0]),
        lambda t: jnp.asarray(QUAT_D_CASE1),
    )
    return tg, amplitude * w, amplitude * w**2


def level_constraints(target):
    """The pose task split in two priority levels: position (3 rows) above orientation (3 rows)."""
    c = target.constraint()
    pos = task.Constraint(lambda poses, q, t: c.fn(poses, q, t)[:3], 3, c.pocs, name="position")
    ori = task.Constraint(lambda poses, q, t: c.fn(poses, q, t)[3:], 3, c.pocs, name="orientation")
    return [pos], [ori]


@functools.lru_cache(maxsize=1)
def certifier():
    """The float64 Taylor-model certifier of case 1's pose task (compiled once; the moving goal has
    the same f(q))."""
    from . import certify

    return certify.Certifier(system(), case1_task(), chunk=64)


@functools.lru_cache(maxsize=1)
def rigorous_certifier():
    """The interval-arithmetic certifier of case 1's pose task (`rigorous`): the study's constants."""
    from . import rigorous

    return rigorous.RigorousCertifier(system(), case1_task())


def theorem1_study(short=False, direction_seed=1) -> dict:
    """Theorem 1 on the iiwa pose task over Q = q* ± R_T1, T = T_T1, J_c law (4.62), rollouts from
    q* + s d (d a seeded unit direction, s up to R_T1 so q0 ∈ Q) over γT:

    - constant: case 1's goal; the admissible sets from the sampled and from the certified constants
      (`rigorous.RigorousCertifier`: interval enclosures; ω and sup |p̈_d| of the moving goal are its
      closed forms A 2π/P, A (2π/P)² rounded up in arb);
    - time_varying: the moving goal (ω = A 2π/P > 0) over Q × [0, steps T], certified constants;
    - levels: `PriorityClik` position over orientation, the two-level condition with the certified
      stacked constants (jcbp/analysis/README.md)."""
    from . import rigorous, theorem1
    from .clik import PriorityClik

    qs, T = q_star(), T_T1
    steps = 150 if short else 400
    gT = GAMMA_T_T1[::2] if short else GAMMA_T_T1
    scales = np.geomspace(1e-5, 0.9 * R_T1, 6 if short else 14)
    d = np.random.default_rng(direction_seed).normal(size=7)
    samples, cells = (4096, 256) if short else (65536, 3000)
    out = {}
    tg = case1_task()
    reg = theorem1.Region.around(qs, R_T1)
    cert = rigorous_certifier()  # every certified constant from outward-rounded interval enclosures
    cc = cert.constants(reg, tol=0.02, max_cells=cells)
    b = theorem1.Bounds(system(), tg)
    for name, const in (("sampled", None), ("certified", cc.constants)):
        r = theorem1.study(
            _clik("case1", "euler", law="task"),
            b,
            reg,
            qs,
            d,
            scales,
            gT,
            T,
            steps,
            samples=samples,
            refine_steps=10,
            constants=const,
        )
        out.setdefault("constant", {})[name] = r
    out["certificate"] = cc
    tv, _, _ = moving_target()
    speed, accel = rigorous.sinusoid_reference_bounds(A_TV, P_TV)  # the closed forms, rounded up in arb
    reg_tv = theorem1.Region.around(qs, R_T1, 0.0, steps * T)
    cc_tv = cert.constants(reg_tv, ref_speed=speed, ref_accel=accel, tol=0.02, max_cells=cells)
    out["time_varying"] = theorem1.study(
        Clik(system(), tv, law="task"),
        theorem1.Bounds(system(), tv),
        reg_tv,
        qs,
        d,
        scales,
        gT,
        T,
        steps,
        constants=cc_tv.constants,
        abs_tol=1e-4,
    )
    out["time_varying"]["reference"] = dict(amplitude=A_TV, period=P_TV, speed=speed, accel=accel)
    pc = PriorityClik(system(), level_constraints(tg))
    out["levels"] = theorem1.study_levels(
        pc, cc.constants, reg, qs, d, scales, gT, T, steps, combine=rigorous.priority_constants
    )
    return out
