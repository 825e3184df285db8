"""vfi_jax.devices: a batch split over JAX's CPU devices gives, lane by lane, what one device
gives; the device count follows ``VFI_JAX_CPU_DEVICES`` and the user's own JAX settings.
(conftest.py asks for two CPU devices, so the split runs whatever the machine's cores.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.sharding import AxisType, Mesh, PartitionSpec

import vfi_jax  # noqa: F401  (float64, two CPU devices)
from vfi_jax import devices, qp
from vfi_jax.qp.problems import random_posture_qps


def _devices_of(tree):
    return {d for leaf in jax.tree.leaves(tree) for d in leaf.sharding.device_set}


def test_the_test_process_has_two_cpu_devices():
    assert jax.local_device_count() == 2 and devices.count() == 2 and devices.count(1) == 1


@pytest.mark.parametrize("B", [2, 5, 64])
def test_spread_pads_splits_and_cuts_back(B):
    """A lane-wise function of a batched pytree and a shared argument: split over two
    devices (B odd: padded with lane 0, cut back), the result equals the unsplit call
    exactly, and it lies on both devices."""
    rng = np.random.default_rng(B)
    batch = {"x": jnp.asarray(rng.normal(size=(B, 3))), "n": jnp.arange(B)}
    shared = jnp.asarray(rng.normal(size=(3,)))

    def fn(b, s):
        return {"y": b["x"] @ s + b["n"], "z": b["x"] * s}

    got = jax.jit(lambda b, s: devices.spread(fn, (b, s), (True, False)))(batch, shared)
    want = fn(batch, shared)
    for key in want:
        np.testing.assert_array_equal(np.asarray(got[key]), np.asarray(want[key]))
    assert len(_devices_of(got)) == 2


def test_spread_is_the_plain_call_for_one_device_a_single_lane_or_inside_a_split():
    fn = lambda x: x * 2  # noqa: E731
    x = jnp.arange(4.0)
    assert len(_devices_of(jax.jit(lambda x: devices.spread(fn, (x,), (True,), devices=1))(x))) == 1
    one = jnp.ones((1, 3))
    assert len(_devices_of(jax.jit(lambda x: devices.spread(fn, (x,), (True,)))(one))) == 1
    mesh = Mesh(np.array(jax.local_devices()), ("outer",), axis_types=(AxisType.Auto,))
    nested = jax.jit(jax.shard_map(lambda x: devices.spread(fn, (x,), (True,)), mesh=mesh,
                                   in_specs=PartitionSpec("outer"), out_specs=PartitionSpec("outer")))
    np.testing.assert_array_equal(np.asarray(nested(x)), np.asarray(fn(x)))


@pytest.mark.slow  # ~37 s; test_stack splits a batch too (slow tier: CI's 20 minutes)
def test_a_qp_batch_split_over_devices_solves_lane_by_lane_as_on_one():
    """37 posture QPs (odd: one padding lane), chunks of 16 on each device: the same
    statuses and iteration counts as on one device, and the same optimum to the solver's
    tolerance (the batched factorisations round differently from chunk to chunk)."""
    probs = {k: jnp.asarray(v) for k, v in random_posture_qps(np.random.default_rng(7), 37).items()}
    split = qp.solve_posture_qp(**probs)
    one = qp.solve_posture_qp(**probs, devices=1)
    assert len(_devices_of(split.qd)) == 2 and len(_devices_of(one.qd)) == 1
    np.testing.assert_array_equal(np.asarray(split.status), np.asarray(one.status))
    np.testing.assert_array_equal(np.asarray(split.iterations), np.asarray(one.iterations))
    assert np.all(np.asarray(split.status) == qp.Status.SOLVED)
    gap = np.abs(np.asarray(split.objective) - np.asarray(one.objective)) / np.abs(np.asarray(one.objective))
    assert gap.max() <= qp.default_tolerance(jnp.float64)


def test_a_bad_device_count_is_named():
    for raw in ("0", "two", "-1"):
        with pytest.raises(ValueError, match=f"{devices.ENV}={raw!r}: expected an integer"):
            devices.configure({devices.ENV: raw})
    with pytest.raises(ValueError, match="devices must be 'auto' or an integer"):
        devices.count(0)


def _device_count(**env):
    """jax.local_device_count() in a fresh process that imports vfi_jax with this environment."""
    environ = {k: v for k, v in os.environ.items() if k not in (devices.ENV, "XLA_FLAGS")} | env
    out = subprocess.run([sys.executable, "-c", "import vfi_jax, jax; print(jax.local_device_count())"],
                         env=environ, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return int(out.stdout.split()[-1])


def test_the_device_count_follows_the_environment_and_the_users_jax_settings():
    assert _device_count() == len(os.sched_getaffinity(0))  # one per usable core
    assert _device_count(**{devices.ENV: "3"}) == 3
    assert _device_count(**{devices.ENV: "1"}) == 1
    assert _device_count(XLA_FLAGS="--xla_force_host_platform_device_count=3") == 3  # the user's own


_POOL_SCRIPT = """
import json, sys
import numpy as np
import jax, vfi_jax
from vfi_jax.config.scenario import load_scenario
from vfi_jax.pool import Buckets
sc = load_scenario(sys.argv[1])
plans = vfi_jax.plan_many(sc, seeds=[0, 1], horizons=1, sizes=Buckets(8, 64, 8))
print(json.dumps({"devices": jax.local_device_count(), "plans": [
    {"status": p.meta["status"], "calls": p.meta["n_posture_calls"], "qp": p.meta["n_qp_solves"],
     "stance_points": np.asarray(p.stance_points).tolist(), "q": np.asarray(p.q).tolist()} for p in plans]}))
"""


@pytest.mark.slow
def test_a_pool_split_over_eight_devices_plans_as_on_one():
    """Issue 39's sharded path on the CPU: the pool's batches split over 8 forced host devices
    (``jax.shard_map`` in ``devices.spread``, as over the GPUs of one host) make the plans of
    one device — statuses and counts equal, positions within 1e-9."""
    from pathlib import Path

    scenario = str(Path(__file__).parent / "data" / "flat_short.yaml")
    runs = {}
    for n in (1, 8):
        environ = {k: v for k, v in os.environ.items() if k not in (devices.ENV, "XLA_FLAGS")}
        environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={n}"
        out = subprocess.run([sys.executable, "-c", _POOL_SCRIPT, scenario], env=environ, capture_output=True,
                             text=True, timeout=1200)
        assert out.returncode == 0, out.stderr[-2000:]
        runs[n] = json.loads(out.stdout.strip().splitlines()[-1])
    assert runs[1]["devices"] == 1 and runs[8]["devices"] == 8
    for one, eight in zip(runs[1]["plans"], runs[8]["plans"]):
        assert one["status"] == eight["status"] == "REACHED_GOAL"
        assert (one["calls"], one["qp"]) == (eight["calls"], eight["qp"])
        for key in ("stance_points", "q"):
            np.testing.assert_allclose(eight[key], one[key], rtol=0, atol=1e-9)
