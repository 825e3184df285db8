"""Benchmark of batched posture-generator calls (``vfi_jax.posture.expand``).

For each batch size B the calls cycle through the wall scene's (foot, surface) pairs
(six floor steps, L1 onto the wall, R1 onto the out-of-reach patch), so a batch mixes
successes and a failure as an RHCP layer does. Reports compile time, calls/s, QP solves
per call and success rate; prints a table and writes JSON with machine, versions, dtype.

    python scripts/bench_posture.py                       # CPU, B = 1 … 256
    python scripts/bench_posture.py --sizes 1 64 1024 4096 --out benchmarks/posture_gpu.json
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import devices as dev
from vfi_jax import machine as vm
from vfi_jax import posture as pm
from vfi_jax import scenes
from vfi_jax.config.robot import load_robot
from vfi_jax.qp import cholesky

PAIRS = scenes.WALL_SCENE_PAIRS


def batch(q0, stance, B):
    idx = np.arange(B) % len(PAIRS)
    feet = jnp.array([PAIRS[i][0] for i in idx])
    surf = jnp.array([PAIRS[i][1] for i in idx])
    st = jax.tree.map(lambda a: jnp.broadcast_to(a, (B,) + a.shape), stance)
    return jnp.tile(q0, (B, 1)), st, feet, surf


def run(sizes, repeats, dtype, linalg="auto", compact=True, restart=False, devices="auto"):
    problem, q0, stance = scenes.wall_scene(load_robot())
    problem = dataclasses.replace(problem, params=dataclasses.replace(problem.params, qp_linalg=linalg,
                                                                      qp_compact=compact, qp_restart=restart))
    if dtype == "float32":
        problem, q0, stance = jax.tree.map(
            lambda a: a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating) else a, (problem, q0, stance)
        )
    rows = []
    for B in sizes:
        args = batch(q0, stance, B)
        t0 = time.perf_counter()
        res = pm.expand(problem, *args, devices=devices)
        jax.block_until_ready(res)
        first = time.perf_counter() - t0
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = pm.expand(problem, *args, devices=devices)
            jax.block_until_ready(res)
            times.append(time.perf_counter() - t0)
        t = float(np.median(times))
        qp = np.asarray(res.qp_solves)
        rows.append({
            "B": B, "dtype": dtype, "linalg": linalg, "compact": compact, "restart": restart,
            "devices": dev.count(devices), "compile_s": first - t, "call_s": t, "calls_per_s": B / t,
            "qp_per_call": float(qp.mean()), "qp_per_s": float(qp.sum() / t),
            "success_rate": float(np.mean(np.asarray(res.success))),
            "backoffs_per_call": float(np.asarray(res.backoffs).mean()),
        })
        r = rows[-1]
        print(f"{B:>6} {dtype:>8} {linalg:>7} {'on' if compact else 'off':>7} {'on' if restart else 'off':>7} "
              f"{r['devices']:>7} {r['compile_s']:>9.1f} {t * 1e3:>10.1f} {r['calls_per_s']:>9.1f} "
              f"{r['qp_per_call']:>8.1f} {r['qp_per_s']:>10.0f} {r['success_rate']:>6.2f}", flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 8, 64, 256])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dtype", choices=["float64", "float32"], nargs="+", default=["float64"])
    ap.add_argument("--linalg", nargs="+", default=["auto"], choices=("auto",) + cholesky.METHODS,
                    help="the QP solver's Newton-matrix factorisations to compare (posture qp_linalg)")
    ap.add_argument("--compact", nargs="+", default=["on"], choices=("on", "off"),
                    help="compaction of unfinished calls and QP solves to compare (posture qp_compact)")
    ap.add_argument("--restart", nargs="+", default=["off"], choices=("on", "off"),
                    help="restart of QPs stopped by their cap to compare (posture qp_restart)")
    ap.add_argument("--devices", nargs="+", default=["auto"], type=dev.parse,
                    help="device counts to split each batch over (int or 'auto': all; on a CPU one per core)")
    ap.add_argument("--out", default="benchmarks/posture_cpu.json")
    args = ap.parse_args()
    info = vm.machine()
    print(json.dumps(info))
    print(f"{'B':>6} {'dtype':>8} {'linalg':>7} {'compact':>7} {'restart':>7} {'devices':>7} {'compile s':>9} "
          f"{'call ms':>10} {'calls/s':>9} {'QP/call':>8} {'QP/s':>10} {'succ':>6}")
    rows = []
    settings = itertools.product(args.dtype, args.linalg, args.compact, args.restart, args.devices)
    for dt, la, co, re, nd in settings:
        rows += run(args.sizes, args.repeats, dt, la, co == "on", re == "on", nd)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump({"machine": info, "scene": "wall_scene", "pairs": PAIRS, "results": rows}, fh, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
