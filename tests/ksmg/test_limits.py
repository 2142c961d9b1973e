"""Task and scene files at and past the resource limits: each statement is compiled and probed once
(load time linear in the file), and every malformed or hostile input is a TaskFileError /
SceneFileError naming the place, never another exception."""

import time

import numpy as np
import pytest

from jcbp import task
from jcbp.ksmg import TaskFileError, parse_tasks
from jcbp.ksmg.lang import MAX_STATEMENTS

TCP = task.Point(np.zeros(3), poc=("iiwa7", "tcp"))
NAMES = dict(TCP=TCP, Q=task.Point([0.4, 0.0, 0.3]))


def _chain(n):
    """A Motion Description of n statements, each defined from the one before."""
    return "\n".join(
        ["Motion Description", "a0 := time"]
        + [f"a{i} := a{i - 1} + 0.001" for i in range(1, n)]
        + [
            "P := createPoint('P', [a%d, 0, 0.3])" % (n - 1),
            "Constraints",
            "Coincident(P, TCP)",
            "Stop Condition",
            f"a{n - 1} >= 2.5",
        ]
    )


def test_a_2000_statement_definition_chain_loads_in_under_5_s():
    n = MAX_STATEMENTS - 3
    t0 = time.process_time()  # CPU time: a loaded machine does not make it fail (was 260 s: quadratic)
    (tk,) = parse_tasks(_chain(n), NAMES)
    assert time.process_time() - t0 < 5.0
    np.testing.assert_allclose(tk.variables["P"].motion(0.5), [0.5 + 0.001 * (n - 1), 0, 0.3])
    assert not bool(tk.stop(0.0)) and bool(tk.stop(1.0))


def _err(src, match, names=NAMES, fmt=None):
    with pytest.raises(TaskFileError, match=match) as info:
        parse_tasks(src, names, file="t.task", fmt=fmt)
    return info.value


def test_deeply_nested_toml_arrays_in_a_task_file_are_a_task_file_error():
    deep = "[" * 5000 + "]" * 5000
    _err(f"[[task]]\nconstraints = 'Coincident(Q, TCP)'\nx = {deep}\n", "nested too deeply", fmt="toml")


def test_indexing_a_time_varying_vector_out_of_range_is_refused_with_its_position():
    e = _err(
        "Motion Description\nv := [time, 0, 1]\nx := v[3]\nConstraints\nCoincident(Q, TCP)\n", "index 3 out of range"
    )
    assert (e.line, e.col) == (3, 8)
    _err("Motion Description\nx := (time * 2)[0]\nConstraints\nCoincident(Q, TCP)\n", "only a vector can be indexed")
    (tk,) = parse_tasks(
        "Motion Description\nv := [time, 2 * time, 1]\nx := v[1]\nP := createPoint('P', [x, 0, 0])\n"
        "Constraints\nCoincident(P, TCP)\nStop Condition\nx > 1\n",
        NAMES,
    )
    np.testing.assert_allclose(tk.variables["P"].motion(0.25), [0.5, 0, 0])


def test_a_time_varying_argument_of_create_point_must_be_a_3_vector():
    _err(
        "Motion Description\nP := createPoint('P', [time, 0])\nConstraints\nCoincident(P, TCP)\n",
        r"argument 2 of createPoint must have shape \(3,\), got \(2,\)",
    )


def test_a_look_alike_unicode_letter_in_a_name_is_pointed_out():
    _err("Constraints\nCoincid\u0435nt(Q, TCP)\n", r"character 8, 'е', is CYRILLIC SMALL LETTER IE U\+0435")
    _err("Constraints\nCoincident(Q, T\u0421P)\n", "CYRILLIC CAPITAL LETTER ES")
    _err("Constraints\nCoincidnt(Q, TCP)\n", "did you mean 'Coincident'")
