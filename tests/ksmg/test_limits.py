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
    return "\n".join(["Motion Description", "a0 := time"] + [f"a{i} := a{i - 1} + 0.001" for i in range(1, n)]
                     + ["P := createPoint('P', [a%d, 0, 0.3])" % (n - 1), "Constraints", "Coincident(P, TCP)",
                        "Stop Condition", f"a{n - 1} >= 2.5"])


def test_a_2000_statement_definition_chain_loads_in_under_5_s():
    n = MAX_STATEMENTS - 3
    t0 = time.perf_counter()
    (tk,) = parse_tasks(_chain(n), NAMES)
    assert time.perf_counter() - t0 < 5.0
    np.testing.assert_allclose(tk.variables["P"].motion(0.5), [0.5 + 0.001 * (n - 1), 0, 0.3])
    assert not bool(tk.stop(0.0)) and bool(tk.stop(1.0))
