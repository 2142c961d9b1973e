"""Round 2, messages: every public entry point named here, given a wrong type, shape or extreme for
one argument (hypothesis), either answers (where the value is in fact valid) or raises a
TypeError/ValueError/KeyError whose message names that argument; a value of the wrong type (None,
a string, a dict, a complex number, an object) is always refused. Never another exception (an
AttributeError, IndexError or a JAX/NumPy internal error that names no argument)."""

import re

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jcbp import esns, kin, search, task

ROBOT = kin.load("iiwa7")
SYSTEM = kin.System((ROBOT,))
Q = np.asarray(kin.home(ROBOT))
I2 = np.eye(2)
SETTINGS = settings(
    max_examples=25, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck)
)

WRONG_TYPE = [None, "abc", b"xy", {"a": 1}, 1 + 2j, object(), [1, "a"], {1, 2}]
WRONG_SHAPE_OR_EXTREME = [
    np.zeros(0),
    np.zeros((0, 3)),
    np.zeros((2, 2, 2, 2)),
    np.full(3, np.nan),
    np.full(7, 1e308),
    np.zeros(7, np.float16),
    [[1.0], [1.0, 2.0]],
    -1,
    2**31,
    10**9,
    True,
    1e-320,
    np.array(["a", "b"]),
]


def _ik(**kw):
    args = dict(robot=ROBOT, frame="flange", pos=[0.5, 0.0, 0.5], quat=[0.0, 1.0, 0.0, 0.0]) | kw
    opts = {k: args.pop(k) for k in list(args) if k in ("starts", "iters")}
    return search.solve_ik(args.pop("robot"), args.pop("frame"), args.pop("pos"), args.pop("quat"), **args, **opts)


def _problem(**kw):
    lvl = dict(A=I2, b=np.ones(2)) | {k: kw.pop(k) for k in list(kw) if k in ("A", "b", "drift", "C", "lower", "upper")}
    if "C" in lvl or "lower" in lvl or "upper" in lvl:
        lvl = dict(C=I2, lower=-np.ones(2), upper=np.ones(2)) | lvl
    return esns.Problem(levels=(esns.Level(**lvl),), **kw)


# (call, argument name, optional: None is a valid value, values must reach the solver cheaply)
ENTRIES = [
    (lambda v: kin.load(v), "name", False),
    (lambda v: kin.from_file(v), "path", False),
    (lambda v: kin.frame_pose(v, Q, "flange"), "robot", False),
    (lambda v: kin.frame_pose(ROBOT, v, "flange"), "q", False),
    (lambda v: kin.frame_pose(ROBOT, Q, v), "frame", False),
    (lambda v: kin.jacobian(ROBOT, v, "flange"), "q", False),
    (lambda v: _problem(A=v), "A", False),
    (lambda v: _problem(b=v), "b", True),
    (lambda v: _problem(upper=v), "upper", True),
    (lambda v: _problem(metric=v), "metric", True),
    (lambda v: _problem(u_ref=v), "u_ref", True),
    (lambda v: esns.solve(v), "problem", False),
    (lambda v: esns.solve(_problem(), method=v), "method", False),
    (lambda v: esns.solve(_problem(), max_iter=v), "max_iter", True),
    (lambda v: esns.sns_problem(v, -np.ones(2), np.ones(2)), "tasks", False),
    (lambda v: esns.sns_problem([(I2, np.ones(2))], -np.ones(2), np.ones(2), drifts=v), "drifts", True),
    (lambda v: _ik(robot=v), "robot", False),
    (lambda v: _ik(frame=v), "frame", False),
    (lambda v: _ik(pos=v), "pos", False),
    (lambda v: _ik(quat=v), "quat", False),
    (lambda v: _ik(q0=v), "q0", True),
    (lambda v: _ik(key=v), "key", True),
    (lambda v: _ik(dtype=v), "dtype", True),
    (lambda v: _ik(starts=v), "starts", False),
    (lambda v: _ik(iters=v), "iters", False),
    (lambda v: task.to_problem(SYSTEM, [[task.joint_position_limits(SYSTEM, "iiwa7")]], v, Q, 0.0), "q", False),
    (lambda v: task.to_problem(SYSTEM, [[task.joint_position_limits(SYSTEM, "iiwa7")]], Q, Q, 0.0, control=v), "control", False),
    (lambda v: task.to_problem(SYSTEM, [[task.joint_position_limits(SYSTEM, "iiwa7")]], Q, Q, 0.0, overrides=v), "overrides", True),
]  # fmt: skip
NAMES = [f"{i}-{name}" for i, (_, name, _) in enumerate(ENTRIES)]


def _outcome(call, name, value, must_raise):
    try:
        with np.errstate(all="ignore"):
            call(value)
    except FileNotFoundError as err:  # a path that names no file: the message is the path
        assert name == "path" and str(value) in str(err)
        return
    except (TypeError, ValueError, KeyError) as err:
        msg = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
        assert re.search(rf"(?<![A-Za-z_]){re.escape(name)}(?![A-Za-z_])", msg, re.I), (
            f"{type(err).__name__} for {name}={value!r} does not name {name!r}: {msg}"
        )
        return
    assert not must_raise, f"{name}={value!r} was accepted"


@pytest.mark.parametrize("k", range(len(ENTRIES)), ids=NAMES)
@SETTINGS
@given(value=st.sampled_from(WRONG_TYPE))
def test_a_value_of_the_wrong_type_is_refused_naming_the_argument(k, value):
    call, name, optional = ENTRIES[k]
    if value is None and optional:
        return
    if name in ("A", "b", "upper", "metric", "u_ref") and type(value) is object:
        return  # a Level/Problem field without a shape is a pytree placeholder of JAX's machinery
    _outcome(call, name, value, must_raise=True)


CHEAP = {"name", "path", "robot", "frame", "A", "b", "upper", "metric", "u_ref", "method", "max_iter", "tasks",
         "drifts", "starts", "iters", "dtype", "control", "overrides", "key"}  # fmt: skip


@pytest.mark.parametrize("k", [k for k, e in enumerate(ENTRIES) if e[1] in CHEAP], ids=lambda k: NAMES[k])
@SETTINGS
@given(value=st.sampled_from(WRONG_SHAPE_OR_EXTREME))
def test_a_wrong_shape_or_extreme_answers_or_names_the_argument(k, value):
    call, name, _ = ENTRIES[k]
    if name in ("starts", "iters") and not isinstance(value, (int, bool)):
        return  # an array there is a wrong type, covered above
    if name in ("starts", "iters") and isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 64:
        return  # a valid count: it would compile a solver
    if name == "key" and isinstance(value, int) and not isinstance(value, bool):
        return  # a seed: a valid value, it would compile a solver
    _outcome(call, name, value, must_raise=False)


def test_the_messages_of_round_2_by_example():
    with pytest.raises(TypeError, match="name must be a zoo robot name"):
        kin.load(None)
    with pytest.raises(TypeError, match="q must be an array of real numbers, got NoneType"):
        kin.frame_pose(ROBOT, None, "flange")
    with pytest.raises(TypeError, match="frame must be a frame name"):
        kin.jacobian(ROBOT, Q, 3)
    with pytest.raises(TypeError, match="Level A must be an array of real numbers, got str"):
        esns.Level(A="abc")
    with pytest.raises(TypeError, match="robot must be a kin.Robot"):
        search.solve_ik(None, "flange", [0.5, 0, 0.5], [1, 0, 0, 0])
    assert isinstance(kin.jacobian._cache_size(), int)  # the jitted function's attributes are kept
    assert jax.jit(lambda q: kin.frame_pose(ROBOT, q, "flange")[0])(Q).shape == (3,)  # tracers pass
