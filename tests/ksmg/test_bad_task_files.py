"""Random corruptions of valid task files (hypothesis): wrong tokens, NaN/inf and huge/tiny
numbers, truncation, deleted or doubled lines, deep nesting, look-alike letters. The only allowed
outcomes are compiled tasks whose functions evaluate, or a TaskFileError with a position; never
another exception, a hang or a file left behind."""

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jcbp import task
from jcbp.ksmg import TaskFileError, parse_tasks
from jcbp.ksmg.values import Namespace

TCP = task.Point(np.zeros(3), poc=("iiwa7", "tcp"))
BEAM = task.Line(np.zeros(3), [0.0, 0.0, 1.0], poc=("kr6r900", "tcp"))
NAMES = {"Tool": Namespace("Tool", {"TCP": TCP}), "Laser": Namespace("Laser", {"Beam": BEAM}), "TCP": TCP}

TEXT = """\
Context
acc := 0.1;
vel := 0.5;
p_ini := [0.5, -0.25, 0.45];
p_end := [0.5, 0.25, 0.45];
Motion Description
s := trapezoidal(time, acc, vel, 0.5);
p := p_ini + s * (p_end - p_ini);
w := [sin(time), cos(time), 0.3][1] * 0.1;
P := createPoint('P', p + [0, 0, w]);
Constraints
Coincident(P, Tool.TCP, K=5);
Coincident(P, Laser.Beam, priority=2);
Stop Condition
s >= 1.0 or time > 20;
"""
TOML = """\
[[task]]
name = "a"
context = '''
x := [0.5, 0.0, 0.4]
'''
motion = '''
P := createPoint('P', x + [0, 0, 0.1 * sin(time)])
'''
constraints = "Coincident(P, Tool.TCP)"
stop = "time >= 1"
"""
TOKENS = [
    "(",
    ")",
    "[",
    "]",
    ",",
    ";",
    ":=",
    "'",
    '"',
    "#",
    "**",
    "^",
    "1e308",
    "1e309",
    "nan",
    "inf",
    "-1e-300",
    "0",
    "time",
    "s",
    "P",
    "Tool.TCP",
    "Tool._x",
    "createPoint(",
    "Coincident(",
    "sin(",
    "[" * 40,
    "]" * 40,
    "\u0435",
    "\x00",
    "\n",
    "lambda x: x",
    "__import__('os')",
    "priority=0",
    "K=-1",
    "K=1e12",
    "[1, 2][5]",
    "Task t2\n",
    "Constraints\n",
    "Context\n",
]
SETTINGS = settings(
    max_examples=60, deadline=10_000, database=None, derandomize=True, suppress_health_check=list(HealthCheck)
)


@st.composite
def corrupted(draw, text):
    """text with one to three edits: insert a token, delete a range, truncate, double or drop a line."""
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(("insert", "delete", "truncate", "line")))
        i = draw(st.integers(0, len(text)))
        if kind == "insert":
            text = text[:i] + draw(st.sampled_from(TOKENS)) + text[i:]
        elif kind == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 12)) :]
        elif kind == "truncate":
            text = text[:i]
        else:
            lines = text.split("\n")
            k = draw(st.integers(0, len(lines) - 1))
            lines[k : k + 1] = [] if draw(st.booleans()) else [lines[k]] * 2
            text = "\n".join(lines)
    return text


def _outcome(text, fmt=None, tmp=None):
    before = set(os.listdir(tmp)) if tmp else None
    try:
        tasks = parse_tasks(text, NAMES, file="f", fmt=fmt)
    except TaskFileError as err:
        assert err.file == "f" and err.line >= 0 and err.col >= 0 and err.message
        return
    finally:
        if tmp:
            assert set(os.listdir(tmp)) == before
    for tk in tasks:  # what compiled evaluates: the stop condition and every moving primitive
        bool(tk.stop(0.7))
        for v in tk.variables.values():
            if getattr(v, "motion", None) is not None:
                np.asarray(v.motion(0.7))


@SETTINGS
@given(corrupted(TEXT))
def test_corrupted_task_files_compile_or_give_a_task_file_error(text):
    _outcome(text, tmp=os.getcwd())


@SETTINGS
@given(corrupted(TOML))
def test_corrupted_toml_task_files_compile_or_give_a_task_file_error(text):
    _outcome(text, fmt="toml")


@pytest.mark.parametrize("depth", [33, 200, 5000])
def test_deep_nesting_in_either_layout_is_a_task_file_error(depth):
    deep = "[" * depth + "1" + "]" * depth
    for text, fmt in (
        (f"Context\nx := {deep}\nConstraints\nCoincident(P, TCP)\n", None),
        (f"[[task]]\nconstraints = 'Coincident(P, TCP)'\ncontext = 'x := {deep}'\n", "toml"),
        (f"[[task]]\nconstraints = 'x'\ny = {deep}\n", "toml"),
    ):
        with pytest.raises(TaskFileError):
            parse_tasks(text, NAMES, fmt=fmt)
