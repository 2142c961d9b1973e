"""What every case shares: a Scenario (phases of closed-loop rollouts), running it, and the generic
numbers of `jcbp reproduce` (max_abs_e_final, min_scale, max_limit_violation, mean_iterations,
solve_us_median), and the comparison of two methods' closed loops (`timed_rollout`,
`trajectory_agreement`)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import numpy as np

from .. import esns, kin, sim, task


@dataclass
class Phase:
    """One closed-loop segment: `rollout` run for `duration` seconds (KSMG: approach, process, retreat)."""

    label: str
    rollout: sim.Rollout
    duration: float

    @property
    def steps(self) -> int:
        return max(1, int(round(self.duration / self.rollout.T)))


@dataclass
class Scenario:
    """A thesis case: the system, its phases, the start state, and the case's own numbers
    (`claims(result) → dict`). `assumptions` lists what the thesis leaves out and we chose."""

    key: str
    title: str
    system: kin.System
    phases: list
    q0: np.ndarray
    qd0: np.ndarray | None = None
    claims: Callable | None = None
    assumptions: tuple = ()
    extra: dict = field(default_factory=dict)


@dataclass
class Result:
    scenario: Scenario
    logs: list  # one sim.Log per phase, as NumPy arrays
    wall_s: list  # per phase, run after compilation
    compile_s: list
    us_per_cycle: list  # per phase: median over repeats of wall / cycles [µs]

    @property
    def log(self):
        """The process log (the last phase that is not a retreat)."""
        return self.process[1]

    @property
    def process(self):
        """(Phase, Log) of the process: the last phase that is not a retreat."""
        pairs = list(zip(self.scenario.phases, self.logs))
        return next((p for p in reversed(pairs) if p[0].label != "retreat"), pairs[-1])

    def phase(self, label):
        for ph, lg in zip(self.scenario.phases, self.logs):
            if ph.label == label:
                return ph, lg
        raise KeyError(label)


def variant(key: str, title: str, build_variant, *args, method: str = "fast"):
    """A stand-in case module (KEY, TITLE, build) for one variant of a module that builds several
    (`build_variant(*args, short=, method=)`), so `cases.get` treats every variant alike."""
    from types import SimpleNamespace

    return SimpleNamespace(
        KEY=key, TITLE=title, build=lambda short=False, method=method: build_variant(*args, short=short, method=method)
    )


def _numpy(log):
    return jax.tree_util.tree_map(np.asarray, log)


def run(scen: Scenario, repeats: int = 3, progress=None) -> Result:
    """Run the phases in order, each from the previous phase's final state; each phase's task clock
    starts at 0 (its log's t is shifted to the global time). Each compiled rollout is rerun
    `repeats` times for the per-cycle wall time (the median is reported)."""
    q, qd, t_global = np.asarray(scen.q0, float), None if scen.qd0 is None else np.asarray(scen.qd0, float), 0.0
    logs, walls, compiles, us = [], [], [], []
    for ph in scen.phases:
        t0 = time.perf_counter()
        out = ph.rollout(q, qd, steps=ph.steps)
        jax.block_until_ready(out)
        compiles.append(time.perf_counter() - t0)
        per = []
        for _ in range(max(1, repeats)):
            t1 = time.perf_counter()
            out = ph.rollout(q, qd, steps=ph.steps)
            jax.block_until_ready(out)
            per.append(time.perf_counter() - t1)
        walls.append(float(np.median(per)))
        us.append(1e6 * float(np.median(per)) / ph.steps)
        log, (qf, qdf, tf) = out
        log = _numpy(log)
        logs.append(dataclasses.replace(log, t=log.t + t_global))
        q, qd, t_global = np.asarray(qf), np.asarray(qdf), t_global + float(tf)
        if progress is not None:
            progress(ph)
    return Result(scen, logs, walls, compiles, us)


def limit_violation(system: kin.System, log) -> dict:
    """Largest joint limit violation over the log, normalised: position by the range q_max − q_min,
    velocity and acceleration by the limit (|q̇|/q̇_max − 1); 0 when every joint stays within."""
    lo = np.concatenate([r.q_min for r in system.robots])
    hi = np.concatenate([r.q_max for r in system.robots])
    vmax = np.concatenate([r.qd_max for r in system.robots])
    amax = np.concatenate([r.qdd_max for r in system.robots])
    rng = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    pos = np.maximum(np.maximum(log.q - hi, lo - log.q), 0.0) / rng
    pos = np.where(np.isfinite(pos), pos, 0.0)
    vel = np.maximum(np.abs(log.qd) / vmax - 1.0, 0.0)
    acc = np.maximum(np.abs(log.qdd[1:]) / amax - 1.0, 0.0) if len(log.qdd) > 1 else np.zeros(1)
    f = lambda a: float(np.max(np.where(np.isfinite(a), a, 0.0))) if a.size else 0.0  # noqa: E731
    return dict(position=f(pos), velocity=f(vel), acceleration=f(acc))


def equality_rows(rollout: sim.Rollout) -> np.ndarray:
    """Indices into Log.e of the equality constraints."""
    kinds = {c.name: c.kind for c in rollout.constraints}
    idx = [np.arange(sl.start, sl.stop) for _, name, sl in rollout.rows if kinds[name] == task.EQUALITY]
    return np.concatenate(idx) if idx else np.zeros(0, int)


def row_slice(rollout: sim.Rollout, name: str) -> slice:
    for _, n, sl in rollout.rows:
        if n == name:
            return sl
    raise KeyError(f"no constraint {name!r}; rows: {[n for _, n, _ in rollout.rows]}")


def report(res: Result) -> dict:
    """The generic numbers of `jcbp reproduce`, plus the case's own claims."""
    scen = res.scenario
    ph, log = res.process
    eq = equality_rows(ph.rollout)
    viol = [limit_violation(scen.system, lg) for lg in res.logs]
    out = dict(
        case=scen.key,
        title=scen.title,
        method=ph.rollout.method,
        control=ph.rollout.control,
        cycle_s=ph.rollout.T,
        duration_s=float(sum(p.duration for p in scen.phases)),
        max_abs_e_final=float(np.max(np.abs(log.e[-1, eq]))) if eq.size else 0.0,
        min_scale=[float(x) for x in log.scales.min(axis=0)],
        max_limit_violation={k: max(v[k] for v in viol) for k in viol[0]},
        mean_iterations=float(log.iterations.sum(axis=1).mean()),
        cycles_by_status={
            esns.STATUS_NAMES[c]: [int(x) for x in (log.status == c).sum(axis=0)]
            for c in sorted(esns.STATUS_NAMES)
            if (log.status == c).any()
        },
        solve_us_median=float(res.us_per_cycle[scen.phases.index(ph)]),
        compile_s=[round(c, 2) for c in res.compile_s],
        any_nan=bool(any(np.isnan(lg.q).any() for lg in res.logs)),
        assumptions=list(scen.assumptions),
    )
    if scen.claims is not None:
        out.update(scen.claims(res))
    return out


def trajectory_agreement(a, b) -> dict:
    """How far apart two closed loops of one case are, each run on its own trajectory from the same
    start: a, b are `sim.Log`s as NumPy arrays of the same length. Differences of the means (the
    mean scale per level, the largest over levels; the mean cost), the largest per-cycle |Δs|, |Δu|
    (in u's units, [rad/s] or [m/s] at velocity level) and |Δq| [rad] or [m], and the number of
    cycles where any level's status or saturation set differs."""
    return dict(
        max_abs_d_mean_scale=float(np.abs(a.scales.mean(axis=0) - b.scales.mean(axis=0)).max()),
        abs_d_mean_cost=float(abs(a.cost.mean() - b.cost.mean())),
        max_abs_d_scale=float(np.abs(a.scales - b.scales).max()),
        max_abs_du=float(np.abs(a.u - b.u).max()),
        max_abs_dq=float(np.abs(a.q - b.q).max()),
        cycles_status_differ=int((a.status != b.status).any(axis=1).sum()),
        cycles_saturation_set_differ=int((a.saturated != b.saturated).reshape(len(a.t), -1).any(axis=1).sum()),
    )


def timed_rollout(ro, q0, steps, qd0=None, t0=0.0):
    """(log as NumPy arrays, first call [s] incl. compilation, second call [s]) of `ro` from
    (q0, q̇0, t0)."""
    c0 = time.perf_counter()
    jax.block_until_ready(ro(q0, qd0, steps=steps, t0=t0))
    c1 = time.perf_counter()
    log, _ = ro(q0, qd0, steps=steps, t0=t0)
    jax.block_until_ready(log)
    c2 = time.perf_counter()
    return jax.tree_util.tree_map(np.asarray, log), c1 - c0, c2 - c1
