"""Round 2 of the hostile corpus, the file boundary: a task, scene or model file must be a regular
file under its cap. A named pipe, a device or a directory is refused at once and by name (checked
with os.stat before anything opens it, so a FIFO never blocks); text is UTF-8 with an optional
byte-order mark; names follow one ASCII rule in scene files and the task language."""

import os
import threading
from pathlib import Path

import pytest

from jcbp import cli, kin
from jcbp._check import read_text_file
from jcbp.ksmg import TaskFileError, load_tasks
from jcbp.ksmg.scenefile import SceneFileError, load_scene

OWN = Path(__file__).resolve().parents[2] / "examples" / "own_robot"


@pytest.fixture
def specials(tmp_path):
    fifo = tmp_path / "pipe.task"
    os.mkfifo(fifo)
    (tmp_path / "adir.toml").mkdir()
    return {"a named pipe": fifo, "a character device": Path("/dev/zero"), "a directory": tmp_path / "adir.toml"}


def _no_hang(fn):
    """fn() on a thread: a reader blocked on a FIFO would fail the test instead of hanging it."""
    out = {}

    def run():
        try:
            fn()
        except Exception as err:  # noqa: BLE001 - the test inspects it
            out["err"] = err

    th = threading.Thread(target=run, daemon=True)
    th.start()
    th.join(20)
    assert not th.is_alive(), "the loader blocked"
    return out.get("err")


@pytest.mark.parametrize("kind", ["a named pipe", "a character device", "a directory"])
def test_task_scene_and_model_files_that_are_not_regular_files_are_refused_by_name(specials, kind):
    path = specials[kind]
    err = _no_hang(lambda: load_tasks(path))
    assert isinstance(err, TaskFileError) and f"the task file is {kind}, expected a regular file" in str(err)
    err = _no_hang(lambda: load_scene(path))
    assert isinstance(err, SceneFileError) and f"the scene file is {kind}, expected a regular file" in str(err)
    err = _no_hang(lambda: kin.from_file(path))
    assert isinstance(err, kin.ModelFileError) and f"the model file is {kind}, expected a regular file" in str(err)


def test_jcbp_run_refuses_a_pipe_as_task_file_with_exit_2(specials, capsys):
    err = _no_hang(
        lambda: (
            pytest.fail("")
            if cli.main(["run", str(OWN / "scene.toml"), str(specials["a named pipe"]), "--check"]) != 2
            else None
        )
    )
    assert err is None
    assert "the task file is a named pipe, expected a regular file" in capsys.readouterr().err


def test_a_file_over_the_cap_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "big.task"
    with open(big, "wb") as f:
        f.truncate(5_000_000)  # sparse: the cap is checked on its size, nothing is read
    with pytest.raises(TaskFileError, match=r"larger than the cap of 1000000 bytes \(5000000 bytes\)"):
        load_tasks(big)
    with pytest.raises(SceneFileError, match="larger than the cap of 1000000 bytes"):
        load_scene(big)


def test_a_file_that_reports_no_size_but_has_more_is_read_only_up_to_the_cap(tmp_path):
    """/proc files report st_size 0: the reader stops at cap + 1 bytes instead of trusting stat."""
    if not os.path.exists("/proc/self/maps"):
        pytest.skip("no /proc")

    def error(m, line, col):
        return ValueError(m)

    with pytest.raises(ValueError, match="larger than the cap of 10 bytes"):
        read_text_file("/proc/self/maps", 10, error)


def test_utf8_with_a_byte_order_mark_loads_and_invalid_utf8_names_its_line(tmp_path):
    task = (OWN / "task.task").read_bytes()
    (tmp_path / "bom.task").write_bytes(b"\xef\xbb\xbf" + task)
    scene = (OWN / "scene.toml").read_text().replace('"three_link.urdf"', f'"{OWN / "three_link.urdf"}"')
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + scene.encode())
    loaded = load_scene(tmp_path / "bom.toml")
    assert [t.name for t in load_tasks(tmp_path / "bom.task", loaded.names, loaded.start_poses)] == ["task1"]
    (tmp_path / "latin1.task").write_bytes(task.replace(b"# The pen", b"# Th\xe9 pen"))
    with pytest.raises(TaskFileError, match=r"latin1.task:1:5: not UTF-8 text \(invalid continuation byte"):
        load_tasks(tmp_path / "latin1.task")


@pytest.mark.parametrize(
    "old,new,message",
    [
        ('name = "Ball"', 'name = "Bäll"', "[[object]] 1: name must be an identifier (ASCII letter"),
        ("primitives.Tip", 'primitives."Tïp"', "primitive name must be an identifier (ASCII letter"),
        ('name = "Ball"', 'name = "Ba\u202ell"', "line 18, column 11: invisible or control character U+202E"),
        ("cycle = 0.01", "cycle = 0.01\u200b", "line 3, column 13: invisible or control character U+200B"),
        ("[run]", "[rum]", "unknown keys ['rum'] (did you mean 'run'?)"),
    ],
)
def test_scene_names_follow_the_task_language_s_ascii_rule_and_invisible_characters_are_refused(
    tmp_path, old, new, message
):
    scene = (OWN / "scene.toml").read_text().replace('"three_link.urdf"', f'"{OWN / "three_link.urdf"}"')
    assert old in scene
    (tmp_path / "s.toml").write_text(scene.replace(old, new))
    with pytest.raises(SceneFileError) as err:
        load_scene(tmp_path / "s.toml")
    assert message in str(err.value), err.value


def test_a_robot_file_with_an_upper_case_suffix_is_refused_with_the_rename_mujoco_needs(tmp_path):
    (tmp_path / "ARM.URDF").write_text((OWN / "three_link.urdf").read_text())
    scene = (OWN / "scene.toml").read_text().replace('"three_link.urdf"', '"ARM.URDF"')
    (tmp_path / "s.toml").write_text(scene.replace('robot = "three_link"', 'robot = "ARM"'))
    with pytest.raises(
        SceneFileError, match=r"MuJoCo reads only the lower-case suffix '.urdf': rename the file to 'ARM.urdf'"
    ):
        load_scene(tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text(scene.replace('model = "ARM.URDF"', 'model = "ARM.URDF"\nname = 7'))
    with pytest.raises(SceneFileError, match=r"\[\[robot\]\] 1.name: name must be a string, got 7"):
        load_scene(tmp_path / "s.toml")
