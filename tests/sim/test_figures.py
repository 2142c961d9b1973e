"""The rollout figures are checked by their matplotlib objects, not pixels: every legend entry
names a curve of the same colour, and that curve plots the data of the row the label names (a
legend made from labels alone, as before, labels the limit band and lines instead)."""

from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jcbp import kin, plot, sim, task  # noqa: E402
from jcbp.task.geometry import Point  # noqa: E402

T = 0.01
S = 50


def _colour(artist):
    if hasattr(artist, "get_xydata"):  # a line
        return mcolors.to_rgba(artist.get_color())
    return np.asarray(artist.get_facecolor()).reshape(-1, 4)[0]  # a band (its legend handle is a patch)


def _legend_curves(ax):
    """[(legend text, the artist of that label)], asserting each legend entry has the colour of the
    artist it names."""
    leg = ax.get_legend()
    assert leg is not None, ax.get_title()
    artists = {a.get_label(): a for a in list(ax.get_lines()) + list(ax.collections)}
    out = []
    for handle, text in zip(leg.legend_handles, leg.get_texts()):
        label = text.get_text()
        assert label in artists, f"legend entry {label!r} names no curve ({ax.get_title()})"
        a = artists[label]
        assert np.allclose(_colour(a), _colour(handle)), label
        out.append((label, a))
    return out


def _log(system, e=None):
    rng = np.random.default_rng(0)
    n = system.dof
    t = np.arange(S) * T
    q = 0.3 * np.sin(np.outer(t, np.arange(1, n + 1))) + 0.01 * np.arange(n)  # every joint its own curve
    qd = np.gradient(q, T, axis=0)
    return SimpleNamespace(
        t=t, q=q, qd=qd, qdd=np.gradient(qd, T, axis=0), e=rng.normal(size=(S, 1)) if e is None else e
    )


def test_joints_figure_legend_names_each_curve_and_the_curve_plots_that_joint():
    system = kin.System((kin.load("iiwa7"), kin.load("kr6r900", base_pos=[1.0, 0, 0])))
    log = _log(system)
    fig = plot.joints_figure(system, log)
    pos, vel, acc = plot.normalised_joints(system, log)
    labels = [f"{r.name}:{j}" for r in system.robots for j in r.joint_names]
    top = fig.axes[0]
    entries = _legend_curves(top)
    assert [label for label, _ in entries] == labels  # all 13 joints, in order
    for j, (label, line) in enumerate(entries):
        np.testing.assert_allclose(line.get_ydata(), pos[:, j], err_msg=label)
    for ax, part in zip(fig.axes, (pos, vel, acc)):
        curves = {ln.get_label(): ln for ln in ax.get_lines()}
        for j, label in enumerate(labels):
            np.testing.assert_allclose(curves[label].get_ydata(), part[:, j], err_msg=label)
        assert "[1]" in ax.get_ylabel()
    assert [ax.get_title(loc="left").split()[1] for ax in fig.axes] == ["position", "velocity", "acceleration"]
    plt.close(fig)


@pytest.fixture(scope="module")
def task_fig():
    robot = kin.load("iiwa7")
    system = kin.System((robot,))
    target = Point(np.array([0.5, 0.0, 0.6]))
    tcp = Point(np.zeros(3), poc=("iiwa7", "tcp"))
    elbow_v = task.link_velocity(("iiwa7", "elbow"), [0, 1, 0], upper=0.3, lower=-0.3)
    levels = [
        [task.self_collision(system, "iiwa7"), task.joint_velocity_limits(system, "iiwa7"), elbow_v],
        [task.coincident(tcp, target)],
    ]
    ro = sim.Rollout(system, levels, T=T)
    m = sum(c.dim for c in ro.constraints)
    rng = np.random.default_rng(1)
    e = np.cumsum(rng.normal(size=(S, m)), axis=0) * 0.01 + np.linspace(0.05, 0.6, m)  # distinct rows
    log = _log(system, e)
    fig = plot.task_figure(ro, log)
    yield ro, log, fig
    plt.close(fig)


def test_task_figure_panels_are_the_task_constraints_labelled_with_what_they_plot_and_units(task_fig):
    ro, log, fig = task_fig
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    assert [t.split(":")[1].split()[0] for t in titles] == ["self_collision", "link_velocity", "coincident"]
    assert [ax.get_ylabel() for ax in fig.axes] == ["e [m]", "ė [m/s]", "e [m]"]
    sl = {name: s for _, name, s in ro.rows}
    speed = next(ax for ax in fig.axes if "link_velocity" in ax.get_title(loc="left")).get_lines()
    curve = next(ln for ln in speed if ln.get_label() == "link_velocity")
    expect = np.diff(log.e[:, sl["link_velocity"]][:, 0], append=np.nan) / T  # ė, not e
    np.testing.assert_allclose(curve.get_ydata(), expect)


def test_task_figure_legends_stay_inside_their_panels(task_fig):
    """Also with long row names: the own-robot example's collision pairs (three columns of them
    used to run over the y ticks)."""
    robot = kin.from_file(Path(__file__).resolve().parents[2] / "examples" / "own_robot" / "three_link.urdf")
    system = kin.System((robot,))
    ro = sim.Rollout(system, [[task.self_collision(system, robot.name)]], T=T)
    m = sum(c.dim for c in ro.constraints)
    own = plot.task_figure(ro, _log(system, np.linspace(0.05, 0.6, m)[None].repeat(S, 0)))
    for fig in (task_fig[2], own):
        assert plot.legends_over_data(fig) == []  # inside its panel, no data point under it
        for ax in fig.axes:
            assert "e" not in ax.yaxis.get_offset_text().get_text()  # no "1e−5" multiplier over the title
    plt.close(own)


def test_legends_over_data_finds_a_legend_on_a_curve():
    fig, ax = plt.subplots()
    t = np.linspace(0, 1, 50)
    ax.plot(t, np.ones_like(t), label="flat at the top")
    ax.plot(t, np.zeros_like(t), label="flat at the bottom")
    ax.legend(loc="upper right")
    ax.set_ylim(0, 1.02)
    assert plot.legends_over_data(fig) == ["axes 0"]
    plot.legend_above_data(ax)
    assert plot.legends_over_data(fig) == []
    twin = ax.twinx()  # a twin axis's curve under the legend counts too, and is raised with it
    twin.plot(t, np.ones_like(t), color="k")
    twin.set_ylim(0, 1.02)
    assert plot.legends_over_data(fig) == ["axes 0"]
    plot.legend_above_data(ax)
    assert plot.legends_over_data(fig) == []
    plt.close(fig)


def test_task_figure_names_the_closest_collision_pairs_and_bands_the_rest(task_fig):
    ro, log, fig = task_fig
    sl = {name: s for _, name, s in ro.rows}
    coll = next(c for c in ro.constraints if c.name == "self_collision")
    e = log.e[:, sl["self_collision"]]
    ax = fig.axes[0]
    entries = _legend_curves(ax)
    closest = np.sort(np.argsort(e.min(axis=0))[: plot.TOP_PAIRS])
    names = [coll.row_names[i] for i in closest]
    assert [label for label, _ in entries] == names + [f"{coll.dim - plot.TOP_PAIRS} other pairs"]
    assert all(" – " in n and n.startswith("iiwa7/") for n in names)
    for label, line in entries[:-1]:
        np.testing.assert_allclose(line.get_ydata(), e[:, coll.row_names.index(label)], err_msg=label)
    band = entries[-1][1].get_paths()[0].vertices[:, 1]
    rest = np.delete(e, closest, axis=1)
    assert band.min() == pytest.approx(rest.min()) and band.max() == pytest.approx(rest.max())
    ax_xyz = fig.axes[2]
    entries = _legend_curves(ax_xyz)
    assert [label for label, _ in entries] == ["x", "y", "z"]
    for i, (label, line) in enumerate(entries):
        np.testing.assert_allclose(line.get_ydata(), log.e[:, sl["coincident"]][:, i], err_msg=label)


def test_task_figure_draws_same_named_constraints_apart_with_their_robot_and_degrees():
    """Two constraints of one name (the joint targets of two robots, as in the demo's approach and
    retreat phases) are two panels, every row drawn, each panel naming its robot; angles in degrees."""
    system = kin.System((kin.load("kr6r900"), kin.load("dkp400", base_pos=[1.2, 0, 0])))
    zero = lambda r: lambda t: np.zeros(system.robot(r).dof)  # noqa: E731
    levels = [
        [task.joint_target(system, "kr6r900", zero("kr6r900")), task.joint_target(system, "dkp400", zero("dkp400"))]
    ]
    ro = sim.Rollout(system, levels, T=T)
    assert [c.name for c in ro.constraints] == ["joint_target", "joint_target"]
    m = sum(c.dim for c in ro.constraints)
    e = np.cumsum(np.random.default_rng(2).normal(size=(S, m)), axis=0) * 0.01 + np.linspace(0.05, 0.6, m)
    fig = plot.task_figure(ro, _log(system, e))
    assert len(fig.axes) == 2
    for ax, (_, _, sl), robot in zip(fig.axes, ro.rows, ("kr6r900", "dkp400")):
        assert f"joint_target of {robot} " in ax.get_title(loc="left"), ax.get_title(loc="left")
        entries = _legend_curves(ax)
        assert [label for label, _ in entries] == list(system.robot(robot).joint_names)  # every row
        for i, (label, line) in enumerate(entries):
            np.testing.assert_allclose(line.get_ydata(), np.degrees(e[:, sl][:, i]), err_msg=label)
        assert ax.get_ylabel() == "e [deg]"
    plt.close(fig)


def test_unlabelled_panels_finds_a_multi_line_panel_without_names_and_only_that():
    fig, (a, b, c) = plt.subplots(1, 3)
    t = np.linspace(0, 1, 5)
    a.plot(t, np.c_[t, 2 * t])  # two data lines, no legend
    a.set_title("bare")
    b.plot(t, np.c_[t, 2 * t], label=["x", "y"])
    b.legend()
    b.axhline(0.5)  # a rule, not data
    c.plot(t, t)  # one line needs no legend
    assert plot.unlabelled_panels(fig) == ["bare"]
    b.plot(t, 3 * t)  # a third, unnamed line
    assert len(plot.unlabelled_panels(fig)) == 2
    plt.close(fig)
