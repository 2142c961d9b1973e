"""task.diagnose on hand-made conflicting tasks, one per kind of finding, on the iiwa7, and on a
consistent task (no finding); the unreachable and redundant cases share one diagnosis (one compile).
The shipped examples and the thesis deburring task with an added contradiction are in
tests/ksmg/test_check.py (through `jcbp run --check`)."""

import dataclasses

import jax
import jax.numpy as jnp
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
    assert d.kinds() == (task.CONTRADICTION,) and d.failed
    f = d.findings[0]
    assert f.constraints == ("tcp_at_A (mine.py:1)", "tcp_at_B") and f.fraction == 1.0
    assert "0.141" in f.message  # |A − B| / √2: where the pair's least-squares projection ends
    assert len(f.where) == 2 and len(f.where[0][1]) == 7
    assert "change tcp_at_A (mine.py:1) or tcp_at_B (a target, a primitive) so that they agree" in f.fix
    assert "put tcp_at_B on level 2 (priority=2)" in f.fix


def test_an_inequality_band_that_contradicts_an_equality_is_found(sys_):
    floor = task.Plane(np.zeros(3), [0.0, 0.0, 1.0])
    above = _named(task.signed_distance(TCP, floor, lower=0.6), "tcp_above_0.6")  # A is at z = 0.5
    d = _diag(sys_, [(AT_A, above)])
    assert d.kinds() == (task.CONTRADICTION,)
    assert "inequality band tcp_above_0.6" in d.findings[0].message
    fix = d.findings[0].fix
    assert "lower the lower bound of tcp_above_0.6 from 0.6 to ≤ 0.5 (its value where tcp_at_A holds)" in fix
    assert fix.endswith("or put tcp_above_0.6 on level 2 (priority=2) so that it gives way to tcp_at_A")


def test_consistent_dependent_equalities_in_one_level_are_redundant_information(sys_):
    on_line = _named(task.point_on_line(TCP, task.Line(A, [1.0, 0.0, 0.0])), "tcp_on_line")  # A is on it
    d = _diag(sys_, [(AT_A, on_line)])
    assert d.kinds() == (task.REDUNDANT,) and d and not d.failed
    f = d.findings[0]
    assert f.constraints == ("tcp_at_A", "tcp_on_line") and f.severity == "info"
    assert "are consistent" in f.message and f.fix.startswith("nothing needed")


# one diagnosis, one compile: three unreachable constraints and three redundant, consistent pairs
SHOULDER = np.array([0.0, 0.0, 0.34])  # [m] the iiwa7's joint-2 anchor, fixed on axis 1
FAR_T = SHOULDER + [3.0, 0.0, 0.0]  # 3 m from the shoulder, at its height
FAR = _named(task.coincident(TCP, task.Point(FAR_T)), "tcp_3m_away")
HIGH = _named(task.link_position(("iiwa7", "tcp"), [0, 0, 1], lower=2.0), "tcp_above_2m")
AT_A2 = _named(task.coincident(TCP, task.Point(A)), "tcp_at_A_again")
ON_PLANE = _named(task.signed_distance(TCP, task.Plane(A, [0.0, 0.3, 1.0]), 0.0, 0.0), "tcp_on_plane_through_A")
Q_BEYOND = np.array([0.0, 0.0, 0.0, 2.2, 0.0, 0.0, 0.0])  # joint 4 0.1492 rad past its limit 2.0508


@pytest.fixture(scope="module")
def mixed(sys_):
    beyond = _named(task.joint_target(sys_, "iiwa7", lambda t: Q_BEYOND), "q_beyond_limit")
    return _diag(sys_, [(AT_A, AT_A2, ON_PLANE, FAR, HIGH, beyond)], sources={"tcp_3m_away": "mine.py:4"})


@pytest.fixture(scope="module")
def reach(sys_):
    """Σ of the iiwa7's link lengths from the shoulder to the TCP, checked to be constant (each is
    between two points of one rigid body) and the shoulder to be fixed; |TCP − shoulder| ≤ this for
    every q, with equality at q = 0 (the arm straight), so 3 m − reach is the exact miss distance."""
    robot = sys_.robots[0]
    frames = ("link2", "link3", "link4", "link5", "link6", "link7", "tcp")
    fk = jax.jit(jax.vmap(lambda q: jnp.stack([kin.frame_pose(robot, q, f)[0] for f in frames])))
    Q = np.vstack([np.zeros(7), np.random.default_rng(1).uniform(robot.q_min, robot.q_max, (4, 7))])
    P = np.asarray(fk(jnp.asarray(Q)))  # (5, 7, 3)
    np.testing.assert_allclose(P[:, 0], np.broadcast_to(SHOULDER, (5, 3)), atol=1e-12)
    lengths = np.linalg.norm(np.diff(P, axis=1), axis=-1)  # (5, 6)
    np.testing.assert_allclose(lengths, np.broadcast_to(lengths[0], (5, 6)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(P[0, -1] - P[0, 0]), lengths[0].sum(), atol=1e-12)
    return float(lengths[0].sum())


def test_a_target_out_of_reach_is_unreachable_with_its_miss_distance(sys_, mixed, reach):
    """Found alone, though no pair is involved (the old pairwise test missed it); the closest
    residual is the exact miss distance 3 m − reach to the search's tolerance."""
    miss = 3.0 - reach
    (f,) = [f for f in mixed.findings if f.constraints == ("tcp_3m_away (mine.py:4)",)]
    assert f.kind == task.UNREACHABLE and f.severity == "error" and f.level == 1 and f.fraction == 1.0
    assert f"no closer than {miss:.3g} m" in f.message and "not a proof" in f.message
    assert f"move the target of tcp_3m_away (mine.py:4) by about {miss:.3g} m" in f.fix
    t, q = f.where[0]  # the closest configuration found, inside the joint limits
    p = np.asarray(kin.frame_pose(sys_.robots[0], np.asarray(q), "tcp")[0])
    assert abs(np.linalg.norm(p - FAR_T) - miss) < 1e-4
    assert np.all(np.abs(q) <= sys_.robots[0].q_max)


def test_an_unreachable_band_names_the_bound_to_change(mixed, reach):
    """The TCP rises at most to shoulder + reach = 1.366 m: the band's lower bound 2 m must come down."""
    (f,) = [f for f in mixed.findings if f.constraints == ("tcp_above_2m",)]
    assert f.kind == task.UNREACHABLE and f"no closer than {2.0 - 0.34 - reach:.3g} m" in f.message
    assert f.fix.startswith(f"lower the lower bound of tcp_above_2m from 2 to ≤ {0.34 + reach:.3g}")


def test_a_joint_target_past_a_limit_misses_by_exactly_the_excess(mixed):
    (f,) = [f for f in mixed.findings if f.constraints == ("q_beyond_limit",)]
    assert f.kind == task.UNREACHABLE and "no closer than 0.149 rad" in f.message
    assert f.where[0][1][3] == pytest.approx(2.0508, abs=1e-12)  # held at the limit


def test_redundant_consistent_pairs_are_information_not_failures(mixed):
    """The same coincidence twice, and a coincidence plus a plane through its target: redundant
    (info). Pairs with an unreachable member are not tried, so no contradiction is reported."""
    red = {f.constraints for f in mixed.findings if f.kind == task.REDUNDANT}
    assert red == {
        ("tcp_at_A", "tcp_at_A_again"),
        ("tcp_at_A", "tcp_on_plane_through_A"),
        ("tcp_at_A_again", "tcp_on_plane_through_A"),
    }
    assert sorted(mixed.kinds()) == sorted([task.UNREACHABLE] * 3 + [task.REDUNDANT] * 3)
    assert mixed.failed  # because of the unreachable ones
    assert [f.severity for f in mixed.findings] == ["error"] * 3 + ["info"] * 3  # errors first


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
    assert not d.failed and sac[0].severity == "warning"
    assert sac[0].fix.startswith("if tcp_at_A must hold, put it on level 1 (priority=1) with pose")


def test_a_consistent_task_has_no_finding(sys_):
    floor = task.Plane(np.zeros(3), [0.0, 0.0, 1.0])
    above = _named(task.signed_distance(TCP, floor, lower=0.2), "tcp_above_0.2")
    d = _diag(sys_, [(AT_A, above), (task.joint_position_limits(sys_, "iiwa7"),)])
    assert not d and not d.failed and d.report() == f"no conflicts found ({SAMPLES} samples)"


def test_diagnose_on_a_trajectory_uses_its_samples_and_checks_shapes(sys_):
    Q = np.tile(np.asarray(kin.home(sys_.robots[0])), (3, 1))
    d = task.diagnose(sys_, [(AT_A, AT_B)], trajectory=(np.zeros(3), Q))
    assert d.samples == 3 and d.kinds() == (task.CONTRADICTION,)
    with pytest.raises(ValueError, match="trajectory"):
        task.diagnose(sys_, [(AT_A,)], trajectory=(np.zeros(2), Q))
    with pytest.raises(ValueError, match="q_region"):
        task.diagnose(sys_, [(AT_A,)], q_region=(np.ones(7), np.zeros(7)))
