"""The KSMG pipeline of thesis 5.2 for tasks from files (`jcbp run scene.toml task.task`).

For each task in order, from the configuration the previous one ended in:
1. **Approach** — unless the task's constraints already hold at t = 0: `search.Approach` solves the
   task at t = 0 from `starts` Gaussian starts (σ = 0.5 rad) around the current configuration,
   within the joint limits and with every collision pair of the scene ≥ d_safe apart (MuJoCo C;
   the scene's `allow` pairs excluded); the valid targets are ranked by joint distance; OMPL
   RRT-Connect plans a collision-free path to the first of the 10 best it can reach (the retry
   policy), time-parameterised at 80 % of the speed and 40 % of the acceleration limits and
   tracked at velocity level (K = 50).
2. **Process** — the task's levels under a top level holding the scene's collision distances ≥
   d_safe (MJX, `task.collision`) and every robot's joint position (K = 10, v̄ = q̇_max) and
   velocity limits; run until the Stop Condition first holds (it depends on time only, so its
   time is found before the rollout on the cycle grid); a task whose condition stays false for
   `max_duration` fails.
3. **Retreat** (optional, after the last task) — an OMPL path back to the start configuration.

`PipelineError` (a clear message; `jcbp run` exits with status 2) when no valid target or no path
exists, or the stop condition never holds.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin, search, sim, task
from ..cases._base import _numpy, limit_violation

TRACK_TOL = 1e-2  # [m | rad]: a process's task error stays below this at every cycle (it starts within EQ_TOL)
LIMIT_RTOL = 1e-6  # joint limits: position by this fraction of the range, velocity and acceleration of the limit
DIST_TOL = 1e-3  # [m]: a process keeps d_safe − DIST_TOL; approach and retreat keep a positive distance
APPROACH_K = 50.0
LIMIT_K = 10.0
EQ_TOL = 1e-3  # [m | rad]: the task holds at t = 0 (no approach needed); the process met the task
RETRIES = 4  # process failures tolerated, each followed by the next approach target
DIVERSE = 0.5  # [rad] max-norm: after a failure, targets this close to a failed one are skipped


class PipelineError(RuntimeError):
    """The pipeline cannot go on (no valid target, no path, stop condition never true)."""


@dataclass
class Phase:
    task: str
    label: str  # approach / process / retreat
    rollout: sim.Rollout
    log: object
    info: dict = field(default_factory=dict)
    distance: tuple | None = None  # (per-cycle minimum distance (S,) or None, {object: minimum}), from `distances`


def check_motion(loaded, ph, d_safe: float):
    """PipelineError with the first time and quantity that broke, over the whole logged phase:
    non-finite values, joint position / velocity / acceleration limits (every sample, the first
    included), the task error of a process (its equality rows ≤ TRACK_TOL), and the collision
    distances (a process keeps d_safe − DIST_TOL, approach and retreat stay apart)."""
    log, system = ph.log, loaded.system
    joints = [f"{r.name}/{j}" for r in system.robots for j in r.joint_names]
    lim = {k: np.concatenate([getattr(r, k) for r in system.robots]) for k in ("q_min", "q_max", "qd_max", "qdd_max")}
    rng = np.where(np.isfinite(lim["q_max"] - lim["q_min"]), lim["q_max"] - lim["q_min"], 1.0)
    what = f"task {ph.task} {ph.label}" if ph.label != "retreat" else "retreat"
    checks = [
        ("a non-finite value", ~np.isfinite(np.concatenate([log.q, log.qd, log.qdd, log.e], axis=1)), None),
        (
            "the position limit",
            (log.q < lim["q_min"] - LIMIT_RTOL * rng) | (log.q > lim["q_max"] + LIMIT_RTOL * rng),
            np.maximum(lim["q_min"] - log.q, log.q - lim["q_max"]) / rng,
        ),
        ("the velocity limit", np.abs(log.qd) > lim["qd_max"] * (1 + LIMIT_RTOL), np.abs(log.qd) / lim["qd_max"]),
        (
            "the acceleration limit",
            np.abs(log.qdd) > lim["qdd_max"] * (1 + LIMIT_RTOL),
            np.abs(log.qdd) / lim["qdd_max"],
        ),
    ]
    for name, bad, amount in checks:
        if bad.any():
            k, j = np.argwhere(bad)[0]
            if amount is None:
                raise PipelineError(f"{what}: {name} at t = {log.t[k]:.4g} s")
            how = f"beyond it by {amount[k, j]:.3g} of the range" if "position" in name else f"{amount[k, j]:.3g} × it"
            raise PipelineError(f"{what}: joint {joints[j]} exceeds {name} at t = {log.t[k]:.4g} s ({how})")
    if ph.label == "process":
        eq = _rows(ph, task.EQUALITY)
        if eq:
            idx = np.concatenate([np.arange(sl.start, sl.stop) for _, sl in eq])
            err = np.abs(log.e[:, idx]).max(axis=1)
            if (err > TRACK_TOL).any():
                k = int(np.argmax(err > TRACK_TOL))
                raise PipelineError(
                    f"{what}: the task error reached {err[k]:.3g} (> {TRACK_TOL:g}) at t = {log.t[k]:.4g} s"
                )
    per_cycle = ph.distance[0] if ph.distance is not None else None
    if per_cycle is not None:
        floor = d_safe - DIST_TOL if ph.label == "process" else 0.0
        if (per_cycle <= floor).any():
            k = int(np.argmax(per_cycle <= floor))
            raise PipelineError(
                f"{what}: a collision pair came {per_cycle[k] * 1e3:.3g} mm apart (≤ {floor * 1e3:.3g} mm) "
                f"at t = {log.t[k]:.4g} s"
            )


def holds_at(system, levels, q, t=0.0, tol=EQ_TOL):
    """Whether every constraint of `levels` holds at (q, t): equalities within tol, inequalities
    within their bounds (+ tol)."""
    cons = [c for lvl in levels for c in lvl]
    e = np.asarray(task.evaluate(system, cons, jnp.asarray(q), t))
    row = 0
    for c in cons:
        x = e[row : row + c.dim]
        row += c.dim
        if c.bound_on != "value":
            continue
        if c.kind == task.EQUALITY and np.max(np.abs(x)) > tol:
            return False
        if c.kind == task.INEQUALITY and (np.any(x < c.lower - tol) or np.any(x > c.upper + tol)):
            return False
    return True


def guard_level(scene: kin.Scene, d_safe: float):
    """The top level KSMG adds: collision distances ≥ d_safe, joint position and velocity limits.
    Returns (constraints, gains overrides)."""
    system = scene.system
    cons, gains = [], {}
    if len(scene.pairs[0]):
        cons.append(task.collision(scene, d_min=d_safe))
    for r in system.robots:
        lim = dataclasses.replace(task.joint_position_limits(system, r.name), name=f"position_limits_{r.name}")
        vel = dataclasses.replace(task.joint_velocity_limits(system, r.name), name=f"velocity_limits_{r.name}")
        cons += [lim, vel]
        gains[lim.name] = task.Gains(K=LIMIT_K, v_max=r.qd_max)
    return cons, gains


def process_rollout(loaded, tk) -> sim.Rollout:
    """The process phase's closed loop: the guard level over the task's levels (also what
    `jcbp view` evaluates for the task scales at a logged state)."""
    cfg = loaded.run
    guard, gains = guard_level(loaded.scene, float(cfg["d_safe"]))
    gains.update(tk.gains)
    return sim.Rollout(
        loaded.system,
        [guard] + tk.levels,
        T=float(cfg["cycle"]),
        method=cfg["method"],
        gains=task.Gains(K=float(cfg["K"])),
        overrides=gains,
    )


def _tracking_rollout(loaded, traj) -> sim.Rollout:
    """The approach/retreat closed loop: the planned, time-parameterised path tracked by eSNS."""
    return sim.Rollout(
        loaded.system,
        search.tracking_levels(loaded.system, traj),
        T=float(loaded.run["cycle"]),
        method=loaded.run["method"],
        gains=task.Gains(K=APPROACH_K),
    )


def check_gains(tk, cycle: float):
    """PipelineError for a task gain the Euler step cannot follow: K · T ≥ 2 makes e ← (1 − K T) e
    grow each cycle (the process would fail later with no word of why)."""
    for name, g in tk.gains.items():
        k = float(np.max(np.asarray(g.K, float)))
        if k * cycle >= 2.0:
            raise PipelineError(
                f"task {tk.name}: {name} has K = {k:g} 1/s; K · cycle = {k * cycle:g} ≥ 2 makes the "
                f"Euler step e ← (1 − K T) e diverge: K < {2.0 / cycle:g} 1/s at cycle = {cycle:g} s"
            )


def stop_time(tk, cycle: float, max_duration: float):
    """The first cycle time at which the task's Stop Condition holds, or PipelineError."""
    ts = np.arange(0.0, max_duration + cycle / 2, cycle)
    hit = np.asarray(jax.jit(jax.vmap(tk.stop))(jnp.asarray(ts)))
    if not hit.any():
        raise PipelineError(
            f"task {tk.name}: the Stop Condition does not hold within max_duration = {max_duration:g} s"
        )
    return float(ts[int(np.argmax(hit))])


def _rollout_phase(loaded, name, label, ro, q, steps, info=None):
    t0 = time.perf_counter()
    log, (qf, _, _) = ro(q, None, steps=steps)
    log = _numpy(log)
    info = dict(info or {})
    info["wall_s"] = round(time.perf_counter() - t0, 2)
    if not np.isfinite(log.q).all():
        raise PipelineError(
            f"task {name} {label}: the rollout produced a non-finite q at t = "
            f"{log.t[np.argmax(~np.isfinite(log.q).all(axis=1))]:.4g} s"
        )
    return Phase(name, label, ro, log, info, distances(loaded, log.q, per_cycle=True)), np.asarray(qf)


def _process_ok(ph, tol=EQ_TOL):
    """The process met its task: the equality rows of the task levels within tol over its last
    tenth (a task the guard level blocked is scaled towards 0 and drifts away)."""
    eq = _rows(ph, task.EQUALITY)
    if not eq:
        return True
    idx = np.concatenate([np.arange(sl.start, sl.stop) for _, sl in eq])
    tail = ph.log.e[-max(1, len(ph.log.e) // 10) :, idx]
    return bool(np.all(np.isfinite(tail)) and np.abs(tail).max() <= tol)


def run(loaded, tasks, *, short: bool = False, progress=None, seed: int = 0, retries: int = RETRIES):
    """Run the tasks on the loaded scene. short: at most 2 s of each process (CI). Returns the phases.
    KSMG's retry policy (thesis 5.2): a target OMPL cannot reach is skipped; a process that fails
    from a target (its equalities off by more than EQ_TOL at the end: the collision or limit rows
    blocked it) is run again from the next target, up to `retries` more times."""
    cfg = loaded.run
    system, scene = loaded.system, loaded.scene
    cycle, d_safe = float(cfg["cycle"]), float(cfg["d_safe"])
    q = np.asarray(loaded.q_start, float)
    phases = []
    note = progress or (lambda msg: None)
    for tk in tasks:
        check_gains(tk, cycle)
    for tk in tasks:
        t_stop = stop_time(tk, cycle, float(cfg["max_duration"]))
        duration = min(t_stop, 2.0) if short else t_stop
        process = process_rollout(loaded, tk)
        steps = max(1, int(round(duration / cycle)))
        if holds_at(system, tk.levels, q):
            note(f"{tk.name}: the constraints hold at t = 0, no approach; process {duration:g} s")
            ph, q = _rollout_phase(loaded, tk.name, "process", process, q, steps, dict(stop_time_s=t_stop))
            phases.append(ph)
            if not _process_ok(ph):
                raise PipelineError(
                    f"task {tk.name}: the process did not meet the task from where the previous "
                    f"task ended (|e| > {EQ_TOL:g} at the end)"
                )
            check_motion(loaded, ph, d_safe)
            continue
        note(f"{tk.name}: approach search ({cfg['starts']} starts)")
        cands, info = search.approach_targets(scene, tk.levels, q, n=int(cfg["starts"]), d_safe=d_safe, seed=seed)
        if not len(cands):
            raise PipelineError(
                f"task {tk.name}: no valid approach target among {cfg['starts']} starts "
                f"({info['converged']} converged, {info['valid']} valid: within the joint limits "
                f"and ≥ {d_safe:g} m from every collision); rejected: " + search.ksmg.rejection_summary(info)
            )
        note(f"{tk.name}: {len(cands)} distinct targets; planning (OMPL RRT-Connect)")
        ranks = np.arange(len(cands))  # the targets' ranks in the search's order (cands gets filtered)
        first, failed = 0, []
        while True:
            try:
                found = search.plan_to_first(scene, q, cands[first:], cycle, d_safe=min(d_safe, 0.005), seed=seed)
            except ValueError as err:  # the configuration the approach starts from is not collision-free
                raise PipelineError(
                    f"task {tk.name}: cannot plan the approach: {err}"
                    + (" (set q_start in the scene's [[robot]])" if not phases else "")
                ) from None
            if found is None:
                raise PipelineError(
                    f"task {tk.name}: no collision-free path to any of the "
                    f"{min(len(cands) - first, search.ksmg.CANDIDATES)} next approach targets"
                    + (f" (the process failed from targets {[int(ranks[f]) for f in failed]})" if failed else "")
                )
            k, traj, path = found
            k += first
            info.update(
                target_rank=int(ranks[k]),
                waypoints=len(path.q),
                path_s=round(float(traj.t[-1]), 3),
                path_min_distance=round(float(search.check_path(scene, path.q)), 4),
                process_failed_from=[int(ranks[f]) for f in failed],
            )
            ro = _tracking_rollout(loaded, traj)
            ap, q_target = _rollout_phase(
                loaded, tk.name, "approach", ro, q, int(round((float(traj.t[-1]) + 0.5) / cycle)), dict(info)
            )
            check_motion(loaded, ap, d_safe)
            note(f"{tk.name}: process {duration:g} s from target {ranks[k]} (stop condition at {t_stop:g} s)")
            ph, q_end = _rollout_phase(loaded, tk.name, "process", process, q_target, steps, dict(stop_time_s=t_stop))
            if _process_ok(ph):
                check_motion(loaded, ph, d_safe)
                phases += [ap, ph]
                q = q_end
                break
            failed.append(k)
            failed_ranks = [int(ranks[f]) for f in failed]
            info["process_failed_from"] = failed_ranks
            if len(failed) > retries or k + 1 >= len(cands):
                raise PipelineError(
                    f"task {tk.name}: the process failed from approach targets {failed_ranks} (the "
                    f"collision or joint-limit rows blocked the task; |e| > {EQ_TOL:g} at the end)"
                )
            # the next target that differs from every failed one (a near copy would fail the same way)
            rest = [
                j
                for j in range(k + 1, len(cands))
                if min(np.max(np.abs(cands[j] - cands[f])) for f in failed) > DIVERSE
            ]
            if not rest:
                raise PipelineError(
                    f"task {tk.name}: the process failed from approach targets {failed_ranks} and no "
                    f"other target differs from them by more than {DIVERSE:g} rad"
                )
            note(f"{tk.name}: the process failed from target {ranks[k]}; next: target {ranks[rest[0]]}")
            cands, ranks = np.concatenate([cands[: k + 1], cands[rest]]), np.concatenate([ranks[: k + 1], ranks[rest]])
            first = k + 1
    # 3. retreat
    if cfg["retreat"] and not np.allclose(q, loaded.q_start, atol=1e-3):
        note("retreat: planning back to the start configuration")
        try:
            found = search.plan_to_first(scene, q, np.asarray(loaded.q_start)[None], cycle, d_safe=0.0, seed=seed)
        except ValueError as err:
            note(f"retreat: not planned ({err})")
            found = None
        if found is None:
            note("retreat: no path found; the motion ends at the last task")
        else:
            _, traj, path = found
            ro = _tracking_rollout(loaded, traj)
            ph, q = _rollout_phase(
                loaded,
                "retreat",
                "retreat",
                ro,
                q,
                int(round((float(traj.t[-1]) + 0.5) / cycle)),
                dict(path_s=round(float(traj.t[-1]), 3)),
            )
            check_motion(loaded, ph, d_safe)
            phases.append(ph)
    return phases


def _rows(ph, kind):
    """Indices into the log's e of the task's (not the guard's) constraints of a kind."""
    out = []
    for lvl, name, sl in ph.rollout.rows:
        c = next(c for c in ph.rollout.constraints if c.name == name)
        if lvl >= 1 and c.kind == kind and c.bound_on == "value":
            out.append((c, sl))
    return out


def distances(loaded, q, per_cycle: bool = False):
    """(the minimum distance [m] over every collision pair of the scene, {object: the minimum
    between the robots and that object's geoms}) over the configurations q (S, dof), one MuJoCo C
    `mj_geomDistance` per pair and configuration (exact for boxes; `allow` pairs left out; reported
    up to 1 m); (None, {}) for a scene without pairs. per_cycle: the first item is the minimum
    at each configuration (S,) instead."""
    import mujoco

    from ..search import planning

    pairs, names = planning._pairs(loaded.scene)
    if not len(pairs):
        return None, {}
    m = loaded.scene.model
    d = mujoco.MjData(m)
    owner = [next((o for o, g in loaded.object_geoms.items() if (a in g) != (b in g)), None) for a, b in names]
    best = np.full(len(pairs), planning._DISTMAX)
    cycle = np.full(len(q), planning._DISTMAX)
    for k, x in enumerate(q):
        d.qpos[:] = x
        mujoco.mj_kinematics(m, d)
        for i, (a, b) in enumerate(pairs):
            dist = mujoco.mj_geomDistance(m, d, int(a), int(b), planning._DISTMAX, None)
            best[i] = min(best[i], dist)
            cycle[k] = min(cycle[k], dist)
    per_object = {}
    for o, dist in zip(owner, best):
        if o is not None:
            per_object[o] = round(float(min(dist, per_object.get(o, np.inf))), 5)
    return (cycle if per_cycle else round(float(best.min()), 5)), per_object


def summary(loaded, phases) -> dict:
    """Per phase: duration, constraint errors (final, max over the last half), inequality
    violations, joint limit violations, minimum distances at every logged cycle (MuJoCo C)."""
    out = []
    for ph in phases:
        log = ph.log
        if ph.distance is not None:  # computed once, by the run
            closest = None if ph.distance[0] is None else round(float(ph.distance[0].min()), 5)
            per_object = ph.distance[1]
        else:
            closest, per_object = distances(loaded, log.q)
        d = dict(
            task=ph.task,
            phase=ph.label,
            t0=float(log.t[0]),
            duration_s=float(log.t[-1] - log.t[0] + ph.rollout.T),
            **ph.info,
            limit_violation=limit_violation(loaded.system, log),
            min_distance_m=closest,
            min_distance_to=per_object,
            min_scale=[float(x) for x in log.scales.min(axis=0)],
        )
        if ph.label == "process":
            half = log.e[len(log.e) // 2 :]
            eq = _rows(ph, task.EQUALITY)
            if eq:
                idx = np.concatenate([np.arange(sl.start, sl.stop) for _, sl in eq])
                d.update(
                    e_eq_initial=float(np.abs(log.e[0, idx]).max()),
                    e_eq_final=float(np.abs(log.e[-1, idx]).max()),
                    e_eq_max_second_half=float(np.abs(half[:, idx]).max()),
                )
            iq = _rows(ph, task.INEQUALITY)
            if iq:
                v = max(
                    float(np.max(np.maximum(np.maximum(c.lower - half[:, sl], half[:, sl] - c.upper), 0.0)))
                    for c, sl in iq
                )
                d.update(e_iq_violation_max_second_half=v)
        out.append(d)
    return dict(scene=loaded.file, robots=list(loaded.system.names), phases=out)


def write_outputs(loaded, phases, out: Path, animate: bool = True) -> dict:
    """motion.csv and motion.npz (t, phase, q), figures per process phase, an animation
    (MuJoCo offscreen where OpenGL exists, else matplotlib) and summary.json. Returns the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .. import plot

    out.mkdir(parents=True, exist_ok=True)
    system = loaded.system
    ends = np.cumsum([ph.log.t[-1] + ph.rollout.T for ph in phases])  # each phase's clock starts at 0
    t = np.concatenate([ph.log.t + t0 for ph, t0 in zip(phases, np.concatenate([[0.0], ends[:-1]]))])
    q = np.concatenate([ph.log.q for ph in phases])
    qd = np.concatenate([ph.log.qd for ph in phases])
    which = np.concatenate([np.full(len(ph.log.t), i) for i, ph in enumerate(phases)])
    labels = [f"{ph.task}:{ph.label}" for ph in phases]
    cols = [f"{r.name}/{j}" for r in system.robots for j in r.joint_names]
    with open(out / "motion.csv", "w") as f:
        f.write("t,phase," + ",".join(cols) + "\n")
        for ti, w, qi in zip(t, which, q):
            f.write(f"{ti:.6f},{labels[w]}," + ",".join(f"{x:.9g}" for x in qi) + "\n")
    np.savez(out / "motion.npz", t=t, q=q, qd=qd, phase=which, labels=np.asarray(labels), joints=np.asarray(cols))
    figs = []
    for i, ph in enumerate(phases):
        if ph.label != "process":
            continue
        title = f"{ph.task} process: {ph.rollout.method}-eSNS, T = {ph.rollout.T * 1e3:g} ms"
        for name, fig in (
            ("joints", plot.joints_figure(system, ph.log, title)),
            ("task", plot.task_figure(ph.rollout, ph.log, title)),
        ):
            path = out / f"{ph.task}_{name}.png"
            fig.savefig(path, dpi=90)
            plt.close(fig)
            figs.append(str(path))
    rep = summary(loaded, phases)
    if animate:
        from types import SimpleNamespace

        whole = SimpleNamespace(t=t, q=q)
        try:
            m = loaded.scene.model  # closer than render's default 2.2 × extent: the cell fills the frame
            figs.append(
                str(
                    plot.render(
                        loaded.scene, q, out / "motion_mujoco.gif", frames=48, distance=1.3 * float(m.stat.extent)
                    )
                )
            )
            rep["animation"] = "motion_mujoco.gif (MuJoCo)"
        except RuntimeError as err:
            figs.append(str(plot.animate(system, whole, out / "motion.gif", frames=36, title=Path(loaded.file).stem)))
            rep["animation"] = f"motion.gif (matplotlib; no MuJoCo rendering: {err})"
    rep["outputs"] = ["motion.csv", "motion.npz", "summary.json"] + [Path(p).name for p in figs]
    (out / "summary.json").write_text(json.dumps(rep, indent=1))
    return rep
