"""analysis.sweep over several devices: on 4 forced CPU host devices, and over 2 processes joined by
jax.distributed on localhost (gloo collectives), the metrics equal the one-device sweep's exactly.
Each configuration runs in its own subprocess (device count and jax.distributed are per process)."""

import os
import socket
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

# the sweep of tests/analysis/test_sweep.py (iiwa7 circle, 0.3 s at 10 ms), 6 grid points, chunk 2:
# one device takes 3 calls of 2, four devices one call of 2 each (the padding rows dropped)
SETUP = textwrap.dedent("""
    import sys
    import jcbp
    nproc = jcbp.configure_distributed()  # from JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES / JAX_PROCESS_ID
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    from jcbp import kin, sim, task
    from jcbp.analysis import sweep as SW
    Q0 = np.array([0.0, np.pi / 4, 0.0, -np.pi / 2, 0.0, np.pi / 4, 0.0])
    sys_ = kin.System((kin.load("iiwa7"),))
    p0, q0 = kin.system_frame_pose(sys_, Q0, "iiwa7", "flange")
    path = task.circle_path(np.asarray(p0) - np.array([0, 0, 0.05]), 0.05, 2.0, normal=(0.0, 1.0, 0.0), start_angle=np.pi)
    pose = task.cartesian_pose(("iiwa7", "flange"), lambda t: path(t)[0], lambda t: np.asarray(q0))
    joints = task.joint_position_limits(sys_, "iiwa7")
    ov = {joints.name: task.Gains(K=10.0, v_max=np.asarray(sys_.robots[0].qd_max))}
    ro = sim.Rollout(sys_, [[pose, joints]], T=0.01, gains=task.Gains(K=20.0), overrides=ov)
    run = lambda devices: SW.sweep(ro, Q0 + 0.02, duration=0.3, grid=dict(K=[5.0, 12.0, 40.0], K1=[2.0, 10.0]),
                                   chunk=2, progress=False, devices=devices)
    def same(a, b):
        for m in SW.METRICS:
            np.testing.assert_array_equal(a["metrics"][m], b["metrics"][m])
        assert a["best"] == b["best"]
""")

FOUR = SETUP + textwrap.dedent("""
    assert len(jax.devices()) == 4
    same(run(None), run(jax.devices()))
    print("SWEEP-4-OK")
""")

TWO = SETUP + textwrap.dedent("""
    assert nproc == 2 and len(jax.devices()) == 2 and len(jax.local_devices()) == 1
    out = run(jax.devices())
    np.savez(f"{sys.argv[1]}/p{jax.process_index()}.npz", **out["metrics"])
    if jax.process_index() == 0:  # the one-process answer, on this process's own device
        same(out, run(None))
    print("SWEEP-2P-OK", jax.process_index())
""")


def _env(**kw):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    return dict(env, JAX_PLATFORMS="cpu", **kw)


def test_sharded_sweep_equals_one_device_sweep_on_four_cpu_devices():
    env = _env(XLA_FLAGS=os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4")
    out = subprocess.run(
        [sys.executable, "-c", FOUR], check=False, capture_output=True, text=True, env=env, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "SWEEP-4-OK" in out.stdout


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_joined_by_jax_distributed_run_one_sweep_with_the_one_process_answer(tmp_path):
    impl = getattr(jax.config, "jax_cpu_collectives_implementation", "gloo")  # the option may go once gloo is fixed
    if impl not in ("gloo", "mpi"):
        pytest.skip(
            f"this jaxlib's CPU backend has no cross-process collectives (jax_cpu_collectives_implementation = {impl!r})"
        )
    addr = f"127.0.0.1:{_free_port()}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", TWO, str(tmp_path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=_env(JAX_COORDINATOR_ADDRESS=addr, JAX_NUM_PROCESSES="2", JAX_PROCESS_ID=str(i)),
        )
        for i in range(2)
    ]
    try:
        outs = [p.communicate(timeout=300) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for i, (p, (so, se)) in enumerate(zip(procs, outs)):
        assert p.returncode == 0, f"process {i}: {se[-3000:]}"
        assert f"SWEEP-2P-OK {i}" in so
    a, b = np.load(tmp_path / "p0.npz"), np.load(tmp_path / "p1.npz")
    assert set(a.files) == set(b.files) and a["rms_e"].shape == (3, 2)
    for k in a.files:  # both processes hold the whole result
        np.testing.assert_array_equal(a[k], b[k])
