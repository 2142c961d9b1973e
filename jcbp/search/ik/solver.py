"""`IK` (the compiled, reusable solver of one robot frame) and `solve_ik`, with their caches and the
collision stage's glue."""

from __future__ import annotations

import dataclasses
import hashlib
import weakref

import jax
import jax.numpy as jnp
import numpy as np

from ... import _shard, kin
from ..._check import did_you_mean
from ..._check import real_array as _real_array
from .. import _soa
from .kernel import _pallas_iterations, _pallas_refine
from .options import IKError, IKOptions, IKResult, IKStatus
from .schedule import _problem_keys, _run_iterations, _xla_refine
from .step import _converged, _cost, _errors, _inward, _quat_rows_to_mat, _residual, _Spec, _State, _status


class IK:
    """Batched IK of one robot frame, compiled once per (robot, frame, options, dtype, batch shape).

    `IK(robot, "flange")(pos, quat)` solves the targets pos (P, 3) [m], quat (P, 4) (η, εx, εy, εz)
    — or one target (3,), (4,) — from `options.starts` uniform random starts per target drawn
    from `key` (or given: q0 (P, S, dof) or (S, dof)). With `position_only`, quat is ignored.
    devices (a `jax.sharding.Mesh` or a list of devices, across processes after
    `jcbp.configure_distributed`): the problems are split over them by `shard_map` (each device
    runs the same solver, Pallas kernel included, on its slice; the answers are those of the
    one-device run) and the result comes back as NumPy arrays.
    """

    def __init__(self, robot: kin.Robot, frame: str, options: IKOptions | None = None, **kw):
        if not isinstance(robot, kin.Robot):
            raise TypeError(f"IK expects a kin.Robot, got {type(robot).__name__}")
        self.robot, self.frame = robot, frame
        self.options = dataclasses.replace(options or IKOptions(), **kw)
        self.chain = _soa.chain(robot, frame)  # KeyError naming close frames when unknown
        lo, hi = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
        if np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)):
            # unbounded joints: the box used for starts and clipping is home ± π
            home = kin.home(robot)
            lo = np.where(np.isfinite(lo), lo, home - np.pi)
            hi = np.where(np.isfinite(hi), hi, home + np.pi)
        self.box = (lo, hi)
        self.reach = kin.reach(robot, frame)  # (base point, bound): UNREACHABLE targets
        self._run = jax.jit(self._solve, static_argnames=("nearest",))
        # from the current state: the drawn starts with the first replaced by q_now (P, dof), one call
        self._run_now = jax.jit(
            lambda pos, quat, q_now, key, from_seed: self._solve(
                pos, quat, *self._draw_now(key, q_now, from_seed), nearest=True
            ),
            static_argnums=4,
        )
        # draw and solve in one compiled call (one dispatch: at a few problems the call's fixed
        # cost is the whole time), from a seed (uint32) or a typed PRNG key
        self._run_drawn = jax.jit(
            lambda pos, quat, key, from_seed: self._solve(
                pos, quat, *self._draw(key, pos.shape[0], pos.dtype, from_seed)
            ),
            static_argnums=3,
        )
        self._draw_jit = jax.jit(self._draw, static_argnums=(1, 2, 3))
        self._first = jax.jit(lambda out: jax.tree.map(lambda x: x[0], out))
        self._soa_outside = True  # read when `_solve` is traced (benchmarks/profile_ik.py compares both)
        self._sharded = {}  # mesh → the compiled shard_map of _solve

    def _spec(self, dtype) -> _Spec:
        lo, hi = _inward(self.box[0], self.box[1], dtype)
        return _Spec(
            self.robot, self.frame, self.chain, self.options, tuple(float(x) for x in lo), tuple(float(x) for x in hi)
        )

    def backend(self) -> str:
        b = self.options.backend
        if b == "auto":
            return "pallas" if jax.default_backend() == "gpu" else "xla"
        return b

    def _solve(self, pos, quat, q0, keys, nearest=False):
        """pos (P, 3), quat (P, 4), q0 (P, S, dof), keys (P, 2) uint32 (restart draws) → IKResult over P.
        nearest: q0[:, 0] is the current state; that start is never pruned, every start runs the
        posture level toward it (posture_gain > 0), and of the converged
        starts the one nearest to it (joint distance in units of each joint's range) is returned."""
        o = self.options
        dt = q0.dtype
        spec = self._spec(dt)
        iterations = _pallas_iterations if self.backend() == "pallas" else _run_iterations
        # the residuals outside the kernels (start, report): with the kernel, the SoA walk,
        # which XLA fuses into a few elementwise GPU kernels (kin's walk is ~100 small dots and
        # launches); on the XLA path kin's walk (the SoA walk's fusions blow up on XLA's CPU)
        outer = spec._replace(in_kernel=True) if self.backend() == "pallas" and self._soa_outside else spec
        R_d = _quat_rows_to_mat(quat.T)  # (3, 3, P)
        P = pos.shape[0]

        def target(S):
            p = [jnp.broadcast_to(pos[:, i, None], (P, S)) for i in range(3)]
            R = [[jnp.broadcast_to(R_d[i, j][:, None], (P, S)) for j in range(3)] for i in range(3)]
            if not (nearest and o.posture_gain):
                return p, R
            # the posture level: every start of a problem toward its current state q0[:, 0]
            return p, R, [jnp.broadcast_to(q0[:, :1, j], (P, S)) for j in range(q0.shape[-1])]

        lo, hi = jnp.asarray(spec.lo, dt), jnp.asarray(spec.hi, dt)
        q = list(jnp.moveaxis(jnp.clip(q0, lo, hi), -1, 0))
        tgt = target(q0.shape[1])
        e, _ = _residual(outer, q, tgt)
        st = _State(
            q=q,
            cost=_cost(spec, e),
            lam=jnp.full((P, q0.shape[1]), o.lam0, dt),
            done=jnp.where(_converged(spec, e), 1.0, 0.0).astype(dt),
            it=jnp.zeros((P, q0.shape[1]), dt),
        )
        S = q0.shape[1]
        start_word = jnp.arange(S, dtype=jnp.uint32) * jnp.uint32(0x632BE5AB)
        seed = (jnp.broadcast_to(keys[:, :1], (P, S)), keys[:, 1:] ^ start_word[None, :])
        refine = _pallas_refine if self.backend() == "pallas" else _xla_refine
        if not o.prune:
            st = refine(spec, st, tgt, seed, o.iters)
        else:
            if o.first_iters:
                st = iterations(spec, st, tgt, o.first_iters)
            # seed pruning: the `keep` lowest costs of each problem go on, with their starts' seeds
            # (from the current state, its start always goes on)
            rank = -st.cost if not nearest else jnp.where(jnp.arange(S) == 0, jnp.inf, -st.cost)
            _, idx = jax.lax.top_k(rank, o.keep)  # (P, keep)
            kept = lambda x: jnp.take_along_axis(x, idx, axis=-1)  # noqa: E731
            st = jax.tree.map(kept, st)
            tgt = target(o.keep)
            if o.iters > o.first_iters:
                st = refine(spec, st, tgt, tuple(kept(x) for x in seed), o.iters - o.first_iters)
        # report: the best kept start of each problem (converged ones first, then lowest cost)
        e, _ = _residual(outer, st.q, tgt)
        conv = _converged(spec, e)
        pe, rot = _errors(e)
        span = [max(h - l, 1e-12) for l, h in zip(spec.lo, spec.hi)]
        if nearest:  # converged starts by their distance to the current state, in [0, 1): before any other
            d = sum(((x - q0[:, :1, j]) / span[j]) ** 2 for j, x in enumerate(st.q))
            score = jnp.where(conv, d / (1.0 + d), 1.0 + jnp.minimum(_cost(spec, e), 0.5))
        else:
            score = jnp.where(conv, 0.0, 1.0) + jnp.minimum(_cost(spec, e), 0.5)
        b = jnp.argmin(score, axis=-1)
        pick = lambda x: jnp.take_along_axis(x, b[:, None], axis=-1)[:, 0]  # noqa: E731
        q_best = jnp.stack([pick(x) for x in st.q], axis=-1)
        converged = pick(conv)
        # why: out of reach (the chain's bound), converged, on a joint bound, or a local minimum
        base, bound = self.reach
        far = jnp.sum((pos - jnp.asarray(base, dt)) ** 2, axis=-1) > jnp.asarray(bound, dt) ** 2 * (1 + 1e-6)
        status = _status(converged, far, q_best, *(jnp.asarray(x, dt) for x in (spec.lo, spec.hi)))
        return IKResult(
            q=q_best,
            pos_error=pick(pe),
            rot_error=pick(rot),
            converged=converged,
            iterations=pick(st.it).astype(jnp.int32),
            start_converged=jnp.mean(conv.astype(dt), axis=-1),
            status=status,
        )

    def starts_for(self, P: int, key, dtype) -> jax.Array:
        """Uniform random starts (P, S, dof) inside the joint box."""
        lo, hi = self.box
        u = jax.random.uniform(key, (P, self.options.starts, self.robot.dof), dtype=dtype)
        return jnp.asarray(lo, dtype) + u * jnp.asarray(hi - lo, dtype)

    def __call__(self, pos, quat=None, *, key=None, q0=None, dtype=None, devices=None) -> IKResult:
        """Solve for pos (3,) / (P, 3) [m] and quat (4,) / (P, 4). q0: the current state (dof,) or
        (P, dof) — one start per problem, the other `starts` − 1 drawn, the converged answer
        nearest to it returned (prefer="auto") — or every start (S, dof) shared / (P, S, dof).
        A target row holding NaN or inf is not solved: its status is INVALID and its q NaN."""
        try:
            dtype = jnp.dtype(jnp.result_type(float) if dtype is None else dtype)
        except (TypeError, ValueError):
            raise TypeError(f"dtype must be float32 or float64, got {dtype!r}") from None
        if dtype not in (jnp.float32, jnp.float64):
            raise TypeError(f"dtype must be float32 or float64, got {dtype}")
        pos = _real_array("pos", pos)
        single = pos.ndim == 1
        pos = np.atleast_2d(pos)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ValueError(f"pos must have shape (3,) or (P, 3), got {np.shape(pos)}")
        P = pos.shape[0]
        if P == 0:
            raise ValueError("pos holds no target: shape (0, 3)")
        if self.options.position_only:
            quat = np.tile([1.0, 0.0, 0.0, 0.0], (P, 1))
        else:
            if quat is None:
                raise ValueError("quat is required (or build the IK with position_only=True)")
            quat = np.atleast_2d(_real_array("quat", quat))
            if quat.shape != (P, 4):
                raise ValueError(f"quat must have shape (4,) or (P, 4) matching pos (P = {P}), got {quat.shape}")
        # rows with a non-finite number are INVALID: solved for a stand-in target, reported as NaN
        invalid = ~(np.all(np.isfinite(pos), axis=1) & np.all(np.isfinite(quat), axis=1))
        if invalid.any():
            pos, quat = pos.copy(), quat.copy()
            pos[invalid], quat[invalid] = self.reach[0], [1.0, 0.0, 0.0, 0.0]
        nrm = np.linalg.norm(quat, axis=1)
        if np.any(np.abs(nrm - 1.0) > 1e-3):
            bad = int(np.argmax(np.abs(nrm - 1.0)))
            raise ValueError(
                f"every quat must be a unit quaternion (η, εx, εy, εz), |‖quat‖ − 1| ≤ 1e-3: row {bad} has norm {nrm[bad]:.6g}"
            )
        quat = quat / nrm[:, None]
        mesh = _shard.mesh_of(devices)
        pos_d, quat_d = pos.astype(dtype), quat.astype(dtype)
        if not (key is None or isinstance(key, (int, np.integer, jax.Array)) and not isinstance(key, bool)):
            raise TypeError(f"key must be None, an integer seed or a jax.random key, got {type(key).__name__}")
        seeded = key is None or (isinstance(key, (int, np.integer)) and 0 <= key < 2**32)
        if seeded:  # drawn as from jax.random.key(key)
            key = np.uint32(0 if key is None else key)
        elif isinstance(key, (int, np.integer)):
            key = jax.random.key(key)
        q_now = None
        if q0 is not None:
            q0 = _real_array("q0", q0)
            dof = self.robot.dof
            q_now = self.current_state(q0, P)
            if q_now is None and q0.ndim == 2 and q0.shape[1:] == (dof,):
                q0 = np.broadcast_to(q0, (P,) + q0.shape)
            if q_now is None and (q0.ndim != 3 or q0.shape[0] != P or q0.shape[2:] != (dof,)):
                raise ValueError(
                    f"q0 must be the current state ({dof},) or ({P}, {dof}), or the starts (S, {dof}) or "
                    f"({P}, S, {dof}); got {q0.shape}"
                )
            if not np.all(np.isfinite(q0)):
                raise ValueError("q0 must be finite")
            if q_now is None and q0.shape[1] < self.options.keep:
                raise ValueError(f"q0 has {q0.shape[1]} starts per problem, fewer than keep = {self.options.keep}")
        if q_now is not None:
            q_now_d = jnp.asarray(q_now, dtype)
            if mesh is None:
                out = self._run_now(pos_d, quat_d, q_now_d, key, seeded)
                return self._finish(out, invalid, single)
            q0, keys = self._draw_now(key, q_now_d, seeded)
        elif q0 is None:
            # the starts and the restart keys are drawn on the device (eager random ops and
            # conversions cost ~1 ms of dispatch per call, more than a small batch's solve), by
            # the same `_draw` for the one-device and the sharded run, so their answers agree bit
            # for bit; on one device the draw is part of the solve's compiled call
            if mesh is None:
                out = self._run_drawn(pos_d, quat_d, key, seeded)
                return self._finish(out, invalid, single)
            q0, keys = self._draw_jit(key, P, dtype, seeded)
        else:
            k = jax.random.key(key) if seeded else key
            q0, keys = jnp.asarray(q0, dtype), _problem_keys(k, P)
        nearest = q_now is not None
        if mesh is None:
            out = self._run(pos_d, quat_d, q0, keys, nearest=nearest)
        else:
            if (mesh, nearest) not in self._sharded:
                self._sharded[mesh, nearest] = _shard.sharded(lambda *a: self._solve(*a, nearest=nearest), mesh, 4)
            out = _shard.run(self._sharded[mesh, nearest], mesh, (pos_d, quat_d, np.asarray(q0), np.asarray(keys)))
        return self._finish(out, invalid, single)

    def current_state(self, q0: np.ndarray, P: int):
        """q0 read as the current state — (dof,), or (P, dof) unless prefer="cost" (then starts) — as
        (P, dof); None when q0 is starts."""
        dof = self.robot.dof
        if q0.shape == (dof,) or (q0.shape == (P, dof) and self.options.prefer != "cost"):
            return np.broadcast_to(q0, (P, dof))
        return None

    def _finish(self, out: IKResult, invalid, single) -> IKResult:
        if invalid.any():  # INVALID rows: no answer
            bad = jnp.asarray(invalid)
            nan = lambda x: jnp.where(bad.reshape((-1,) + (1,) * (x.ndim - 1)), jnp.nan, x)  # noqa: E731
            out = dataclasses.replace(
                out,
                q=nan(out.q),
                pos_error=nan(out.pos_error),
                rot_error=nan(out.rot_error),
                converged=out.converged & ~bad,
                status=jnp.where(bad, int(IKStatus.INVALID), out.status).astype(jnp.int32),
            )
        return self._first(out) if single else out

    def _draw_now(self, key, q_now, from_seed=False):
        """`_draw`, with each problem's first start replaced by its current state q_now (P, dof)."""
        q0, keys = self._draw(key, q_now.shape[0], q_now.dtype, from_seed)
        return q0.at[:, 0].set(q_now), keys

    def explain(self, out: IKResult, pos) -> list[str]:
        """One line per problem that did not converge: its status and the numbers behind it."""
        pos = np.atleast_2d(np.asarray(pos, np.float64))
        base, bound = self.reach
        lines = []
        for i, st in enumerate(np.asarray(out.status).reshape(-1)):
            st = IKStatus(int(st))
            if st == IKStatus.CONVERGED:
                continue
            if st == IKStatus.INVALID:
                why = "the target holds NaN or inf"
            elif st == IKStatus.IN_COLLISION:
                dm = (
                    ""
                    if out.min_distance is None
                    else f" (closest pair {float(np.asarray(out.min_distance).reshape(-1)[i]):.3g} m)"
                )
                why = f"no collision-free answer found: the pose is reached only with a pair closer than d_safe{dm}"
            elif st == IKStatus.UNREACHABLE:
                d = float(np.linalg.norm(pos[i] - base))
                why = (
                    f"the target is {d:.4g} m from the chain's base point, beyond its reach bound {bound:.4g} m"
                    " (a target in millimetres?)"
                )
            else:
                pe, re = (
                    float(np.asarray(out.pos_error).reshape(-1)[i]),
                    float(np.asarray(out.rot_error).reshape(-1)[i]),
                )
                why = f"best start ends {pe:.3g} m / {re:.3g} rad from the target" + (
                    " with a joint on its bound" if st == IKStatus.LIMIT_BLOCKED else ", inside the joint box"
                )
            lines.append(f"problem {i}: {st.name.lower()}: {why}")
        return lines

    def _draw(self, key, P, dtype, from_seed=False):
        """The uniform starts (P, S, dof) and the per-problem restart keys (P, 2) of a typed PRNG key
        (or of a uint32 seed, from_seed: its jax.random.key)."""
        if from_seed:
            key = jax.random.key(key)
        return self.starts_for(P, key, dtype), _problem_keys(key, P)


_CACHE: dict = {}


_FINGERPRINTS: dict = {}  # id(robot) → (weak reference, fingerprint): hashing reads every leaf back


def _fingerprint(robot: kin.Robot) -> str:
    hit = _FINGERPRINTS.get(id(robot))
    if hit is not None and hit[0]() is robot:
        return hit[1]
    fp = _hash_robot(robot)
    try:
        _FINGERPRINTS[id(robot)] = (weakref.ref(robot), fp)
    except TypeError:  # not weakly referenceable: hash every call
        pass
    return fp


def _hash_robot(robot: kin.Robot) -> str:
    h = hashlib.sha1()
    for leaf in jax.tree.leaves(robot):
        h.update(np.ascontiguousarray(np.asarray(leaf, np.float64)).tobytes())
    h.update(
        repr(
            (robot.name, robot.body_parent, robot.body_joints, robot.joint_type, robot.frame_names, robot.frame_body)
        ).encode()
    )
    return h.hexdigest()


_COLLIDERS: dict = {}


COLLISION_ATTEMPTS = 3  # pose IK draws tried per problem whose answers stay in collision after repair


def _collide(ik, ik_key, out, pos, quat, scene, d_safe, q_scene, iters, key=None, q0=None):
    """The collision stage (`search.collide.Collider`, cached like the IK) on out."""
    from .. import collide
    from ..collide import Collider

    ck = (ik_key, scene, repr(d_safe), repr(iters))
    col = _COLLIDERS.get(ck)
    if col is None:
        col = _COLLIDERS[ck] = Collider(ik, scene, d_safe, iters)
    single = np.ndim(out.status) == 0
    pos2 = np.atleast_2d(np.asarray(pos, np.float64))
    quat2 = (
        np.tile([1.0, 0.0, 0.0, 0.0], (pos2.shape[0], 1))
        if ik.options.position_only
        else np.atleast_2d(np.asarray(quat, np.float64))
    )
    quat2 = quat2 / np.where(
        np.isfinite(quat2).all(axis=1, keepdims=True), np.linalg.norm(quat2, axis=1, keepdims=True), 1.0
    )
    if single:
        out = jax.tree.map(lambda x: x[None], out)
    out = col(out, pos2, quat2, q_scene)
    # answers still in collision: new starts (other draws of the pose IK), then the check and repair
    # again, up to COLLISION_ATTEMPTS in all; batches padded as the repair's (`collide.bucket`)
    if key is None or isinstance(key, (int, np.integer)):
        base = jax.random.key(0 if key is None else int(key))
    elif jnp.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key):
        base = key
    else:  # a raw uint32 key (jax.random.PRNGKey)
        base = jax.random.wrap_key_data(jnp.asarray(key, jnp.uint32))
    # the current state (dof,) / (P, dof), if one was given: the retries start from it too
    q_now = None
    if q0 is not None:
        q_now = ik.current_state(np.asarray(q0, np.float64), pos2.shape[0])
    for attempt in range(1, COLLISION_ATTEMPTS):
        todo = np.flatnonzero(np.asarray(out.status) == int(IKStatus.IN_COLLISION))
        for lo in range(0, todo.size, collide.BUCKETS[-1]):  # in chunks of the largest batch
            redo = todo[lo : lo + collide.BUCKETS[-1]]
            pad = np.concatenate([redo, np.repeat(redo[-1:], collide.bucket(redo.size) - redo.size)])
            kw = dict(key=jax.random.fold_in(jax.random.fold_in(base, attempt), lo), dtype=out.q.dtype)
            if q_now is not None:
                kw["q0"] = q_now[pad]
            again = col(ik(pos2[pad], quat2[pad], **kw), pos2[pad], quat2[pad], q_scene)
            better = np.asarray(again.converged)[: redo.size]
            take = redo[better]
            if take.size:
                put = lambda x, y, t=take, n=redo.size, b=better: jnp.asarray(x).at[t].set(jnp.asarray(y)[:n][b])  # noqa: E731
                out = jax.tree.map(put, out, again)
    return jax.tree.map(lambda x: x[0], out) if single else out


def solve_ik(
    robot: kin.Robot,
    frame: str,
    pos,
    quat=None,
    *,
    key=None,
    q0=None,
    dtype=None,
    devices=None,
    throw: bool = False,
    scene: kin.Scene | None = None,
    d_safe: float = 0.01,
    q_scene=None,
    collision_iters: int = 60,
    **options,
) -> IKResult:
    """Solve IK for one target (pos (3,), quat (4,)) or many (P, 3), (P, 4) in one call.

    Returns an `IKResult` (the chosen start per target, its errors, whether it converged, and an
    `IKStatus` saying why). q0: the robot's current state (dof,) or (P, dof): one start per
    problem, and the converged answer nearest to it is returned (see `IK.__call__` for starts).
    throw=True raises `IKError` naming each problem that did not converge and why. The compiled
    solver is cached per (robot, frame, options): later calls with the same shapes compile
    nothing. Options: the fields of `IKOptions` (starts, keep, iters, tol_pos, tol_rot,
    rot_weight, position_only, prefer, …); keep defaults to min(4, starts). Joint limits are hard:
    every returned q is inside the box. devices: a `jax.sharding.Mesh` or a list of devices to
    split the problems over (see `IK`).

    scene: a `kin.Scene` holding the robot (by name; other robots held at their part of q_scene,
    default home): every returned answer has all the scene's pairs ≥ d_safe [m] apart, or the status
    IN_COLLISION (answers closer are repaired by eSNS with the distances as the top inequality level
    and the pose below it, up to collision_iters iterations: `jcbp.search.collide`); the result's
    min_distance says how far. Not with devices.
    """
    if not isinstance(robot, kin.Robot):
        raise TypeError(f"robot must be a kin.Robot (kin.load, kin.from_file), got {type(robot).__name__}")
    if not isinstance(frame, str):
        raise TypeError(f"frame must be a frame name (str) of robot {robot.name!r}, got {frame!r}")
    unknown = sorted(set(options) - {f.name for f in dataclasses.fields(IKOptions)})
    if unknown:
        raise TypeError(
            f"solve_ik: unknown option {unknown[0]!r}{did_you_mean(unknown[0], [f.name for f in dataclasses.fields(IKOptions)])}; "
            f"options are the fields of IKOptions and the keywords of solve_ik"
        )
    if "starts" in options and "keep" not in options and isinstance(options["starts"], (int, np.integer)):
        options["keep"] = max(1, min(IKOptions.keep, int(options["starts"])))
    opts = IKOptions(**options)
    k = (_fingerprint(robot), frame, opts)
    ik = _CACHE.get(k)
    if ik is None:
        ik = _CACHE[k] = IK(robot, frame, opts)
    out = ik(pos, quat, key=key, q0=q0, dtype=dtype, devices=devices)
    if scene is not None:
        if devices is not None:
            raise ValueError(
                "solve_ik: scene= and devices= cannot be combined (the collision stage runs on one device)"
            )
        out = _collide(ik, k, out, pos, quat, scene, d_safe, q_scene, collision_iters, key, q0)
    if throw and not bool(np.all(np.asarray(out.converged))):
        lines = ik.explain(out, pos)
        more = f"\n… and {len(lines) - 10} more" if len(lines) > 10 else ""
        raise IKError(
            f"{len(lines)} of {np.size(out.converged)} IK problems did not converge:\n" + "\n".join(lines[:10]) + more
        )
    return out
