"""Outward-rounded interval arithmetic over numpy arrays, and the pose task's derivatives enclosed in it.

Why an interval type of our own rather than python-flint's `arb` balls throughout: the certifier
evaluates, per cell, 2ⁿ vertex matrices (128 for the iiwa7) and their eigenvalue bounds; in numpy
these are a few vectorised operations over thousands of cells at once, while one `arb` object per
entry would be ~10⁷ Python-level operations per chunk. Rigour comes from IEEE 754: +, −, ×, ÷ and
√ of float64 are correctly rounded, so the exact result of an operation on two floats lies within
one ulp of the computed one; every operation here moves the lower end one ulp down and the upper
end one ulp up (`np.nextafter`), on every element, separately (no fused or reordered sums: a sum
is a chain of interval additions). The only transcendental functions, cos and sin of the joint
angles, are not correctly rounded in libm: they are taken from `arb` (python-flint), whose balls
are rigorous, and widened to floats outward. An `Interval` holds lo ≤ hi arrays of one shape.

`pose_jets` encloses, at points c (N, n), f(c), J(c) = Df, H(c) = D²f and D³f of a pose task's
f(q) = [p(q) − p_d; −e_o(q)] on a revolute chain, by the closed forms of `certify`'s docstring:
for sorted joint indices i₁ ≤ … ≤ i_k, ∂ᵏp = a_{i₁} × (… (a_{i_k} × (p − o_{i_k}))) and
∂ᵏp_o = 2⁻ᵏ (0, a_{i₁}) ⊗ … ⊗ (0, a_{i_k}) ⊗ p_o (world axes a_j, anchors o_j, the flange's unit
quaternion p_o); e_o is linear in p_o, with the goal quaternion's float coefficients as given.
The kinematics enclosed is the model's in exact arithmetic with its quaternions and joint axes
normalised exactly (jcbp normalises the quaternions too, not the axes, which are unit to rounding;
its float64 FK equals the enclosed one to ~1e-16; the tests compare with jax's autodiff and arb).
"""

from __future__ import annotations

import itertools

import numpy as np

_INF = np.inf


def _dn(x):
    return np.nextafter(x, -_INF)


def _up(x):
    return np.nextafter(x, _INF)


class Interval:
    """[lo, hi] elementwise (numpy arrays of one shape); operations round outward."""

    __slots__ = ("lo", "hi")

    def __init__(self, lo, hi=None):
        lo = np.asarray(lo, float)
        hi = lo if hi is None else np.asarray(hi, float)
        self.lo, self.hi = np.broadcast_arrays(lo, hi)

    @classmethod
    def point(cls, x):
        """The exact float(s) x (no widening: a float is exactly representable)."""
        return cls(np.asarray(x, float))

    @property
    def shape(self):
        return self.lo.shape

    @property
    def mid(self):
        return 0.5 * (self.lo + self.hi)

    @property
    def rad(self):
        return _up(0.5 * (self.hi - self.lo))

    def mag(self):
        """max |x| over the interval (an upper bound, exact as a float)."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def __getitem__(self, k):
        return Interval(self.lo[k], self.hi[k])

    def contains(self, x, atol=0.0):
        x = np.asarray(x, float)
        return (self.lo - atol <= x) & (x <= self.hi + atol)

    @staticmethod
    def _as(x):
        return x if isinstance(x, Interval) else Interval.point(x)

    def __add__(self, o):
        o = Interval._as(o)
        return Interval(_dn(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __neg__(self):
        return Interval(-self.hi, -self.lo)

    def __sub__(self, o):
        o = Interval._as(o)
        return Interval(_dn(self.lo - o.hi), _up(self.hi - o.lo))

    def __rsub__(self, o):
        return Interval._as(o) - self

    def __mul__(self, o):
        o = Interval._as(o)
        p = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
        return Interval(_dn(np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))),
                        _up(np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))))  # fmt: skip

    __rmul__ = __mul__

    def __truediv__(self, o):
        o = Interval._as(o)
        if np.any((o.lo <= 0) & (o.hi >= 0)):
            raise ZeroDivisionError("interval division by an interval containing 0")
        p = (self.lo / o.lo, self.lo / o.hi, self.hi / o.lo, self.hi / o.hi)
        return Interval(_dn(np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))),
                        _up(np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))))  # fmt: skip

    def sqr(self):
        lo2, hi2 = self.lo * self.lo, self.hi * self.hi
        straddle = (self.lo <= 0) & (self.hi >= 0)
        lo = np.where(straddle, 0.0, _dn(np.minimum(lo2, hi2)))
        return Interval(lo, _up(np.maximum(lo2, hi2)))

    def sqrt(self):
        """√ of the non-negative part (callers pass intervals that are ≥ 0 in exact arithmetic)."""
        return Interval(_dn(np.sqrt(np.maximum(self.lo, 0.0))), _up(np.sqrt(np.maximum(self.hi, 0.0))))

    def sum(self, axis):
        """Σ along `axis` as a chain of interval additions."""
        lo, hi = np.moveaxis(self.lo, axis, 0), np.moveaxis(self.hi, axis, 0)
        out = Interval(lo[0], hi[0])
        for k in range(1, lo.shape[0]):
            out = out + Interval(lo[k], hi[k])
        return out

    def swap(self, a=-1, b=-2):
        return Interval(np.swapaxes(self.lo, a, b), np.swapaxes(self.hi, a, b))

    def expand(self, axis):
        return Interval(np.expand_dims(self.lo, axis), np.expand_dims(self.hi, axis))


def concat(xs, axis=0):
    return Interval(np.concatenate([x.lo for x in xs], axis), np.concatenate([x.hi for x in xs], axis))


def stack(xs, axis=0):
    return Interval(np.stack([x.lo for x in xs], axis), np.stack([x.hi for x in xs], axis))


def matmul(A: Interval, B: Interval) -> Interval:
    """(…, i, k) @ (…, k, j) with outward rounding (a chain of additions over k)."""
    return (A.expand(-1) * B.expand(-3)).sum(-2)


def cos_sin_half(x, x0, prec=80):
    """Enclosures of cos((x − x0)/2) and sin((x − x0)/2) for floats x (N, n), x0 (n,), from arb balls
    (the difference taken in arb, so no float rounding)."""
    from flint import arb, ctx

    x = np.asarray(x, float)
    x0 = np.broadcast_to(np.asarray(x0, float), x.shape)
    old = ctx.prec
    ctx.prec = prec
    try:
        lo_c, hi_c, lo_s, hi_s = (np.empty(x.shape) for _ in range(4))
        for idx, v in np.ndenumerate(x):
            s, c = ((arb(float(v)) - arb(float(x0[idx]))) / 2).sin_cos()
            lo_c[idx], hi_c[idx] = float(c.lower()), float(c.upper())
            lo_s[idx], hi_s[idx] = float(s.lower()), float(s.upper())
    finally:
        ctx.prec = old
    return Interval(_dn(lo_c), _up(hi_c)), Interval(_dn(lo_s), _up(hi_s))  # float() of an endpoint rounds


# quaternions (η, εx, εy, εz) and 3-vectors as Intervals with the component on axis −1 ----------
def _c(x, i):
    return x[..., i]


def cross(a: Interval, b: Interval) -> Interval:
    return stack(
        [
            _c(a, 1) * _c(b, 2) - _c(a, 2) * _c(b, 1),
            _c(a, 2) * _c(b, 0) - _c(a, 0) * _c(b, 2),
            _c(a, 0) * _c(b, 1) - _c(a, 1) * _c(b, 0),
        ],
        -1,
    )


def qmul(a: Interval, b: Interval) -> Interval:
    aw, ax, ay, az = (_c(a, i) for i in range(4))
    bw, bx, by, bz = (_c(b, i) for i in range(4))
    return stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def qrot(qn: Interval, v: Interval) -> Interval:
    """R(q) v for a unit quaternion q (enclosed): v + 2w (ε × v) + 2 ε × (ε × v)."""
    eps = stack([_c(qn, 1), _c(qn, 2), _c(qn, 3)], -1)
    t = cross(eps, v) * 2.0
    return v + _c(qn, 0).expand(-1) * t + cross(eps, t)


def normalise(x) -> Interval:
    """x/‖x‖ for a float vector x (last axis) — encloses the exact unit vector."""
    x = Interval.point(x)
    n = x.sqr().sum(-1).sqrt()
    return x / n.expand(-1)


def pose_jets(robot, frame: str, quat_d, c, pos_d=None, order: int = 3):
    """Enclosures (f (N, 6), J (N, 6, n), H (N, 6, n, n), D3 (N, 6, n, n, n)) at configurations c (N, n)
    of f(q) = [p(q) − pos_d; −e_o(q)] (the `task.cartesian_pose` rows, e_o on quat_d's hemisphere:
    ValueError if ⟨p_o, p_o,d⟩'s enclosure contains 0); pos_d None: 0. The chain must be every joint
    of `robot`, all revolute. Also returns the unit quaternion p_o (N, 4) (on quat_d's hemisphere)."""
    from ..kin.model import REVOLUTE

    c = np.atleast_2d(np.asarray(c, float))
    N, n = c.shape
    fi = robot.frame_index(frame)
    bodies = sorted(robot.ancestors(robot.frame_body[fi]))
    chain = [j for b in bodies for j in robot.body_joints[b]]
    if chain != list(range(robot.dof)) or any(robot.joint_type[j] != REVOLUTE for j in chain) or n != robot.dof:
        raise ValueError("pose_jets: the frame's chain must be all of the robot's joints, revolute, in order")
    ch, sh = cos_sin_half(c, robot.qpos0)
    Q = normalise(np.broadcast_to(robot.base_quat, (N, 4)))
    P = Interval.point(np.broadcast_to(robot.base_pos, (N, 3)))
    axes, anchors = {}, {}
    Rs = {}
    for b in bodies:
        par = robot.body_parent[b]
        if par >= 0:
            Q, P = Rs[par]
        P = P + qrot(Q, Interval.point(np.broadcast_to(robot.body_pos[b], (N, 3))))
        Q = qmul(Q, normalise(np.broadcast_to(robot.body_quat[b], (N, 4))))
        for j in robot.body_joints[b]:
            nj = normalise(np.broadcast_to(robot.joint_axis[j], (N, 3)))
            jp = Interval.point(np.broadcast_to(robot.joint_pos[j], (N, 3)))
            axes[j] = qrot(Q, nj)
            anchors[j] = P + qrot(Q, jp)
            E = stack([ch[:, j], sh[:, j] * nj[..., 0], sh[:, j] * nj[..., 1], sh[:, j] * nj[..., 2]], -1)
            Q = qmul(Q, E)
            P = anchors[j] - qrot(Q, jp)
        Rs[b] = (Q, P)
    Q, P = Rs[robot.frame_body[fi]]
    p = P + qrot(Q, Interval.point(np.broadcast_to(robot.frame_pos[fi], (N, 3))))
    po = qmul(Q, normalise(np.broadcast_to(robot.frame_quat[fi], (N, 4))))
    qd = np.asarray(quat_d, float)
    qd_i = Interval.point(qd)  # as jcbp takes it: e_o is linear in p_o with these exact coefficients
    dot = (po * Interval.point(np.broadcast_to(qd, (N, 4)))).sum(-1)
    if np.any((dot.lo <= 0) & (dot.hi >= 0)):
        raise ValueError("pose_jets: ⟨p_o, p_o,d⟩ may be 0 at a point: the quaternion error is not smooth there")
    sgn = np.where(dot.lo > 0, 1.0, -1.0)[:, None]
    po = Interval(np.where(sgn > 0, po.lo, -po.hi), np.where(sgn > 0, po.hi, -po.lo))

    def orient_rows(x):  # −e_o(x) with e_o = η ε_d − η_d ε − ε_d × ε, linear in the quaternion x (…, 4)
        eta = _c(x, 0).expand(-1)
        eps = stack([_c(x, 1), _c(x, 2), _c(x, 3)], -1)
        eps_d = Interval(np.broadcast_to(qd_i.lo[..., 1:], eps.shape), np.broadcast_to(qd_i.hi[..., 1:], eps.shape))
        eta_d = Interval(np.broadcast_to(qd_i.lo[..., :1], eps.shape), np.broadcast_to(qd_i.hi[..., :1], eps.shape))
        return -(eta * eps_d - eta_d * eps - cross(eps_d, eps))

    def w(j, shape):  # ½ (0, a_j) broadcast to shape's leading axes
        a = axes[j] * 0.5
        z = Interval(np.zeros(a.shape[:-1]))
        q = stack([z, a[..., 0], a[..., 1], a[..., 2]], -1)
        return Interval(np.broadcast_to(q.lo, shape), np.broadcast_to(q.hi, shape))

    pd = np.zeros(3) if pos_d is None else np.asarray(pos_d, float)
    f = concat([p - Interval.point(np.broadcast_to(pd, (N, 3))), orient_rows(po)], -1)
    # first order: P1[j] = a_j × (p − o_j), Q1[j] = ½(0, a_j) ⊗ p_o
    P1 = {j: cross(axes[j], p - anchors[j]) for j in range(n)}
    Q1 = {j: qmul(w(j, po.shape), po) for j in range(n)}
    out = [f]

    def assemble(Pk, Qk, k):
        shape = (N, 6) + (n,) * k
        lo, hi = np.empty(shape), np.empty(shape)
        rows = {key: concat([Pk[key], orient_rows(Qk[key])], -1) for key in Pk}

        for idx in itertools.product(range(n), repeat=k):
            key = tuple(sorted(idx))
            row = rows[key]
            lo[(slice(None), slice(None)) + idx] = row.lo
            hi[(slice(None), slice(None)) + idx] = row.hi
        return Interval(lo, hi)

    Pk = {(j,): P1[j] for j in range(n)}
    Qk = {(j,): Q1[j] for j in range(n)}
    for k in range(1, order + 1):
        if k > 1:
            Pk = {(i,) + key: cross(axes[i], Pk[key]) for key in list(Pk) for i in range(n) if i <= key[0]}
            Qk = {(i,) + key: qmul(w(i, po.shape), Qk[key]) for key in list(Qk) for i in range(n) if i <= key[0]}
        out.append(assemble(Pk, Qk, k))
    return tuple(out), po, dict(axes=axes, anchors=anchors, p=p)
