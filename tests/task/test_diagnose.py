"""task.diagnose on hand-made conflicting tasks, one per kind of finding, on the iiwa7, and on a
consistent task (no finding). The shipped examples and the thesis deburring task with an added
contradiction are in tests/ksmg/test_check.py (through `jcbp run --check`)."""

import dataclasses

import numpy as np
import pytest

from jcbp import kin, task

SAMPLES = 12
A = np.array([0.5, 0.0, 0.5])  # [m], reachable TCP targets
B = np.array([0.5, 0.2, 0.5])


@pytest.fixture(scope="module")
def sys_():
    return kin.System((kin.load("iiwa7"),))


def _named(c, name):
    return dataclasses.replace(c, name=name)


TCP = task.Point(np.zeros(3), poc=("iiwa7", "tcp"))
AT_A = _named(task.coincident(TCP, task.Point(A)), "tcp_at_A")
AT_B = _named(task.coincident(TCP, task.Point(B)), "tcp_at_B")


def _diag(sys_, levels, **kw):
    return task.diagnose(sys_, levels, samples=SAMPLES, **kw)


def test_two_coincidences_of_one_point_with_different_targets_are_a_contradiction(sys_):
    d = _diag(sys_, [(AT_A, AT_B)], sources={"tcp_at_A": "mine.py:1"})
    assert d.kinds() == (task.CONTRADICTION,)
    f = d.findings[0]
    assert f.constraints == ("tcp_at_A (mine.py:1)", "tcp_at_B") and f.fraction == 1.0
    assert "0.141" in f.message  # |A − B| / √2: where the pair's least-squares projection ends
    assert len(f.where) == 2 and len(f.where[0][1]) == 7


def test_an_inequality_band_that_contradicts_an_equality_is_found(sys_):
    floor = task.Plane(np.zeros(3), [0.0, 0.0, 1.0])
    above = _named(task.signed_distance(TCP, floor, lower=0.6), "tcp_above_0.6")  # A is at z = 0.5
    d = _diag(sys_, [(AT_A, above)])
    assert d.kinds() == (task.CONTRADICTION,)
    assert "inequality band tcp_above_0.6" in d.findings[0].message


def test_consistent_dependent_equalities_in_one_level_are_reported_as_dependent(sys_):
    on_line = _named(task.point_on_line(TCP, task.Line(A, [1.0, 0.0, 0.0])), "tcp_on_line")  # A is on it
    d = _diag(sys_, [(AT_A, on_line)])
    assert d.kinds() == (task.DEPENDENT,)
    assert d.findings[0].constraints == ("tcp_at_A", "tcp_on_line")


def test_a_lower_level_whose_directions_a_higher_level_takes_is_sacrificed(sys_):
    """The full TCP pose on level 1 leaves the iiwa one direction (the elbow's swivel): a TCP
    coincidence on level 2 keeps none of its three, a TCP-height band cannot act, an elbow-height
    band keeps its direction."""
    pose = _named(task.cartesian_pose(("iiwa7", "tcp"), lambda t: A, lambda t: np.array([0.0, 1.0, 0.0, 0.0])), "pose")
    elbow = _named(task.link_position(("iiwa7", "elbow"), [0, 0, 1], 0.3, 0.9), "elbow_band")
    tcp_band = _named(task.link_position(("iiwa7", "tcp"), [0, 0, 1], 0.2, 0.9), "tcp_band")
    d = _diag(sys_, [(pose,), (AT_A, elbow, tcp_band)])
    sac = [f for f in d.findings if f.kind == task.SACRIFICED]
    assert [f.constraints for f in sac] == [("tcp_at_A", "pose"), ("tcp_band", "pose")]
    assert "keeps 0 of its 3 directions" in sac[0].message
    assert "has 1 of its 1 rows locked" in sac[1].message
    assert task.CONTRADICTION not in d.kinds()  # the same target: consistent, only sacrificed


def test_a_consistent_task_has_no_finding(sys_):
    floor = task.Plane(np.zeros(3), [0.0, 0.0, 1.0])
    above = _named(task.signed_distance(TCP, floor, lower=0.2), "tcp_above_0.2")
    d = _diag(sys_, [(AT_A, above), (task.joint_position_limits(sys_, "iiwa7"),)])
    assert not d and d.report() == f"no conflicts found ({SAMPLES} samples)"


def test_diagnose_on_a_trajectory_uses_its_samples_and_checks_shapes(sys_):
    Q = np.tile(np.asarray(kin.home(sys_.robots[0])), (3, 1))
    d = task.diagnose(sys_, [(AT_A, AT_B)], trajectory=(np.zeros(3), Q))
    assert d.samples == 3 and d.kinds() == (task.CONTRADICTION,)
    with pytest.raises(ValueError, match="trajectory"):
        task.diagnose(sys_, [(AT_A,)], trajectory=(np.zeros(2), Q))
    with pytest.raises(ValueError, match="q_region"):
        task.diagnose(sys_, [(AT_A,)], q_region=(np.ones(7), np.zeros(7)))
