"""Benchmark: does batching the physics replay with mujoco-mjx pay? (docs/validation.md)

The replay of ``vfi-jax validate`` steps MuJoCo's C engine from Python, one plan at a
time. This script measures, on a scenario's scene with the robot holding its start
posture (servo targets = the start angles, torso free):

  - ``mujoco C``: ``mj_step`` in a Python loop that sets ``ctrl`` every step (as the
    replay does), one plan;
  - ``mujoco C ×P``: P such loops at once, one process each (P = ``--pools``), as
    ``scripts/validate_all.py --jobs P`` replays plans: what a batched MJX replay must beat;
  - ``mjx``: ``jax.vmap`` over B copies of ``mjx.step`` inside a ``lax.scan`` of
    ``--steps`` steps, one compiled call per batch (B = ``--sizes``);

and prints steps per second (all plans together), the compile time, and how far MJX's
torso ends from the C engine's after the same steps from the same state (the two must
agree for a batched replay to stand in for the C one). JSON with machine, versions and
dtype.

    python scripts/bench_replay.py                                   # CPU: B = 1, 16, 256
    python scripts/bench_replay.py --sizes 1 256 4096 16384 --pools 4 16 --out benchmarks/replay_gpu.json
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from vfi_jax import machine as vm
from vfi_jax import scenario as scm
from vfi_jax.config.scenario import load_scenario
from vfi_jax.sim.scene import load_sim_config, scene_to_mjcf
from vfi_jax.sim.validate import qpos_of


def c_engine(model, qpos0, steps):
    """(steps/s, final qpos) of the C engine stepped from Python."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    ctrl = qpos0[7:].copy()
    mujoco.mj_forward(model, data)
    t = time.perf_counter()
    for _ in range(steps):
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t), data.qpos.copy()


def _c_worker(xml, qpos0, steps):
    return c_engine(mujoco.MjModel.from_xml_string(xml), qpos0, steps)[0]


def c_pool(xml, qpos0, steps, procs):
    """Steps/s of ``procs`` C engines stepping at once, one process each (all together)."""
    with ProcessPoolExecutor(procs, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(_c_worker, [xml] * procs, [qpos0] * procs, [10] * procs))  # start every worker first
        t = time.perf_counter()
        list(pool.map(_c_worker, [xml] * procs, [qpos0] * procs, [steps] * procs))
        return procs * steps / (time.perf_counter() - t)


def mjx_engine(model, qpos0, steps, batch, repeats):
    """(compile s, steps/s over the batch, final qpos of lane 0) of vmapped mjx.step."""
    mx = mjx.put_model(model)
    d0 = mjx.make_data(mx).replace(qpos=jnp.asarray(qpos0), ctrl=jnp.asarray(qpos0[7:]))
    d0 = mjx.forward(mx, d0)

    def rollout(d):
        return jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), d, None, length=steps)[0]

    ds = jax.tree.map(lambda a: jnp.broadcast_to(a, (batch,) + a.shape), d0)
    t = time.perf_counter()
    run = jax.jit(jax.vmap(rollout)).lower(ds).compile()
    compile_s = time.perf_counter() - t
    out = jax.block_until_ready(run(ds))
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(run(ds))
        best = min(best, time.perf_counter() - t)
    return compile_s, batch * steps / best, np.asarray(out.qpos[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["flat_ground", "wall_walking"])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 256])
    ap.add_argument("--steps", type=int, default=200, help="simulation steps per call")
    ap.add_argument("--pools", type=int, nargs="*", default=[2], help="processes of the C-engine pool rows")
    ap.add_argument("--pool-steps", type=int, default=20000, help="steps per process in a pool row")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/replay_cpu.json")
    args = ap.parse_args(argv)
    sim = load_sim_config()
    rows = []
    out = {"machine": vm.machine(("vfi_jax", "jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy")),
           "dtype": str(jnp.zeros(()).dtype), "steps": args.steps, "timestep_s": sim.scene["timestep"],
           "timing": "best of --repeats calls after a warm-up; C engine: one Python loop", "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)

    def save():  # after every row, so an interrupted run keeps what it measured
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"{'scenario':14s} {'engine':10s} {'B':>6s} {'compile s':>9s} {'steps/s':>11s} {'vs C':>7s} "
          f"{'torso Δ (m)':>11s}")
    for name in args.scenarios:
        sc = load_scenario(name)
        xml = scene_to_mjcf(sc, sim)
        model = mujoco.MjModel.from_xml_string(xml)
        qpos0 = qpos_of(scm.start_configuration(sc, 0)[None])[0]
        c_rate = c_engine(model, qpos0, args.pool_steps)[0]  # timed as long as a pool row
        c_qpos = c_engine(model, qpos0, args.steps)[1]
        rows.append({"scenario": name, "engine": "mujoco C", "batch": 1, "compile_s": 0.0, "steps_per_s": c_rate,
                     "torso_delta_m": 0.0})
        save()
        print(f"{name:14s} {'mujoco C':10s} {1:6d} {0.0:9.1f} {c_rate:11.0f} {1.0:7.2f} {0.0:11.2e}", flush=True)
        for P in args.pools:
            rate = c_pool(xml, qpos0, args.pool_steps, P)
            rows.append({"scenario": name, "engine": f"mujoco C x{P} processes", "batch": P, "compile_s": 0.0,
                         "steps_per_s": rate, "torso_delta_m": 0.0})
            save()
            print(f"{name:14s} {f'C x{P} proc':10s} {P:6d} {0.0:9.1f} {rate:11.0f} {rate / c_rate:7.2f} {0.0:11.2e}",
                  flush=True)
        for B in args.sizes:
            comp, rate, qpos = mjx_engine(model, qpos0, args.steps, B, args.repeats)
            delta = float(np.linalg.norm(qpos[:3] - c_qpos[:3]))
            rows.append({"scenario": name, "engine": "mjx", "batch": B, "compile_s": comp, "steps_per_s": rate,
                         "torso_delta_m": delta})
            save()
            print(f"{name:14s} {'mjx':10s} {B:6d} {comp:9.1f} {rate:11.0f} {rate / c_rate:7.2f} {delta:11.2e}",
                  flush=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
