"""Figures: a robot at a configuration (kinematic chain, geoms, named frames); the thesis-style rollout
plots (normalised joint position/velocity/acceleration with ±1 bands, task function components,
task scales per level, iterations and time per cycle); an animation of the robots and task geometry."""

from __future__ import annotations

import numpy as np

from . import kin


def _set_equal(ax, pts):
    lo, hi = pts.min(0), pts.max(0)
    c, r = (lo + hi) / 2, max((hi - lo).max() / 2, 0.2)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(max(c[2] - r, min(0.0, lo[2])), c[2] + r)


def _geom_segments(robot, q):
    """World end points and radius of every capsule/cylinder/sphere/box geom (MuJoCo C forward pass)."""
    import mujoco

    m = kin.compile_model(robot.mjcf_path)
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(q)
    mujoco.mj_kinematics(m, d)
    Rb, pb = np.asarray(kin.quat_to_mat(robot.base_quat)), np.asarray(robot.base_pos)  # the robot's placement
    out = []
    for g in range(m.ngeom):
        pos, R = pb + Rb @ d.geom_xpos[g], Rb @ d.geom_xmat[g].reshape(3, 3)
        size, t = m.geom_size[g], int(m.geom_type[g])
        rgba = m.geom_rgba[g]
        if t in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
            out.append((pos - R[:, 2] * size[1], pos + R[:, 2] * size[1], size[0], rgba))
        elif t == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            out.append((pos, pos, size[0], rgba))
        elif t == int(mujoco.mjtGeom.mjGEOM_BOX):
            k = int(np.argmax(size))
            out.append((pos - R[:, k] * size[k], pos + R[:, k] * size[k], float(np.sort(size)[1]), rgba))
    return out


def draw_robot(ax, robot, q, frame_scale: float = 0.08, label_frames: bool = True):
    """Draw robot at q on a 3-D axis: geoms as thick segments, body chain, named-site triads."""
    Rb, pb = kin.body_transforms(robot, q)
    Rb, pb = np.asarray(Rb), np.asarray(pb)
    pts = [pb]
    for a, b, r, rgba in _geom_segments(robot, q):
        ax.plot(*np.stack([a, b]).T, color=rgba[:3], alpha=0.45, linewidth=max(2.0, 120 * r), solid_capstyle="round")
        pts.append(np.stack([a, b]))
    for b, parent in enumerate(robot.body_parent):
        start = np.asarray(robot.base_pos) if parent < 0 else pb[parent]
        ax.plot(*np.stack([start, pb[b]]).T, color="k", linewidth=1.0)
    P, Q = kin.frame_poses(robot, q)
    for fi, name in enumerate(robot.frame_names):
        if name in robot.body_names:
            continue
        R = np.asarray(kin.quat_to_mat(Q[fi]))
        for k, c in enumerate("rgb"):
            ax.quiver(*P[fi], *(R[:, k] * frame_scale), color=c, linewidth=1.2)
        if label_frames:
            ax.text(*(np.asarray(P[fi]) + 0.02), name, fontsize=7)
    _set_equal(ax, np.concatenate(pts + [np.asarray(P)]))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def robot_figure(robot, q, title: str | None = None):
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    draw_robot(ax, robot, q)
    ax.set_title(title or f"{robot.name} ({robot.dof} DoF)")
    fig.tight_layout()
    return fig


# ---- rollout figures -------------------------------------------------------------------------


def _limits(system):
    cat = lambda f: np.concatenate([getattr(r, f) for r in system.robots])  # noqa: E731
    return cat("q_min"), cat("q_max"), cat("qd_max"), cat("qdd_max")


def normalised_joints(system, log):
    """(position, velocity, acceleration) (S, n) mapped so each allowed range is [−1, 1]."""
    lo, hi, vmax, amax = _limits(system)
    mid, half = (hi + lo) / 2, (hi - lo) / 2
    half = np.where(np.isfinite(half) & (half > 0), half, np.inf)
    pos = np.where(np.isfinite(half), (log.q - np.where(np.isfinite(mid), mid, 0.0)) / half, np.nan)
    return pos, log.qd / vmax, log.qdd / amax


def joints_figure(system, log, title="", acceleration=True):
    """Fig. 4.3 style: normalised joint position, velocity (and acceleration) with the ±1 band (the
    limits); one curve per joint, labelled `<robot>:<joint>` (the legend is made from the curves)."""
    import matplotlib.pyplot as plt

    parts = normalised_joints(system, log)
    names = [("position", "(q − q_mid) / half range"), ("velocity", "q̇ / q̇_max"), ("acceleration", "q̈ / q̈_max")][
        : 3 if acceleration else 2
    ]
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.2 * len(names) + 0.6), sharex=True, squeeze=False)
    labels = [f"{r.name}:{j}" for r in system.robots for j in r.joint_names]
    for ax, (name, what), y in zip(axes[:, 0], names, parts):
        ax.axhspan(-1, 1, color="0.92", zorder=0)
        for b in (-1, 1):
            ax.axhline(b, color="r", linewidth=0.8, linestyle="--")
        lines = [ax.plot(log.t, y[:, j], linewidth=0.9, label=label)[0] for j, label in enumerate(labels)]
        ax.set_title(f"joint {name} (±1 = the limits)", fontsize=8, loc="left")
        ax.set_ylabel(f"{what} [1]", fontsize=8)
        ax.set_ylim(-1.6, 1.6)
    axes[0, 0].legend(handles=lines, fontsize=6, ncol=min(len(labels), 6), loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


TOP_PAIRS = 5  # a constraint with more rows (collision pairs) shows the closest ones, the rest as a band
LIMIT_ROWS = (
    "joint_position_limits",
    "joint_velocity_limits",
    "joint_acceleration_limits",
    "position_limits_",
    "velocity_limits_",
)  # shown by joints_figure


def _rate_unit(unit: str, power: int) -> str:
    tail = "/s" if power == 1 else "/s²"
    if not unit:
        return f"1{tail}"
    if "(" in unit:
        return f"({unit}){tail}"
    return " | ".join(f"{u}{tail}" for u in unit.split(" | "))


def constraint_curves(constraint, e, T):
    """What a task panel plots for one constraint: (symbol, unit, values (S, dim)). Bounds on the
    value: e itself; bounds on ė or ë (`bound_on`): forward differences of e with the cycle time T
    (the last cycle NaN), which equal q̇ (q̈) exactly for joint rows at velocity level."""
    e = np.asarray(e, dtype=np.float64)
    if constraint.bound_on == "value":
        return "e", constraint.unit, e
    power = 1 if constraint.bound_on == "velocity" else 2
    y = e
    for _ in range(power):
        y = np.diff(y, axis=0, append=np.full((1, y.shape[1]), np.nan)) / T
    return ("ė" if power == 1 else "ë"), _rate_unit(constraint.unit, power), y


def row_labels(constraint) -> list:
    """The legend label of each row: its row name, or `<name>[i]` (the name alone for one row)."""
    if constraint.row_names:
        return list(constraint.row_names)
    return [constraint.name] if constraint.dim == 1 else [f"{constraint.name}[{i}]" for i in range(constraint.dim)]


def task_figure(rollout, log, title="", top=TOP_PAIRS):
    """One panel per constraint of the task (joint limits are in `joints_figure`): e(t), or ė / ë
    for bounds on the rate, in the constraint's unit, with its bounds dashed. Rows are labelled by
    `row_labels`; a constraint with more than `top` + 1 rows (collision pairs) shows the `top`
    rows that come closest to their lower bound and the others as a grey band (their min–max)."""
    import matplotlib.pyplot as plt

    # rows and constraints are in the same (task) order: pair them by position, not by name (two
    # constraints of one name, e.g. the joint targets of two phases or two robots, are two panels)
    pairs = [(r, c) for r, c in zip(rollout.rows, rollout.constraints) if not r[1].startswith(LIMIT_ROWS)]
    pairs = pairs or list(zip(rollout.rows, rollout.constraints))
    fig, axes = plt.subplots(len(pairs), 1, figsize=(8, 1.9 * len(pairs) + 0.6), sharex=True, squeeze=False)
    t = np.asarray(log.t)
    for ax, ((lvl, name, sl), c) in zip(axes[:, 0], pairs):
        sym, unit, y = constraint_curves(c, np.asarray(log.e)[:, sl], rollout.T)
        lower, upper = c.lower, c.upper
        if unit in ("rad", "rad/s", "rad/s²"):  # angles in degrees (the torch angle, revolute joint targets)
            y, unit = np.degrees(y), "deg" + unit[3:]
            lower, upper = (None if b is None else np.degrees(b) for b in (lower, upper))
        labels = row_labels(c)
        shown = np.arange(c.dim)
        band = None
        if c.dim > top + 1:
            slack = np.nanmin(y - (lower if c.kind != "equality" else 0.0), axis=0)
            shown = np.sort(np.argsort(slack)[:top])
            rest = np.setdiff1d(np.arange(c.dim), shown)
            what = "pairs" if c.row_names and " – " in c.row_names[0] else "rows"
            band = ax.fill_between(
                t,
                np.nanmin(y[:, rest], axis=1),
                np.nanmax(y[:, rest], axis=1),
                color="0.8",
                linewidth=0,
                label=f"{len(rest)} other {what}",
            )
        lines = [ax.plot(t, y[:, i], linewidth=1.0, label=labels[i])[0] for i in shown]
        if c.kind != "equality":
            for b in np.unique(np.concatenate([lower, upper])):
                if np.isfinite(b):
                    ax.axhline(b, color="r", linewidth=0.8, linestyle="--")
        robots = list(dict.fromkeys([*c.robots, *(r for r, _ in c.pocs)]))
        of = f" of {', '.join(robots)}" if robots else ""
        ax.set_title(
            f"level {lvl + 1}: {name}{of} ({c.kind}, {c.dim} row{'s' if c.dim > 1 else ''})", fontsize=8, loc="left"
        )
        finite = y[np.isfinite(y)]
        big = float(np.max(np.abs(finite))) if finite.size else 1.0
        if unit and 0 < big < 1e-2 or big >= 1e4:  # no "1e−5" multiplier over the title: engineering prefixes
            from matplotlib.ticker import EngFormatter

            ax.yaxis.set_major_formatter(EngFormatter(unit=unit.split(" | ")[0] if unit else "", places=1))
            ax.set_ylabel(sym, fontsize=8)
        else:
            ax.set_ylabel(f"{sym} [{unit}]" if unit else sym, fontsize=8)
        if c.dim > 1 or c.row_names:
            handles = lines + ([band] if band is not None else [])
            longest = max(len(h.get_label()) for h in handles)
            # as many columns as fit inside the axes (a legend wider than its panel covers the y ticks)
            ncol = max(1, min(len(handles), 4, 72 // max(longest + 4, 1)))
            ax.legend(handles=handles, fontsize=6, loc="upper right", ncol=ncol)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    for ax in axes[:, 0]:
        legend_above_data(ax)
    return fig


def legend_above_data(ax, margin=0.04):
    """Raise the top of the y range so that every data point lies below the legend (kept in the
    upper part, inside the axes): a legend never covers a curve, of this axes or of a twin
    (`twinx`) drawn in the same place."""
    leg = ax.get_legend()
    if leg is None:
        return
    fig = ax.figure
    fig.canvas.draw()
    (x0, y0), _ = ax.transAxes.inverted().transform(leg.get_window_extent())
    if y0 <= 0.2:
        return
    for a in _twins(ax):
        lo, hi = a.get_ylim()
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
            continue
        data_hi = max(
            [float(np.nanmax(ln.get_ydata())) for ln in a.get_lines() if np.size(ln.get_ydata())]
            + [float(np.nanmax(col.get_paths()[0].vertices[:, 1])) for col in a.collections if col.get_paths()],
            default=hi,
        )
        if (data_hi - lo) / (hi - lo) > y0 - margin:  # where the highest point sits, in axes fractions
            a.set_ylim(lo, lo + (data_hi - lo) / (y0 - margin))


def _twins(ax):
    """ax and the axes drawn in the same place (twinx / twiny)."""
    return [ax] + [a for a in ax.figure.axes if a is not ax and a.get_position().bounds == ax.get_position().bounds]


def solver_figure(log, us_per_cycle=None, title=""):
    """Task scales per level (Fig. 4.9/4.16) and iterations per cycle (Fig. 4.17)."""
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 4.6), sharex=True)
    for k in range(log.scales.shape[1]):
        a.plot(log.t, log.scales[:, k], label=f"level {k + 1}")
    a.set_ylim(-0.05, 1.05)
    a.set_ylabel("task scale s_k")
    a.legend(fontsize=7)
    b.plot(log.t, log.iterations.sum(axis=1), color="k", linewidth=0.8)
    b.set_ylabel("iterations / cycle")
    b.set_xlabel("t [s]")
    if us_per_cycle is not None:
        b.set_title(f"{us_per_cycle:.1f} µs per cycle (median, problem build + solve + step, this machine)", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _draw_system(ax, system, q, alpha=0.5):
    pts = []
    for r, qr in zip(system.robots, system.split(q)):
        for a, b, rad, rgba in _geom_segments(r, qr):
            ax.plot(
                *np.stack([a, b]).T, color=rgba[:3], alpha=alpha, linewidth=max(2.0, 120 * rad), solid_capstyle="round"
            )
            pts.append(np.stack([a, b]))
    return np.concatenate(pts) if pts else np.zeros((1, 3))


def animate(system, log, path, points=None, frames=60, title="", fps=12):
    """GIF of the robots along the log (matplotlib 3-D). points: {label: (S, 3) array} drawn as
    moving markers with their trail (targets, tool tips). Returns the path written."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    idx = np.unique(np.linspace(0, len(log.t) - 1, frames).astype(int))
    fig = plt.figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    all_pts = np.concatenate([_draw_system(ax, system, log.q[i]) for i in idx[:: max(1, len(idx) // 4)]])
    points = points or {}

    def draw(i):
        ax.cla()
        _draw_system(ax, system, log.q[i])
        for (label, P), c in zip(points.items(), "mgyk"):
            ax.plot(*P[: i + 1].T, color=c, linewidth=1.0)  # NaN rows (point not defined then) are gaps
            if np.all(np.isfinite(P[i])):
                ax.scatter(*P[i], color=c, s=18, label=label)
        _set_equal(ax, all_pts)
        ax.set_title(f"{title}  t = {log.t[i]:.2f} s", fontsize=9)
        if points:
            ax.legend(fontsize=7, loc="upper left")
        return []

    anim = FuncAnimation(fig, draw, frames=list(idx), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path


def render(
    scene,
    q,
    path=None,
    points=None,
    t=None,
    frames=60,
    fps=12,
    size=(480, 360),
    azimuth=135.0,
    elevation=-25.0,
    distance=None,
    lookat=None,
    marker=0.012,
):
    """MuJoCo offscreen rendering of a `kin.Scene` (robots, tools, obstacles) along joint
    trajectories q (S, dof) (or one configuration (dof,)): GIF at `path` when given, else the RGB
    frames (F, H, W, 3). points: {label: (S, 3)} task geometry drawn as spheres with their trail
    (NaN rows are skipped), spheres of radius `marker` [m]. A floor is drawn at z = 0 (unless the
    scene has a plane obstacle), under a sky gradient and two lights (`kin.Scene`). Raises RuntimeError when no OpenGL backend is available (MUJOCO_GL:
    egl, osmesa or a display); `animate` is the matplotlib fallback."""
    import mujoco

    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    m = scene.model
    if q.shape[1] != m.nq:
        raise ValueError(f"render: q must have {m.nq} columns (the scene's DoF), got {q.shape}")
    idx = np.unique(np.linspace(0, len(q) - 1, min(frames, len(q))).astype(int))
    points = {k: np.asarray(v, dtype=np.float64) for k, v in (points or {}).items()}
    try:
        r = mujoco.Renderer(m, height=size[1], width=size[0])
    except Exception as err:  # no GL context: MUJOCO_GL unset/unsupported, no EGL/OSMesa library
        raise RuntimeError(
            f"MuJoCo offscreen rendering is not available here ({type(err).__name__}: {err}); "
            "set MUJOCO_GL=egl or osmesa, or use plot.animate"
        ) from err
    floor = not any(o.type == "plane" for o in scene.obstacles)  # a visual floor unless the scene has one
    half = 1.5 * float(m.stat.extent)
    cam = mujoco.MjvCamera()
    cam.azimuth, cam.elevation = azimuth, elevation
    cam.distance = distance if distance is not None else 1.6 * m.stat.extent
    cam.lookat[:] = lookat if lookat is not None else m.stat.center
    d = mujoco.MjData(m)
    colours = [(1, 0, 1, 1), (0.1, 0.8, 0.1, 1), (1, 0.8, 0, 1), (0, 0, 0, 1)]
    out = []
    try:
        for i in idx:
            d.qpos[:] = q[i]
            mujoco.mj_kinematics(m, d)
            r.update_scene(d, camera=cam)
            sc = r.scene
            if floor and sc.ngeom < sc.maxgeom:  # z = 0, where the robots stand; drawn only, no contacts
                mujoco.mjv_initGeom(
                    sc.geoms[sc.ngeom],
                    mujoco.mjtGeom.mjGEOM_PLANE,
                    np.array([half, half, 0.1]),
                    np.array([m.stat.center[0], m.stat.center[1], -1e-3]),
                    np.eye(3).ravel(),
                    np.array([0.85, 0.85, 0.82, 1.0], np.float32),
                )
                sc.ngeom += 1
            for (label, P), rgba in zip(points.items(), colours):
                trail = P[: i + 1][np.all(np.isfinite(P[: i + 1]), axis=1)]
                for a, b in zip(trail[:-1:2], trail[1::2]):
                    if sc.ngeom < sc.maxgeom and np.linalg.norm(b - a) > 1e-9:
                        g = sc.geoms[sc.ngeom]
                        mujoco.mjv_initGeom(
                            g,
                            mujoco.mjtGeom.mjGEOM_CAPSULE,
                            np.zeros(3),
                            np.zeros(3),
                            np.eye(3).ravel(),
                            np.array(rgba, np.float32) * [1, 1, 1, 0.6],
                        )
                        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.003, a, b)
                        sc.ngeom += 1
                if np.all(np.isfinite(P[i])) and sc.ngeom < sc.maxgeom:
                    mujoco.mjv_initGeom(
                        sc.geoms[sc.ngeom],
                        mujoco.mjtGeom.mjGEOM_SPHERE,
                        np.array([marker, 0, 0]),
                        P[i],
                        np.eye(3).ravel(),
                        np.array(rgba, np.float32),
                    )
                    sc.ngeom += 1
            out.append(r.render().copy())
    finally:
        r.close()
    frames_rgb = np.stack(out)
    if path is None:
        return frames_rgb
    from PIL import Image

    imgs = [Image.fromarray(f) for f in frames_rgb]
    imgs[0].save(str(path), save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
    return path


def unlabelled_panels(fig) -> list[str]:
    """The panels of `fig` that draw more than one data line with a line no legend entry names
    (each a title, or its index): what a figure a reader can trust must not have. Lines whose
    label starts with "_" (matplotlib's unlabelled default, reference lines such as bounds drawn
    with axhline) count as data only when they are not horizontal or vertical rules."""
    bad = []
    for k, ax in enumerate(fig.axes):
        lines = [ln for ln in ax.get_lines() if not _is_rule(ln)]
        if len(lines) < 2:
            continue
        leg = next((a.get_legend() for a in _twins(ax) if a.get_legend() is not None), None)  # a twin's counts
        named = {t.get_text() for t in leg.get_texts()} if leg is not None else set()
        if any(ln.get_label().startswith("_") or ln.get_label() not in named for ln in lines):
            bad.append(ax.get_title() or ax.get_title(loc="left") or f"axes {k}")
    return bad


def legends_over_data(fig) -> list[str]:
    """The panels of `fig` whose legend leaves its axes or covers a data point of one of its
    lines (each a title, or its index). Draws the figure."""
    fig.canvas.draw()
    bad = []
    for k, ax in enumerate(fig.axes):
        leg = ax.get_legend()
        if leg is None:
            continue
        lb, ab = leg.get_window_extent(), ax.get_window_extent()
        name = ax.get_title() or ax.get_title(loc="left") or f"axes {k}"
        if lb.x0 < ab.x0 - 1 or lb.x1 > ab.x1 + 1 or lb.y0 < ab.y0 - 1 or lb.y1 > ab.y1 + 1:
            bad.append(name)
            continue
        for ln in (ln for a in _twins(ax) for ln in a.get_lines()):
            xy = ln.get_transform().transform(np.c_[ln.get_xdata(), ln.get_ydata()])  # axhline: blended
            xy = xy[np.all(np.isfinite(xy), axis=1)]
            if np.any((xy[:, 0] > lb.x0) & (xy[:, 0] < lb.x1) & (xy[:, 1] > lb.y0) & (xy[:, 1] < lb.y1)):
                bad.append(name)
                break
    return bad


def _is_rule(line) -> bool:
    x, y = (np.asarray(v, dtype=float) for v in (line.get_xdata(), line.get_ydata()))
    return x.size <= 2 and (np.ptp(x) == 0 or np.ptp(y) == 0)
