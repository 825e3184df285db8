"""One-at-a-time sweep of posture-generator parameters around configs/planner/default.yaml.

Each setting runs the nine calls of the wall scene used in tests/test_posture.py (six
floor steps, L1 onto the wall, R1 towards an unreachable patch, L1 with L2 already
lifted) as one ``expand`` batch and reports: successes (of the 8 feasible calls), QP
solves and τ back-offs per call, the mean forward progress of the six floor steps (m)
and the final potential U_F. Prints a table and writes JSON.

    python scripts/sweep_posture.py --out benchmarks/posture_sweep.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import vfi_jax  # noqa: F401
from vfi_jax import posture as pm
from vfi_jax import scenes
from vfi_jax.config.planner import load_posture_params
from vfi_jax.config.robot import load_robot

SWEEP = {
    "eta_d": [2.0, 4.0, 8.0],
    "tau_max": [0.05, 0.1, 0.2],
    "lam": [0.02, 0.05, 0.1],
    "alpha": [1.0, 10.0, 100.0],
    "contact_rows": ["linear", "squared"],
    "task_speed": [0.1, 0.2, 1000.0],  # 1000 m/s: effectively uncapped (the paper's η_o x̃)
}


def calls(stance):
    four = pm.Stance(stance.feet, stance.normals, stance.in_contact.at[1].set(False), stance.surface)
    pairs = [(f, scenes.FLOOR, stance) for f in range(6)]
    pairs += [(0, scenes.WALL, stance), (3, scenes.FAR, stance), (0, scenes.FLOOR, four)]
    return pairs


def evaluate(params):
    problem, q0, stance = scenes.wall_scene(load_robot(), params)
    pairs = calls(stance)
    B = len(pairs)
    st = jax.tree.map(lambda *a: jnp.stack(a), *[p[2] for p in pairs])
    args = (jnp.tile(q0, (B, 1)), st, jnp.array([p[0] for p in pairs]), jnp.array([p[1] for p in pairs]))
    t0 = time.perf_counter()
    res = pm.expand(problem, *args)
    jax.block_until_ready(res)
    elapsed = time.perf_counter() - t0
    ok = np.asarray(res.success)
    feasible = np.array([True] * 7 + [False, True])
    forward = np.asarray(res.stance.feet[np.arange(6), np.arange(6), 0] - stance.feet[:, 0])
    return {
        "successes": int(ok[feasible].sum()),
        "unreachable_failed": bool(not ok[7]),
        "qp_per_call": float(np.asarray(res.qp_solves).mean()),
        "backoffs_per_call": float(np.asarray(res.backoffs).mean()),
        "forward_m": float(forward.mean()),
        "potential": float(np.asarray(res.potential)[feasible].mean()),
        "statuses": [pm.PostureStatus(int(s)).name for s in np.asarray(res.status)],
        "seconds_incl_compile": elapsed,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/posture_sweep.json")
    args = ap.parse_args()
    base = load_posture_params()
    rows = []
    print(f"{'parameter':>14} {'value':>8} {'succ/8':>6} {'QP/call':>8} {'backoff':>8} {'fwd m':>7} {'U_F':>9}")
    for name, values in SWEEP.items():
        for v in values:
            r = {"parameter": name, "value": v, **evaluate(dataclasses.replace(base, **{name: v}))}
            rows.append(r)
            print(f"{name:>14} {str(v):>8} {r['successes']:>6} {r['qp_per_call']:>8.1f} "
                  f"{r['backoffs_per_call']:>8.1f} {r['forward_m']:>7.3f} {r['potential']:>9.2e}", flush=True)
    with open(args.out, "w") as fh:
        json.dump({"jax": jax.__version__, "dtype": "float64", "rows": rows}, fh, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
