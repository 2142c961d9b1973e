"""One task, three ways: written as a task file (the thesis's low-level constraints), through the
action API (from a task file and from Python), and in plain jcbp.task Python — the constraint
values and Jacobians agree (task.linearise, float64) at random configurations and times."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import ksmg, task
from jcbp.ksmg.scenefile import load_scene

ROOT = Path(__file__).resolve().parents[2] / "examples"
DEPTH, ANGLE, VEL, ACC = 0.002, np.pi / 4, 0.05, 0.1


def _linearised(system, constraints, q, t):
    lin = task.linearise(system, list(constraints), jnp.asarray(q), t)
    return np.asarray(lin.e), np.asarray(lin.J_c), np.asarray(lin.e_t)


def _compare(system, variants, n=4, seed=0, atol=1e-10):
    rng = np.random.default_rng(seed)
    lo, hi = system.limits("q_min"), system.limits("q_max")
    for _ in range(n):
        q = rng.uniform(lo, hi)
        t = float(rng.uniform(0.0, 2.5))
        ref = _linearised(system, variants[0], q, t)
        assert np.abs(ref[1]).max() > 0.1  # the Jacobian is not trivially zero
        for v in variants[1:]:
            for a, b in zip(ref, _linearised(system, v, q, t)):
                np.testing.assert_allclose(b, a, rtol=0, atol=atol)


def test_deburring_file_action_and_plain_python_agree():
    L = load_scene(ROOT / "deburring" / "scene.toml")
    (low,) = ksmg.load_tasks(ROOT / "deburring" / "task.task", L.names, start_poses=L.start_poses)
    (act,) = ksmg.load_tasks(ROOT / "deburring" / "task_action.task", L.names, start_poses=L.start_poses)
    cyl, edge = L.primitives["DeburringTool.Cylinder"], L.primitives["Workpiece.Edge"]
    py_action = ksmg.Deburring(tool=cyl, edge=edge, depth=DEPTH, angle=ANGLE, vel=VEL, acc=ACC)
    # plain Python, from the geometry by hand: the faces are the top (+z) and the back (+x)
    a, b = np.asarray(edge.start), np.asarray(edge.end)
    length = float(np.linalg.norm(b - a))
    p1 = a + DEPTH / np.sin(ANGLE) * np.array([-1.0, 0.0, 0.0])  # on the top face
    p2 = a + DEPTH / np.cos(ANGLE) * np.array([0.0, 0.0, -1.0])  # on the back face
    path = task.segment_path(a, b, ACC, VEL)

    def seg(t):
        shift = path(t)[0] - a
        return jnp.asarray(p1) + shift, jnp.asarray(p2) + shift

    plane = task.Plane((p1 + p2) / 2, [np.sin(ANGLE), 0.0, np.cos(ANGLE)])
    plain = task.tangent(cyl, plane, task.Segment(np.zeros(3), np.ones(3), motion=seg))
    assert [c.name for c in low.levels[0]] == [c.name for c in act.levels[0]] == ["tangent_eq", "tangent_iq"]
    for c in (low.levels[0][1], act.levels[0][1], py_action.constraints[1]):  # l/2 ≤ n_B·(P_m − P_B) ≤ h − l/2
        np.testing.assert_allclose([c.lower, c.upper], [plain[1].lower, plain[1].upper], atol=1e-12)
    np.testing.assert_allclose(plain[1].lower, 0.002, atol=1e-12)
    _compare(L.system, [plain, low.levels[0], act.levels[0], py_action.constraints])
    assert act.durations == (pytest.approx(task.trapezoidal_duration(ACC, VEL, length)),)
    assert float(jax.jit(low.stop)(act.durations[0] - 1e-3)) == 0.0 and bool(low.stop(act.durations[0] + 1e-9))


def test_laser_tracing_file_action_and_plain_python_agree():
    L = load_scene(ROOT / "following_a_line" / "scene.toml")
    (tk,) = ksmg.load_tasks(ROOT / "following_a_line" / "task.task", L.names, start_poses=L.start_poses)
    beam = L.primitives["LaserDevice.Beam"]
    p2_ini, p2_end = np.array([0.55, -1.45, 0.0]), np.array([0.55, -0.95, 0.0])
    action = ksmg.LaserTracing(tool=beam, target=task.Segment(p2_ini, p2_end), vel=0.5, acc=0.1)
    path = task.segment_path(p2_ini, p2_end, 0.1, 0.5)
    plain = task.point_on_line(task.Point(np.zeros(3), motion=lambda t: path(t)[0]), beam)
    from_file = [c for c in tk.levels[0] if c.name == "point_on_line"]
    _compare(L.system, [[plain], from_file, list(action.constraints)])
    src = "Constraints\nLaserTracing(tool=LaserDevice.Beam, target=S, vel=0.5, acc=0.1)\n"
    (tk2,) = ksmg.parse_tasks(src, dict(L.names, S=task.Segment(p2_ini, p2_end)))
    _compare(L.system, [[plain], tk2.levels[0]])
    assert tk2.durations == (pytest.approx(path.duration),)


def test_welding_action_is_the_thesis_constraint_pair():
    L = load_scene(ROOT / "welding" / "scene.toml")
    tk, tk2 = ksmg.load_tasks(ROOT / "welding" / "task.toml", L.names, start_poses=L.start_poses)
    torch, seam, top = (L.primitives[k] for k in ("Torch.Axis", "Plate.Seam", "Plate.Top"))
    path = task.segment_path(seam.start, seam.end, 0.32, 0.16)
    target = task.Point(np.zeros(3), poc=seam.poc, motion=lambda t: path(t)[0])
    plain = [
        task.coincident(task.Point(np.zeros(3), poc=torch.poc), target),
        task.angle_line_plane(torch, top, np.pi / 3),
    ]
    _compare(L.system, [plain, tk.levels[0]])
    assert tk.gains["coincident"].K == 5.0 and tk.gains["angle_line_plane"].K == 3.0
    # the second task: the seam's second leg, starting where the first ends
    seam2 = L.primitives["Plate.Seam2"]
    np.testing.assert_allclose(seam2.start, seam.end)
    path2 = task.segment_path(seam2.start, seam2.end, 0.32, 0.16)
    target2 = task.Point(np.zeros(3), poc=seam2.poc, motion=lambda t: path2(t)[0])
    plain2 = [task.coincident(task.Point(np.zeros(3), poc=torch.poc), target2), plain[1]]
    _compare(L.system, [plain2, tk2.levels[0]], seed=1)


def test_actions_check_their_elements():
    L = load_scene(ROOT / "deburring" / "scene.toml")
    cyl, edge = L.primitives["DeburringTool.Cylinder"], L.primitives["Workpiece.Edge"]
    with pytest.raises(TypeError, match="tool must be a Cylinder"):
        ksmg.Deburring(tool=edge, edge=edge, depth=0.002, angle=0.5)
    with pytest.raises(ValueError, match="angle must be in"):
        ksmg.Deburring(tool=cyl, edge=edge, depth=0.002, angle=2.0)
    with pytest.raises(ValueError, match="wide, more than the drill bit"):
        ksmg.Deburring(tool=cyl, edge=edge, depth=0.02, angle=0.3)
    with pytest.raises(TypeError, match="target must be a Point or a Segment"):
        ksmg.LaserTracing(tool=task.Line(np.zeros(3), [0, 0, 1.0]), target=cyl)
    with pytest.raises(ValueError, match="min_angle"):
        ksmg.Welding(
            torch=task.Line(np.zeros(3), [0, 0, 1.0]),
            seam=task.Point(np.zeros(3)),
            plane=task.Plane(np.zeros(3), [0, 0, 1.0]),
            min_angle=2.0,
        )
    p1, p2, rect = ksmg.deburring_surface(edge, 0.002, np.pi / 4)
    assert rect.width == pytest.approx(0.004) and rect.length == pytest.approx(0.095)
    assert np.linalg.norm(p2 - p1) == pytest.approx(0.004)
