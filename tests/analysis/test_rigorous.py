"""Theorem-1 constants in outward-rounded interval arithmetic (analysis.interval, analysis.rigorous).

Oracles: python-flint's arb balls (the interval operations at random floats; the iiwa7 forward
kinematics and its Jacobian / Hessian by central differences at 128 bits, an independent code
path: rotation matrices, not quaternion chains); jax's autodiff f, J, H, D³f; random points of
random boxes for the cell bounds; a deliberately wrong eigenvalue bound and wrong constants, which
must be caught. Small shapes: a few points and cells (the full certificate: benchmarks/certify_rigorous.py).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp.analysis import certify, rigorous, studies
from jcbp.analysis import interval as iv
from jcbp.analysis import theorem1 as T1

flint = pytest.importorskip("flint")
BATCH = 32  # configurations per autodiff call (one shape: one compile per derivative)
arb = flint.arb


@pytest.fixture(scope="module")
def rc():
    return rigorous.RigorousCertifier(studies.system(), studies.case1_task(), chunk=8)


@functools.lru_cache(maxsize=1)
def autodiff():
    tg = studies.case1_task()
    c = tg.constraint()
    sys_ = studies.system()
    from jcbp import kin

    def fq(q):
        return c.fn({tg.poc: kin.system_frame_pose(sys_, q, *tg.poc)}, q, jnp.zeros((), q.dtype))

    J = jax.jacfwd(fq)
    H = jax.jacfwd(J)
    return tuple(jax.jit(jax.vmap(g)) for g in (fq, J, H, jax.jacfwd(H)))  # on BATCH points: one compile each


def _arb_in(x: arb, I: iv.Interval, idx) -> bool:
    return float(I.lo[idx]) <= x.lower() and x.upper() <= float(I.hi[idx])


def test_interval_operations_enclose_arb_at_random_floats():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=200) * 10.0 ** rng.integers(-5, 5, 200), rng.normal(size=200) + 3.0
    A, B = iv.Interval.point(a), iv.Interval.point(b)
    flint.ctx.prec = 200
    ops = {
        "+": (A + B, lambda x, y: x + y),
        "-": (A - B, lambda x, y: x - y),
        "*": (A * B, lambda x, y: x * y),
        "/": (A / B, lambda x, y: x / y),
        "sqrt": ((B.sqr()).sqrt(), lambda x, y: abs(y)),
        "sqr": (A.sqr(), lambda x, y: x * x),
    }
    for name, (I, fn) in ops.items():
        for k in range(len(a)):
            assert _arb_in(fn(arb(a[k]), arb(b[k])), I, k), (name, k)
    c, s = iv.cos_sin_half(a[:20, None], np.array([0.1]))
    for k in range(20):
        sa, ca = ((arb(a[k]) - arb(0.1)) / 2).sin_cos()
        assert _arb_in(ca, c, (k, 0)) and _arb_in(sa, s, (k, 0))
    flint.ctx.prec = 53


def _arb_fk(robot, frame, q, quat_d, pos_d):
    """f(q) of the pose task in arb with rotation matrices (Rodrigues), at 128 bits."""

    def mat(x):
        return [[arb(float(x[i][j])) if not isinstance(x[i][j], arb) else x[i][j] for j in range(3)] for i in range(3)]

    def mm(A, B):
        return [[sum((A[i][k] * B[k][j] for k in range(3)), arb(0)) for j in range(3)] for i in range(3)]

    def mv(A, v):
        return [sum((A[i][k] * v[k] for k in range(3)), arb(0)) for i in range(3)]

    def qmat(qq):
        qq = [arb(float(x)) for x in qq]
        n = (sum((x * x for x in qq), arb(0))).sqrt()
        w, x, y, z = (v / n for v in qq)
        return [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]

    def rot(axis, ang):
        ax = [arb(float(v)) for v in axis]
        n = (sum((v * v for v in ax), arb(0))).sqrt()
        x, y, z = (v / n for v in ax)
        s, c = ang.sin_cos()
        C = 1 - c
        return [
            [c + C * x * x, C * x * y - s * z, C * x * z + s * y],
            [C * x * y + s * z, c + C * y * y, C * y * z - s * x],
            [C * x * z - s * y, C * y * z + s * x, c + C * z * z],
        ]

    fi = robot.frame_index(frame)
    R, p = qmat(robot.base_quat), [arb(float(v)) for v in robot.base_pos]
    for b in sorted(robot.ancestors(robot.frame_body[fi])):
        p = [pi + di for pi, di in zip(p, mv(R, [arb(float(v)) for v in robot.body_pos[b]]))]
        R = mm(R, qmat(robot.body_quat[b]))
        for j in robot.body_joints[b]:
            jp = [arb(float(v)) for v in robot.joint_pos[j]]
            anchor = [pi + di for pi, di in zip(p, mv(R, jp))]
            R = mm(R, rot(robot.joint_axis[j], q[j] - arb(float(robot.qpos0[j]))))
            p = [ai - di for ai, di in zip(anchor, mv(R, jp))]
    p = [pi + di for pi, di in zip(p, mv(R, [arb(float(v)) for v in robot.frame_pos[fi]]))]
    R = mm(R, qmat(robot.frame_quat[fi]))
    # unit quaternion of R (η the largest component's formula: here the trace or R_yy branch is fine)
    t = R[0][0] + R[1][1] + R[2][2]
    cands = [
        [1 + t, R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1]],
        [R[2][1] - R[1][2], 1 + R[0][0] - R[1][1] - R[2][2], R[0][1] + R[1][0], R[0][2] + R[2][0]],
        [R[0][2] - R[2][0], R[0][1] + R[1][0], 1 - R[0][0] + R[1][1] - R[2][2], R[1][2] + R[2][1]],
        [R[1][0] - R[0][1], R[0][2] + R[2][0], R[1][2] + R[2][1], 1 - R[0][0] - R[1][1] + R[2][2]],
    ]
    k = int(np.argmax([float(t.mid()), float(R[0][0].mid()), float(R[1][1].mid()), float(R[2][2].mid())]))
    v = cands[k]
    qo = [x / (2 * v[k].sqrt()) for x in v]
    qd = [arb(float(x)) for x in quat_d]
    if float(sum((a * b for a, b in zip(qo, qd)), arb(0)).mid()) < 0:
        qo = [-x for x in qo]
    eta, eps, eta_d, eps_d = qo[0], qo[1:], qd[0], qd[1:]
    cr = [
        eps_d[1] * eps[2] - eps_d[2] * eps[1],
        eps_d[2] * eps[0] - eps_d[0] * eps[2],
        eps_d[0] * eps[1] - eps_d[1] * eps[0],
    ]
    e_o = [eta * eps_d[i] - eta_d * eps[i] - cr[i] for i in range(3)]
    return [p[i] - arb(float(pos_d[i])) for i in range(3)] + [-x for x in e_o]


def test_pose_jets_enclose_arb_fk_and_its_differences_and_autodiff(rc):
    rng = np.random.default_rng(1)
    qs = studies.q_star()[None] + 0.4 * rng.normal(size=(BATCH, 7))
    (f, J, H, D3), _, _ = iv.pose_jets(rc.robot, rc.frame, rc._quat_d, qs, pos_d=rc._pos_d)
    fq, Jq, Hq, D3q = autodiff()
    for name, I, fn in (("f", f, fq), ("J", J, Jq), ("H", H, Hq), ("D3", D3, D3q)):
        ref = np.asarray(fn(jnp.asarray(qs)))
        assert np.all(I.contains(ref, atol=1e-13)), name  # jax's float64 values, to their rounding
        assert np.all(I.hi - I.lo < 1e-12), name  # and the enclosures are tight
    flint.ctx.prec = 128
    try:
        eps = arb(2.0) ** -40
        for n, q in enumerate(qs[:1]):  # one point: each arb FK is ~0.1 s of Python
            qa = [arb(float(x)) for x in q]
            fa = _arb_fk(rc.robot, rc.frame, qa, rc._quat_d, rc._pos_d)
            for i in range(6):
                assert _arb_in(fa[i], f, (n, i)), ("f", i)
            for j in range(7):  # central differences at 128 bits: truncation ~eps² ‖D³f‖ ≈ 1e-24
                up = _arb_fk(
                    rc.robot, rc.frame, [x + eps if k == j else x for k, x in enumerate(qa)], rc._quat_d, rc._pos_d
                )
                dn = _arb_fk(
                    rc.robot, rc.frame, [x - eps if k == j else x for k, x in enumerate(qa)], rc._quat_d, rc._pos_d
                )
                for i in range(6):
                    d = (up[i] - dn[i]) / (2 * eps)
                    assert float(J.lo[n, i, j]) - 1e-20 <= d.mid() <= float(J.hi[n, i, j]) + 1e-20, ("J", i, j)
    finally:
        flint.ctx.prec = 53


def test_rigorous_derivative_bounds_cover_the_float_ones(rc):
    fl = certify.derivative_bounds(studies.system(), studies.case1_task())
    for k in ("K3", "K4", "P3", "P4", "O3", "O4"):
        a, b = getattr(rc.derivs, k), getattr(fl, k)
        assert a >= b and a <= b * (1 + 1e-12), k


def test_cell_bounds_hold_at_random_points_of_random_boxes(rc):
    rng = np.random.default_rng(2)
    C = studies.q_star()[None] + 0.05 * rng.normal(size=(2, 7))
    h = np.full((2, 7), 0.004)
    cen, bnd = rc._cells(C, h)
    _, Jq, Hq, _ = autodiff()
    for k in range(2):
        pts = C[k] + h[k] * rng.uniform(-1, 1, size=(BATCH, 7))
        pts[:8] = C[k] + h[k] * np.sign(rng.normal(size=(8, 7)))  # corners too
        Jv, Hv = (np.asarray(fn(jnp.asarray(pts))) for fn in (Jq, Hq))
        lam = np.linalg.eigvalsh(Jv @ np.swapaxes(Jv, -1, -2))
        assert np.all(lam[:, 0] >= bnd[k, 0]) and np.all(np.sqrt(lam[:, -1]) <= bnd[k, 1])
        assert np.abs(np.linalg.eigvalsh(0.5 * (Hv + np.swapaxes(Hv, -1, -2)))).max() <= bnd[k, 2]
        # the bounds are near the attained values (second-order cells): within 15 % here
        assert bnd[k, 0] > 0.85 * cen[k, 0] and bnd[k, 1] < 1.15 * cen[k, 1] and bnd[k, 2] < 1.15 * cen[k, 2]


def test_a_wrong_eigenvalue_bound_is_not_verified():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    B = A @ A.T + 0.1 * np.eye(6)
    lam = np.linalg.eigvalsh(B)
    I = iv.Interval.point(np.stack([B, B]))
    s_ok, s_bad = np.array([lam[0] * (1 - 1e-6)] * 2), np.array([lam[0] * (1 + 1e-6)] * 2)
    assert np.all(rigorous.cholesky_ok(rigorous._shift(I, s_ok, +1)))
    assert not np.any(rigorous.cholesky_ok(rigorous._shift(I, s_bad, +1)))  # λ_min ≥ s_bad is false: caught
    assert not np.any(rigorous.cholesky_ok(rigorous._shift(I, np.array([lam[-1] * (1 - 1e-6)] * 2), -1)))
    lo, hi = rigorous.eig_bounds(I, "min"), rigorous.eig_bounds(I, "max")
    assert np.all(lo <= lam[0]) and np.all(lo > lam[0] * (1 - 1e-9)) and np.all(hi >= lam[-1])


def test_certified_constants_hold_and_a_wrong_constant_is_refuted(rc):
    reg = T1.Region.around(studies.q_star(), 0.003)
    cc = rc.constants(reg, tol=0.05, max_cells=4, splits=1)
    k = cc.constants
    assert k.status == "ok" and k.sigma_star > 0
    pts = reg.q_lo + (reg.q_hi - reg.q_lo) * np.random.default_rng(4).uniform(size=(16, 7))
    claims = dict(sigma_star=k.sigma_star, delta=k.delta, mu_q=k.mu)
    assert rc.refuted(pts, **claims) == dict(sigma_star=False, delta=False, mu_q=False)
    centre = 0.5 * (reg.q_lo + reg.q_hi)
    cen, _ = rc._cells(centre[None], np.full((1, 7), 1e-6))  # the values at the centre
    wrong = dict(sigma_star=cen[0, 0] * 1.01, delta=cen[0, 1] * 0.99, mu_q=cen[0, 2] * 0.99)  # 1 % too optimistic
    assert rc.refuted(centre[None], **wrong) == dict(sigma_star=True, delta=True, mu_q=True)


def test_rounded_up_levels_and_reference_bounds_cover_the_float_ones():
    c = T1.Constants(sigma_star=0.0342, delta=1.1134, delta_prime=32.6, omega=0.0063, mu=1.0053, nu=1.2312, m=6,
                     status="ok", samples=0)  # fmt: skip
    fl, rg = T1.priority_constants(c, (3, 3)), rigorous.priority_constants(c, (3, 3))
    for k in ("delta_prime", "omega", "nu"):
        a, b = getattr(rg, k), getattr(fl, k)
        assert b <= a <= b * (1 + 1e-13), k
    v, acc = rigorous.sinusoid_reference_bounds(studies.A_TV, studies.P_TV)
    _, speed, accel = studies.moving_target()
    assert speed <= v <= speed * (1 + 1e-15) and accel <= acc <= accel * (1 + 1e-15)
    flint.ctx.prec = 200
    w = 2 * arb.pi() / arb(studies.P_TV)
    assert arb(studies.A_TV) * w < v and arb(studies.A_TV) * w * w < acc  # above the exact values
    flint.ctx.prec = 53
