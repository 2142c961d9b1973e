"""The run pipeline checks the whole logged motion (not only NaN in q): a target that becomes
infinite at run time, joint limits at every sample (the first included), the task error and the
collision distances fail the run with the first time and quantity that broke."""

import dataclasses

import numpy as np
import pytest

from jcbp import ksmg, sim, task
from jcbp.ksmg import pipeline
from jcbp.ksmg.pipeline import PipelineError, check_motion
from jcbp.ksmg.scenefile import scene_from_dict

SCENE = {
    "robot": [{"model": "iiwa7"}],
    "tool": [
        {"name": "Tool", "robot": "iiwa7", "frame": "tcp", "primitives": {"TCP": {"type": "point", "pos": [0, 0, 0]}}}
    ],
}
CYCLE = 0.01


@pytest.fixture(scope="module")
def loaded():
    return scene_from_dict(SCENE)


def _process(loaded, text, seconds):
    (tk,) = ksmg.parse_tasks(text, loaded.names, start_poses=loaded.start_poses)
    ro = sim.Rollout(loaded.system, tk.levels, T=CYCLE, gains=task.Gains(K=10.0))
    ph, _ = pipeline._rollout_phase(loaded, tk.name, "process", ro, loaded.q_start, int(round(seconds / CYCLE)))
    return ph


def test_a_target_that_becomes_infinite_at_run_time_fails_with_time_and_quantity(loaded):
    text = (
        "Context\np0 := getWorldPosition(Tool.TCP)\nMotion Description\n"
        "P := createPoint('P', p0 + [0, 0.002 / (0.3 - time) - 0.002 / 0.3, 0])\n"
        "Constraints\nCoincident(P, Tool.TCP)\nStop Condition\ntime >= 0.5\n"
    )
    ph = _process(loaded, text, 0.5)
    assert not np.isnan(ph.log.q).any()  # the old check (NaN in q) passed this run
    with pytest.raises(PipelineError, match=r"task task1 process: .* at t = 0\.\d+ s"):
        check_motion(loaded, ph, d_safe=0.01)


def _fake(loaded, **logs):
    """A process phase of 3 cycles at rest at the start configuration, with `logs` replaced."""
    n = loaded.system.dof
    cons = [task.joint_position_limits(loaded.system, "iiwa7")]
    ro = sim.Rollout(loaded.system, [cons], T=CYCLE)
    base = dict(
        t=np.arange(3) * CYCLE,
        q=np.tile(loaded.q_start, (3, 1)),
        qd=np.zeros((3, n)),
        qdd=np.zeros((3, n)),
        e=np.zeros((3, cons[0].dim)),
    )
    log = type("Log", (), dict(base, **logs))
    return pipeline.Phase("t", "process", ro, log, {}, (np.array([0.5, 0.5, 0.5]), {}))


def test_the_first_sample_s_acceleration_counts(loaded):
    qdd = np.zeros((3, 7))
    qdd[0, 2] = 3.0 * loaded.system.robots[0].qdd_max[2]
    with pytest.raises(PipelineError, match=r"joint iiwa7/\w+ exceeds the acceleration limit at t = 0 s \(3 × it\)"):
        check_motion(loaded, _fake(loaded, qdd=qdd), d_safe=0.01)
    check_motion(loaded, _fake(loaded), d_safe=0.01)  # at rest: nothing broke


def test_velocity_position_non_finite_and_distance_are_checked(loaded):
    r = loaded.system.robots[0]
    qd = np.zeros((3, 7))
    qd[1, 0] = 2 * r.qd_max[0]
    with pytest.raises(PipelineError, match=r"velocity limit at t = 0\.01 s \(2 × it\)"):
        check_motion(loaded, _fake(loaded, qd=qd), 0.01)
    q = np.tile(loaded.q_start, (3, 1))
    q[2, 1] = r.q_max[1] + 0.1
    with pytest.raises(PipelineError, match=r"position limit at t = 0\.02 s"):
        check_motion(loaded, _fake(loaded, q=q), 0.01)
    e = np.zeros((3, 14))
    e[1, 0] = np.inf
    with pytest.raises(PipelineError, match=r"a non-finite value at t = 0\.01 s"):
        check_motion(loaded, _fake(loaded, e=e), 0.01)
    ph = dataclasses.replace(_fake(loaded), distance=(np.array([0.5, 0.002, 0.5]), {}))
    with pytest.raises(PipelineError, match=r"a collision pair came 2 mm apart \(≤ 9 mm\) at t = 0\.01 s"):
        check_motion(loaded, ph, d_safe=0.01)
