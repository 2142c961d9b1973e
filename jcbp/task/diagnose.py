"""Conflict diagnosis of a task before any motion (thesis Ch. 6: "unintentional design of conflicting
geometric constraints … strategies could be developed to … promptly detect and inform the user").

`diagnose(system, levels, q_region | trajectory)` samples configurations (uniformly in a box, by
default the joint limits, at the given times) or takes the (t, q) pairs of a trajectory, and reports
findings of three severities, each naming its constraints (by `sources[name]`, e.g. "task.task:21",
or by name), the samples where it happens, and what to change (`Finding.fix`):

errors (`Diagnosis.failed`, `jcbp run --check` exits 1):

* unreachable — a constraint that alone is not met anywhere the search looks: from every sample of
  one sample time (the starts), a box-bounded Levenberg-Marquardt search of its residual over the
  box (the joint limits, or `q_region`) ends farther than `CONFLICT_TOL`. The closest residual found
  is quoted. The search is local: when it meets a constraint that proves the constraint reachable
  in the box; when it does not, that is evidence from N starts, not a proof (a small or oddly
  shaped reachable set can be missed), and the residual quoted is the smallest found, an upper
  bound of the true miss distance, not a lower one.
* contradiction — two constraints that cannot hold together: each alone is met by the same search
  from the sample (inequalities: the distance to their band), the pair is not. Two coincidences of
  one point with different targets, an inequality band the equality forces the value out of. Only
  pairs that share directions are tried (the others hold together locally); pairs with an
  unreachable member are not (that finding comes first).

warnings (printed, exit status 0):

* sacrificed — a constraint of level k whose directions the equality rows of levels 1..k−1 take,
  with P_{k−1} their null-space projector (4.25): an equality with rank(J_c P_{k−1}) < rank(J_c) is
  met at most partly; an inequality with a row r where r P_{k−1} = 0 cannot be enforced when that
  row becomes active (rows are enforced one at a time, so a multi-row band such as the joint limits
  below a task is not sacrificed as a whole). The higher constraints that take them are named.

information:

* redundant — two equalities of one level sharing directions (rank [J_a; J_b] < rank J_a + rank J_b)
  that the search meets together: consistent, one repeats (part of) the other. The solver copes.
* dependent — equality rows that are linearly dependent and whose consistency was not shown: a
  constraint whose own rows are (rank(J_c) < dim), or a pair sharing directions that the search
  could not try or did not meet together at enough samples.

A finding from samples is reported when it holds at ≥ `min_fraction` of the usable samples
(structural, not a singular configuration met by chance); unreachable is decided per sample time
(no start of that time meets it). Bounds on ė or ë (`bound_on` ≠ "value") are left out of the
reachability and contradiction tests: they say nothing about where e can be.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin
from .constraints import EQUALITY, linearise

UNREACHABLE, CONTRADICTION, SACRIFICED = "unreachable", "contradiction", "sacrificed"
REDUNDANT, DEPENDENT = "redundant", "dependent"
ERROR, WARNING, INFO = "error", "warning", "info"
SEVERITY = {UNREACHABLE: ERROR, CONTRADICTION: ERROR, SACRIFICED: WARNING, REDUNDANT: INFO, DEPENDENT: INFO}
RANK_TOL = 1e-7  # singular values of row-normalised Jacobians below this count as zero
MET_TOL = 1e-6  # [m | rad]: a search that ended within this meets the constraint(s)
CONFLICT_TOL = 1e-4  # [m | rad]: a search that ended farther than this does not
LM_DAMPING = (1e-3, 1e-12, 1e6)  # Levenberg-Marquardt λ: start, floor, ceiling (÷3 on success, ×10 on failure)
LM_STEP_MAX = 0.5  # [rad | m]: the search's step is clipped to this norm (large first steps diverge)
EXAMPLES = 2  # samples quoted per finding


@dataclass(frozen=True)
class Finding:
    """kind: UNREACHABLE / CONTRADICTION / SACRIFICED / REDUNDANT / DEPENDENT; level: 1-based level
    of the (lower-priority) constraint; constraints: labels (file:line or name); message: one
    sentence; fix: what to change (which bound, which priority level), one sentence; where: up to
    EXAMPLES (t, q) samples where it happens (unreachable: the closest configurations found);
    fraction: of the usable samples (unreachable: of the sample times)."""

    kind: str
    level: int
    constraints: tuple
    message: str
    where: tuple
    fraction: float
    fix: str = ""

    @property
    def severity(self) -> str:
        return SEVERITY[self.kind]

    def __str__(self):
        at = "; ".join(f"t = {t:.3g} s, q = [{', '.join(f'{x:.2f}' for x in q)}]" for t, q in self.where)
        scope = (
            f"at {self.fraction:.0%} of the sample times, closest at {at}"
            if self.kind == UNREACHABLE
            else f"at {self.fraction:.0%} of the samples, e.g. {at}"
        )
        return f"{self.kind} ({self.severity}): {self.message} ({scope}). Fix: {self.fix}"


@dataclass(frozen=True)
class Diagnosis:
    """findings: sorted errors first; samples: how many (t, q) samples were used. `bool(d)`: any
    finding at all; `d.failed`: any error (unreachable or contradiction), what `--check` fails on."""

    findings: tuple
    samples: int

    def __bool__(self):
        return bool(self.findings)

    @property
    def failed(self) -> bool:
        return any(f.severity == ERROR for f in self.findings)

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


def _box(system, q_region, finite=True):
    """(lower, upper) (n,): q_region, default the joint limits — with `default_region`'s span for a
    joint without limits where the box is sampled (finite=True); finite=False keeps ±inf (a search
    box may be unbounded, a sampling box not)."""
    if q_region is None:
        if finite:
            return default_region(system)
        return np.asarray(system.limits("q_min"), float), np.asarray(system.limits("q_max"), float)
    lo, hi = (np.asarray(x, float) for x in q_region)
    if lo.shape != (system.dof,) or hi.shape != (system.dof,) or np.any(lo > hi) or not np.all(np.isfinite(lo - hi)):
        raise ValueError(f"q_region must be two finite ({system.dof},) arrays with lower ≤ upper")
    return lo, hi


def _samples(system, q_region, trajectory, times, samples, seed):
    if trajectory is not None:
        ts, Q = (np.asarray(x, float) for x in trajectory)
        if Q.ndim != 2 or Q.shape[1] != system.dof or ts.shape != (Q.shape[0],):
            raise ValueError(f"trajectory must be (t (S,), q (S, {system.dof})), got {ts.shape} and {Q.shape}")
        return ts, Q
    lo, hi = _box(system, q_region)
    rng = np.random.default_rng(seed)
    times = np.atleast_1d(np.asarray(times, float))
    Q = lo + (hi - lo) * rng.uniform(size=(samples, system.dof))
    return times[np.arange(samples) % len(times)], Q


def _bounds(cons):
    lower = np.concatenate([np.zeros(c.dim) if c.kind == EQUALITY else c.lower for c in cons])
    upper = np.concatenate([np.zeros(c.dim) if c.kind == EQUALITY else c.upper for c in cons])
    return lower, upper


def _search(system, cons, iterations, lo, hi):
    """Box-bounded Levenberg-Marquardt on the masked rows' residual (equalities: e; inequalities:
    the distance to the band), from q at time t: a step on the joints that are not held at a bound
    by the gradient, clipped to the box, kept when it lowers the residual (then λ ÷ 3) and dropped
    otherwise (λ × 10), so the residual never rises and q never leaves [lo, hi]. Returns, per mask
    and sample, the final residual norm over the masked rows, e of every row at the end (m,) and
    the final q (n,)."""
    lower, upper = _bounds(cons)
    lam0, lam_min, lam_max = LM_DAMPING
    n = system.dof
    lo, hi = jnp.asarray(lo), jnp.asarray(hi)

    def signed(e):
        return e - jnp.clip(e, lower, upper)

    def run(q, t, mask):
        def lin(q):
            lin = linearise(system, cons, q, t)
            r = signed(lin.e)
            on = mask & (r != 0.0)
            return jnp.where(on, r, 0.0), jnp.where(on[:, None], lin.J_c, 0.0), lin.e

        def trial(q, r, J, lam):
            g = J.T @ r
            free = ~(((q <= lo) & (g > 0.0)) | ((q >= hi) & (g < 0.0)))
            Jf = jnp.where(free[None, :], J, 0.0)
            dq = -jnp.linalg.solve(Jf.T @ Jf + lam * jnp.eye(n), Jf.T @ r)
            dq = dq * jnp.minimum(1.0, LM_STEP_MAX / jnp.maximum(jnp.linalg.norm(dq), 1e-300))
            return jnp.clip(q + dq, lo, hi)

        def step(_, state):  # one linearisation per iteration: at the trial point, kept if better
            q, r, J, e, lam, qt = state
            rt, Jt, et = lin(qt)
            better = rt @ rt < r @ r
            q, r, J, e = (jnp.where(better, new, old) for new, old in ((qt, q), (rt, r), (Jt, J), (et, e)))
            lam = jnp.where(better, jnp.maximum(lam / 3.0, lam_min), jnp.minimum(lam * 10.0, lam_max))
            return q, r, J, e, lam, trial(q, r, J, lam)

        q = jnp.clip(q, lo, hi)
        r, J, e = lin(q)
        lam = jnp.asarray(lam0, q.dtype)
        q, r, _, e, _, _ = jax.lax.fori_loop(0, iterations, step, (q, r, J, e, lam, trial(q, r, J, lam)))
        return jnp.linalg.norm(r), e, q

    return jax.jit(jax.vmap(jax.vmap(run, in_axes=(0, 0, None)), in_axes=(None, None, 0)))


def _fmt(x):
    return "inf" if np.isposinf(x) else "-inf" if np.isneginf(x) else f"{x:.3g}"


def _band_fix(c, label, e):
    """What to change in inequality c so that its values e (dim,) fall in its band: "raise the upper
    bound (row) from U to ≥ e" per row outside it."""
    r = e - np.clip(e, c.lower, c.upper)
    parts = []
    for j in np.flatnonzero(np.abs(r) > MET_TOL):
        row = f" ({c.row_names[j]})" if c.row_names else (f" (row {j + 1})" if c.dim > 1 else "")
        if r[j] > 0:
            parts.append(f"raise the upper bound of {label}{row} from {_fmt(c.upper[j])} to ≥ {e[j]:.3g}")
        else:
            parts.append(f"lower the lower bound of {label}{row} from {_fmt(c.lower[j])} to ≤ {e[j]:.3g}")
    return ", ".join(parts)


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
    """Report unreachable, contradictory, sacrificed, redundant and dependent constraints of `levels`
    (highest priority first), each with what to change.

    q_region: (q_lower, q_upper) (n,) box to sample `samples` configurations in and to search within
    (default the joint limits, sampled over `default_region`: ±π rad or ±1 m for a joint without
    limits), paired with `times` in turn; or trajectory: (t (S,), q (S, n)) samples to use as they
    are (searched within the joint limits). The samples of one time are the starts of the
    reachability search at that time. sources: {constraint name: label} (a task file's file:line,
    `ksmg.Task.sources`).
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
    lo, hi = _box(system, None, finite=False) if trajectory is not None else _box(system, q_region)
    S = len(ts)
    offs = np.concatenate([[0], np.cumsum([c.dim for c in cons])])
    rows = [slice(a, b) for a, b in itertools.pairwise(offs)]

    lin = jax.jit(jax.vmap(lambda q, t: linearise(system, cons, q, t).J_c))
    J = np.asarray(lin(jnp.asarray(Q), jnp.asarray(ts)))  # (S, m, n)
    Jc = [J[:, sl] for sl in rows]
    rank_c = [_rank(x) for x in Jc]
    eq = [c.kind == EQUALITY for c in cons]
    value = [c.bound_on == "value" for c in cons]
    unit = [f" {c.unit}" if c.unit else "" for c in cons]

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

    # one search per constraint alone and per candidate pair, from every sample
    singles = [i for i in range(C) if value[i]]
    tested = [(a, b) for (a, b) in shared if value[a] and value[b]]
    resid = np.zeros((0, S))
    if singles:
        m = int(offs[-1])
        masks = np.zeros((len(singles) + len(tested), m), bool)
        for k, i in enumerate(singles):
            masks[k, rows[i]] = True
        for k, (a, b) in enumerate(tested):
            masks[len(singles) + k, rows[a]] = True
            masks[len(singles) + k, rows[b]] = True
        resid, e_end, q_end = (
            np.asarray(x)
            for x in _search(system, cons, iterations, lo, hi)(jnp.asarray(Q), jnp.asarray(ts), jnp.asarray(masks))
        )
    alone = {i: k for k, i in enumerate(singles)}
    pair = {ab: len(singles) + k for k, ab in enumerate(tested)}
    out = []

    # unreachable: at some sample time, no start meets the constraint alone
    uniq_t = np.unique(ts)
    unreachable = set()
    for i in singles:
        res_i = resid[alone[i]]
        best = [np.flatnonzero(ts == tt)[np.argmin(res_i[ts == tt])] for tt in uniq_t]
        bad = [s for s in best if res_i[s] > CONFLICT_TOL]
        if not bad:
            continue
        unreachable.add(i)
        worst = max(bad, key=lambda s: res_i[s])
        starts = int(np.min([np.sum(ts == tt) for tt in uniq_t]))
        when = "at t = " + ", ".join(f"{ts[s]:.3g}" for s in bad[:4]) + (" …" if len(bad) > 4 else "") + " s"
        box = "the joint box" if q_region is None or trajectory is not None else "q_region"
        worst_t = f" (at t = {ts[worst]:.3g} s, the worst of those times)" if len(bad) > 1 else ""
        msg = (
            f"{label[i]} (level {level_of[i] + 1}) is not reached within {box} {when}: from {starts} "
            f"start(s) each, a bounded search came no closer than {res_i[worst]:.3g}{unit[i]}{worst_t} "
            f"(the smallest residual found, a local search: not a proof that it cannot be reached)"
        )
        if eq[i]:
            fix = (
                f"move the target of {label[i]} by about {res_i[worst]:.3g}{unit[i]} towards what the robot "
                f"reaches (or the robot's base towards it), or widen the joint limits / q_region"
            )
        else:
            fix = _band_fix(cons[i], label[i], e_end[alone[i], worst, rows[i]]) + " (the closest values found)"
        out.append(
            Finding(
                UNREACHABLE,
                level_of[i] + 1,
                (label[i],),
                msg,
                tuple((float(ts[s]), tuple(float(x) for x in q_end[alone[i], s])) for s in bad[:EXAMPLES]),
                len(bad) / len(uniq_t),
                fix,
            )
        )

    # contradictions: each alone met from the sample, the pair not
    contradicted, together = {}, {}
    alone_met = {i: resid[alone[i]] < MET_TOL for i in singles}
    for (a, b), k in pair.items():
        if a in unreachable or b in unreachable:
            continue
        usable = alone_met[a] & alone_met[b]
        if not usable.any():
            continue
        hit = usable & (resid[k] > CONFLICT_TOL)
        if hit.sum() >= min_fraction * usable.sum():
            contradicted[(a, b)] = (hit, hit.sum() / usable.sum(), float(np.median(resid[k][hit])), usable)
        together[(a, b)] = (usable & (resid[k] < CONFLICT_TOL)).sum() / usable.sum()

    for (a, b), (hit, frac, gap, usable) in contradicted.items():
        lv = (level_of[a] + 1, level_of[b] + 1)
        kinds = " and ".join(("equality" if eq[i] else "inequality band") + f" {label[i]}" for i in (a, b))
        lvl_txt = f"level {lv[0]}" if lv[0] == lv[1] else f"levels {lv[0]} and {lv[1]}"
        fixes = []
        for keep, give in ((a, b), (b, a)):
            if eq[give]:
                continue
            # the band's values where `keep` alone was met: the bound it would need, the closest one found
            ee = e_end[alone[keep]][:, rows[give]]
            miss = np.linalg.norm(ee - np.clip(ee, cons[give].lower, cons[give].upper), axis=-1)
            s = np.flatnonzero(usable)[np.argmin(miss[usable])]
            if miss[s] > CONFLICT_TOL:
                fixes.append(_band_fix(cons[give], label[give], ee[s]) + f" (its value where {label[keep]} holds)")
        # the one to give way: the lower level's; in one level the band (an equality pair: the second)
        low = (a if not eq[a] and eq[b] else b) if lv[0] == lv[1] else (b if lv[1] > lv[0] else a)
        if lv[0] == lv[1]:
            fixes.append(
                f"or put {label[low]} on level {level_of[low] + 2} (priority={level_of[low] + 2}) so that it "
                f"gives way to {label[a if low == b else b]}"
            )
        else:
            fixes.append(
                f"or drop {label[low]}: while {label[a if low == b else b]} holds, level {level_of[low] + 1} "
                f"never meets it"
            )
        if eq[a] and eq[b]:
            fixes.insert(0, f"change {label[a]} or {label[b]} (a target, a primitive) so that they agree")
        out.append(
            Finding(
                CONTRADICTION,
                max(lv),
                (label[a], label[b]),
                f"{kinds} ({lvl_txt}) cannot hold together: each alone is met, together their "
                f"least-squares residual stays {gap:.3g} [m | rad]",
                where(hit),
                float(frac),
                "; ".join(fixes[:-1]) + " " + fixes[-1] if len(fixes) > 1 else fixes[0].removeprefix("or "),
            )
        )

    # dependent equality rows within a constraint
    for i in range(C):
        if eq[i]:
            hit = rank_c[i] < cons[i].dim
            if hit.mean() >= min_fraction:
                rk = int(np.median(rank_c[i]))
                out.append(
                    Finding(
                        DEPENDENT,
                        level_of[i] + 1,
                        (label[i],),
                        f"the {cons[i].dim} equality rows of {label[i]} (level {level_of[i] + 1}) have rank {rk}",
                        where(hit),
                        float(hit.mean()),
                        f"nothing needed (the solver compares with the task's own rank); {cons[i].dim - rk} of "
                        f"its rows repeat the others",
                    )
                )
    # equalities of one level sharing directions: redundant when met together, else dependent
    for (a, b), hit in shared.items():
        if not (eq[a] and eq[b] and level_of[a] == level_of[b]) or (a, b) in contradicted:
            continue
        if a in unreachable or b in unreachable or hit.mean() < min_fraction:
            continue
        lv = level_of[a] + 1
        if together.get((a, b), 0.0) >= min_fraction:
            out.append(
                Finding(
                    REDUNDANT,
                    lv,
                    (label[a], label[b]),
                    f"equalities {label[a]} and {label[b]} (level {lv}) constrain the same directions and "
                    f"are consistent: the search meets them together at {together[(a, b)]:.0%} of the "
                    f"samples where each alone is met",
                    where(hit),
                    float(hit.mean()),
                    f"nothing needed (the solver copes); drop {label[b]} if it was not meant to repeat (part of) {label[a]}",
                )
            )
        else:
            why = (
                "their consistency was not tested (no sample where each alone is met)"
                if (a, b) not in together
                else f"the search meets them together at only {together[(a, b)]:.0%} of the samples"
            )
            out.append(
                Finding(
                    DEPENDENT,
                    lv,
                    (label[a], label[b]),
                    f"equalities {label[a]} and {label[b]} (level {lv}) constrain the same directions "
                    f"(linearly dependent rows); {why}",
                    where(hit),
                    float(hit.mean()),
                    f"check that {label[a]} and {label[b]} agree; if they do, nothing needed",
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
            j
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
        names = ", ".join(label[j] for j in takers)
        top = min((level_of[j] for j in takers), default=0) + 1
        out.append(
            Finding(
                SACRIFICED,
                k + 1,
                (label[i],) + tuple(label[j] for j in takers),
                f"{what} under the equalities of levels 1..{k}" + (f" ({names})" if takers else ""),
                where(hit),
                float(hit.mean()),
                f"if {label[i]} must hold, put it on level {top} (priority={top})"
                + (f" with {names}, so that they are solved (and diagnosed) together," if takers else "")
                + " or drop the directions it shares with the levels above; if it may give way, nothing needed",
            )
        )
    order = {UNREACHABLE: 0, CONTRADICTION: 1, SACRIFICED: 2, REDUNDANT: 3, DEPENDENT: 4}
    return Diagnosis(tuple(sorted(out, key=lambda f: (order[f.kind], f.level))), S)
