"""Random corruptions of a valid scene file (hypothesis): a value replaced by a wrong type, NaN,
inf, a huge, tiny or negative number, a deep array, a missing or unknown key; and the TOML text
truncated. The only allowed outcomes are a loaded scene or a SceneFileError; never another
exception, a hang or a file left behind."""

import copy
import os

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jcbp.ksmg.scenefile import SceneFileError, load_scene, scene_from_dict

BASE = {
    "run": {"cycle": 0.005, "max_duration": 10.0, "d_safe": 0.01, "starts": 8, "K": 10.0, "method": "fast"},
    "robot": [
        {
            "model": "iiwa7",
            "name": "arm",
            "base_pos": [0.0, 0.0, 0.0],
            "base_quat": [1.0, 0.0, 0.0, 0.0],
            "q_start": [0.0, 0.5, 0.0, -1.0, 0.0, 1.0, 0.0],
        }
    ],
    "tool": [
        {
            "name": "Tool",
            "robot": "arm",
            "frame": "flange",
            "pos": [0, 0, 0.1],
            "quat": [1, 0, 0, 0],
            "primitives": {"Tip": {"type": "point", "pos": [0, 0, 0.02]}},
        }
    ],
    "object": [
        {
            "name": "Block",
            "pos": [0.6, 0.0, 0.2],
            "geoms": [{"type": "box", "size": [0.05, 0.05, 0.05], "pos": [0, 0, 0], "rgba": [1, 0, 0, 1]}],
            "primitives": {
                "Top": {"type": "plane", "point": [0, 0, 0.05], "normal": [1, 0, 0]},
                "Axis": {"type": "cylinder", "base": [0, 0, 0], "axis": [0, 0, 1], "radius": 0.01, "height": 0.1},
            },
        },
        {
            "name": "Carried",
            "attach": {"robot": "arm", "frame": "flange"},
            "primitives": {
                "Edge": {"type": "edge", "start": [0, 0, 0], "end": [0.1, 0, 0], "normals": [[0, 0, 1], [0, 1, 0]]}
            },
        },
    ],
    "allow": [["arm/tool_col", "Block"]],
}
BAD = [
    float("nan"),
    float("inf"),
    -1e308,
    1e-300,
    -1.0,
    0.0,
    0,
    10**30,
    True,
    "x",
    "",
    [],
    {},
    [1.0],
    [[1.0]] * 3,
    {"type": "point"},
    [[[[[[[[[[[[[[[[[[[[1.0]]]]]]]]]]]]]]]]]]]],
    ["arm/tool_col"],
    "../../../etc/passwd.xml",
    10**400,
]
SETTINGS = settings(
    max_examples=150, deadline=20_000, database=None, derandomize=True, suppress_health_check=list(HealthCheck)
)


def _paths(x, prefix=()):
    """Every key / index path of the nested dict-and-list x."""
    out = [prefix] if prefix else []
    items = x.items() if isinstance(x, dict) else enumerate(x) if isinstance(x, list) else ()
    for k, v in items:
        out += _paths(v, prefix + (k,))
    return out


PATHS = _paths(BASE)


@st.composite
def corrupted(draw):
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 2))):
        path = draw(st.sampled_from(PATHS))
        parent = data
        try:
            for k in path[:-1]:
                parent = parent[k]
            kind = draw(st.sampled_from(("replace", "replace", "delete", "unknown")))
            if kind == "replace":
                parent[path[-1]] = draw(st.sampled_from(BAD))
            elif kind == "delete":
                del parent[path[-1]]
            elif isinstance(parent, dict):
                parent["surprise"] = 1
        except (KeyError, IndexError, TypeError):  # an earlier edit removed or replaced the path
            pass
    return data


@SETTINGS
@given(corrupted())
def test_corrupted_scenes_load_or_give_a_scene_file_error(data):
    before = set(os.listdir("."))
    try:
        loaded = scene_from_dict(data, file="s.toml")
    except SceneFileError as err:
        assert str(err).startswith("s.toml: ")
    else:
        assert loaded.system.dof == 7
    assert set(os.listdir(".")) == before


TEXT = """[run]
cycle = 0.005
[[robot]]
model = "iiwa7"
[[object]]
name = "Block"
pos = [0.6, 0.0, 0.2]
geoms = [{ type = "box", size = [0.05, 0.05, 0.05] }]
"""


@settings(max_examples=15, deadline=20_000, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(st.integers(0, len(TEXT)), st.sampled_from(["", "[", "]", "=", '"', "[[", "nan", "\x00", "\xff"]))
def test_truncated_or_garbled_scene_text_loads_or_gives_a_scene_file_error(tmp_path_factory, cut, junk):
    p = tmp_path_factory.mktemp("s") / "scene.toml"
    p.write_text(TEXT[:cut] + junk, encoding="utf-8", errors="surrogateescape")
    try:
        load_scene(p)
    except SceneFileError:
        pass
