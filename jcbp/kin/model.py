"""Robot model type: a kinematic tree read through MuJoCo's compiler.

A `Robot` is an immutable pytree. Topology, names and sizes are static fields (part of the
treedef, so they are hashable and never traced); every number is an array leaf. A model never
changes inside a solve; `with_base` returns a new one placed elsewhere.

Conventions (as MuJoCo's `mj_kinematics`):
- body b's frame = parent frame ∘ (body_pos[b], body_quat[b]) ∘ its joints, in order;
- a hinge j rotates by q_j − qpos0_j about `joint_axis[j]` through `joint_pos[j]` (body frame);
- a slide j translates by (q_j − qpos0_j) · `joint_axis[j]`;
- quaternions are (η, εx, εy, εz), scalar first, as in the thesis and MuJoCo.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import functools
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import jax
import numpy as np

from .._check import check_regular_file

REVOLUTE = 0
PRISMATIC = 1

MODELS_DIR = Path(__file__).parent / "models"
ZOO = ("iiwa7", "iiwa14", "kr6r900", "panda", "dkp400", "omnibase", "mobile_dual_iiwa")
# Caps on a model file's numbers: finite but absurd values (a link offset of 1e308 m) would give
# non-finite kinematics; a robot is refused beyond them rather than computed with overflow.
MAX_LENGTH = 1e4  # [m] body, joint, site and geom positions, geom sizes
MAX_POSITION_LIMIT = 1e4  # [rad | m] finite joint position limits
MAX_MODEL_BYTES = 50_000_000  # a model file (meshes are files of their own)
MAX_RATE_LIMIT = 1e9  # [rad/s, rad/s², N·m | m/s, m/s², N] finite velocity, acceleration, torque limits


def _static():
    return field(metadata=dict(static=True))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Robot:
    """A serial or tree-shaped robot with revolute and prismatic joints.

    Arrays (pytree leaves), with nb bodies, n = dof joints, nf named frames:
      body_pos (nb, 3) [m], body_quat (nb, 4): each body's frame in its parent's (world for roots).
      joint_axis (n, 3) unit, joint_pos (n, 3) [m]: in the joint's body frame. qpos0 (n,).
      frame_pos (nf, 3) [m], frame_quat (nf, 4): each named frame in its body's frame.
      base_pos (3,) [m], base_quat (4,): placement of the whole model in the world.
      q_min, q_max (n,) [rad | m]; qd_max (n,) [rad/s | m/s]; qdd_max (n,) [rad/s² | m/s²];
      tau_max (n,) [N·m | N]. Unknown limits are +inf (−inf for q_min).
      mass_scale (nb,) or None: factors on each body's mass and inertia in the MJX dynamics (a
      perturbed plant, `with_mass_scale`); None is the model's own.
    Static: names, body_parent (nb,) (−1 = world), body_joints (nb,) tuples of joint indices,
      joint_body (n,), joint_type (n,) (REVOLUTE/PRISMATIC), frame_body (nf,), mjcf_path.
    """

    body_pos: np.ndarray
    body_quat: np.ndarray
    joint_axis: np.ndarray
    joint_pos: np.ndarray
    qpos0: np.ndarray
    frame_pos: np.ndarray
    frame_quat: np.ndarray
    base_pos: np.ndarray
    base_quat: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    tau_max: np.ndarray
    name: str = _static()
    mjcf_path: str = _static()
    body_names: tuple = _static()
    body_parent: tuple = _static()
    body_joints: tuple = _static()
    joint_names: tuple = _static()
    joint_body: tuple = _static()
    joint_type: tuple = _static()
    frame_names: tuple = _static()
    frame_body: tuple = _static()
    mass_scale: np.ndarray | None = None
    locked_joints: tuple = field(default=(), metadata=dict(static=True))  # (name, value) of joints
    # the file declares with lower == upper: folded into their body as fixed, not degrees of freedom

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    def frame_index(self, frame: str) -> int:
        """Index of a named frame; KeyError listing close names when unknown."""
        if not isinstance(frame, str):
            raise TypeError(f"frame must be a frame name (str) of robot {self.name!r}, got {frame!r}")
        try:
            return self.frame_names.index(frame)
        except ValueError:
            close = difflib.get_close_matches(frame, self.frame_names, n=5, cutoff=0.3)
            raise KeyError(
                f"robot {self.name!r} has no frame {frame!r}; close names: {close or 'none'}; "
                f"all frames: {list(self.frame_names)}"
            ) from None

    def joint_index(self, joint: str) -> int:
        if not isinstance(joint, str):
            raise TypeError(f"joint must be a joint name (str) of robot {self.name!r}, got {joint!r}")
        try:
            return self.joint_names.index(joint)
        except ValueError:
            locked = dict(self.locked_joints)
            if joint in locked:
                raise KeyError(
                    f"robot {self.name!r}: joint {joint!r} is locked at {locked[joint]} (lower == upper in "
                    f"the file) and is not a degree of freedom"
                ) from None
            close = difflib.get_close_matches(joint, self.joint_names, n=5, cutoff=0.3)
            raise KeyError(f"robot {self.name!r} has no joint {joint!r}; close names: {close}") from None

    def ancestors(self, body: int) -> tuple[int, ...]:
        """Bodies from the root down to `body` (inclusive)."""
        chain = []
        while body >= 0:
            chain.append(body)
            body = self.body_parent[body]
        return tuple(reversed(chain))

    def supporting_joints(self, body: int) -> tuple[int, ...]:
        """Joints that move `body`, in DoF order."""
        return tuple(sorted(j for b in self.ancestors(body) for j in self.body_joints[b]))

    def with_base(self, pos=None, quat=None) -> Robot:
        """Same robot placed with its model origin at (pos, quat) in the world."""
        pos = self.base_pos if pos is None else _vec(pos, 3, "base pos")
        quat = self.base_quat if quat is None else _unit_quat(quat, "base quat")
        return dataclasses.replace(self, base_pos=pos, base_quat=quat)

    def with_mass_scale(self, scale) -> Robot:
        """Same robot with every body's mass and inertia multiplied by `scale` (scalar or (nb,), > 0):
        a perturbed model for the dynamics (e.g. masses +10 % as the plant of a torque-level rollout)."""
        s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (len(self.body_names),)).copy()
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ValueError(f"robot {self.name!r}: mass scale must be finite and > 0, got {scale}")
        return dataclasses.replace(self, mass_scale=s)

    def renamed(self, name: str) -> Robot:
        return dataclasses.replace(self, name=name)

    def __repr__(self) -> str:  # the dataclass repr would print every array
        return f"Robot({self.name!r}, dof={self.dof}, frames={len(self.frame_names)}, path={self.mjcf_path!r})"


def _vec(x, n, what):
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be a finite array of shape ({n},), got {a.shape}: {a}")
    return a


def _unit_quat(q, what):
    a = _vec(q, 4, what)
    nrm = np.linalg.norm(a)
    if nrm < 1e-9:
        raise ValueError(f"{what} must be a non-zero quaternion (η, εx, εy, εz), got {a}")
    return a / nrm


@functools.lru_cache(maxsize=64)
def compile_model(path: str):
    """MuJoCo's compiler on an MJCF or URDF file, keeping fixed links as bodies (no fusestatic)."""
    spec = _spec(path)
    with mujoco_warnings(path):
        return spec.compile()


@contextlib.contextmanager
def mujoco_warnings(path, handled=()):
    """MuJoCo's warnings as Python `warnings` naming the file, instead of MuJoCo's default of
    appending them to MUJOCO_LOG.TXT in the working directory (no loader writes there). Warnings
    containing one of the strings `handled` are about something jcbp handles itself and are dropped."""
    import mujoco

    got = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(got.append)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)
        for msg in got:
            if any(h in msg for h in handled):
                continue
            warnings.warn(f"{path}: MuJoCo: {msg.strip()}", stacklevel=3)


def _spec(path: str):
    """The model's MjSpec as jcbp compiles it: fixed links kept as bodies, unnamed geoms named
    `<body>/<k>` (k: the geom's index in its body; a Scene prefixes `<robot>/`), every moving
    body excluded from contact with a fixed parent body, and URDF joints with lower == upper
    folded into their body at that value (`_fold_locked_joints`)."""
    import mujoco

    # lower == upper: folded below as a locked joint
    with mujoco_warnings(path, handled=("has equal lower and upper limits",)):
        spec = mujoco.MjSpec.from_file(path)
    spec.compiler.fusestatic = False
    taken = {g.name for g in spec.geoms if g.name}
    for b in spec.bodies:
        for k, g in enumerate(b.geoms):
            if not g.name:
                name = f"{b.name or 'world'}/{k}"
                if name in taken:
                    raise ValueError(f"{path}: geom name {name!r} is taken; name the geoms of body {b.name!r}")
                g.name = name
                taken.add(name)
    _fold_locked_joints(spec, path, _urdf_joint_limits(path)[1] if path.lower().endswith(".urdf") else {})
    # MuJoCo filters parent-child contacts only between bodies that move: a root link welded to the
    # world (a URDF's base_link, which has the first joint's housing) always touches its child. Such
    # a pair is excluded here like any parent-child pair (geoms directly in the world body stay in).
    excluded = {frozenset((e.bodyname1, e.bodyname2)) for e in spec.excludes}
    static = {spec.worldbody.name}
    for b in spec.bodies:  # parents come before children
        parent = b.parent.name if b.parent is not None else None
        if parent is None:
            continue
        if not b.joints and parent in static:
            static.add(b.name)
        elif (
            b.joints
            and parent in static
            and parent != spec.worldbody.name
            and frozenset((parent, b.name)) not in excluded
        ):
            e = spec.add_exclude()
            e.bodyname1, e.bodyname2 = parent, b.name
    return spec


def _urdf_joint_limits(path: str):
    """URDF joints whose <limit> MuJoCo's URDF parser would drop without a word: `inverted`
    {name: (lower, upper)} with lower > upper, and `locked` {name: value} with lower == upper
    (MuJoCo loads both as unlimited joints). Continuous joints have no position limits."""
    inverted, locked = {}, {}
    for j in ET.parse(path).getroot().iter("joint"):
        lim = j.find("limit")
        if j.get("type") not in ("revolute", "prismatic") or lim is None:
            continue
        try:
            lo, hi = float(lim.get("lower", "0")), float(lim.get("upper", "0"))
        except ValueError:
            raise ModelFileError(
                path,
                f"joint {j.get('name')!r}: <limit lower={lim.get('lower')!r} upper={lim.get('upper')!r}> "
                "is not a number",
            ) from None
        if lo > hi:
            inverted[j.get("name")] = (lo, hi)
        elif lo == hi:
            locked[j.get("name")] = lo
    return inverted, locked


def _fold_locked_joints(spec, path: str, locked: dict):
    """Each joint of `locked` {name: value} becomes fixed at that value: its transform at q = value
    (MuJoCo's mj_kinematics for one joint, about `pos` along the unit `axis`, from q = ref) is folded
    into its body's pose and the joint is deleted, so neither jcbp's kinematics nor MuJoCo's dynamics
    have it as a degree of freedom. Read from the spec (URDF: poses as quaternions, radians), not a
    compiled model: a massless link may move only while its joint is still there."""
    if not locked:
        return
    import mujoco

    owner = {j.name: b for b in spec.bodies for j in b.joints}
    for name, value in locked.items():
        body, joint = owner[name], spec.joint(name)
        if body.joints[0].name != name or body.alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT:
            raise ModelFileError(path, f"locked joint {name!r}: cannot fold it into body {body.name!r}")
        pos, quat = np.array(body.pos, dtype=np.float64), np.array(body.quat, dtype=np.float64)
        quat /= np.linalg.norm(quat)
        p, a = np.array(joint.pos, dtype=np.float64), np.array(joint.axis, dtype=np.float64)
        a /= np.linalg.norm(a)
        d = value - float(joint.ref)
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            qloc, rp, new_quat = np.zeros(4), np.zeros(3), np.zeros(4)
            mujoco.mju_axisAngle2Quat(qloc, a, d)
            mujoco.mju_rotVecQuat(rp, p, qloc)
            mujoco.mju_mulQuat(new_quat, quat, qloc)
            shift = p - rp
        else:
            shift, new_quat = d * a, quat
        world_shift = np.zeros(3)
        mujoco.mju_rotVecQuat(world_shift, shift, quat)
        body.pos, body.quat = pos + world_shift, new_quat
        spec.delete(joint)


class ModelFileError(ValueError):
    """A robot model file that cannot be used: `path: message` (what, and where in the file)."""

    def __init__(self, path, message):
        self.path = str(path)
        super().__init__(f"{path}: {message}")


def _refuse_non_finite(path: str):
    """ModelFileError for a numeric attribute holding NaN or ±inf (MuJoCo's parser would accept it
    with a warning, written to MUJOCO_LOG.TXT in the working directory, and every pose would be
    NaN) and for XML that does not parse."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise ModelFileError(path, f"not well-formed XML: {err}") from None
    for el in root.iter():
        for key, val in el.attrib.items():
            if key == "name":
                continue
            try:
                nums = [float(x) for x in val.split()]
            except ValueError:
                continue
            if nums and not all(np.isfinite(nums)):
                raise ModelFileError(
                    path,
                    f"<{el.tag}{' name=' + repr(el.get('name')) if el.get('name') else ''}> "
                    f"{key}={val!r} is not finite",
                )


def _refuse_coupled_joints(m, path: str):
    """ModelFileError for equality constraints (a URDF <mimic> becomes a joint equality in MuJoCo):
    jcbp's kinematics and solver treat every joint as independent, so a coupled joint would move
    away from its leader. Coupled joints are refused rather than silently freed."""
    import mujoco

    for e in range(m.neq):
        kind = mujoco.mjtEq(int(m.eq_type[e]))
        if kind == mujoco.mjtEq.mjEQ_JOINT:
            follower = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.eq_obj1id[e]))
            leader = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.eq_obj2id[e]))
            raise ModelFileError(
                path,
                f"joint {follower!r} is coupled to joint {leader!r} (URDF <mimic> or MJCF <equality><joint>): "
                "jcbp does not model coupled joints; remove the coupling (the joint becomes independent) "
                "or lock the joint (URDF lower == upper)",
            )
        raise ModelFileError(
            path, f"equality constraint {e} ({kind.name}): jcbp does not model equality constraints (closed chains)"
        )


def _refuse_absurd_magnitudes(m, path: str):
    """ModelFileError for finite numbers beyond MAX_LENGTH / MAX_POSITION_LIMIT / MAX_RATE_LIMIT."""
    import mujoco

    O = mujoco.mjtObj
    checks = [
        ("body pos [m]", m.body_pos[1:], O.mjOBJ_BODY, 1, MAX_LENGTH),
        ("joint pos [m]", m.jnt_pos, O.mjOBJ_JOINT, 0, MAX_LENGTH),
        ("site pos [m]", m.site_pos, O.mjOBJ_SITE, 0, MAX_LENGTH),
        ("geom pos [m]", m.geom_pos, O.mjOBJ_GEOM, 0, MAX_LENGTH),
        ("geom size [m]", m.geom_size, O.mjOBJ_GEOM, 0, MAX_LENGTH),
        (
            "joint range [rad | m]",
            np.where(m.jnt_limited[:, None], m.jnt_range, 0.0),
            O.mjOBJ_JOINT,
            0,
            MAX_POSITION_LIMIT,
        ),
        ("joint force range [N·m | N]", m.jnt_actfrcrange, O.mjOBJ_JOINT, 0, MAX_RATE_LIMIT),
    ]
    for what, arr, obj, offset, cap in checks:
        arr = np.abs(np.asarray(arr, dtype=np.float64))
        if arr.size == 0:
            continue
        arr = arr.reshape(len(arr), -1)
        bad = np.flatnonzero(np.any(arr > cap, axis=-1))
        if len(bad):
            i = int(bad[0])
            name = mujoco.mj_id2name(m, obj, i + offset) or f"#{i + offset}"
            raise ModelFileError(path, f"{what} of {name!r} is {arr[i].max():g}, beyond the cap of {cap:g}")


def _urdf_velocity_limits(path: str, joint_names) -> np.ndarray:
    """URDF <limit velocity=...> per joint (MuJoCo's URDF parser keeps effort, not velocity)."""
    root = ET.parse(path).getroot()
    vel = {}
    for j in root.iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("velocity") is not None:
            try:
                vel[j.get("name")] = float(lim.get("velocity"))
            except ValueError:
                raise ModelFileError(
                    path, f"joint {j.get('name')!r}: <limit velocity={lim.get('velocity')!r}> is not a number"
                ) from None
    return np.array([vel.get(n, np.inf) for n in joint_names], dtype=np.float64)


def _custom_numeric(m, key: str, n: int, path: str):
    import mujoco

    for i in range(m.nnumeric):
        if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_NUMERIC, i) == key:
            adr, size = m.numeric_adr[i], m.numeric_size[i]
            data = np.array(m.numeric_data[adr : adr + size], dtype=np.float64)
            if size != n:
                raise ModelFileError(path, f"custom numeric {key!r} has {size} entries, the model has {n} DoF")
            return data
    return np.full(n, np.inf)


def from_file(path, name: str | None = None, base_pos=None, base_quat=None) -> Robot:
    """Read a robot from an MJCF (.xml) or URDF (.urdf) file through MuJoCo's compiler.

    Joint position limits come from the joint ranges, torque limits from `actuatorfrcrange` (URDF
    `effort`), velocity/acceleration limits from the MJCF custom numerics `jcbp/qd_max` and
    `jcbp/qdd_max` (URDF `velocity`). Bodies and sites become named frames.
    Raises FileNotFoundError for a missing file, and `ModelFileError` (a ValueError) for anything
    else: not a .xml/.urdf file, MuJoCo's compiler refusing it, ball/free joints, non-finite
    geometry or magnitudes beyond `MAX_LENGTH` / `MAX_POSITION_LIMIT` / `MAX_RATE_LIMIT`, inverted
    limits, malformed limit data, coupled joints (URDF <mimic>, MJCF equalities: not modelled).
    A URDF joint with lower == upper is locked: fixed at that value, listed in `locked_joints`,
    not a degree of freedom. Nothing is written to the working directory (MuJoCo's warnings
    become Python warnings).
    """
    import mujoco

    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a str or os.PathLike naming a .xml (MJCF) or .urdf file, got {path!r}")
    path = os.fspath(Path(path).resolve())
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    check_regular_file(path, MAX_MODEL_BYTES, lambda m, line, col: ModelFileError(path, m), "model file")
    suffix = Path(path).suffix
    if suffix.lower() not in (".xml", ".urdf"):
        raise ModelFileError(path, f"unknown model format {suffix!r}: expected .xml (MJCF) or .urdf")
    if suffix not in (".xml", ".urdf"):  # MuJoCo picks its decoder by the lower-case suffix
        raise ModelFileError(
            path,
            f"MuJoCo reads only the lower-case suffix {suffix.lower()!r}: rename the file to "
            f"{Path(path).with_suffix(suffix.lower()).name!r}",
        )
    _refuse_non_finite(path)
    locked = {}
    if path.lower().endswith(".urdf"):
        inverted, locked = _urdf_joint_limits(path)
        for jn, (lo, hi) in inverted.items():
            raise ModelFileError(path, f"joint {jn!r}: <limit lower={lo} upper={hi}>: lower > upper (inverted limits)")
    try:
        m = compile_model(path)
    except ModelFileError:
        raise
    except ValueError as err:  # mujoco's parser and compiler errors
        raise ModelFileError(path, f"MuJoCo cannot compile it: {str(err).strip()}") from None
    _refuse_coupled_joints(m, path)
    _refuse_absurd_magnitudes(m, path)
    for what, arr, names in (
        ("body pos", m.body_pos[1:], lambda i: m.body(i + 1).name),
        ("body quat", m.body_quat[1:], lambda i: m.body(i + 1).name),
        ("joint axis", m.jnt_axis, lambda i: m.joint(i).name),
        ("joint pos", m.jnt_pos, lambda i: m.joint(i).name),
        ("site pos", m.site_pos, lambda i: m.site(i).name),
        ("site quat", m.site_quat, lambda i: m.site(i).name),
        ("qpos0", m.qpos0[:, None], str),
    ):
        bad = np.flatnonzero(~np.all(np.isfinite(np.asarray(arr)), axis=-1))
        if len(bad):
            raise ModelFileError(path, f"{what} of {names(int(bad[0]))!r} is not finite: {np.asarray(arr)[bad[0]]}")
    HINGE, SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    types = [int(t) for t in m.jnt_type]
    bad = [
        f"{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)!s} ({mujoco.mjtJoint(t).name})"
        for j, t in enumerate(types)
        if t not in (HINGE, SLIDE)
    ]
    if bad:
        raise ModelFileError(
            path, f"unsupported joints {bad}; jcbp supports revolute (hinge) and prismatic (slide) joints only"
        )
    n = m.njnt
    nb = m.nbody - 1  # body 0 is MuJoCo's world
    body_names = tuple(m.body(b + 1).name or f"body{b + 1}" for b in range(nb))
    body_parent = tuple(int(m.body_parentid[b + 1]) - 1 for b in range(nb))
    body_joints = tuple(
        tuple(range(m.body_jntadr[b + 1], m.body_jntadr[b + 1] + m.body_jntnum[b + 1])) for b in range(nb)
    )
    joint_names = tuple(m.joint(j).name or f"joint{j}" for j in range(n))
    joint_body = tuple(int(m.jnt_bodyid[j]) - 1 for j in range(n))
    joint_type = tuple(REVOLUTE if t == HINGE else PRISMATIC for t in types)

    frame_names = list(body_names)
    frame_body = list(range(nb))
    frame_pos = [np.zeros(3)] * nb
    frame_quat = [np.array([1.0, 0, 0, 0])] * nb
    for s in range(m.nsite):
        sname = m.site(s).name
        if not sname:
            continue
        if sname in frame_names:
            raise ModelFileError(path, f"site {sname!r} has the same name as a body")
        if m.site_bodyid[s] == 0:
            continue  # world sites are scene features, not robot frames
        frame_names.append(sname)
        frame_body.append(int(m.site_bodyid[s]) - 1)
        frame_pos.append(np.array(m.site_pos[s], dtype=np.float64))
        frame_quat.append(np.array(m.site_quat[s], dtype=np.float64))

    limited = m.jnt_limited.astype(bool)
    q_min = np.where(limited, m.jnt_range[:, 0], -np.inf).astype(np.float64)
    q_max = np.where(limited, m.jnt_range[:, 1], np.inf).astype(np.float64)
    frc_limited = m.jnt_actfrclimited.astype(bool)
    tau_max = np.where(frc_limited, np.maximum(-m.jnt_actfrcrange[:, 0], m.jnt_actfrcrange[:, 1]), np.inf)
    if path.lower().endswith(".urdf"):
        qd_max = _urdf_velocity_limits(path, joint_names)
    else:
        qd_max = _custom_numeric(m, "jcbp/qd_max", n, path)
    qdd_max = _custom_numeric(m, "jcbp/qdd_max", n, path)

    label = name or Path(path).stem
    try:
        check_limits(label, joint_names, q_min, q_max, qd_max, qdd_max, tau_max)
    except ValueError as err:
        raise ModelFileError(path, str(err)) from None
    qpos0 = np.array(m.qpos0, dtype=np.float64)
    robot = Robot(
        body_pos=np.array(m.body_pos[1:], dtype=np.float64),
        body_quat=np.array(m.body_quat[1:], dtype=np.float64),
        joint_axis=np.array(m.jnt_axis, dtype=np.float64),
        joint_pos=np.array(m.jnt_pos, dtype=np.float64),
        qpos0=qpos0,
        frame_pos=np.array(frame_pos, dtype=np.float64).reshape(-1, 3),
        frame_quat=np.array(frame_quat, dtype=np.float64).reshape(-1, 4),
        base_pos=np.zeros(3),
        base_quat=np.array([1.0, 0.0, 0.0, 0.0]),
        q_min=q_min,
        q_max=q_max,
        qd_max=np.asarray(qd_max, dtype=np.float64),
        qdd_max=np.asarray(qdd_max, dtype=np.float64),
        tau_max=np.asarray(tau_max, dtype=np.float64),
        name=label,
        mjcf_path=path,
        body_names=body_names,
        body_parent=body_parent,
        body_joints=body_joints,
        joint_names=joint_names,
        joint_body=joint_body,
        joint_type=joint_type,
        frame_names=tuple(frame_names),
        frame_body=tuple(frame_body),
        locked_joints=tuple(locked.items()),
    )
    if base_pos is not None or base_quat is not None:
        robot = robot.with_base(base_pos, base_quat)
    return robot


def check_limits(name, joint_names, q_min, q_max, qd_max, qdd_max, tau_max):
    """ValueError for inverted position limits or non-positive / NaN rate limits."""
    for j, jn in enumerate(joint_names):
        if np.isnan(q_min[j]) or np.isnan(q_max[j]) or q_min[j] > q_max[j] or q_min[j] == np.inf or q_max[j] == -np.inf:
            raise ValueError(f"robot {name!r}, joint {jn!r}: q_min = {q_min[j]} > q_max = {q_max[j]} (inverted limits)")
        for what, arr in (("qd_max", qd_max), ("qdd_max", qdd_max), ("tau_max", tau_max)):
            if not arr[j] > 0:  # also catches NaN
                raise ValueError(f"robot {name!r}, joint {jn!r}: {what} = {arr[j]} must be > 0")
            if np.isfinite(arr[j]) and arr[j] > MAX_RATE_LIMIT:
                raise ValueError(
                    f"robot {name!r}, joint {jn!r}: {what} = {arr[j]:g} is beyond the cap of {MAX_RATE_LIMIT:g} "
                    "(leave the limit out for none)"
                )


def load(name: str, **kwargs) -> Robot:
    """A robot of the shipped zoo: iiwa7, iiwa14, kr6r900, panda, dkp400, omnibase, mobile_dual_iiwa."""
    if not isinstance(name, str):
        raise TypeError(
            f"name must be a zoo robot name (str), one of {list(ZOO)}, got {name!r}; kin.from_file reads a file"
        )
    if name not in ZOO:
        close = difflib.get_close_matches(name, ZOO, n=3, cutoff=0.3)
        raise KeyError(f"no zoo robot {name!r} (name must be one of the zoo); close names: {close}; zoo: {list(ZOO)}")
    return from_file(MODELS_DIR / f"{name}.xml", name=kwargs.pop("name", name), **kwargs)


def home(robot: Robot) -> np.ndarray:
    """The model's `home` keyframe (qpos0 when there is none), (dof,)."""
    m = compile_model(robot.mjcf_path)
    for k in range(m.nkey):
        if m.key(k).name == "home":
            return np.array(m.key_qpos[k], dtype=np.float64)
    return np.array(robot.qpos0)
