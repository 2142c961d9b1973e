"""examples/c_controller: the generated 4.3.5-A step, built with MuJoCo C for M(q) and run by the
C program against its integrating plant, retraces JAX's closed loop of the same case cycle by
cycle, and its summary equals `jcbp.cases.report`'s."""

import dataclasses
import importlib.util
import json
import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from jcbp import cases

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "c_controller"
GCC = shutil.which("gcc")
pytestmark = pytest.mark.skipif(GCC is None, reason="needs gcc")
STEPS = 400


def _generate_module():
    spec = importlib.util.spec_from_file_location("c_controller_generate", EXAMPLE / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_c_controller_retraces_the_jax_closed_loop(tmp_path):
    gen = _generate_module()
    gen.generate(tmp_path)
    exe = tmp_path / "controller"
    cmd = [GCC, "-O2", "-std=c99", "-Wall", "-Werror", "-fno-fast-math", "-ffp-contract=off", f"-I{tmp_path}"]
    cmd += [
        "-o",
        str(exe),
        str(EXAMPLE / "controller.c"),
        str(tmp_path / "star_step.c"),
        str(tmp_path / "star_monitor.c"),
    ]
    subprocess.run(cmd + shlex.split(gen.mujoco_flags()) + ["-lm"], check=True, capture_output=True)
    trace, summary = tmp_path / "q.bin", tmp_path / "summary.json"
    args = [str(exe), "--free", "--steps", str(STEPS), "--trace", str(trace), "--summary", str(summary)]
    subprocess.run(args, check=True, capture_output=True)
    c = json.loads(summary.read_text())
    q_c = np.fromfile(trace).reshape(STEPS, -1)

    scen = cases.get(gen.CASE).build()
    scen = dataclasses.replace(
        scen, phases=[dataclasses.replace(scen.phases[0], duration=STEPS * scen.phases[0].rollout.T)]
    )
    res = cases.run(scen, repeats=1)
    rep = cases.report(res)
    q_j = res.logs[0].q
    assert q_c.shape == q_j.shape
    np.testing.assert_allclose(q_c, q_j, rtol=0, atol=1e-9)  # cycle by cycle, M from MuJoCo C vs MJX
    assert np.abs(q_j[-1] - q_j[0]).max() > 0.05  # the arm moved along the star
    assert c["cycles_by_status"] == rep["cycles_by_status"]
    np.testing.assert_allclose(c["min_scale"], rep["min_scale"], atol=1e-9)
    for k in ("max_abs_e_final", "max_abs_elbow_vy"):
        assert c[k] == pytest.approx(rep[k], abs=1e-9), k
    for k, v in rep["max_limit_violation"].items():
        assert c["max_limit_violation"][k] == pytest.approx(v, abs=1e-7), k
    assert c["acceleration_limit_violated"] == rep["acceleration_limit_violated"] and not c["any_nan"]
