"""Command line: `jcbp demo` (the main job), `jcbp run scene.toml task.task`, `jcbp list`,
`jcbp view scene.toml [task] [--motion motion.npz]`, `jcbp view --ik ROBOT FRAME [--scene scene.toml]`, `jcbp reproduce <case>`, `jcbp zoo`, `jcbp --version`,
`jcbp search ik` (over every device, and every host that JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES /
JAX_PROCESS_ID join)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _fmt(x):
    return "∞" if not np.isfinite(x) else f"{x:.4g}"


def zoo_table(robots) -> str:
    """Markdown table: robot, DoF, joints with position, velocity, acceleration, torque limits."""
    lines = [
        "| robot | DoF | joint | q_min | q_max | qd_max | qdd_max | tau_max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in robots:
        for j, jn in enumerate(r.joint_names):
            head = (r.name, str(r.dof)) if j == 0 else ("", "")
            lines.append(
                f"| {head[0]} | {head[1]} | {jn} | {_fmt(r.q_min[j])} | {_fmt(r.q_max[j])} | "
                f"{_fmt(r.qd_max[j])} | {_fmt(r.qdd_max[j])} | {_fmt(r.tau_max[j])} |"
            )
    return "\n".join(lines)


def _joined(logs):
    """t and q of consecutive phase logs, end to end (what an animation needs)."""
    from types import SimpleNamespace

    return SimpleNamespace(t=np.concatenate([lg.t for lg in logs]), q=np.concatenate([lg.q for lg in logs]))


def _figures(res, out: Path, stem: str):
    """The thesis-style figures of a case run; returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import plot

    scen = res.scenario
    written = []
    for ph, log, us in zip(scen.phases, res.logs, res.us_per_cycle):
        tag = f"{stem}_{ph.label}" if len(scen.phases) > 1 else stem
        title = f"{scen.key} {ph.label}: {ph.rollout.control} level, {ph.rollout.method}"
        figs = [
            ("joints", plot.joints_figure(scen.system, log, title, acceleration=ph.rollout.control != "torque")),
            ("task", plot.task_figure(ph.rollout, log, title)),
            ("solver", plot.solver_figure(log, us, title)),
        ]
        for name, fig in figs:
            path = out / f"{tag}_{name}.png"
            fig.savefig(path, dpi=100)
            plt.close(fig)
            written.append(path)
    return written


def reproduce(key: str, out: Path, method: str | None = None, short: bool = False, quiet: bool = False) -> dict:
    """Run one thesis case, write its figures and `out/<case>.json`; returns the JSON's dict.
    method None: the case's default (the method the thesis used where it says)."""
    from . import cases

    mod = cases.get(key)
    out.mkdir(parents=True, exist_ok=True)
    scen = mod.build(short=short) if method is None else mod.build(short=short, method=method)
    res = cases.run(scen)
    rep = cases.report(res)
    rep["short"] = short
    stem = key.replace(".", "_")
    rep["figures"] = [str(p) for p in _figures(res, out, stem)]
    (out / f"{key}.json").write_text(json.dumps(rep, indent=1))
    if not quiet:
        print(json.dumps({k: v for k, v in rep.items() if k not in ("figures", "assumptions")}, indent=1))
        print(f"figures and {key}.json in {out}/")
    return rep


def approach_line(a: dict) -> str:
    return (
        f"  approach search: {a['starts']} Gaussian starts around home → {a['converged']} converged, {a['valid']} "
        f"valid, {a['distinct']} distinct, {a['seconds']:.1f} s incl. compile; target {a['distance']:.2f} rad from "
        f"home, {a['min_distance'] * 1e3:.0f} mm clearance; path: {a.get('planner')}"
        + (
            f", target #{a['target_rank']}, {a['waypoints']} waypoints, {a['path_s']:.2f} s, "
            f"{a['path_min_distance'] * 1e3:.0f} mm clearance"
            if "path_s" in a
            else ""
        )
    )


def demo(out: Path, short: bool = False, animate: bool = True) -> int:
    """The main job: multi-robot welding (3.4.2-B) end to end through the KSMG pipeline — approach,
    process, retreat — with figures, an animation (skipped with animate=False) and a one-screen
    summary that times each phase (the computation, the figures, the GIFs)."""
    import time

    from tqdm import tqdm

    from . import cases, kin
    from .cases import welding

    t_start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    print("jcbp demo: approach search (compiling the batched eSNS CLIK) …", flush=True)
    scen = welding.build(short=short, pipeline=True)
    bar = tqdm(total=len(scen.phases) + 2, desc="jcbp demo", unit="step")
    bar.set_postfix_str("approach: compiling")

    def done(ph):
        bar.update(1)
        bar.set_postfix_str(f"{ph.label} done")

    res = cases.run(scen, progress=done)
    t_solved = time.perf_counter()
    rep = cases.report(res)
    rep["approach_search"] = scen.extra["approach"]
    sys_ = scen.system
    seam = scen.extra["seam"]

    ph_proc, log_proc = res.phase("process")
    t_proc0 = float(log_proc.t[0])

    def points(log):
        """The torch tip, and the seam target P_d (on the moving table) while the process runs."""
        tip = np.stack([np.asarray(kin.system_frame_pose(sys_, q, welding.AGILUS, "tcp")[0]) for q in log.q])
        target = np.full_like(tip, np.nan)
        for i, (q, t) in enumerate(zip(log.q, log.t)):
            if t_proc0 <= t <= t_proc0 + ph_proc.duration:
                pos, quat = kin.system_frame_pose(sys_, q, welding.TABLE, "table_centre")
                local = np.asarray(seam(t - t_proc0)[0])
                target[i] = np.asarray(pos) + np.asarray(kin.quat_to_mat(quat)) @ local
        return {"torch tip": tip, "seam target": target}

    bar.set_postfix_str("figures")
    figs = _figures(res, out, "welding")
    t_figures = time.perf_counter()
    bar.update(1)
    rendered = "no GIFs (--no-animation)"
    if animate:
        bar.set_postfix_str("animation")
        from . import plot

        whole = _joined(res.logs)
        pts = points(whole)
        figs.append(plot.animate(sys_, whole, out / "welding.gif", points=pts, title="3.4.2-B welding"))
        try:  # MuJoCo offscreen rendering of the same motion, where an OpenGL backend (EGL, OSMesa, a display) exists
            figs.append(
                plot.render(
                    kin.Scene(sys_),
                    whole.q,
                    out / "welding_mujoco.gif",
                    points=pts,
                    frames=60,
                    azimuth=150.0,
                    elevation=-20.0,
                )
            )
            rendered = "welding.gif and welding_mujoco.gif (MuJoCo)"
        except RuntimeError as err:
            rendered = f"welding.gif; no MuJoCo rendering ({err})"
    bar.update(1)
    bar.close()
    t_end = time.perf_counter()
    rep["figures"] = [str(p) for p in figs]
    rep["wall_s"] = round(t_end - t_start, 1)
    rep["phase_wall_s"] = {
        "approach, process, retreat (compile + solve)": round(t_solved - t_start, 1),
        "figures": round(t_figures - t_solved, 1),
        "GIFs": round(t_end - t_figures, 1),
    }
    (out / "welding.json").write_text(json.dumps(rep, indent=1))
    lines = [
        "",
        f"jcbp demo — {welding.TITLE}",
        f"  system: {' + '.join(f'{r.name} ({r.dof} DoF)' for r in sys_.robots)}, cycle {welding.CYCLE * 1e3:g} ms, "
        f"{rep['control']} level, {rep['method']}-eSNS",
        "  phases: "
        + ", ".join(
            f"{ph.label} {ph.duration:g} s ({us:.0f} µs/cycle)" for ph, us in zip(scen.phases, res.us_per_cycle)
        ),
        approach_line(scen.extra["approach"]),
        f"  torch angle: {rep['angle_deg_initial']:.1f}° at the process start, ≥ 60° from t = {rep['t_angle_ok']:.2f} s "
        f"on, min {rep['angle_deg_min_after_ok']:.2f}° (the thesis case from a 35° start: `jcbp reproduce 3.4.2-B`)",
        f"  tip on target: max error after recovery {rep['max_tip_error_after_ok_m'] * 1e3:.3f} mm, "
        f"final |e| {rep['max_abs_e_final']:.2e}",
        f"  task scale min {min(rep['min_scale']):.3f}; joint limits exceeded by (normalised): "
        + ", ".join(f"{k} {v:.3g}" for k, v in rep["max_limit_violation"].items()),
        f"  solver iterations per cycle (mean, process): {rep['mean_iterations']:.2f}",
        f"  outputs in {out}/: welding.json, {len(figs)} figures incl. {rendered}",
        f"  wall time {rep['wall_s']} s: " + ", ".join(f"{k} {v} s" for k, v in rep["phase_wall_s"].items()),
    ]
    print("\n".join(lines))
    return 0


def run_files(
    scene_path: Path, task_path: Path, out: Path, short: bool = False, animate: bool = True, check: bool = False
) -> int:
    """`jcbp run`: exit status 0, or 2 with one clear line on stderr (bad file, no target, no path);
    check: the conflict diagnosis only, exit status 1 when it finds an error (an unreachable
    constraint or a contradiction; warnings and information are printed, exit status 0)."""
    import time

    from .ksmg import TaskFileError, load_tasks
    from .ksmg.pipeline import PipelineError, run, write_outputs
    from .ksmg.scenefile import SceneFileError, load_scene

    t0 = time.perf_counter()
    try:
        loaded = load_scene(scene_path)
        tasks = load_tasks(task_path, loaded.names, start_poses=loaded.start_poses)
    except (SceneFileError, TaskFileError) as err:
        print(f"jcbp run: {err}", file=sys.stderr)
        return 2
    for tk in tasks:
        print(
            f"task {tk.name}: "
            + "; ".join(f"level {k + 1}: " + ", ".join(c.name for c in lvl) for k, lvl in enumerate(tk.levels))
        )
    if check:
        from .ksmg.check import check_tasks

        found = False
        for name, diag in check_tasks(loaded, tasks).items():
            print(f"check {name}: " + diag.report().replace("\n", "\n  "))
            found = found or diag.failed
        return 1 if found else 0
    try:
        phases = run(loaded, tasks, short=short, progress=lambda msg: print("  " + msg, flush=True))
    except PipelineError as err:
        print(f"jcbp run: {err}", file=sys.stderr)
        return 2
    rep = write_outputs(loaded, phases, out, animate=animate)
    for ph in rep["phases"]:
        extra = ""
        if "e_eq_final" in ph:
            extra += f", final |e_eq| {ph['e_eq_final']:.2e}"
        if "e_iq_violation_max_second_half" in ph:
            extra += f", inequality violation {ph['e_iq_violation_max_second_half']:.2e}"
        md = ph["min_distance_m"]
        label = ph["phase"] if ph["task"] == ph["phase"] else f"{ph['task']} {ph['phase']}"
        print(
            f"  {label}: {ph['duration_s']:.2f} s{extra}, min distance "
            f"{'n/a' if md is None else f'{md * 1e3:.1f} mm'}, joint limits exceeded by "
            + ", ".join(f"{k} {v:.2g}" for k, v in ph["limit_violation"].items())
        )
    print(f"  outputs in {out}/: {', '.join(rep['outputs'])}; wall time {time.perf_counter() - t0:.1f} s")
    return 0


def search_ik(
    robot_name: str, targets: Path, out: Path, frame: str | None, devices: int | None, seed: int, **options
) -> int:
    """`jcbp search ik`: IK of every target row (x y z [m], then η εx εy εz unless position_only) of a
    .npy or whitespace/comma-separated text file, the problems split over the devices; process 0
    writes out (.npz: q, pos_error, rot_error, converged, iterations) and prints a summary."""
    import time

    import jax

    from . import kin, search

    try:
        rows = (
            np.load(targets)
            if targets.suffix == ".npy"
            else np.loadtxt(targets, delimiter="," if targets.suffix == ".csv" else None, ndmin=2)
        )
    except (OSError, ValueError) as err:
        print(f"jcbp search ik: cannot read {targets}: {err}", file=sys.stderr)
        return 2
    rows = np.atleast_2d(np.asarray(rows, float))
    width = 3 if options.get("position_only") else 7
    if rows.ndim != 2 or rows.shape[1] != width:
        print(
            f"jcbp search ik: {targets} must have {width} columns per target, got shape {rows.shape}", file=sys.stderr
        )
        return 2
    robot = kin.load(robot_name)
    frame = frame or ("flange" if "flange" in robot.frame_names else robot.frame_names[-1])
    devs = jax.devices() if devices is None else jax.devices()[:devices]
    t0 = time.perf_counter()
    try:
        res = search.solve_ik(
            robot, frame, rows[:, :3], None if width == 3 else rows[:, 3:], key=seed, devices=devs, **options
        )
    except (ValueError, KeyError) as err:
        print(f"jcbp search ik: {err}", file=sys.stderr)
        return 2
    res = jax.tree.map(np.asarray, res)
    wall = time.perf_counter() - t0
    if jax.process_index() == 0:
        np.savez(
            out,
            q=res.q,
            pos_error=res.pos_error,
            rot_error=res.rot_error,
            converged=res.converged,
            iterations=res.iterations,
        )
        print(
            f"{len(rows)} targets × {search.IKOptions(**options).starts} starts on {len(devs)} device(s), "
            f"{jax.process_count()} process(es): {int(res.converged.sum())} converged, max position error "
            f"{res.pos_error.max():.2e} m, {wall:.1f} s incl. compile → {out}"
        )
    return 0


def view_files(args) -> int:
    """`jcbp view`: serve until Ctrl-C; exit 2 with one line on stderr for a bad file."""
    import time

    from .ksmg import TaskFileError
    from .ksmg.scenefile import SceneFileError

    try:
        import viser  # noqa: F401
    except ImportError:
        print("jcbp view: needs viser (pip install 'jcbp[view]')", file=sys.stderr)
        return 2
    from .viewer import view, view_ik

    scene = args.scene_opt or args.scene
    if args.ik is None and scene is None:
        print("jcbp view: needs a scene file (or --ik ROBOT FRAME)", file=sys.stderr)
        return 2
    try:
        if args.ik is not None:
            if args.task is not None or args.motion is not None:
                raise ValueError("--ik takes no task file or motion (it solves for the target you drag)")
            print("jcbp view --ik: compiling the IK and the scene's distances (once) …", flush=True)
            v = view_ik(args.ik[0], args.ik[1], scene, host=args.host, port=args.port)
        else:
            v = view(scene, args.task, args.motion, host=args.host, port=args.port, targets=args.targets)
    except (SceneFileError, TaskFileError, ValueError, OSError, KeyError) as err:
        print(f"jcbp view: {err}", file=sys.stderr)
        return 2
    print(f"jcbp view: {v.url} (Ctrl-C ends)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        v.stop()
    return 0


def list_cases() -> str:
    """Every key `jcbp reproduce` takes: the thesis cases and the Sec. 4.4 analysis studies."""
    from . import cases
    from .analysis.reproduce import TITLES

    rows = ["| key | title |", "|---|---|"]
    rows += [f"| {k} | {cases.get(k).TITLE} |" for k in cases.KEYS]
    rows += [f"| {k} | {title} |" for k, title in TITLES.items()]
    return "\n".join(rows)


def version() -> str:
    """jcbp's version and the versions of what it runs on."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist

    from . import __version__

    def known(name):
        try:
            return dist(name)
        except PackageNotFoundError:
            return "not installed"

    return (
        f"jcbp {__version__} (jax {known('jax')}, jaxlib {known('jaxlib')}, mujoco {known('mujoco')}, python "
        f"{sys.version.split()[0]})"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="jcbp", description="JAX constraint-based robot programming")
    parser.add_argument("--version", action="version", version=version())
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_demo = sub.add_parser("demo", help="the main job: multi-robot welding end to end (approach, process, retreat)")
    p_demo.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder (default demo_out)")
    p_demo.add_argument("--short", action="store_true", help="short horizons (CI)")
    p_demo.add_argument("--no-animation", action="store_true", help="skip the two GIFs (minutes on a CPU)")
    p_run = sub.add_parser("run", help="a task file on a scene file: approach search, OMPL path, process, retreat")
    p_run.add_argument("scene", type=Path, help="scene file (TOML; schema in jcbp/ksmg/scenefile.py)")
    p_run.add_argument("task", type=Path, help="task file (KSMG layout, or .toml with [[task]] tables)")
    p_run.add_argument(
        "--out", type=Path, default=Path("run_out"), help="output folder: motion, figures, summary (default run_out)"
    )
    p_run.add_argument("--short", action="store_true", help="at most 2 s of each process (CI)")
    p_run.add_argument("--no-animation", action="store_true", help="skip the GIF")
    p_run.add_argument(
        "--check",
        action="store_true",
        help="load and compile the files, print the task and its conflict diagnosis "
        "(exit status 1 on an unreachable constraint or a contradiction); no motion",
    )
    p_view = sub.add_parser("view", help="the web viewer (viser): scene, task primitives, a motion on a time slider")
    p_view.add_argument("scene", type=Path, nargs="?", default=None, help="scene file (TOML)")
    p_view.add_argument(
        "task",
        type=Path,
        nargs="?",
        default=None,
        help="task file: its primitives, constraint values, task scales and approach targets",
    )
    p_view.add_argument("--motion", type=Path, default=None, help="motion.npz written by jcbp run")
    p_view.add_argument("--host", default="127.0.0.1")
    p_view.add_argument("--port", type=int, default=8080)
    p_view.add_argument("--targets", type=int, default=5, help="approach-search targets shown as ghosts (0: none)")
    p_view.add_argument(
        "--ik",
        nargs=2,
        metavar=("ROBOT", "FRAME"),
        default=None,
        help="a target gizmo on ROBOT's FRAME: drag it, the robot follows by collision-aware IK from its "
        "current state (ROBOT: a robot of the scene file, or a zoo name / URDF / MJCF alone)",
    )
    p_view.add_argument(
        "--scene", dest="scene_opt", type=Path, default=None, help="scene file (TOML), as the positional"
    )
    sub.add_parser("list", help="every key `reproduce` knows (thesis cases and Sec. 4.4 studies)")
    p_rep = sub.add_parser("reproduce", help="run a thesis case: figures (PNG) and <case>.json")
    p_rep.add_argument("case", help="a case key or an analysis key (jcbp list)")
    p_rep.add_argument("--out", type=Path, default=Path("reproduce_out"), help="output folder (default reproduce_out)")
    p_rep.add_argument(
        "--method",
        default=None,
        choices=("basic", "fast", "opt", "fast_opt"),
        help="eSNS method (default: the one the thesis used for the case)",
    )
    p_rep.add_argument("--short", action="store_true", help="short horizons (CI)")
    sub.add_parser("zoo", help="print the zoo's DoF and limits table")
    p_search = sub.add_parser(
        "search",
        help="batched searches over every device (several hosts: JAX_COORDINATOR_ADDRESS, "
        "JAX_NUM_PROCESSES, JAX_PROCESS_ID)",
    )
    p_ik = p_search.add_subparsers(dest="search", required=True).add_parser("ik", help="IK of many pose targets")
    p_ik.add_argument("robot", help="a zoo robot (jcbp zoo)")
    p_ik.add_argument("targets", type=Path, help=".npy / .csv / text: one target per row, x y z [m] η εx εy εz")
    p_ik.add_argument("--frame", default=None, help="robot frame (default: flange, else the last frame)")
    p_ik.add_argument("--out", type=Path, default=Path("ik.npz"), help="the answers as .npz (default ik.npz)")
    p_ik.add_argument("--devices", type=int, default=None, help="use the first N devices (default: all)")
    p_ik.add_argument("--starts", type=int, default=64)
    p_ik.add_argument("--keep", type=int, default=4)
    p_ik.add_argument("--iters", type=int, default=64)
    p_ik.add_argument("--position-only", action="store_true", help="targets are x y z only")
    p_ik.add_argument("--seed", type=int, default=0)
    p_phrc = sub.add_parser("phrc", help="Q-LMPVIC vs MBRLC on the simulated pHRC testbed (JSON + figures)")
    from .phrc import experiments as phrc_experiments

    phrc_experiments.add_arguments(p_phrc)
    args = parser.parse_args(argv)
    if args.cmd == "phrc":  # float32, like the controllers it reproduces
        return phrc_experiments.main(args)
    from ._shard import configure_distributed

    configure_distributed()  # before any JAX computation; nothing without the JAX_* variables
    import jax

    jax.config.update("jax_enable_x64", True)  # reproductions and the demo run in float64
    if args.cmd == "demo":
        return demo(args.out, short=args.short, animate=not args.no_animation)
    if args.cmd == "run":
        return run_files(
            args.scene, args.task, args.out, short=args.short, animate=not args.no_animation, check=args.check
        )
    if args.cmd == "view":
        return view_files(args)
    if args.cmd == "list":
        print(list_cases())
        return 0
    if args.cmd == "reproduce":
        from . import cases
        from .analysis import reproduce as analysis_reproduce

        if args.case in analysis_reproduce.KEYS:  # thesis Sec. 4.4 (jcbp.analysis)
            rep = analysis_reproduce.run(args.case, args.out, short=args.short)
            if "table" in rep:
                print(rep["table"])
            print(f"{args.case}: {rep['figure']} and {args.case}.json in {args.out}/")
            return 0

        if args.case not in cases.KEYS:
            print(f"unknown case {args.case!r}; known: {', '.join(cases.KEYS)}", file=sys.stderr)
            return 2
        reproduce(args.case, args.out, method=args.method, short=args.short)
        return 0
    if args.cmd == "search":
        return search_ik(
            args.robot,
            args.targets,
            args.out,
            args.frame,
            args.devices,
            args.seed,
            starts=args.starts,
            keep=args.keep,
            iters=args.iters,
            position_only=args.position_only,
        )
    if args.cmd == "zoo":
        from . import kin

        print(zoo_table([kin.load(n) for n in kin.ZOO]))
        return 0
    return 1


if __name__ == "__main__":
    sys.exit(main())
