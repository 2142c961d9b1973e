"""Scene files: the schema is checked key by key with a message saying where; primitives land in
the world (fixed objects) or in their robot frame (tools, attached objects); obstacles and intended
contacts reach the collision Scene."""

import copy

import numpy as np
import pytest

from jcbp import kin, ksmg, task
from jcbp.ksmg.scenefile import SceneFileError, scene_from_dict

BASE = {
    "robot": [{"model": "iiwa7"}],
    "tool": [
        {
            "name": "Tool",
            "robot": "iiwa7",
            "frame": "flange",
            "pos": [0, 0, 0.1],
            "primitives": {"Tip": {"type": "point", "pos": [0, 0, 0.02]}},
        }
    ],
    "object": [
        {
            "name": "Block",
            "pos": [0.6, 0.0, 0.2],
            "quat": [0.7071067811865476, 0, 0, 0.7071067811865476],
            "geoms": [{"type": "box", "size": [0.05, 0.05, 0.05]}],
            "primitives": {
                "Corner": {"type": "point", "pos": [0.05, 0.0, 0.05]},
                "Top": {"type": "plane", "point": [0, 0, 0.05], "normal": [1, 0, 0]},
                "Tip": {"type": "point", "pos": [0, 0, 0]},
            },
        }
    ],
    "allow": [["iiwa7/tool_col", "Block"]],
}


def test_primitives_are_placed_in_the_world_or_their_robot_frame():
    L = scene_from_dict(copy.deepcopy(BASE))
    corner, top = L.primitives["Block.Corner"], L.primitives["Block.Top"]
    np.testing.assert_allclose(corner.pos, [0.6, 0.05, 0.25], atol=1e-12)  # rotated 90° about z
    np.testing.assert_allclose(top.normal, [0.0, 1.0, 0.0], atol=1e-12)
    tip = L.primitives["Tool.Tip"]
    assert tip.poc == ("iiwa7", "flange")
    np.testing.assert_allclose(tip.pos, [0, 0, 0.12])
    assert L.object_geoms == {"Tool": [], "Block": ["obstacle/Block"]}
    assert ("iiwa7/tool_col", "obstacle/Block") in L.scene.allow
    assert isinstance(L.names["Corner"], task.Point)  # unique: reachable bare
    with pytest.raises(ksmg.TaskFileError, match="'Tip' is ambiguous: write one of Tool.Tip, Block.Tip"):
        ksmg.parse_tasks("Constraints\nCoincident(Tip, Corner)\nStop Condition\ntime > 1\n", L.names)
    pos, _ = kin.system_frame_pose(L.system, L.q_start, "iiwa7", "flange")
    (tk,) = ksmg.parse_tasks(
        "Context\np := getWorldPosition(Tool.Tip)\nConstraints\nCoincident(Tool.Tip, Corner)\n"
        "Stop Condition\ntime > 1\n",
        L.names,
        start_poses=L.start_poses,
    )
    assert np.linalg.norm(tk.variables["p"] - np.asarray(pos)) == pytest.approx(0.12)


def _broken(path, value):
    d = copy.deepcopy(BASE)
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize(
    "path,value,message",
    [
        (("robot",), [], "at least one [[robot]]"),
        (("robot", 0, "model"), "robbie", "model must be a zoo robot"),
        (("robot", 0, "base_pos"), [0, 0], "expected 3 finite numbers"),
        (("robot", 0, "q_start"), [9.0] * 7, "outside the joint limits"),
        (("robot", 0, "colour"), "red", "unknown keys ['colour']"),
        (("tool", 0, "frame"), "wrist", "has no frame 'wrist'"),
        (("tool", 0, "robot"), "ur5", "no robot 'ur5'"),
        (("object", 0, "name"), "1block", "name must be an identifier"),
        (("object", 0, "primitives", "Corner", "type"), "blob", "unknown primitive type 'blob'"),
        (("object", 0, "primitives", "Corner", "pos"), [0, "a", 0], "expected 3 numbers"),
        (("object", 0, "primitives", "Top", "normal"), [0, 0, 0], "a direction must be non-zero"),
        (("object", 0, "primitives", "Top", "point"), KeyError, "missing keys ['point']"),
        (("object", 0, "geoms", 0, "type"), "cone", "type must be one of"),
        (("object", 0, "geoms", 0, "size"), [0.05, -1, 0.05], "positive finite"),
        (("object", 0, "attach"), {"robot": "iiwa7", "frame": "flange"}, "attached object cannot have geoms"),
        (("allow",), [["iiwa7/tool_col", "nothing/here"]], "unknown geoms ['nothing/here']"),
        (("run",), {"cycle": -1.0}, "expected a positive finite number"),
        (("run",), {"method": "newton"}, "method must be basic, fast or opt"),
        (("run",), {"starts": 10**9}, "starts must be a whole number"),
        (("extra",), 1, "unknown keys ['extra']"),
    ],
)
def test_scene_schema_errors_say_where(path, value, message):
    with pytest.raises(SceneFileError) as err:
        scene_from_dict(_broken(path, value), file="s.toml")
    assert message in str(err.value) and str(err.value).startswith("s.toml: ")


def test_load_scene_reports_toml_errors(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[[robot]]\nmodel = 'iiwa7'\nbase_pos = [0, 0\n")
    with pytest.raises(SceneFileError, match="not a valid TOML file"):
        ksmg.scenefile.load_scene(f)


def test_a_missing_robot_file_says_not_found_and_the_close_name(tmp_path):
    (tmp_path / "three_link.urdf").write_text("<robot name='x'/>")
    with pytest.raises(SceneFileError) as err:
        scene_from_dict({"robot": [{"model": "three_lnk.urdf"}]}, base_dir=tmp_path, file="s.toml")
    msg = str(err.value)
    assert "robot file not found" in msg and "three_lnk.urdf" in msg and "did you mean 'three_link.urdf'" in msg
