"""Benchmark: forward kinematics and Jacobians of vfi_jax against MuJoCo MJX, on the CPU.

For every batch size B and dtype it times, on the same B random configurations:
  - vfi_jax FK: ``forward_kinematics`` (every field: torso, joint frames, feet, links,
    collision primitives, CoM);
  - vfi_jax FK + all Jacobians: ``kinematics_and_jacobians`` (every field and its 25
    columns);
  - vfi_jax feet + CoM + Jacobians: the same call, only the feet and CoM kept (XLA drops
    the rest), the quantities MJX computes below;
  - vfi_jax dense jacfwd (ablation, B ≤ 1024): ``vmap(jacfwd(forward_kinematics))``;
  - mjx kinematics: ``mjx.kinematics`` on the MJCF exported from the same YAML;
  - mjx kinematics + com_pos + jac (6 feet): the two (nv, 3) Jacobians of each foot site
    via ``mjx.jac`` (w.r.t. the 24 velocity dofs, not the 25 entries of q).
Compile time is lowering + XLA compilation; call time is the median of ``--repeats``
calls after one warm-up, each ended by ``block_until_ready``. Results are printed as a
table and written as JSON with the machine, CPU, versions, dtype and load average.

    python scripts/bench_kinematics.py                        # B = 1, 1024, 65536
    python scripts/bench_kinematics.py --batches 1 1024 --dtypes float64
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from datetime import UTC, datetime
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from vfi_jax import machine as vm
from vfi_jax.config.robot import load_robot
from vfi_jax.robot import (
    forward_kinematics,
    kinematics_and_jacobians,
    random_configuration,
)
from vfi_jax.sim.mjcf import qpos_from_q, robot_to_mjcf

DENSE_MAX_BATCH = 1024


def _time(fn, arg, repeats: int) -> dict:
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(arg).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(arg))  # warm-up
    calls = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(arg))
        calls.append(time.perf_counter() - t)
    return {
        "compile_s": compile_s,
        "call_ms": 1e3 * statistics.median(calls),
        "call_ms_min": 1e3 * min(calls),
        "load_average": os.getloadavg()[0],
    }


def _variants(robot, mx, foot_sites, foot_bodies, batch: int):
    """name → function of q (B, 25)."""

    def feet_com(q):
        kin, jac = kinematics_and_jacobians(robot, q)
        return kin.feet, kin.com, jac.feet, jac.com

    def mjx_kin(q):
        def one(qpos):
            d = mjx.make_data(mx).replace(qpos=qpos)
            return mjx.kinematics(mx, d).site_xpos
        return jax.vmap(one)(qpos_from_q(q))

    def mjx_kin_jac(q):
        def one(qpos):
            d = mjx.make_data(mx).replace(qpos=qpos)
            d = mjx.com_pos(mx, mjx.kinematics(mx, d))
            feet = d.site_xpos[foot_sites]
            jacp, jacr = jax.vmap(lambda p, b: mjx.jac(mx, d, p, b))(feet, foot_bodies)
            return feet, d.subtree_com[1], jacp, jacr
        return jax.vmap(one)(qpos_from_q(q))

    out = {
        "vfi_jax FK": lambda q: forward_kinematics(robot, q),
        "vfi_jax FK + all Jacobians": lambda q: kinematics_and_jacobians(robot, q),
        "vfi_jax feet + CoM + Jacobians": feet_com,
    }
    if batch <= DENSE_MAX_BATCH:
        out["vfi_jax dense jacfwd (ablation)"] = jax.vmap(
            jax.jacfwd(lambda qi: forward_kinematics(robot, qi))
        )
    out["mjx kinematics"] = mjx_kin
    out["mjx kinematics + com_pos + jac (6 feet)"] = mjx_kin_jac
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 1024, 65536])
    parser.add_argument("--dtypes", nargs="+", default=["float64", "float32"])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", default="benchmarks/kinematics_cpu.json")
    args = parser.parse_args(argv)

    robot64 = load_robot()
    model = mujoco.MjModel.from_xml_string(robot_to_mjcf(robot64))
    foot_sites = jnp.array([model.site(f"foot_{leg}").id for leg in robot64.leg_names])
    foot_bodies = jnp.array([model.site_bodyid[int(s)] for s in foot_sites])
    rows = []
    for dtype_name in args.dtypes:
        dtype = jnp.dtype(dtype_name)
        robot = jax.tree.map(lambda a: a.astype(dtype), robot64)  # noqa: B023 (called at once)
        mx = jax.tree.map(
            lambda a: a.astype(dtype) if jnp.issubdtype(a.dtype, jnp.floating) else a,  # noqa: B023 (called at once)
            mjx.put_model(model),
        )
        for batch in args.batches:
            q = random_configuration(robot64, jax.random.key(batch), (batch,)).astype(dtype)
            for name, fn in _variants(robot, mx, foot_sites, foot_bodies, batch).items():
                result = _time(fn, q, args.repeats)
                out_dtypes = {str(a.dtype) for a in jax.tree.leaves(jax.eval_shape(fn, q))}
                row = {"variant": name, "batch": batch, "dtype": dtype_name,
                       "output_dtypes": sorted(out_dtypes), **result}
                rows.append(row)
                per_config_us = 1e3 * result["call_ms"] / batch
                print(
                    f"{name:42s} {dtype_name:8s} B={batch:<6d}"
                    f" compile {result['compile_s']:6.2f} s  call {result['call_ms']:10.3f} ms"
                    f"  ({per_config_us:9.3f} µs/config)  load {result['load_average']:.1f}",
                    flush=True,
                )

    meta = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        **vm.device(),
        "os": platform.platform(),
        "versions": vm.versions(("vfi_jax", "jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy")),
        "device": str(jax.devices()[0]),
        "repeats": args.repeats,
        "timing": "compile = lower + XLA compile; call = median wall time after a warm-up",
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"meta": meta, "results": rows}, indent=2) + "\n")
    print(_table(rows))
    print(f"wrote {out}")
    return 0


def _table(rows) -> str:
    """Markdown table: one line per variant and dtype, batches as column groups."""
    batches = sorted({r["batch"] for r in rows})
    cols = " | ".join(f"B={b}: compile s / call ms" for b in batches)
    head = f"| variant | dtype | {cols} |"
    lines = [head, "|" + "---|" * (2 + len(batches))]
    keys = list(dict.fromkeys((r["variant"], r["dtype"]) for r in rows))
    for variant, dtype in keys:
        cells = []
        for b in batches:
            hit = [r for r in rows if (r["variant"], r["dtype"], r["batch"]) == (variant, dtype, b)]
            cells.append(f"{hit[0]['compile_s']:.2f} / {hit[0]['call_ms']:.3f}" if hit else "–")
        lines.append(f"| {variant} | {dtype} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
