"""Scene files (TOML): robots, tools, objects with collision geometry, named primitives, and the
defaults of `jcbp run`. Schema (every key is checked; unknown keys are errors):

    [run]                               # optional; defaults shown
    cycle = 0.005                       # control cycle T [s]
    method = "fast"                     # eSNS method
    max_duration = 30.0                 # a task whose Stop Condition stays false this long fails [s]
    d_safe = 0.01                       # minimum distance of every collision pair [m] (approach and process)
    starts = 64                         # approach-search starts (Gaussian, σ = 0.5 rad around the current q)
    retreat = true                      # back to the start configuration after the last task
    K = 10.0                            # default gain of the task constraints [1/s]

Limits (a SceneFileError otherwise): 1e-4 ≤ cycle ≤ 1 s; max_duration / cycle ≤ MAX_CYCLES;
0 ≤ d_safe ≤ 1 m; K > 0 with K · cycle < 2 (the Euler step e ← (1 − K T) e diverges beyond, thesis
4.4); vectors (positions, quaternions, q_start) of finite entries ≤ MAX_MAGNITUDE; arrays and tables
nested at most MAX_TOML_DEPTH deep.

    [[robot]]
    model = "iiwa7"                     # a zoo name, or a .xml (MJCF) / .urdf path relative to this file
    name = "iiwa7"                      # optional (default: the zoo name / file stem)
    base_pos = [0, 0, 0]                # optional base placement [m], base_quat = [η, εx, εy, εz]
    q_start = [...]                     # optional start configuration (default: the model's home)

    [[tool]]                            # a tool on a robot frame: its primitives live in that frame
    name = "DeburringTool"
    robot = "iiwa7"
    frame = "flange"
    pos = [0, 0, 0]                     # optional offset of the tool frame in the robot frame, quat likewise
    primitives.TCP = { type = "point", pos = [0, 0, 0.06] }

    [[object]]                          # a workpiece, a table, an obstacle: fixed in the world …
    name = "Workpiece"
    pos = [0.5, 0, 0.3]                 # the object frame in the world; quat likewise
    geoms = [{ type = "box", size = [0.05, 0.05, 0.05], pos = [0, 0, 0] }]   # collision geometry
    primitives.Edge = { type = "edge", start = [...], end = [...], normals = [[...], [...]] }
    # … or carried by a robot: attach = { robot = "dkp400", frame = "table_centre" } (no geoms then)

    allow = [["iiwa7/tool_col", "Workpiece"]]   # intended contacts: geom names or object names

Primitive types and their fields (coordinates in the tool's / object's frame): point (pos), line
(origin, direction), plane (point, normal), segment (start, end), cylinder (base, axis, radius,
height), sphere (centre, radius), frame (pos, quat), rectangle (centre, normal, u, length, width),
edge (start, end, normals: the two faces' outward normals). Geom types: sphere (size = [r]),
capsule ([r, half-length] along z), box (half-extents), plane (half-extents of the drawn patch).

In a task, an object is `Workpiece`, a primitive `Workpiece.Edge`, a field `Workpiece.Edge.start`;
a primitive name that is unique in the scene may also be written alone (`Edge`).
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import kin
from .._check import IDENTIFIER, did_you_mean, read_text_file, refuse_invisible
from ..kin.quat import quat_mul, quat_to_mat
from ..task.geometry import Cylinder, Frame, Line, Plane, Point, Segment, Sphere
from .values import Ambiguous, Edge, Namespace, Rectangle

MIN_CYCLE, MAX_CYCLE = 1e-4, 1.0  # [s]
MAX_CYCLES = 200_000  # max_duration / cycle: the longest process a file may ask for (its log is held in memory)
MAX_D_SAFE = 1.0  # [m]
MAX_MAGNITUDE = 1e6  # |coordinate| [m], |q| [rad | m], |quaternion entry|: larger is a typo, not a cell
MAX_FILE_BYTES = 1_000_000  # a scene file (regular file, UTF-8, a leading BOM allowed)
MAX_TOML_DEPTH = 16  # nesting of arrays and tables (the deepest the schema has is 3)
RUN_DEFAULTS = dict(cycle=0.005, method="fast", max_duration=30.0, d_safe=0.01, starts=64, retreat=True, K=10.0)
_PRIM_FIELDS = {
    "point": ("pos",),
    "line": ("origin", "direction"),
    "plane": ("point", "normal"),
    "segment": ("start", "end"),
    "cylinder": ("base", "axis", "radius", "height"),
    "sphere": ("centre", "radius"),
    "frame": ("pos", "quat"),
    "rectangle": ("centre", "normal", "u", "length", "width"),
    "edge": ("start", "end", "normals"),
}
_POINTS = {"pos", "origin", "point", "start", "end", "centre", "base"}  # transformed as points
_DIRS = {"direction", "normal", "axis", "u"}  # transformed as directions


class SceneFileError(ValueError):
    """A scene file that cannot be loaded: `file: where: message`."""

    def __init__(self, message, file="<scene>", where=""):
        self.file, self.where = str(file), where
        super().__init__(f"{file}: {where + ': ' if where else ''}{message}")


@dataclass
class LoadedScene:
    """What a scene file describes: the System, the collision Scene, the names a task may use,
    the start configuration, the run settings and the objects (for drawing)."""

    system: kin.System
    scene: kin.Scene
    names: dict
    q_start: np.ndarray
    run: dict
    file: str = "<scene>"
    primitives: dict = field(default_factory=dict)  # "Object.Primitive" → primitive
    object_geoms: dict = field(default_factory=dict)  # object → its geoms' names in the scene model

    def start_poses(self, poc):
        pos, quat = kin.system_frame_pose(self.system, self.q_start, poc[0], poc[1])
        return {poc: (np.asarray(pos), np.asarray(quat))}


def _vec(v, n, file, where):
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise SceneFileError(f"expected {n} numbers, got {v!r}", file, where) from None
    if a.shape != (n,) or not np.all(np.abs(a) <= MAX_MAGNITUDE):
        raise SceneFileError(
            f"expected {n} finite numbers of magnitude ≤ {MAX_MAGNITUDE:g}, got {str(v)[:60]}", file, where
        )
    return a


def _num(v, file, where, positive=True):
    try:
        x = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
    except OverflowError:  # an integer beyond the float range
        x = None
    if x is None or not np.isfinite(x) or (positive and not x > 0):
        raise SceneFileError(
            f"expected a {'positive ' if positive else ''}finite number, got {str(v)[:40]}", file, where
        )
    return x


def _list(v, file, where):
    if not isinstance(v, list):
        raise SceneFileError(f"expected an array, got {type(v).__name__}", file, where)
    return v


def _keys(d, allowed, file, where, required=()):
    if not isinstance(d, dict):
        raise SceneFileError(f"expected a table, got {type(d).__name__}", file, where)
    bad = sorted(set(d) - set(allowed))
    if bad:
        raise SceneFileError(
            f"unknown keys {bad}{did_you_mean(bad[0], allowed)}; allowed: {', '.join(allowed)}", file, where
        )
    missing = [k for k in required if k not in d]
    if missing:
        raise SceneFileError(f"missing keys {missing}", file, where)


def _primitive(name, spec, pose, poc, file, where):
    """A jcbp.task (or ksmg) primitive from its table, its coordinates mapped by `pose` = (p, R)
    from the tool/object frame to the world (fixed) or to the robot frame (poc)."""
    if not isinstance(spec, dict) or "type" not in spec:
        raise SceneFileError("a primitive is a table with a type and its fields", file, where)
    kind = spec["type"]
    if not isinstance(kind, str) or kind not in _PRIM_FIELDS:
        raise SceneFileError(f"unknown primitive type {kind!r}; types: {', '.join(_PRIM_FIELDS)}", file, where)
    _keys(spec, ("type",) + _PRIM_FIELDS[kind], file, where, required=("type",) + _PRIM_FIELDS[kind])
    p, R, _ = pose
    vals = {}
    for k in _PRIM_FIELDS[kind]:
        v = spec[k]
        if k in ("radius", "height", "length", "width"):
            vals[k] = _num(v, file, f"{where}.{k}")
        elif k == "quat":
            vals[k] = np.asarray(quat_mul(pose[2], _vec(v, 4, file, f"{where}.{k}")))
        elif k == "normals":
            try:
                n = np.asarray(v, dtype=np.float64) if isinstance(v, list) else None
            except (TypeError, ValueError, OverflowError):
                n = None
            if n is None or n.shape != (2, 3) or not np.all(np.isfinite(n)) or not np.all(np.abs(n).max(axis=1) > 0):
                raise SceneFileError("normals must be two non-zero 3-vectors", file, f"{where}.{k}")
            n = n / np.abs(n).max(axis=1, keepdims=True)  # (no overflow in the norm of 1e308s)
            vals[k] = np.stack([R @ (x / np.linalg.norm(x)) for x in n])
        elif k in _POINTS:
            vals[k] = p + R @ _vec(v, 3, file, f"{where}.{k}")
        else:
            d = _vec(v, 3, file, f"{where}.{k}")
            d = d / max(np.abs(d).max(), 1e-300)  # (no overflow in the norm)
            if np.linalg.norm(d) < 1e-12:
                raise SceneFileError("a direction must be non-zero", file, f"{where}.{k}")
            vals[k] = R @ (d / np.linalg.norm(d))
    try:
        if kind == "point":
            return Point(vals["pos"], poc=poc)
        if kind == "line":
            return Line(vals["origin"], vals["direction"], poc=poc)
        if kind == "plane":
            return Plane(vals["point"], vals["normal"], poc=poc)
        if kind == "segment":
            return Segment(vals["start"], vals["end"], poc=poc)
        if kind == "cylinder":
            return Cylinder(vals["base"], vals["axis"], vals["radius"], vals["height"], poc=poc)
        if kind == "sphere":
            return Sphere(vals["centre"], vals["radius"], poc=poc)
        if kind == "frame":
            return Frame(vals["pos"], vals["quat"], poc=poc)
        if kind == "rectangle":
            n, u = vals["normal"], vals["u"]
            if abs(n @ u) > 1e-9:
                raise ValueError("a rectangle's u must be orthogonal to its normal")
            return Rectangle(vals["centre"], n, u, vals["length"], vals["width"], poc=poc)
        na, nb = vals["normals"]
        if np.linalg.norm(vals["end"] - vals["start"]) < 1e-12:
            raise ValueError("an edge has zero length")
        if abs(na @ nb) > 1 - 1e-6:
            raise ValueError("an edge's two face normals must not be parallel")
        return Edge(vals["start"], vals["end"], vals["normals"], poc=poc)
    except ValueError as err:
        raise SceneFileError(str(err), file, where) from None


def _pose_of(d, file, where):
    pos = _vec(d.get("pos", [0.0, 0.0, 0.0]), 3, file, f"{where}.pos")
    quat = _vec(d.get("quat", [1.0, 0.0, 0.0, 0.0]), 4, file, f"{where}.quat")
    if np.linalg.norm(quat) < 1e-12:
        raise SceneFileError("quat must be non-zero", file, f"{where}.quat")
    quat = quat / np.linalg.norm(quat)
    return pos, np.asarray(quat_to_mat(quat)), quat


def load_scene(path) -> LoadedScene:
    """Read a scene file (TOML, schema in the module docstring)."""
    path = Path(path)
    file = str(path)

    def error(message, line, col):
        return SceneFileError(message, file, f"line {line}, column {col}" if line else "")

    text = read_text_file(path, MAX_FILE_BYTES, error, "scene file")
    refuse_invisible(text, error)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneFileError(f"not a valid TOML file: {err}", file) from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise SceneFileError(f"arrays or tables nested deeper than {MAX_TOML_DEPTH}", file) from None
    return scene_from_dict(data, base_dir=path.parent, file=file)


def _depth(x, limit, file, where="top level", d=0):
    if d > limit:
        raise SceneFileError(f"arrays or tables nested deeper than {limit}", file, where)
    items = x.items() if isinstance(x, dict) else enumerate(x) if isinstance(x, list) else ()
    for k, v in items:
        _depth(v, limit, file, f"{where}.{k}" if isinstance(k, str) else f"{where}[{k}]", d + 1)


def _run_settings(data, file):
    """[run] with its defaults, every value type- and range-checked."""
    run = dict(RUN_DEFAULTS)
    if "run" in data:
        _keys(data["run"], tuple(RUN_DEFAULTS), file, "[run]")
        for k, v in data["run"].items():
            if k in ("method",):
                if v not in ("basic", "fast", "opt"):
                    raise SceneFileError(f"method must be basic, fast or opt, got {v!r}", file, "[run].method")
            elif k == "retreat":
                if not isinstance(v, bool):
                    raise SceneFileError("retreat must be true or false", file, "[run].retreat")
            elif k == "starts":
                if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 100_000:
                    raise SceneFileError(f"starts must be a whole number in 1..100000, got {v!r}", file, "[run].starts")
            else:
                v = _num(v, file, f"[run].{k}", positive=k != "d_safe")
            run[k] = v
    cycle = run["cycle"]
    if not MIN_CYCLE <= cycle <= MAX_CYCLE:
        raise SceneFileError(f"cycle must be in [{MIN_CYCLE:g}, {MAX_CYCLE:g}] s, got {cycle:g}", file, "[run].cycle")
    if run["max_duration"] / cycle > MAX_CYCLES:
        raise SceneFileError(
            f"max_duration / cycle = {run['max_duration'] / cycle:.3g} cycles; at most {MAX_CYCLES} "
            f"(max_duration ≤ {MAX_CYCLES * cycle:g} s at this cycle)",
            file,
            "[run].max_duration",
        )
    if not 0.0 <= run["d_safe"] <= MAX_D_SAFE:
        raise SceneFileError(f"d_safe must be in [0, {MAX_D_SAFE:g}] m, got {run['d_safe']:g}", file, "[run].d_safe")
    if run["K"] * cycle >= 2.0:
        raise SceneFileError(
            f"K · cycle = {run['K'] * cycle:g} ≥ 2: the Euler step e ← (1 − K T) e diverges; "
            f"K < {2.0 / cycle:g} 1/s at this cycle",
            file,
            "[run].K",
        )
    return run


def scene_from_dict(data: dict, base_dir=".", file="<scene>") -> LoadedScene:
    _keys(data, ("run", "robot", "tool", "object", "allow"), file, "top level", required=("robot",))
    _depth(data, MAX_TOML_DEPTH, file)
    run = _run_settings(data, file)
    robots, q_start = [], []
    if not isinstance(data["robot"], list) or not data["robot"]:
        raise SceneFileError("at least one [[robot]] is needed", file, "robot")
    for i, r in enumerate(data["robot"]):
        where = f"[[robot]] {i + 1}"
        _keys(r, ("model", "name", "base_pos", "base_quat", "q_start"), file, where, required=("model",))
        model = r["model"]
        if "name" in r and not isinstance(r["name"], str):
            raise SceneFileError(f"name must be a string, got {r['name']!r}", file, f"{where}.name")
        kw = {}
        if "base_pos" in r:
            kw["base_pos"] = _vec(r["base_pos"], 3, file, f"{where}.base_pos")
        if "base_quat" in r:
            kw["base_quat"] = _vec(r["base_quat"], 4, file, f"{where}.base_quat")
        try:
            if isinstance(model, str) and model in kin.ZOO:
                robot = kin.load(model, **kw)
                if r.get("name", model) != model:
                    robot = robot.renamed(str(r["name"]))
            elif isinstance(model, str) and model.lower().endswith((".xml", ".urdf")):
                path = Path(base_dir) / model
                if not path.is_file():
                    near = difflib.get_close_matches(path.name, [f.name for f in path.parent.glob("*")], n=1)
                    hint = f" (did you mean {near[0]!r}?)" if near else ""
                    raise SceneFileError(f"robot file not found: {path}{hint}", file, f"{where}.model")
                robot = kin.from_file(path, name=r.get("name"), **kw)
            else:
                raise SceneFileError(
                    f"model must be a zoo robot ({', '.join(kin.ZOO)}) or a .xml/.urdf file, got {model!r}", file, where
                )
        except (KeyError, ValueError, TypeError, FileNotFoundError) as err:
            raise SceneFileError(f"cannot load the robot: {err}", file, where) from None
        robots.append(robot)
        q_start.append(_vec(r["q_start"], robot.dof, file, f"{where}.q_start") if "q_start" in r else kin.home(robot))
    try:
        system = kin.System(tuple(robots))
    except ValueError as err:
        raise SceneFileError(str(err), file, "robot") from None
    q0 = np.concatenate(q_start)
    lo, hi = system.limits("q_min"), system.limits("q_max")
    if np.any(q0 < lo) or np.any(q0 > hi):
        raise SceneFileError("q_start is outside the joint limits", file, "robot")

    entries, obstacles, object_geoms, flat = {}, [], {}, {}
    for section in ("tool", "object"):
        items = data.get(section, [])
        if not isinstance(items, list):
            raise SceneFileError(f"use [[{section}]] tables", file, section)
        for i, o in enumerate(items):
            where = f"[[{section}]] {i + 1}"
            allowed = ("name", "pos", "quat", "primitives") + (
                ("robot", "frame") if section == "tool" else ("geoms", "attach")
            )
            _keys(o, allowed, file, where, required=("name",) + (("robot", "frame") if section == "tool" else ()))
            name = o["name"]
            if not (isinstance(name, str) and IDENTIFIER.fullmatch(name)):
                raise SceneFileError(
                    f"name must be an identifier (ASCII letter, then letters, digits, _), got {name!r}", file, where
                )
            if name in entries:
                raise SceneFileError(f"two tools/objects named {name!r}", file, where)
            where = f"{section} {name}"
            pos, R, quat = _pose_of(o, file, where)
            poc = None
            attach = (o["robot"], o["frame"]) if section == "tool" else None
            if section == "object" and "attach" in o:
                _keys(o["attach"], ("robot", "frame"), file, f"{where}.attach", required=("robot", "frame"))
                attach = (o["attach"]["robot"], o["attach"]["frame"])
                if "geoms" in o:
                    raise SceneFileError(
                        "an attached object cannot have geoms (collision geometry moves with the "
                        "robot model: put it in the robot's MJCF)",
                        file,
                        where,
                    )
            if attach is not None:
                if attach[0] not in system.names:
                    raise SceneFileError(f"no robot {attach[0]!r}; robots: {list(system.names)}", file, where)
                if attach[1] not in system.robot(attach[0]).frame_names:
                    raise SceneFileError(
                        f"robot {attach[0]} has no frame {attach[1]!r}; frames: "
                        f"{list(system.robot(attach[0]).frame_names)}",
                        file,
                        where,
                    )
                poc = attach
            prims = {}
            prim_specs = o.get("primitives", {})
            if not isinstance(prim_specs, dict):
                raise SceneFileError(f"primitives must be a table, got {type(prim_specs).__name__}", file, where)
            for pname, spec in prim_specs.items():
                if not IDENTIFIER.fullmatch(pname):
                    raise SceneFileError(
                        f"primitive name must be an identifier (ASCII letter, then letters, digits, _), got {pname!r}",
                        file,
                        where,
                    )
                prims[pname] = _primitive(pname, spec, (pos, R, quat), poc, file, f"{where}.{pname}")
                flat[f"{name}.{pname}"] = prims[pname]
            geoms = []
            for k, g in enumerate(_list(o.get("geoms", []), file, f"{where}.geoms")):
                gw = f"{where}.geoms[{k}]"
                _keys(g, ("type", "size", "pos", "quat", "rgba", "name"), file, gw, required=("type", "size"))
                gpos, gR, gquat = _pose_of(g, file, gw)
                gname = g.get("name", f"{name}_{k}" if len(o.get("geoms", [])) > 1 else name)
                try:
                    obstacles.append(
                        kin.Obstacle(
                            gname,
                            g["type"],
                            g["size"],
                            tuple(pos + R @ gpos),
                            tuple(np.asarray(quat_mul(quat, gquat))),
                            **({"rgba": tuple(g["rgba"])} if "rgba" in g else {}),
                        )
                    )
                except (ValueError, TypeError, OverflowError) as err:
                    raise SceneFileError(str(err), file, gw) from None
                geoms.append(f"obstacle/{gname}")
            object_geoms[name] = geoms
            entries[name] = Namespace(name, prims)

    # bare primitive names: those unique in the scene and not an object's name
    counts = {}
    for key in flat:
        counts.setdefault(key.split(".")[1], []).append(key)
    names = dict(entries)
    for pname, keys in counts.items():
        if pname not in names:
            names[pname] = flat[keys[0]] if len(keys) == 1 else Ambiguous(pname, tuple(keys))

    allow = []
    for i, pair in enumerate(_list(data.get("allow", []), file, "allow")):
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, str) for x in pair)):
            raise SceneFileError("each allow entry is a pair of names", file, f"allow[{i}]")
        sides = [object_geoms.get(x, [x]) for x in pair]
        if not all(sides):
            raise SceneFileError(f"{pair}: an object without geoms", file, f"allow[{i}]")
        allow += [(a, b) for a in sides[0] for b in sides[1]]
    try:
        scene = kin.Scene(system, tuple(obstacles), allow=tuple(allow))
    except ValueError as err:
        raise SceneFileError(str(err), file, "allow") from None
    return LoadedScene(system, scene, names, q0, run, file, flat, object_geoms)
