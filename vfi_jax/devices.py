"""Spread a batch over the local devices — on a CPU, its cores as JAX host devices.

XLA:CPU runs a program on one device at a time, and the small batched operations of the
QP solver and the posture generator find little intra-op parallelism in it: a chunked
batch of QP solves keeps 1.3 of 2 cores busy. JAX can present the CPU as several devices
(its ``jax_num_cpu_devices`` option); :func:`spread` then splits the leading axis of a
batch over them with ``jax.shard_map``, each device running the same single-device
program on its share, in parallel. On the 2-core VM that doubles the throughput of
batched QP solves and of the planner's posture calls (docs/qp.md, "Devices"). On a
machine with one GPU it does nothing; with several GPUs the batch is split over them.

Importing ``vfi_jax`` calls :func:`configure`: unless told otherwise, JAX's CPU gets one
device per core this process may run on (``os.sched_getaffinity``). The environment
variable ``VFI_JAX_CPU_DEVICES`` (an integer ≥ 1) sets the count; 1 turns the splitting
off. A count the user gave JAX already (``jax_num_cpu_devices``, or
``--xla_force_host_platform_device_count`` in ``XLA_FLAGS``) is left alone, and so are
backends that are already running (the option only takes effect before JAX's first
computation).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import AxisType, Mesh, PartitionSpec

ENV = "VFI_JAX_CPU_DEVICES"
AXIS = "devices"


def configure(environ=os.environ) -> int | None:
    """Give JAX's CPU backend one device per usable core (or ``$VFI_JAX_CPU_DEVICES``).

    Returns the count set, or None when it was left alone (the user chose one, or JAX's
    backends are already initialised). Raises ValueError for a malformed variable."""
    if not hasattr(jax.config, "jax_num_cpu_devices"):  # a JAX without the option
        return None
    raw = environ.get(ENV)
    if raw is not None:
        try:
            n = int(raw)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"environment variable {ENV}={raw!r}: expected an integer ≥ 1 "
                             f"(the number of JAX CPU devices; 1 turns the splitting off)")
    elif jax.config.jax_num_cpu_devices != -1 or "xla_force_host_platform_device_count" in environ.get(
            "XLA_FLAGS", ""):
        return None
    else:
        n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # JAX has already computed: its devices are what they are
        return None
    return n


def parse(text: str) -> int | str:
    """A command-line device count: "auto" or an integer (for argparse's ``type``)."""
    return text if text == "auto" else int(text)


def count(devices: int | str = "auto") -> int:
    """How many devices :func:`spread` uses: all local devices of the default backend for
    "auto", else ``min(devices, that)``."""
    n = jax.local_device_count()
    if devices == "auto":
        return n
    if not isinstance(devices, int) or devices < 1:
        raise ValueError(f"devices must be 'auto' or an integer ≥ 1, got {devices!r}")
    return min(devices, n)


def spread(fn: Callable[..., Any], args: tuple, batched: tuple, devices: int | str = "auto") -> Any:
    """``fn(*args)`` with the leading axis of the batched arguments split over devices.

    fn: maps arguments whose batched leaves share a leading axis of size B to a pytree of
    arrays, each with that leading axis (a batch in, a batch out, lane by lane: what
    ``jax.vmap`` or ``lax.map`` of a per-problem function gives). args: its arguments
    (pytrees). batched: one bool per argument — True splits every leaf of it along axis 0,
    False gives every device the whole of it. devices: see :func:`count`.

    With k > 1 devices the batch is padded to a multiple of k with copies of lane 0, each
    device runs ``fn`` on B/k lanes, and the padding is cut off the result. With one device,
    a batch smaller than k, or inside a computation already split (nested
    ``shard_map``), this is ``fn(*args)``. Works inside ``jit``; the result lives on the
    devices in shards (NumPy conversion and later jitted code gather it).
    """
    k = count(devices)
    leaves = [l for a, b in zip(args, batched) if b for l in jax.tree.leaves(a)]
    if k <= 1 or not leaves or leaves[0].shape[0] < k or jax.sharding.get_abstract_mesh().manual_axes:
        return fn(*args)
    size = leaves[0].shape[0]
    pad = -size % k

    def padded(a):
        return jnp.concatenate([a, jnp.broadcast_to(a[:1], (pad,) + a.shape[1:])]) if pad else a

    args = tuple(jax.tree.map(padded, a) if b else a for a, b in zip(args, batched))
    mesh = Mesh(np.array(jax.local_devices()[:k]), (AXIS,), axis_types=(AxisType.Auto,))
    specs = tuple(PartitionSpec(AXIS) if b else PartitionSpec() for b in batched)
    # check_vma=False: the per-device program's loops carry device-independent values
    # (iteration counters, constants) next to split ones, which the check would reject
    out = jax.shard_map(fn, mesh=mesh, in_specs=specs, out_specs=PartitionSpec(AXIS), check_vma=False)(*args)
    return jax.tree.map(lambda o: o[:size], out) if pad else out
