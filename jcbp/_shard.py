"""Sharding of a batch axis over JAX devices (one host or several), and `jax.distributed` set-up.

Everything batched in jcbp is independent along its batch axis (fixed-iteration masking: a problem's
answer does not depend on its neighbours), so spreading a batch over devices needs no communication
while it runs: `shard_map` gives every device its slice and the same program, and a `pallas_call`
inside runs per device (it is not partitioned automatically). Across hosts the mesh spans the
devices of every process (`jax.devices()` after `configure_distributed`); every process passes the
same full input, takes its own slices of it, and gets the full result back.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "batch"
ENV = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")


def mesh_of(devices) -> Mesh | None:
    """The mesh to shard over: a `jax.sharding.Mesh` as given (the batch split over all its axes),
    a sequence of devices as a 1-D mesh, or None (and a single device): no sharding."""
    if devices is None:
        return None
    if isinstance(devices, Mesh):
        return devices if devices.size > 1 else None
    if not isinstance(devices, Sequence) or not all(isinstance(d, jax.Device) for d in devices):
        raise TypeError(
            f"devices must be a jax.sharding.Mesh or a sequence of jax devices, got {type(devices).__name__}"
        )
    if len(set(devices)) != len(devices):
        raise ValueError("devices has repeated entries")
    return Mesh(np.asarray(devices), (AXIS,)) if len(devices) > 1 else None


def _spec(mesh: Mesh) -> PartitionSpec:
    return PartitionSpec(tuple(mesh.axis_names))


def sharded(fn, mesh: Mesh, n_batched: int, n_shared: int = 0):
    """jit(shard_map(fn)): fn(*batched, *shared) on each device's slice of the batched arguments
    (leading axis) with the shared ones replicated; every output leaf is batched on its leading
    axis. Build once per (fn, mesh) and keep it: each build compiles anew."""
    b, r = _spec(mesh), PartitionSpec()
    # check_vma off: a pallas_call (and a while loop on per-device values) has no replication rule
    return jax.jit(
        jax.shard_map(fn, mesh=mesh, in_specs=(b,) * n_batched + (r,) * n_shared, out_specs=b, check_vma=False)
    )


def padded_size(n: int, mesh: Mesh) -> int:
    return n + (-n) % mesh.size


def put(mesh: Mesh, x, n: int, batched: bool = True):
    """x (a host array with leading axis n, or a pytree of them) as a global array on the mesh,
    padded to a multiple of the device count by repeating its last row (padding rows are real
    problems whose answers are dropped). Each process supplies only its own devices' slices."""

    def one(a):
        a = np.asarray(a)
        a = a.astype(jax.dtypes.canonicalize_dtype(a.dtype), copy=False)  # float64 → float32 without x64
        if not batched:
            return jax.make_array_from_callback(a.shape, NamedSharding(mesh, PartitionSpec()), lambda idx: a[idx])
        pad = padded_size(n, mesh) - n
        if pad:
            a = np.concatenate([a, np.repeat(a[-1:], pad, axis=0)])
        return jax.make_array_from_callback(a.shape, NamedSharding(mesh, _spec(mesh)), lambda idx: a[idx])

    return jax.tree.map(one, x)


def fetch(out, n: int):
    """The first n rows of every leaf of a batched result, as NumPy arrays on every process."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        out = multihost_utils.process_allgather(out, tiled=True)
    return jax.tree.map(lambda a: np.asarray(a)[:n], out)


def run(fn_sharded, mesh: Mesh, batched: tuple, shared: tuple = ()):
    """Pad, place, run and gather: fn_sharded (from `sharded`) over the batched arguments (all of
    one leading size), the shared ones replicated. Returns NumPy arrays (leading size as given)."""
    n = {np.shape(leaf)[0] for leaf in jax.tree.leaves(batched)}
    if len(n) != 1:
        raise ValueError(f"batched arguments differ in leading size: {sorted(n)}")
    (n,) = n
    args = put(mesh, batched, n) + tuple(put(mesh, s, n, batched=False) for s in shared)
    return fetch(fn_sharded(*args), n)


def configure_distributed(
    coordinator_address: str | None = None, num_processes: int | None = None, process_id: int | None = None
) -> int:
    """Start `jax.distributed` for a run over several processes (hosts), from the arguments or the
    environment variables JAX_COORDINATOR_ADDRESS ("host:port" of process 0), JAX_NUM_PROCESSES
    and JAX_PROCESS_ID. Does nothing when none is set (one process) or when already started.
    Call it before any JAX computation; then `jax.devices()` lists every process's devices and a
    jcbp batch sharded over them (devices=jax.devices()) is split across the processes. On CPU
    the cross-process collectives go through gloo. Returns jax.process_count()."""
    env = os.environ
    addr = coordinator_address or env.get(ENV[0])
    nproc = num_processes if num_processes is not None else env.get(ENV[1])
    pid = process_id if process_id is not None else env.get(ENV[2])
    given = [x is not None for x in (addr, nproc, pid)]
    if not any(given):
        return jax.process_count() if jax.distributed.is_initialized() else 1
    if not all(given):
        missing = [k for k, g in zip(ENV, given) if not g]
        raise ValueError(
            f"jax.distributed needs a coordinator address, a process count and a process id; missing {missing}"
        )
    try:
        nproc, pid = int(nproc), int(pid)
    except ValueError:
        raise ValueError(f"JAX_NUM_PROCESSES and JAX_PROCESS_ID must be integers, got {nproc!r}, {pid!r}") from None
    if not (nproc >= 1 and 0 <= pid < nproc):
        raise ValueError(f"need 0 ≤ process id < process count, got {pid} of {nproc}")
    if not jax.distributed.is_initialized():
        jax.distributed.initialize(coordinator_address=addr, num_processes=nproc, process_id=pid)
    return jax.process_count()
