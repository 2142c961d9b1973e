"""Issue 35: the comparison figures, checked by their data — the indicator legend covers no bars and
the panels say they are physical measures (the paper's Figs. 8/11/14 are ratings); the Fig. 10-style
plot gives each variant its own row; `compare` alone fills every panel of the learning curves."""

from types import SimpleNamespace

import numpy as np

from jcbp.phrc import experiments

NAMES = ("qlmpvic", "mbrlc", "mbrlc_hold", "fixed", "fixed_tick", "qlmpvic_projected", "mbrlc_z")


def _stats():
    rng = np.random.default_rng(0)
    return {
        s: {n: {i: {"mean": float(rng.uniform(1, 30)), "ci95": 1.0} for i in experiments.INDICATORS} for n in NAMES}
        for s in ("no_payload", "payload")
    }


def _overlap(a, b):
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_indicator_legend_is_outside_every_panel_and_names_physical_measures(tmp_path):
    fig = experiments.plot_indicators(tmp_path, _stats())
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    (leg,) = fig.legends
    assert [t.get_text() for t in leg.get_texts()] == list(NAMES)
    lb = leg.get_window_extent(r)
    for ax in fig.axes:
        assert not _overlap(lb, ax.get_window_extent(r)), ax.get_title()
        assert ax.get_legend() is None
        assert len(ax.patches) == 2 * len(NAMES)  # two scenarios per variant
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == [experiments.LABELS[i] for i in experiments.INDICATORS]
    assert "physical" in fig._suptitle.get_text() and "questionnaire" in fig._suptitle.get_text()
    assert (tmp_path / "fig8_11_indicators.png").exists()


def _log(n_hl=6, sub=167, seed=0):
    rng = np.random.default_rng(seed)
    ticks = SimpleNamespace(x=rng.uniform(0.3, 0.7, n_hl * sub), f_hand=rng.normal(0, 5, n_hl * sub))
    ticks.x_d = ticks.x + 0.01
    return SimpleNamespace(
        x_d=rng.uniform(0.3, 0.7, n_hl), stiffness=np.full(n_hl, 500.0), zeta=np.full(n_hl, 0.7), ticks=ticks
    )


def test_session_figure_gives_each_variant_its_own_row(tmp_path):
    logs = {n: _log(seed=i) for i, n in enumerate(NAMES)}
    fig = experiments.plot_session(tmp_path, logs)
    axs = np.array(fig.axes).reshape(len(NAMES), 4)
    for row, name in zip(axs, NAMES):
        assert row[0].get_ylabel() == name
        np.testing.assert_array_equal(row[0].lines[0].get_ydata(), logs[name].ticks.x_d)  # this variant's data
        assert all(len(ax.lines) <= 2 for ax in row)  # no overlay of variants


def test_compare_alone_fills_the_learning_curve_panels(tmp_path):
    per_seed = [
        {
            "pretrain_mean_abs_force": {"qlmpvic": [3.0, 2.0], "mbrlc": [4.0, 4.0]},
            "scenarios": {"no_payload": {n: {"mean_abs_force_by_motion": [5.0 + k, 4.0, 3.0]} for n in NAMES}},
        }
        for k in range(2)
    ]
    fig = experiments.plot_learning(tmp_path, per_seed, None)
    assert len(fig.axes) == 2
    for ax, names in zip(fig.axes, (("qlmpvic", "mbrlc"), NAMES)):
        assert [t.get_text() for t in ax.get_legend().get_texts()] == list(names)
    right = fig.axes[1].lines[0].get_ydata()  # errorbar's data line: mean over seeds
    np.testing.assert_allclose(right, [5.5, 4.0, 3.0])
    training = {"mean_abs_force_per_session": [[3.0], [2.0]], "session_s": 60.0, "reference": 2.0}
    assert len(experiments.plot_learning(tmp_path, per_seed, training).axes) == 3
