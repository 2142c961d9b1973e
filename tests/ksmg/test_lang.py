"""The task language (jcbp.ksmg.lang): the thesis's own task descriptions compile, and a corpus of
malformed and hostile files is refused with file:line:col and a message saying what was expected,
without ever running code."""

import builtins
import os
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import ksmg, task
from jcbp.ksmg import TaskFileError, parse_tasks
from jcbp.ksmg.values import Namespace

TCP = task.Point(np.zeros(3), poc=("iiwa7", "tcp"))
BEAM = task.Line(np.zeros(3), [0.0, 0.0, 1.0], poc=("kr6r900", "tcp"))
CYL = task.Cylinder([0.0, 0.0, 0.07], [0.0, 0.0, 1.0], radius=0.006, height=0.024, poc=("iiwa7", "flange"))
NAMES = {
    "DeburringTool": Namespace("DeburringTool", {"TCP": TCP, "Cylinder": CYL}),
    "LaserDevice": Namespace("LaserDevice", {"Beam": BEAM}),
    "Cylinder": CYL,
}

FOLLOWING = """\
Context
acc_des := 0.1;
vel_cruise := 0.5;
path_lenght := 0.5;
p1_ini := [-0.61, 4.3, 0.852];
p1_end := [-0.11, 4.3, 0.852];
p2_ini := [-0.6, 1.2, 1.2];
p2_end := [-0.1, 1.2, 1.2];
cyl_radius := DeburringTool.Cylinder.radius;
Motion Description
s := trapezoidal(time, acc_des, vel_cruise, path_lenght);
p1 := p1_ini + s*(p1_end - p1_ini);
p2 := p2_ini + s*(p2_end - p2_ini);
P1 := createPoint('P1', p1);
P2 := createPoint('P2', p2);
Constraints
Coincident(P1, DeburringTool.TCP); Coincident(P2, LaserDevice.Beam);
Stop Condition
s >= 1.0
"""


def test_the_thesis_example_of_5_1_compiles_to_jax_functions_of_time():
    (tk,) = parse_tasks(FOLLOWING, NAMES)
    assert [[c.name for c in lvl] for lvl in tk.levels] == [["coincident", "point_on_line"]]
    assert float(tk.variables["cyl_radius"]) == 0.006
    P1 = tk.variables["P1"]
    t_end = task.trapezoidal_duration(0.1, 0.5, 0.5)
    np.testing.assert_allclose(P1.motion(0.0), [-0.61, 4.3, 0.852])
    np.testing.assert_allclose(P1.motion(t_end + 1.0), [-0.11, 4.3, 0.852], atol=1e-12)
    s_half = float(task.trapezoidal(t_end / 2, 0.1, 0.5, 0.5)[0]) / 0.5
    np.testing.assert_allclose(P1.motion(t_end / 2), [-0.61 + 0.5 * s_half, 4.3, 0.852], atol=1e-12)
    assert not bool(tk.stop(t_end - 0.01)) and bool(tk.stop(t_end + 1e-9))
    # the constraint is the plain-Python one of the same primitives
    poses = {("iiwa7", "tcp"): (jnp.array([0.1, 0.2, 0.3]), jnp.array([1.0, 0, 0, 0]))}
    e = tk.levels[0][0].fn(poses, None, 1.0)
    np.testing.assert_allclose(e, P1.motion(1.0) - np.array([0.1, 0.2, 0.3]), atol=1e-14)


def test_priorities_gains_and_several_tasks_in_sequence():
    src = """Task first
Constraints
Coincident(P, DeburringTool.TCP, priority=2, K=4)
Coincident(Q, DeburringTool.TCP)
Stop Condition
time >= 1
Task second
Context
target := [0.5, 0, 0.3]
Motion Description
X := createPoint('X', target + [0, 0, 0.1] * sin(time))
Constraints
Coincident(X, DeburringTool.TCP)
Stop Condition
time > 2 and not (time > 3)
"""
    names = dict(NAMES, P=task.Point([0.5, 0.0, 0.3]), Q=task.Point([0.4, 0.0, 0.3]))
    first, second = parse_tasks(src, names)
    assert (first.name, second.name) == ("first", "second")
    assert [[c.name for c in lvl] for lvl in first.levels] == [["coincident"], ["coincident_2"]]
    assert first.gains["coincident_2"].K == 4.0 and "coincident" not in first.gains
    np.testing.assert_allclose(second.variables["X"].motion(np.pi / 2), [0.5, 0.0, 0.4], atol=1e-12)
    assert [bool(second.stop(t)) for t in (1.0, 2.5, 3.5)] == [False, True, False]


def test_toml_task_files_keep_line_and_column_numbers(tmp_path):
    f = tmp_path / "t.toml"
    f.write_text(
        "[[task]]\nname = \"a\"\nconstraints = '''\nCoincident(P1, DeburringTool.TCP)\n'''\n"
        "stop = '''\ntime >= 1\n'''\n\n[[task]]\nname = \"b\"\nconstraints = '''\n\n  Coincident(Nope, P1)\n'''\n"
        "stop = 'time > 1'\n"
    )
    with pytest.raises(TaskFileError) as err:
        ksmg.load_tasks(f, dict(NAMES, P1=task.Point([0.0, 0.0, 1.0])))
    assert (err.value.file, err.value.line, err.value.col) == (str(f), 14, 14)
    assert "unknown name 'Nope'" in err.value.message


# --- the hostile corpus -----------------------------------------------------------------------
# (file text, what the message says, line, column); every one must be refused
def _c(body, field="Constraints"):
    return (
        f"{field}\n{body}\nStop Condition\ntime > 1\n"
        if field == "Constraints"
        else f"{field}\n{body}\nConstraints\nCoincident(DeburringTool.TCP, LaserDevice.Beam)\nStop Condition\ntime > 1\n"
    )


CORPUS = [
    # syntax errors and structure
    (_c("Coincident(P1,, P2)"), "syntax error", 2, 15),
    (_c("x := (1 + 2", "Context"), "bracket is not closed", 2, 6),
    (_c("x := 1 + 2)", "Context"), "unmatched ')'", 2, 11),
    (_c("x := 'abc", "Context"), "string is not closed", 2, 10),
    (_c("x = 1", "Context"), "expected 'name := expression;'", 2, 1),
    ("Coincident(A, B)\n", "text before the first field", 1, 1),
    ("Context\nx := 1\nContext\ny := 2\n", "appears twice", 3, 1),
    ("Context\nx := 1\n", "Constraints field is missing", 1, 1),
    (_c("x := 1;\nx := 2", "Context"), "'x' is already defined", 3, 1),
    (_c("time := 1", "Context"), "reserved", 2, 1),
    (_c("x := time", "Context"), "'time' is only defined in Motion Description", 2, 6),
    (_c("x := 1", "Constraints"), "holds constraint calls, not assignments", 2, 1),
    (_c("1 + 2"), "expected a constraint such as Coincident", 2, 1),
    (
        "Constraints\nCoincident(DeburringTool.TCP, LaserDevice.Beam)\nStop Condition\ntime + 1\n",
        "expected a boolean",
        4,
        1,
    ),
    # unknown names, wrong arity, primitives a constraint does not apply to
    (_c("Coincident(P9, DeburringTool.TCP)"), "unknown name 'P9'", 2, 12),
    (
        _c("Coincident(DeburringTool.Nozzle, LaserDevice.Beam)"),
        "DeburringTool has no primitive or field 'Nozzle'",
        2,
        12,
    ),
    (_c("Touch(DeburringTool.TCP, LaserDevice.Beam)"), "unknown function 'Touch'", 2, 1),
    (_c("Coincident(DeburringTool.TCP)"), "Coincident takes 2 primitives", 2, 1),
    (
        _c("Tangent(DeburringTool.TCP, LaserDevice.Beam, DeburringTool.TCP)"),
        "Tangent is not applicable to a Point",
        2,
        1,
    ),
    (_c("Angle(LaserDevice.Beam, DeburringTool.TCP, 1)"), "Angle is not applicable", 2, 1),
    (_c("Coincident(DeburringTool.TCP, LaserDevice.Beam, priority=0)"), "priority must be a whole number", 2, 58),
    (_c("Coincident(DeburringTool.TCP, LaserDevice.Beam, gain=3)"), "unknown keyword 'gain'", 2, 54),
    (_c("Coincident(DeburringTool.TCP, LaserDevice.Beam.radius)"), "a Line has no field 'radius'", 2, 31),
    (_c("x := createPoint(1, [0, 0, 0])", "Context"), "the primitive's name as a 'string'", 2, 6),
    (_c("x := createPoint('x', [0, 0])", "Context"), "shape (3,)", 2, 6),
    (_c("x := [1, 2] + [1, 2, 3]", "Context"), "vectors of different sizes", 2, 6),
    (_c("x := sin(1, 2)", "Context"), "sin takes 1 argument", 2, 6),
    (_c("x := trapezoidal(time, 0, 1, 1)", "Motion Description"), "trapezoidal needs acc > 0", 2, 6),
    # code execution attempts: imports, dunders, eval, lambdas, comprehensions, attribute escapes
    (_c("import os"), "syntax error", 2, 1),
    (_c("x := __import__('os')", "Context"), "names starting with '_' are not accessible", 2, 6),
    (_c("x := DeburringTool.__class__", "Context"), "names starting with '_' are not accessible", 2, 6),
    (_c("x := DeburringTool._entries", "Context"), "names starting with '_' are not accessible", 2, 6),
    (_c("x := LaserDevice.Beam.__dict__", "Context"), "names starting with '_' are not accessible", 2, 6),
    (_c("x := (1).real", "Context"), "field access 'real' on a number", 2, 6),
    (_c("x := eval('1')", "Context"), "unknown function 'eval'", 2, 6),
    (_c("x := exec", "Context"), "unknown name 'exec'", 2, 6),
    (_c("x := open('/etc/passwd')", "Context"), "unknown function 'open'", 2, 6),
    (_c("x := (lambda: 1)()", "Context"), "only the built-in functions can be called", 2, 6),
    (_c("x := lambda: 1", "Context"), "lambdas are not part of the language", 2, 6),
    (_c("x := [i for i in [1, 2]]", "Context"), "comprehensions are not part of the language", 2, 6),
    (_c("x := {'a': 1}", "Context"), "dictionaries are not part of the language", 2, 6),
    (_c("x := f'{1}'", "Context"), "f-strings are not part of the language", 2, 6),
    (_c("x := sin.__globals__", "Context"), "names starting with '_' are not accessible", 2, 6),
    (_c("x := sin", "Context"), "'sin' is a function", 2, 6),
    (_c("x := [1, 2, 3][0:2]", "Context"), "slices are not allowed", 2, 16),
    (_c("x := (y := 3)", "Context"), "':=' only at the start of a statement", 2, 7),
    (_c("x := 2 ^ 3", "Context"), "'^' is not a power here", 2, 6),
    (_c("x := '../../etc'", "Context"), "must be an identifier", 2, 6),
    # huge numbers and deep nesting
    (_c("x := 1e400", "Context"), "out of range", 2, 6),
    (_c("x := 99999999999999999999", "Context"), "out of range", 2, 6),
    (
        _c(
            "x := 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12"
            " * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12 * 1e12",
            "Context",
        ),
        "not finite",
        2,
        6,
    ),
    (_c("x := 10.0 ** 400", "Context"), "not finite", 2, 6),
    (_c("x := " + "9" * 5000, "Context"), "longer than 4000 characters", 2, 1),
    (_c("x := " + "(" * 200 + "1" + ")" * 200, "Context"), "nested deeper than 32", 2, 38),
    (_c("x := " + "-" * 3000 + "1", "Context"), "nested too deeply", 2, 6),
    (_c("x := " + " + ".join(["1"] * 60), "Context"), "nested deeper than 32", 2, 6),
    ("Context\nx := 1\x00\n", "NUL byte", 1, 1),
    # round 2: invisible, control and bidirectional characters, by code point, line and column
    (_c("Coincident(DeburringTool.TCP,\u202e LaserDevice.Beam)"), "U+202E (RIGHT-TO-LEFT OVERRIDE)", 2, 30),
    (_c("Coincident(DeburringTool.TCP, \u2066LaserDevice.Beam)"), "U+2066 (LEFT-TO-RIGHT ISOLATE)", 2, 31),
    (_c("x :=\u200b 1", "Context"), "U+200B (ZERO WIDTH SPACE)", 2, 5),
    (_c("x :=\u00a01", "Context"), "U+00A0 (NO-BREAK SPACE)", 2, 5),
    (_c("x := 1\x07", "Context"), "U+0007 (a control character)", 2, 7),
    (_c("x := 1\x1b[2J", "Context"), "U+001B", 2, 7),
    (_c("x := 1\u2028y := 2", "Context"), "U+2028 (LINE SEPARATOR)", 2, 7),
    (_c("\ufeffx := 1", "Context"), "U+FEFF (ZERO WIDTH NO-BREAK SPACE)", 2, 1),
    (_c("x := 1 # note\u200d", "Context"), "U+200D (ZERO WIDTH JOINER)", 2, 14),
]


@pytest.mark.parametrize("text,message,line,col", CORPUS, ids=[str(i) for i in range(len(CORPUS))])
def test_hostile_and_malformed_task_files_are_refused_with_a_position(text, message, line, col, monkeypatch):
    def forbidden(*a, **k):  # noqa: ARG001
        raise AssertionError("the task compiler called eval/exec")

    for name in ("eval", "exec"):  # (ast.parse itself goes through compile(…, PyCF_ONLY_AST): parsing only)
        monkeypatch.setattr(builtins, name, forbidden)
    with pytest.raises(TaskFileError) as err:
        parse_tasks(text, NAMES, file="bad.task")
    e = err.value
    assert message in e.message, e
    assert (e.file, e.line, e.col) == ("bad.task", line, col), str(e)
    assert str(e).startswith(f"bad.task:{line}:{col}: ")


def test_action_calls_check_their_arguments():
    w = "Welding(torch=LaserDevice.Beam, seam=DeburringTool.TCP, plane=LaserDevice.Beam, min_angle=DeburringTool.TCP)"
    cases = [
        (
            "Deburring(tool=DeburringTool.TCP, edge=LaserDevice.Beam, depth=0.002, angle=0.5)",
            "Deburring: tool must be a Cylinder (the drill bit), got Point",
            1,
        ),
        (w, "min_angle must be a number, got a Point", w.index("DeburringTool.TCP)") + 1),
        (
            "Welding(torch=LaserDevice.Beam, seam=DeburringTool.TCP, plane=LaserDevice.Beam)",
            "Welding: plane must be a Plane, got Line",
            1,
        ),
        ("LaserTracing(LaserDevice.Beam, DeburringTool.TCP)", "LaserTracing takes keyword arguments only", 1),
        ("LaserTracing(tool=LaserDevice.Beam, target=DeburringTool.TCP, speed=1)", "unknown keyword 'speed'", 69),
    ]
    for src, message, col in cases:
        with pytest.raises(TaskFileError) as err:
            parse_tasks(_c(src), NAMES, file="a.task")
        assert message in err.value.message and (err.value.line, err.value.col) == (2, col), str(err.value)


def test_a_payload_never_runs(tmp_path):
    """Statements that would touch the file system in Python are refused and leave no trace."""
    marker = tmp_path / "pwned"
    payloads = [
        f"x := __import__('os').system('touch {marker}')",
        f"x := open('{marker}', 'w')",
        "x := [c for c in ().__class__.__base__.__subclasses__()]",
        "x := getattr(DeburringTool, '_entries')",
    ]
    for p in payloads:
        with pytest.raises(TaskFileError):
            parse_tasks(_c(p, "Context"), NAMES)
    assert not marker.exists()
    assert not os.path.exists("pwned")


def test_load_tasks_refuses_binary_and_oversized_files(tmp_path):
    b = tmp_path / "b.task"
    b.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(TaskFileError, match="not UTF-8"):
        ksmg.load_tasks(b, NAMES)
    big = tmp_path / "big.task"
    big.write_text("Context\n" + "x := 1\n" * 200_000)
    with pytest.raises(TaskFileError, match="larger than"):
        ksmg.load_tasks(big, NAMES)
    with pytest.raises(TaskFileError, match="cannot read"):
        ksmg.load_tasks(tmp_path / "missing.task", NAMES)
    many = "Context\n" + "".join(f"x{i} := {i}\n" for i in range(2100))
    with pytest.raises(TaskFileError, match="more than 2000 statements"):
        parse_tasks(many, NAMES)


def test_shipped_task_files_compile_against_their_scenes():
    from jcbp.ksmg.scenefile import load_scene

    root = Path(__file__).resolve().parents[2] / "examples"
    pairs = [
        ("following_a_line/scene.toml", "following_a_line/task.task"),
        ("deburring/scene.toml", "deburring/task.task"),
        ("deburring/scene.toml", "deburring/task_action.task"),
        ("deburring_cluttered/scene.toml", "deburring/task.task"),
        ("welding/scene.toml", "welding/task.toml"),
    ]
    for scene, taskfile in pairs:
        loaded = load_scene(root / scene)
        tasks = ksmg.load_tasks(root / taskfile, loaded.names, start_poses=loaded.start_poses)
        assert tasks and all(lvl for tk in tasks for lvl in tk.levels)
