"""search.IK and search.Approach over several devices (4 forced CPU host devices, each
configuration in its own subprocess so the rest of the suite keeps one device): the answers equal
the one-device run's exactly, with a batch that is not a multiple of the device count. Plus the
boundary checks of jcbp._shard (in process)."""

import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import jcbp
from jcbp import _shard

HEAD = textwrap.dedent("""
    import os
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    from jax.sharding import Mesh
    from jcbp import kin, search, task
    assert len(jax.devices()) == 4
    def same(a, b):
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
""")

IK = HEAD + textwrap.dedent("""
    import sys
    robot = kin.load("iiwa7")
    opts = search.IKOptions(starts=12, keep=3, first_iters=8, iters=24, chunk=8, **eval(sys.argv[1]))
    q = np.random.default_rng(0).uniform(0.8 * robot.q_min, 0.8 * robot.q_max, (7, robot.dof))
    pos, quat = jax.vmap(lambda x: kin.frame_pose(robot, x, "flange"))(q)
    ik = search.IK(robot, "flange", opts)
    a = ik(pos, quat, key=1)
    b = ik(pos, quat, key=1, devices=Mesh(np.asarray(jax.devices()).reshape(2, 2), ("x", "y")))
    same(a, b)
    assert np.asarray(a.converged).sum() >= 5
    print("IK-4-OK")
""")

APPROACH = HEAD + textwrap.dedent("""
    robot = kin.load("iiwa7"); system = kin.System((robot,))
    tcp = robot.frame_names[-1]
    levels = lambda target: [[task.cartesian_pose(("iiwa7", tcp), lambda t: target[0], lambda t: target[1])]]
    ap = search.Approach(system, levels, iters=60, check_collision=False, until="any")
    q = np.random.default_rng(4).uniform(0.6 * robot.q_min, 0.6 * robot.q_max, (5, robot.dof))
    targets = jax.vmap(lambda x: kin.frame_pose(robot, x, tcp))(q)  # 5 reachable poses over 4 devices
    s = search.starts(system, 5 * 4, jax.random.key(1)).reshape(5, 4, -1)
    a, b = ap(s, targets), ap(s, targets, devices=jax.devices())
    same(a, b)
    print("converged per problem", np.asarray(a.converged).sum(axis=1))
    assert np.asarray(a.converged).any(axis=1).sum() >= 3
    print("APPROACH-4-OK")
""")


def _run(script, *args):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["JAX_PLATFORMS"] = "cpu"
    out = subprocess.run(
        [sys.executable, "-c", script, *args], check=False, capture_output=True, text=True, env=env, timeout=900
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_ik_sharded_over_a_two_by_two_mesh_equals_the_one_device_run():
    assert "IK-4-OK" in _run(IK, "{}")


@pytest.mark.slow
def test_ik_pallas_kernel_under_shard_map_equals_its_one_device_run():
    """The pallas_call (interpret mode on the CPU) runs inside shard_map, one kernel per device."""
    assert "IK-4-OK" in _run(IK, "dict(backend='pallas', interpret=True, block=16)")


def test_approach_sharded_over_problems_equals_the_one_device_run():
    out = _run(APPROACH)
    assert "APPROACH-4-OK" in out, out


def test_devices_argument_is_checked_at_the_boundary():
    assert _shard.mesh_of(None) is None and _shard.mesh_of(jax.devices()[:1]) is None
    with pytest.raises(TypeError, match="Mesh or a sequence"):
        _shard.mesh_of("gpu")
    with pytest.raises(ValueError, match="repeated"):
        _shard.mesh_of([jax.devices()[0]] * 2)


def test_configure_distributed_does_nothing_without_the_environment_and_names_what_is_missing(monkeypatch):
    for k in _shard.ENV:
        monkeypatch.delenv(k, raising=False)
    assert jcbp.configure_distributed() == 1 and not jax.distributed.is_initialized()
    monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "127.0.0.1:1")
    with pytest.raises(ValueError, match="JAX_NUM_PROCESSES"):
        jcbp.configure_distributed()
    with pytest.raises(ValueError, match="0 ≤ process id"):
        jcbp.configure_distributed(num_processes=2, process_id=2)


def test_cli_search_ik_writes_the_answers_of_solve_ik_and_refuses_a_bad_targets_file(tmp_path, capsys):
    from jcbp import cli, kin, search

    robot = kin.load("iiwa7")
    q = np.random.default_rng(2).uniform(0.8 * robot.q_min, 0.8 * robot.q_max, (5, robot.dof))
    pos, quat = jax.vmap(lambda x: kin.frame_pose(robot, x, "flange"))(q)
    targets = tmp_path / "targets.csv"
    np.savetxt(targets, np.hstack([pos, quat]), delimiter=",")
    out = tmp_path / "ik.npz"
    small = ["--starts", "12", "--keep", "3", "--iters", "24"]  # tests/search/test_ik.py's compiled size
    assert cli.main(["search", "ik", "iiwa7", str(targets), "--out", str(out), *small]) == 0
    assert "5 targets × 12 starts on 1 device(s), 1 process(es)" in capsys.readouterr().out
    got = np.load(out)
    ref = search.solve_ik(robot, "flange", pos, quat, key=0, starts=12, keep=3, iters=24)
    np.testing.assert_array_equal(got["q"], np.asarray(ref.q))
    np.testing.assert_array_equal(got["converged"], np.asarray(ref.converged))
    assert got["converged"].sum() >= 4
    np.savetxt(targets, np.asarray(pos), delimiter=",")  # 3 columns without --position-only
    assert cli.main(["search", "ik", "iiwa7", str(targets), "--out", str(out), *small]) == 2
    assert "must have 7 columns" in capsys.readouterr().err
