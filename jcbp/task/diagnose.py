"""Conflict diagnosis of a task before any motion (thesis Ch. 6: "unintentional design of conflicting
geometric constraints … strategies could be developed to … promptly detect and inform the user").

`diagnose(system, levels, q_region | trajectory)` samples configurations (uniformly in a box, by
default the joint limits, at the given times) or takes the (t, q) pairs of a trajectory, and reports
three kinds of finding, each naming its constraints (by `sources[name]`, e.g. "task.task:21", or by
name) and the samples where it happens:

* dependent — equality rows of one level that are linearly dependent: a constraint whose own rows
  are (rank(J_c) < dim), or two constraints sharing directions (rank [J_a; J_b] < rank J_a + rank J_b),
  when the pair can hold together (else it is a contradiction). The solver copes (its rank tests
  compare with the task's own rank), but the task says less than it seems to.
* contradiction — two constraints that cannot hold together: each alone is met by a damped
  Gauss-Newton projection from the sample (inequalities: the distance to their band), the pair is not.
  Two coincidences of one point with different targets, an inequality band the equality forces the
  value out of. Only pairs that share directions are tried (the others hold together locally).
* sacrificed — a constraint of level k whose directions the equality rows of levels 1..k−1 take,
  with P_{k−1} their null-space projector (4.25): an equality with rank(J_c P_{k−1}) < rank(J_c) is
  met at most partly; an inequality with a row r where r P_{k−1} = 0 cannot be enforced when that
  row becomes active (rows are enforced one at a time, so a multi-row band such as the joint limits
  below a task is not sacrificed as a whole). The higher constraints that take them are named.

A finding is reported when it holds at ≥ `min_fraction` of the usable samples (structural, not a
singular configuration met by chance). Bounds on ė or ë (`bound_on` ≠ "value") are left out of
the contradiction test: they say nothing about where e can be.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin
from .constraints import EQUALITY, linearise

DEPENDENT, CONTRADICTION, SACRIFICED = "dependent", "contradiction", "sacrificed"
RANK_TOL = 1e-7  # singular values of row-normalised Jacobians below this count as zero
MET_TOL = 1e-6  # [m | rad]: a projection ended within this meets the constraint(s)
CONFLICT_TOL = 1e-4  # [m | rad]: a pair's projection that ends farther than this does not
LM_DAMPING = 1e-6
LM_STEP_MAX = 0.5  # [rad | m]: the projection's step is clipped to this norm (large first steps diverge)
EXAMPLES = 2  # samples quoted per finding


@dataclass(frozen=True)
class Finding:
    """kind: DEPENDENT / CONTRADICTION / SACRIFICED; level: 1-based level of the (lower-priority)
    constraint; constraints: labels (file:line or name); message: one sentence; where: up to
    EXAMPLES (t, q) samples where it happens; fraction: of the usable samples."""

    kind: str
    level: int
    constraints: tuple
    message: str
    where: tuple
    fraction: float

    def __str__(self):
        at = "; ".join(f"t = {t:.3g} s, q = [{', '.join(f'{x:.2f}' for x in q)}]" for t, q in self.where)
        return f"{self.kind}: {self.message} (at {self.fraction:.0%} of the samples, e.g. {at})"


@dataclass(frozen=True)
class Diagnosis:
    findings: tuple
    samples: int

    def __bool__(self):
        return bool(self.findings)

    def kinds(self):
        return tuple(f.kind for f in self.findings)

    def report(self) -> str:
        if not self.findings:
            return f"no conflicts found ({self.samples} samples)"
        return "\n".join(str(f) for f in self.findings)


def _rank(X, tol=RANK_TOL, ref=None):
    """Numerical rank of X (..., r, n), rows normalised by `ref` (their norms before a projection; default
    their own): a row that a projector has annihilated is not blown up."""
    nrm = np.linalg.norm(X if ref is None else ref, axis=-1, keepdims=True)
    Xn = np.where(nrm > 0, X / np.where(nrm > 0, nrm, 1.0), 0.0)
    if Xn.shape[-2] == 0:
        return np.zeros(Xn.shape[:-2], int)
    return np.sum(np.linalg.svd(Xn, compute_uv=False) > tol, axis=-1)


def _nullspace(J):
    """P = I − J⁺J (…, n, n) for J (…, m, n), thresholded like `_rank`."""
    n = J.shape[-1]
    if J.shape[-2] == 0:
        return np.broadcast_to(np.eye(n), J.shape[:-2] + (n, n))
    nrm = np.linalg.norm(J, axis=-1, keepdims=True)
    Jn = np.where(nrm > 0, J / np.where(nrm > 0, nrm, 1.0), 0.0)
    _, S, Vt = np.linalg.svd(Jn, full_matrices=False)
    V = np.where((S > RANK_TOL)[..., None], Vt, 0.0)
    return np.eye(n) - np.swapaxes(V, -1, -2) @ V


UNLIMITED_SPAN = (np.pi, 1.0)  # [rad, m]: half-width sampled for a joint without position limits


def default_region(system):
    """The sampled box when no q_region is given: the joint limits, and for a joint without limits
    (continuous revolute, free slide) ±π rad (every angle of a revolute joint) or ±1 m about 0."""
    lo, hi = np.asarray(system.limits("q_min"), float), np.asarray(system.limits("q_max"), float)
    span = np.concatenate(
        [[UNLIMITED_SPAN[0] if t == kin.REVOLUTE else UNLIMITED_SPAN[1] for t in r.joint_type] for r in system.robots]
    )
    lo = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi - 2 * span, -span))
    hi = np.where(np.isfinite(hi), hi, lo + 2 * span)
    return lo, hi


def _samples(system, q_region, trajectory, times, samples, seed):
    if trajectory is not None:
        ts, Q = (np.asarray(x, float) for x in trajectory)
        if Q.ndim != 2 or Q.shape[1] != system.dof or ts.shape != (Q.shape[0],):
            raise ValueError(f"trajectory must be (t (S,), q (S, {system.dof})), got {ts.shape} and {Q.shape}")
        return ts, Q
    if q_region is None:
        lo, hi = default_region(system)
    else:
        lo, hi = (np.asarray(x, float) for x in q_region)
        if (
            lo.shape != (system.dof,)
            or hi.shape != (system.dof,)
            or np.any(lo > hi)
            or not np.all(np.isfinite(lo - hi))
        ):
            raise ValueError(f"q_region must be two finite ({system.dof},) arrays with lower ≤ upper")
    rng = np.random.default_rng(seed)
    times = np.atleast_1d(np.asarray(times, float))
    Q = lo + (hi - lo) * rng.uniform(size=(samples, system.dof))
    return times[np.arange(samples) % len(times)], Q


def _residual_fn(system, cons):
    """(q, t, mask) → (r, J): the residual of the masked rows (equalities: e; inequalities: the
    distance to the band) and its Jacobian."""
    lower = np.concatenate([np.zeros(c.dim) if c.kind == EQUALITY else c.lower for c in cons])
    upper = np.concatenate([np.zeros(c.dim) if c.kind == EQUALITY else c.upper for c in cons])

    def res(q, t, mask):
        lin = linearise(system, cons, q, t)
        r = lin.e - jnp.clip(lin.e, lower, upper)
        on = mask & (r != 0.0)
        return jnp.where(on, r, 0.0), jnp.where(on[:, None], lin.J_c, 0.0)

    return res


def _projector(system, cons, iterations):
    """Damped Gauss-Newton from q on the masked rows; returns the final residual norm."""
    res = _residual_fn(system, cons)
    n = system.dof

    def run(q, t, mask):
        def step(_, q):
            r, J = res(q, t, mask)
            dq = -jnp.linalg.solve(J.T @ J + LM_DAMPING * jnp.eye(n), J.T @ r)
            nrm = jnp.linalg.norm(dq)
            return q + dq * jnp.minimum(1.0, LM_STEP_MAX / jnp.maximum(nrm, 1e-300))

        qf = jax.lax.fori_loop(0, iterations, step, q)
        return jnp.linalg.norm(res(qf, t, mask)[0])

    return jax.jit(jax.vmap(jax.vmap(run, in_axes=(0, 0, None)), in_axes=(None, None, 0)))


def diagnose(
    system: kin.System,
    levels,
    q_region=None,
    trajectory=None,
    *,
    times=(0.0,),
    samples: int = 32,
    seed: int = 0,
    sources: dict | None = None,
    min_fraction: float = 0.75,
    iterations: int = 60,
) -> Diagnosis:
    """Report dependent, contradictory and sacrificed constraints of `levels` (highest priority first).

    q_region: (q_lower, q_upper) (n,) box to sample `samples` configurations in (default
    `default_region`: the joint limits, ±π rad or ±1 m for a joint without), paired with `times` in turn; or trajectory: (t (S,), q (S, n)) samples to use as they are.
    sources: {constraint name: label} (a task file's file:line, `ksmg.Task.sources`).
    """
    levels = [tuple(lvl) for lvl in levels]
    if not levels or not all(levels):
        raise ValueError("a task needs at least one level, and every level at least one constraint")
    if not 0.0 < min_fraction <= 1.0:
        raise ValueError(f"min_fraction must be in (0, 1], got {min_fraction}")
    cons = [c for lvl in levels for c in lvl]
    level_of = [k for k, lvl in enumerate(levels) for _ in lvl]
    sources = sources or {}
    label = [f"{c.name} ({sources[c.name]})" if c.name in sources else c.name for c in cons]
    ts, Q = _samples(system, q_region, trajectory, times, samples, seed)
    S = len(ts)
    offs = np.concatenate([[0], np.cumsum([c.dim for c in cons])])
    rows = [slice(a, b) for a, b in itertools.pairwise(offs)]

    lin = jax.jit(jax.vmap(lambda q, t: linearise(system, cons, q, t).J_c))
    J = np.asarray(lin(jnp.asarray(Q), jnp.asarray(ts)))  # (S, m, n)
    Jc = [J[:, sl] for sl in rows]
    rank_c = [_rank(x) for x in Jc]
    eq = [c.kind == EQUALITY for c in cons]

    def where(hit):
        idx = np.flatnonzero(hit)[:EXAMPLES]
        return tuple((float(ts[i]), tuple(float(x) for x in Q[i])) for i in idx)

    # pairs sharing directions at some sample: the candidates for dependence and contradiction
    C = len(cons)
    shared = {}
    for a in range(C):
        for b in range(a + 1, C):
            r_ab = _rank(np.concatenate([Jc[a], Jc[b]], axis=1))
            hit = r_ab < rank_c[a] + rank_c[b]
            if hit.any():
                shared[(a, b)] = hit

    # contradictions: each alone met, the pair not
    tested = [(a, b) for (a, b) in shared if all(cons[i].bound_on == "value" for i in (a, b))]
    contradicted = {}
    if tested:
        m = int(offs[-1])
        masks = [np.zeros(m, bool) for _ in range(C)] + [np.zeros(m, bool) for _ in tested]
        for i in range(C):
            masks[i][rows[i]] = True
        for k, (a, b) in enumerate(tested):
            masks[C + k][rows[a]] = True
            masks[C + k][rows[b]] = True
        resid = np.asarray(
            _projector(system, cons, iterations)(jnp.asarray(Q), jnp.asarray(ts), jnp.asarray(np.stack(masks)))
        )
        alone_met = resid[:C] < MET_TOL
        for k, (a, b) in enumerate(tested):
            usable = alone_met[a] & alone_met[b]
            hit = usable & (resid[C + k] > CONFLICT_TOL)
            if usable.any() and hit.sum() >= min_fraction * usable.sum():
                contradicted[(a, b)] = (hit, hit.sum() / usable.sum(), float(np.median(resid[C + k][hit])))

    out = []
    for (a, b), (hit, frac, gap) in contradicted.items():
        lv = (level_of[a] + 1, level_of[b] + 1)
        kinds = " and ".join(("equality" if eq[i] else "inequality band") + f" {label[i]}" for i in (a, b))
        lvl_txt = f"level {lv[0]}" if lv[0] == lv[1] else f"levels {lv[0]} and {lv[1]}"
        out.append(
            Finding(
                CONTRADICTION,
                max(lv),
                (label[a], label[b]),
                f"{kinds} ({lvl_txt}) cannot hold together: each alone is met, together their "
                f"least-squares residual stays {gap:.3g} [m | rad]",
                where(hit),
                float(frac),
            )
        )

    # dependent equality rows within a level
    for i in range(C):
        if eq[i]:
            hit = rank_c[i] < cons[i].dim
            if hit.mean() >= min_fraction:
                out.append(
                    Finding(
                        DEPENDENT,
                        level_of[i] + 1,
                        (label[i],),
                        f"the {cons[i].dim} equality rows of {label[i]} (level {level_of[i] + 1}) have "
                        f"rank {int(np.median(rank_c[i]))}",
                        where(hit),
                        float(hit.mean()),
                    )
                )
    for (a, b), hit in shared.items():
        if eq[a] and eq[b] and level_of[a] == level_of[b] and (a, b) not in contradicted and hit.mean() >= min_fraction:
            out.append(
                Finding(
                    DEPENDENT,
                    level_of[a] + 1,
                    (label[a], label[b]),
                    f"equalities {label[a]} and {label[b]} (level {level_of[a] + 1}) constrain the same "
                    f"directions (linearly dependent rows)",
                    where(hit),
                    float(hit.mean()),
                )
            )

    # sacrificed by the equality rows of the levels above
    for i in range(C):
        k = level_of[i]
        above = [j for j in range(C) if level_of[j] < k and eq[j]]
        if not above:
            continue
        P = _nullspace(np.concatenate([Jc[j] for j in above], axis=1))
        JP = Jc[i] @ P
        if eq[i]:  # the task's directions that survive the projection
            left = _rank(JP, ref=Jc[i])
            hit = left < rank_c[i]
        else:  # an inequality row is enforced alone when it becomes active: each row must survive
            nrm = np.linalg.norm(Jc[i], axis=-1)
            locked = (nrm > 0) & (np.linalg.norm(JP, axis=-1) <= RANK_TOL * nrm)
            hit = locked.any(axis=-1)
        if hit.mean() < min_fraction:
            continue
        takers = [
            label[j]
            for j in above
            if (min(i, j), max(i, j)) in shared and shared[(min(i, j), max(i, j))].mean() >= min_fraction
        ]
        if eq[i]:
            what = (
                f"equality {label[i]} (level {k + 1}) keeps {int(np.median(left[hit]))} of its "
                f"{int(np.median(rank_c[i][hit]))} directions"
            )
        else:
            what = (
                f"inequality {label[i]} (level {k + 1}) has {int(np.median(locked[hit].sum(-1)))} of its "
                f"{cons[i].dim} rows locked (not enforceable when active)"
            )
        out.append(
            Finding(
                SACRIFICED,
                k + 1,
                (label[i],) + tuple(takers),
                f"{what} under the equalities of levels 1..{k}" + (f" ({', '.join(takers)})" if takers else ""),
                where(hit),
                float(hit.mean()),
            )
        )
    order = {CONTRADICTION: 0, SACRIFICED: 1, DEPENDENT: 2}
    return Diagnosis(tuple(sorted(out, key=lambda f: (order[f.kind], f.level))), S)
