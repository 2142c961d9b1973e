"""Gain sweeps (vmapped, chunked) and forward-mode gradients through the eSNS rollout.

The sweep's metrics are checked against single rollouts run by `sim.Rollout` with the same gains
built the ordinary way (an independent construction), and the gradient against central finite
differences of the cost in an unsaturated state (where the eSNS output is smooth)."""

import functools

import numpy as np
import pytest

from jcbp import kin, sim, task
from jcbp.analysis import sweep as SW

T, DUR = 0.01, 0.3
Q0 = np.array([0.0, np.pi / 4, 0.0, -np.pi / 2, 0.0, np.pi / 4, 0.0])


@functools.lru_cache(maxsize=None)
def setup():
    sys_ = kin.System((kin.load("iiwa7"),))
    p0, q0 = kin.system_frame_pose(sys_, Q0, "iiwa7", "flange")
    p0 = np.asarray(p0)
    path = task.circle_path(p0 - np.array([0, 0, 0.05]), 0.05, 2.0, normal=(0.0, 1.0, 0.0), start_angle=np.pi)
    pose = task.cartesian_pose(("iiwa7", "flange"), lambda t: path(t)[0], lambda t: np.asarray(q0))
    joints = task.joint_position_limits(sys_, "iiwa7")
    r = sys_.robots[0]
    ov = {joints.name: task.Gains(K=10.0, v_max=np.asarray(r.qd_max))}
    ro = sim.Rollout(sys_, [[pose, joints]], T=T, gains=task.Gains(K=20.0), overrides=ov)
    return sys_, pose, joints, ro


def test_sweep_matches_single_rollouts_built_directly():
    sys_, pose, joints, ro = setup()
    grid = dict(K=[5.0, 40.0], K1=[2.0, 10.0])
    out = SW.sweep(ro, Q0 + 0.02, duration=DUR, grid=grid, chunk=3, progress=False)
    assert out["shape"] == (2, 2)
    for i, K in enumerate(grid["K"]):
        for j, K1 in enumerate(grid["K1"]):
            r = sys_.robots[0]
            direct = sim.Rollout(
                sys_,
                [[pose, joints]],
                T=T,
                gains=task.Gains(K=K),
                overrides={joints.name: task.Gains(K=K1, v_max=np.asarray(r.qd_max))},
            )
            log, _ = direct(Q0 + 0.02, steps=int(round(DUR / T)))
            e = np.asarray(log.e)[:, :6]
            assert out["metrics"]["max_e"][i, j] == pytest.approx(np.abs(e).max(), rel=1e-9)
            assert out["metrics"]["rms_e"][i, j] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-9)
    # a higher task gain tracks better here
    assert out["metrics"]["rms_e"][1, 0] < out["metrics"]["rms_e"][0, 0]
    assert out["best"]["params"]["K"] == 40.0


def test_with_params_copy_runs_its_own_parameters_when_called():
    sys_, pose, joints, ro = setup()
    r5 = SW.with_params(ro, dict(K=5.0))
    steps = int(round(DUR / T))
    log5, _ = r5(Q0 + 0.02, steps=steps)
    log20, _ = ro(Q0 + 0.02, steps=steps)
    direct, _ = sim.Rollout(sys_, [[pose, joints]], T=T, gains=task.Gains(K=5.0), overrides=ro.overrides)(
        Q0 + 0.02, steps=steps
    )
    np.testing.assert_allclose(np.asarray(log5.e), np.asarray(direct.e), rtol=0, atol=1e-12)
    assert np.abs(np.asarray(log5.e) - np.asarray(log20.e)).max() > 1e-4  # not the original K = 20


def test_forward_mode_gradient_matches_finite_differences_when_unsaturated():
    sys_, pose, joints, ro = setup()
    p = dict(K=12.0)
    c, g = SW.cost_and_grad(ro, Q0 + 0.02, p, duration=DUR)
    h = 1e-5
    cp, _ = SW.cost_and_grad(ro, Q0 + 0.02, dict(K=12.0 * np.exp(h)), duration=DUR)
    cm, _ = SW.cost_and_grad(ro, Q0 + 0.02, dict(K=12.0 * np.exp(-h)), duration=DUR)
    assert g[0] == pytest.approx((cp - cm) / (2 * h), rel=1e-4)
    assert g[0] < 0  # more gain, less tracking error


def test_tuning_improves_on_the_start_and_is_compared_with_the_grid():
    sys_, pose, joints, ro = setup()
    res = SW.tune(ro, Q0 + 0.02, dict(K=5.0), duration=DUR, iters=6, lr=0.5)
    assert res["cost"] < res["history"][0][1]
    grid = SW.sweep(ro, Q0 + 0.02, duration=DUR, grid=dict(K=[5.0, 10.0, 20.0]), chunk=3, progress=False)
    assert res["cost"] <= grid["metrics"]["cost"].ravel()[1]  # at least as good as the middle grid point


def test_sweep_rejects_bad_grids():
    _, _, _, ro = setup()
    with pytest.raises(ValueError):
        SW.sweep(ro, Q0, duration=DUR, grid=dict(P=[1.0]))
    with pytest.raises(ValueError):
        SW.sweep(ro, Q0, duration=DUR, grid=dict(K=[]))
    with pytest.raises(ValueError):
        SW.with_params(ro, dict(k_damp=1.0))
