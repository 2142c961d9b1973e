"""A scene: the robots of a System plus fixed obstacles, compiled into one MuJoCo model.

MuJoCo's compiler attaches each robot's file at its base placement (prefix `<robot>/`) and adds
the obstacles to the world body, so q of the System is the scene model's qpos. The model serves
three things: signed distances between every geom pair MuJoCo's filters keep — robot–obstacle,
robot–robot and each robot's own pairs (`scene_distances`, the rows of `task.collision`) — the
collision status of the approach search, and MuJoCo offscreen rendering (`plot.render`).

Distances. MJX's narrow phase with a large margin gives the exact signed distance of
sphere/capsule/plane pairs. For a pair with a box MJX resolves only contact (a placeholder of 1 m
while apart), so sphere–box and capsule–box pairs are computed here from MJX's geom poses (the
point-to-box distance along the capsule's segment is convex; a fixed golden-section search finds
its minimum) and checked against MuJoCo C's `mj_geomDistance` in the tests. While such a pair
penetrates, the value is the deepest point's depth minus the radius (negative, zero at contact
like MuJoCo's, but not MuJoCo's minimal-translation depth). Box–box and box–plane
pairs keep MJX's contact-only value; `Scene.pair_kinds` says which pairs those are.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .dynamics import DISTANCE_MARGIN, _contact, _mjx
from .model import _spec, _unit_quat, _vec
from .system import System

OBSTACLE_TYPES = ("sphere", "capsule", "box", "plane")
_SIZE_LEN = {"sphere": 1, "capsule": 2, "box": 3, "plane": 2}


@dataclass(frozen=True)
class Obstacle:
    """A fixed collision geom in the world.

    type: "sphere" (size = (radius,)), "capsule" (size = (radius, half-length) along its local z),
    "box" (size = half-extents (3,)) or "plane" (size = half-extents (2,) of the drawn patch; the
    distance is to the infinite plane, its normal is the local z axis). pos (3,) [m], quat (4,)
    (η, εx, εy, εz).
    """

    name: str
    type: str
    size: tuple
    pos: tuple = (0.0, 0.0, 0.0)
    quat: tuple = (1.0, 0.0, 0.0, 0.0)
    rgba: tuple = (0.6, 0.6, 0.65, 1.0)

    def __post_init__(self):
        if self.type not in OBSTACLE_TYPES:
            raise ValueError(f"obstacle {self.name!r}: type must be one of {OBSTACLE_TYPES}, got {self.type!r}")
        size = tuple(float(s) for s in np.atleast_1d(np.asarray(self.size, dtype=np.float64)))
        if len(size) != _SIZE_LEN[self.type] or not all(np.isfinite(s) and s > 0 for s in size):
            raise ValueError(
                f"obstacle {self.name!r}: a {self.type} needs {_SIZE_LEN[self.type]} positive finite "
                f"size values, got {self.size}"
            )
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pos", tuple(float(x) for x in _vec(self.pos, 3, f"obstacle {self.name!r} pos")))
        object.__setattr__(self, "quat", tuple(float(x) for x in _unit_quat(self.quat, f"obstacle {self.name!r} quat")))
        object.__setattr__(self, "rgba", tuple(float(x) for x in self.rgba))


@dataclass(frozen=True, eq=False)
class Scene:
    """Robots (a System) and obstacles. allow: geom-name pairs whose contact the task intends (the
    torch on the workpiece, a tool on its part), left out of the distances. Static: hash and
    equality by the compiled model's key, so a Scene can be a static argument of jitted functions."""

    system: System
    obstacles: tuple = ()
    allow: tuple = ()
    _key: tuple = field(init=False, repr=False)

    def __post_init__(self):
        obstacles = tuple(self.obstacles)
        for o in obstacles:
            if not isinstance(o, Obstacle):
                raise TypeError(f"Scene obstacles must be kin.Obstacle, got {type(o).__name__}")
        names = [o.name for o in obstacles]
        if len(set(names)) != len(names):
            raise ValueError(f"obstacle names must be unique, got {names}")
        object.__setattr__(self, "obstacles", obstacles)
        robots = tuple(
            (
                r.name,
                r.mjcf_path,
                tuple(np.round(np.asarray(r.base_pos), 12)),
                tuple(np.round(np.asarray(r.base_quat), 12)),
            )
            for r in self.system.robots
        )
        allow = tuple(tuple(sorted((str(a), str(b)))) for a, b in self.allow)
        object.__setattr__(self, "allow", allow)
        object.__setattr__(self, "_key", (robots, obstacles, bool(jax.config.jax_enable_x64), allow))
        if allow:
            import mujoco

            m = self.model
            known = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)}
            bad = sorted({n for pair in allow for n in pair} - known)
            if bad:
                raise ValueError(
                    f"Scene allow: unknown geoms {bad}; geoms are named '<robot>/<geom>' or 'obstacle/<name>'"
                )

    def __hash__(self):
        return hash(self._key)

    def __eq__(self, other):
        return isinstance(other, Scene) and self._key == other._key

    @property
    def model(self):
        """The compiled MuJoCo model (MjModel), qpos = the System's q."""
        return _compile(self._key)

    @property
    def pairs(self):
        """Geom pairs (P, 2) whose distances `scene_distances` reports, and their names."""
        lay = _layout(self._key)
        return lay.pairs, lay.names

    @property
    def pair_kinds(self):
        """Per pair: "mjx" (exact, MJX), "box" (exact, sphere/capsule–box here), "contact-only" (a box
        with a box or a plane: MJX resolves contact only, a placeholder of 1 m while apart)."""
        return _layout(self._key).kinds


@functools.lru_cache(maxsize=16)
def _compile(key, margin: float | None = None):
    import mujoco

    robots, obstacles = key[0], key[1]
    spec = mujoco.MjSpec()
    spec.modelname = "jcbp_scene"
    for name, path, pos, quat in robots:
        child = _spec(path)
        frame = spec.worldbody.add_frame(pos=list(pos), quat=list(quat))
        spec.attach(child, prefix=f"{name}/", frame=frame)
    gtype = {
        "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
        "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
        "box": mujoco.mjtGeom.mjGEOM_BOX,
        "plane": mujoco.mjtGeom.mjGEOM_PLANE,
    }
    for o in obstacles:
        size = list(o.size) + [0.0] * (3 - len(o.size))
        if o.type == "plane":
            size[2] = 0.05  # grid spacing of the drawn patch
        spec.worldbody.add_geom(
            name=f"obstacle/{o.name}",
            type=gtype[o.type],
            size=size,
            pos=list(o.pos),
            quat=list(o.quat),
            rgba=list(o.rgba),
        )
    # what renderings need (no effect on contacts): a sky gradient instead of a black void, a key
    # light from above with shadows and a fill light from the side
    spec.add_texture(
        name="jcbp_sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.93, 0.95, 0.98],
        rgb2=[0.62, 0.68, 0.78],
        width=64,
        height=64,
    )
    spec.worldbody.add_light(pos=[0.0, 0.0, 4.0], dir=[0.0, 0.0, -1.0], diffuse=[0.6, 0.6, 0.6], castshadow=True)
    spec.worldbody.add_light(pos=[3.0, -3.0, 2.0], dir=[-0.6, 0.6, -0.4], diffuse=[0.25, 0.25, 0.25], castshadow=False)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    m = spec.compile()
    if margin is not None:
        m.geom_margin[:] = margin
    return m


@dataclass(frozen=True)
class _Layout:
    pairs: np.ndarray  # (P, 2) geom ids
    names: list
    kinds: tuple
    slot: np.ndarray  # MJX contact slot → pair index
    box_pairs: np.ndarray  # (B, 2): (primitive geom, box geom) for the pairs computed here
    box_index: np.ndarray  # (B,) their pair indices


@functools.lru_cache(maxsize=16)
def _mjx_scene(key):
    mjx = _mjx()
    m = _compile(key, DISTANCE_MARGIN)
    with jax.ensure_compile_time_eval():
        return mjx.put_model(m)


def _traced_contact_geoms(key):
    """The geom pair of every MJX contact slot, from running MJX's collision once op by op (slow:
    tens of seconds on a cold CPU for a few dozen pairs)."""
    mjx = _mjx()
    mx = _mjx_scene(key)
    with jax.ensure_compile_time_eval():
        d = mjx.collision(mx, mjx.kinematics(mx, mjx.make_data(mx)))
    return np.asarray(_contact(d).geom)


def _static_contact_geoms(m):
    """The same slots computed from MJX's static grouping (its `_geom_groups` and collision
    functions' `ncon`, contacts concatenated by condim as `mjx.collision` does) in numpy, or None
    when this MJX has no such internals (then `_traced_contact_geoms`). A test checks both agree."""
    import mujoco

    _mjx()  # the package first, quietly
    try:
        from mujoco.mjx._src import collision_driver as cd
    except ImportError:
        return None
    groups = getattr(cd, "_geom_groups", None)
    funcs = getattr(cd, "_COLLISION_FUNC", None)
    if (
        groups is None
        or funcs is None
        or int(getattr(cd, "_numeric")(m, "max_geom_pairs")) > -1
        or int(cd._numeric(m, "max_contact_points")) > -1
    ):
        return None
    by_condim = {}
    for k, ids in groups(m).items():
        func = funcs.get(k.types)
        if func is None or k.types[0] == int(mujoco.mjtGeom.mjGEOM_HFIELD):
            return None
        g = np.repeat(np.asarray(ids)[:, :2], func.ncon, axis=0)
        by_condim.setdefault(k.condim, []).append(g)
    if not by_condim:
        return np.zeros((0, 2), dtype=int)
    return np.concatenate([g for c in sorted(by_condim) for g in by_condim[c]])


@functools.lru_cache(maxsize=16)
def _layout(key) -> _Layout:
    import mujoco

    m = _compile(key, DISTANCE_MARGIN)
    geom = _static_contact_geoms(m)
    if geom is None:
        geom = _traced_contact_geoms(key)
    pairs, slot = np.unique(np.sort(geom, axis=1), axis=0, return_inverse=True)
    BOX, PRIM = int(mujoco.mjtGeom.mjGEOM_BOX), (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE))
    kinds, box_pairs, box_index = [], [], []
    for i, (a, b) in enumerate(pairs):
        ta, tb = int(m.geom_type[a]), int(m.geom_type[b])
        if BOX in (ta, tb) and (ta in PRIM or tb in PRIM):
            kinds.append("box")
            box_pairs.append((a, b) if tb == BOX else (b, a))
            box_index.append(i)
        elif BOX in (ta, tb):
            kinds.append("contact-only")
        else:
            kinds.append("mjx")
    names = [
        (
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(a)) or f"geom{a}",
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(b)) or f"geom{b}",
        )
        for a, b in pairs
    ]
    allow = set(key[3])
    keep = np.array([tuple(sorted(n)) not in allow for n in names], dtype=bool)
    new = np.where(keep, np.cumsum(keep) - 1, keep.sum())  # allowed pairs go to a dropped segment
    box = [(bp, new[i]) for bp, i in zip(box_pairs, box_index) if keep[i]]
    return _Layout(
        pairs[keep],
        [n for n, k in zip(names, keep) if k],
        tuple(k for k, kp in zip(kinds, keep) if kp),
        new[slot.reshape(-1)],
        np.asarray([b for b, _ in box], dtype=int).reshape(-1, 2),
        np.asarray([i for _, i in box], dtype=int),
    )


_GOLDEN = 0.6180339887498949


def _point_box(p, c, R, h):
    """Signed distance of point p to the box (centre c, rotation R, half-extents h)."""
    x = R.T @ (p - c)
    qd = jnp.abs(x) - h
    outside = jnp.linalg.norm(jnp.maximum(qd, 0.0) + 1e-300) * (jnp.max(qd) > 0)
    return outside + jnp.minimum(jnp.max(qd), 0.0)


def primitive_box_distance(a, b, radius, c, R, h, iters: int = 60):
    """Signed distance between a capsule (segment a→b, radius; a sphere when a = b) and a box:
    min over s ∈ [0, 1] of the point-to-box distance of a + s(b − a), minus the radius. The
    minimum is found by a fixed golden-section search (the function is convex in s); the value at
    the minimiser is differentiable in the poses (envelope theorem: s* carries no gradient)."""
    f = lambda s: _point_box(a + s * (b - a), c, R, h)  # noqa: E731

    def body(_, lohi):
        lo, hi = lohi
        m1, m2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
        left = f(m1) < f(m2)
        return jnp.where(left, lo, m1), jnp.where(left, m2, hi)

    lo, hi = jax.lax.fori_loop(0, iters, body, (jnp.zeros((), a.dtype), jnp.ones((), a.dtype)))
    s = jax.lax.stop_gradient(0.5 * (lo + hi))
    cands = jnp.stack([jnp.zeros_like(s), s, jnp.ones_like(s)])
    return jnp.min(jax.vmap(f)(cands)) - radius


def check_scene_q(scene: Scene, q):
    q = jnp.asarray(q)
    if q.shape != (scene.system.dof,):
        raise ValueError(
            f"scene of {list(scene.system.names)} has {scene.system.dof} DoF: q must have shape "
            f"({scene.system.dof},), got {q.shape}"
        )
    return q


@functools.partial(jax.jit, static_argnames=("scene",))
def scene_distances(scene: Scene, q: Float[ArrayLike, " n"]) -> Float[Array, " P"]:
    """Signed distance (P,) [m] of every geom pair of the scene that MuJoCo's filters keep
    (negative = penetration), in the order of `scene.pairs`."""
    mjx = _mjx()
    q = check_scene_q(scene, q)
    lay = _layout(scene._key)
    mx = _mjx_scene(scene._key)
    d = mjx.make_data(mx).replace(qpos=q.astype(mx.body_pos.dtype))
    d = mjx.kinematics(mx, d)
    dist = jax.ops.segment_min(
        _contact(mjx.collision(mx, d)).dist, jnp.asarray(lay.slot), num_segments=len(lay.pairs) + 1
    )[:-1]
    if len(lay.box_index):
        import mujoco

        m = _compile(scene._key)
        g, bx = lay.box_pairs[:, 0], lay.box_pairs[:, 1]
        half = np.where(
            m.geom_type[g] == int(mujoco.mjtGeom.mjGEOM_CAPSULE), m.geom_size[g, 1], 0.0
        )  # capsule half-length, 0 for a sphere
        xpos, xmat = d.geom_xpos, d.geom_xmat.reshape(-1, 3, 3)
        axis = xmat[g][:, :, 2]
        a = xpos[g] - axis * half[:, None]
        b = xpos[g] + axis * half[:, None]
        vals = jax.vmap(primitive_box_distance)(
            a, b, jnp.asarray(m.geom_size[g, 0]), xpos[bx], xmat[bx], jnp.asarray(m.geom_size[bx])
        )
        dist = dist.at[jnp.asarray(lay.box_index)].set(vals.astype(dist.dtype))
    return dist


def named_distances(scene: Scene, q: Float[ArrayLike, " n"]) -> dict:
    """{(geom a, geom b): signed distance [m]} of every pair `scene_distances` reports, closest
    first (eager; for reading, not under jit)."""
    d = np.asarray(scene_distances(scene, q))
    return {tuple(scene.pairs[1][i]): float(d[i]) for i in np.argsort(d, kind="stable")}


@functools.partial(jax.jit, static_argnames=("scene",))
def min_distance(scene: Scene, q: Float[ArrayLike, " n"]) -> tuple[Float[Array, ""], Int[Array, ""]]:
    """(minimum signed distance over all pairs [m], index of that pair)."""
    d = scene_distances(scene, q)
    return jnp.min(d), jnp.argmin(d)
