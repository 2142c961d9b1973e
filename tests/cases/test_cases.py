"""Every thesis case against the claims the thesis makes for it (issue 5), full horizons where they
are cheap; `jcbp demo --short`, `jcbp list` and `jcbp reproduce` end to end."""

import json

import pytest

from jcbp import cases, cli


@pytest.fixture(scope="module")
def reports():
    memo = {}

    def get(key, short=False, method=None):
        if (key, short, method) not in memo:
            mod = cases.get(key)
            scen = mod.build(short=short) if method is None else mod.build(short=short, method=method)
            res = cases.run(scen, repeats=1)
            memo[(key, short, method)] = (cases.report(res), res)
        return memo[(key, short, method)]

    return get


def test_341a_tip_recovers_into_the_sphere_and_stays(reports):
    rep, _ = reports("3.4.1-A")
    assert rep["e_initial_m"] > 0.1  # starts outside
    assert 0.3 <= rep["t_recover"] <= 1.2  # thesis: 0.8 s
    assert rep["stays_inside"]


def test_341b_three_tool_tips_become_equidistant_after_about_two_seconds(reports):
    rep, _ = reports("3.4.1-B")
    assert rep["distance_mismatch_initial_m"] > 0.1
    assert rep["t_distances_equal_1cm"] <= 2.5  # thesis: "about t = 2 s" (k = 2: 0.28 m → 1 cm in 1.66 s)
    assert rep["distance_mismatch_final_m"] < 1e-3


@pytest.mark.parametrize("key", ["3.4.2-A", "3.4.2-A-iiwa"])
def test_342a_laser_beams_pass_through_their_targets_after_recovery(reports, key):
    rep, _ = reports(key)
    assert rep["e_initial"] > 0.1
    assert rep["t_within_1mm"] < 0.5 and rep["max_abs_e_after_1s"] < 1e-4
    assert rep["max_limit_violation"]["position"] == 0.0


def test_342c_deburring_tool_becomes_tangent_along_the_edge(reports):
    rep, _ = reports("3.4.2-C")
    assert rep["e_eq_initial"] > 0.5 and rep["e_iq_violation_initial_m"] > 0.0
    assert rep["e_eq_final"] < 1e-5 and rep["e_iq_violation_final_m"] == 0.0  # k = 2: e(7 s) = e(0)·e^-14


def test_342b_welding_angle_met_by_three_seconds_and_tip_stays_on_the_seam(reports):
    rep, _ = reports("3.4.2-B")
    assert rep["angle_deg_initial"] < 60.0
    assert rep["t_angle_ok"] <= 3.0  # thesis: 2.2 s
    assert rep["angle_deg_min_after_ok"] >= 60.0 - 1e-3
    assert rep["max_tip_error_after_ok_m"] < 1e-3
    assert rep["max_limit_violation"]["position"] == 0.0 and rep["max_limit_violation"]["velocity"] == 0.0


def test_435a_velocity_level_keeps_position_and_velocity_limits_at_scale_one(reports):
    rep, _ = reports("4.3.5-A-velocity")
    assert rep["max_limit_violation"]["position"] <= 1e-6
    assert rep["max_limit_violation"]["velocity"] <= 1e-6
    assert rep["min_scale"] == [1.0]
    assert rep["max_abs_elbow_vy"] <= 0.35 + 1e-6
    assert rep["max_abs_e_final"] < 1e-4


def test_435a_velocity_level_exceeds_the_acceleration_limits_as_fig_4_3(reports):
    """With the thesis's metric H = M the velocity-level run exceeds the acceleration limits, as
    Fig. 4.3 shows (velocity-level eSNS has no acceleration rows); with H = I, which the package
    used by mistake until 2026-12-21 (metric='mass' was ignored at velocity level), it did not."""
    rep, _ = reports("4.3.5-A-velocity")
    assert rep["acceleration_limit_violated"]


def test_435a_acceleration_level_keeps_the_acceleration_limits(reports):
    """(Fig. 4.5) and the position and velocity limits too: where the unscaled drift J̇q̇ makes the
    pose task infeasible next to a saturated joint, the task is dropped, not the limits."""
    rep, _ = reports("4.3.5-A-acceleration")
    assert rep["max_limit_violation"]["acceleration"] <= 1e-6
    assert rep["max_limit_violation"]["position"] <= 1e-6 and rep["max_limit_violation"]["velocity"] <= 1e-6
    assert 0 < rep["cycles_by_status"]["task dropped, inequalities kept"][0] < 1000  # of 12000 cycles
    assert not rep["any_nan"]


def test_435d_tasks_are_dropped_in_decreasing_priority(reports):
    rep, _ = reports("4.3.5-D")
    assert rep["drop_order"] == [3, 2]
    assert rep["base_y_final_m"] == pytest.approx(1.4, abs=1e-3)  # halted at the virtual wall
    assert rep["min_scale"][0] < 1.0 and rep["max_limit_violation"]["position"] <= 1e-6


def test_435c_level_one_is_never_scaled(reports):
    rep, _ = reports("4.3.5-C", method="basic")
    assert rep["min_scale"][0] == 1.0
    assert rep["max_limit_violation"]["position"] <= 1e-6 and rep["max_limit_violation"]["velocity"] <= 1e-6


def test_demo_short_runs_end_to_end_and_writes_its_outputs(tmp_path, capsys):
    assert cli.main(["demo", "--short", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "torch angle" in out and "welding.gif" in out
    rep = json.loads((tmp_path / "welding.json").read_text())
    assert (tmp_path / "welding.gif").stat().st_size > 10_000
    assert rep["t_angle_ok"] <= 3.0 and not rep["any_nan"]
    phases = rep["phase_wall_s"]  # the summary times the GIFs as a phase of their own (`--no-animation` skips it)
    assert len(phases) == 3 and sum(phases.values()) <= rep["wall_s"] + 0.5 and "GIFs" in out
    if "welding_mujoco.gif (MuJoCo)" in out:  # an OpenGL backend (EGL here) was there
        assert (tmp_path / "welding_mujoco.gif").stat().st_size > 10_000
    else:
        assert "no MuJoCo rendering" in out


def test_cli_list_and_reproduce(tmp_path, capsys):
    assert cli.main(["list"]) == 0
    listed = capsys.readouterr().out
    for key in cases.KEYS:
        assert key in listed
    assert cli.main(["reproduce", "no-such-case"]) == 2
    rep = cli.reproduce("3.4.1-A", tmp_path, short=True, quiet=True)
    saved = json.loads((tmp_path / "3.4.1-A.json").read_text())
    for key in (
        "max_abs_e_final",
        "min_scale",
        "max_limit_violation",
        "mean_iterations",
        "solve_us_median",
        "t_recover",
    ):
        assert key in saved
    assert saved["t_recover"] == rep["t_recover"]
    assert all((tmp_path / f.split("/")[-1]).exists() for f in saved["figures"])
