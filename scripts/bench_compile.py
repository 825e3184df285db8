"""Benchmark: what it costs to get the posture generator compiled, per process.

Every process that plans pays for tracing, lowering and compiling ``posture.expand``
before its first posture call (JAX's persistent cache, where enabled, saves only the
compile). This script measures the three, and the run time, for

  - ``kinematics``: ``kinematics_and_jacobians`` vmapped over B = 1024 configurations;
  - ``expand``: ``posture.expand`` on ``scenes.wall_scene`` with the nine calls of
    tests/test_posture.py (six floor steps, a wall, an unreachable patch, four legs);

under three variants of the library, each in a fresh process (tracing caches are per
process):

  - ``library``: the code as it is;
  - ``unjitted``: ``kinematics_and_jacobians`` without its ``jax.jit`` (traced again at
    each call site) — isolates the jit;
  - ``scalar_qmul``: the Hamilton product written as sixteen scalar products (its form
    before the structure-tensor one) — isolates ``dq.qmul``;
  - ``scalar_qmul_unjitted``: both — the library before the two changes.

Prints a table and writes JSON (machine, versions, dtype float64).

    python scripts/bench_compile.py --out benchmarks/compile_cpu.json
    python scripts/bench_compile.py --cases kinematics --batch 65536 --variants library scalar_qmul \
        --out benchmarks/compile_gpu_kinematics.json        # on a GPU: does the short form cost run time?
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

VARIANTS = ("library", "unjitted", "scalar_qmul", "scalar_qmul_unjitted")


def _scalar_qmul(a, b):
    import jax.numpy as jnp

    a0, a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    b0, b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return jnp.stack(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ],
        axis=-1,
    )


def _apply(variant: str):
    from vfi_jax import dq, robot
    from vfi_jax.posture import generator, rows

    if variant in ("scalar_qmul", "scalar_qmul_unjitted"):
        dq.qmul = _scalar_qmul  # dq's own functions look it up at call time
    if variant in ("unjitted", "scalar_qmul_unjitted"):
        generator.kinematics_and_jacobians = robot.kinematics_and_jacobians.__wrapped__
        rows.kinematics_and_jacobians = robot.kinematics_and_jacobians.__wrapped__


def _stages(fn, args, repeats: int) -> dict:
    """Trace, lower, compile and call a jitted ``fn`` on ``args`` (seconds)."""
    import jax

    t0 = time.perf_counter()
    traced = fn.trace(*args)
    t1 = time.perf_counter()
    lowered = traced.lower()
    t2 = time.perf_counter()
    ops = lowered.as_text().count("stablehlo.")
    compiled = lowered.compile()
    t3 = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    calls = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = compiled(*args)
        jax.block_until_ready(out)
        calls.append(time.perf_counter() - t)
    return {"trace_s": t1 - t0, "lower_s": t2 - t1, "compile_s": t3 - t2, "stablehlo_ops": ops,
            "call_s": statistics.median(calls), "output": out}


def _kinematics_case(batch: int):
    import jax
    import jax.numpy as jnp

    from vfi_jax.config.robot import load_robot
    from vfi_jax.posture import generator
    from vfi_jax.robot import random_configuration

    robot = load_robot()
    q = random_configuration(robot, jax.random.PRNGKey(0), (batch,))
    kin = jax.jit(lambda r, x: generator.kinematics_and_jacobians(r, x))
    return kin, (robot, jnp.asarray(q))


def _expand_case(batch: int):
    import jax
    import jax.numpy as jnp

    from vfi_jax import posture as pm
    from vfi_jax import scenes
    from vfi_jax.config.robot import load_robot

    problem, q0, stance = scenes.wall_scene(load_robot(), pm.PostureParams())
    four = pm.Stance(stance.feet, stance.normals, stance.in_contact.at[1].set(False), stance.surface)
    calls = [(f, scenes.FLOOR, stance) for f in range(6)] + [
        (0, scenes.WALL, stance), (3, scenes.FAR, stance), (0, scenes.FLOOR, four)]
    st = jax.tree.map(lambda *a: jnp.stack(a), *[c[2] for c in calls])
    args = (problem, jnp.tile(q0, (len(calls), 1)), st,
            jnp.array([c[0] for c in calls]), jnp.array([c[1] for c in calls]))
    return pm.expand_jit, args


CASES = ("kinematics", "expand")


def _child(variant: str, repeats: int, cases, batch: int) -> dict:
    import numpy as np

    import vfi_jax  # noqa: F401  (float64)

    _apply(variant)
    out = {}
    for name in cases:
        fn, args = {"kinematics": _kinematics_case, "expand": _expand_case}[name](batch)
        r = _stages(fn, args, repeats)
        res = r.pop("output")
        if name == "kinematics":
            r["checksum"] = float(np.sum(np.asarray(res[1].feet)))
        else:
            r["lengths"] = [int(x) for x in np.asarray(res.length)]
        out[name] = r
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    ap.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    ap.add_argument("--batch", type=int, default=1024, help="configurations of the kinematics case")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/compile_cpu.json")
    ap.add_argument("--child", choices=VARIANTS, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(_child(args.child, args.repeats, args.cases, args.batch)))
        return

    from vfi_jax import machine as vm

    rows = []
    for variant in args.variants:
        cmd = [sys.executable, __file__, "--child", variant, "--repeats", str(args.repeats),
               "--batch", str(args.batch), "--cases", *args.cases]
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
        res = json.loads(done.stdout.strip().splitlines()[-1])
        for case, r in res.items():
            rows.append({"variant": variant, "case": case, "batch": args.batch if case == "kinematics" else 9, **r})
            print(f"{variant:22s} {case:10s} trace {r['trace_s']:7.1f} s  lower {r['lower_s']:6.1f} s  "
                  f"compile {r['compile_s']:7.1f} s  ops {r['stablehlo_ops']:6d}  call {r['call_s']:7.3f} s",
                  flush=True)
    info = {"date": datetime.now(UTC).isoformat(timespec="seconds"), "dtype": "float64",
            **vm.machine(("vfi_jax", "jax", "jaxlib", "numpy"))}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump({"machine": info, "results": rows}, fh, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
