"""Where an interior-point iteration of the posture QP spends its time, per operation.

    python scripts/bench_qp_linalg.py --sizes 1024 8192 65536 --out benchmarks/qp_linalg_gpu.json

One iteration of ``vfi_jax.qp``'s IPM on the posture QP (n = 25, m rows: ``--rows``, 64 by
default; the default planner's QPs have 158, scripts/posture_kkt_structure.py) forms the
reduced Newton matrix K = H + Wᵀ diag(ω) W + diag(d) (a batched 25 × m × 25 product),
factors it once and solves with it twice (predictor and corrector), each solve with one
product by W and one by Wᵀ, plus the residuals' products. This times each of those
operations alone, vmapped over B problems, for every ``vfi_jax.qp.cholesky`` method
("factor + 2 solves"), so a device's bottleneck shows before the whole solver is tuned
(scripts/bench_qp.py --linalg compares the whole solver). Random SPD K with the condition
numbers of late iterations are not needed: the work is the same for any K.

Prints a table and writes JSON with machine, versions, dtype and device.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import machine as vm  # (importing vfi_jax turns float64 on)
from vfi_jax.qp import cholesky


def best_time(fn, args, reps):
    """(compile + first call s, best steady call s)."""
    t = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return first, best


def operations(methods):
    """name → single-problem function of (K, W, omega, r, z)."""

    def gram(K, W, omega, r, z):
        return K + (W.T * omega) @ W

    def products(K, W, omega, r, z):
        return W @ r, W.T @ z

    def gram_sqrt(K, W, omega, r, z):
        V = W * jnp.sqrt(omega)[:, None]
        return K + V.T @ V

    def gram_elementwise(K, W, omega, r, z):  # no dot: one fused multiply-reduce
        return K + jnp.sum(W[:, :, None] * (omega[:, None] * W)[:, None, :], axis=0)

    ops = {"K = H + Wᵀ diag(ω) W": gram, "K = H + VᵀV, V = √ω W": gram_sqrt,
           "K by multiply-reduce": gram_elementwise, "W r and Wᵀ z": products}
    for m in methods:
        def fac(K, W, omega, r, z, m=m):
            solve = cholesky.factor(K, m)
            x = solve(r)
            return solve(r + x)  # the corrector's right-hand side depends on the predictor

        ops[f"factor + 2 solves ({m})"] = fac
    return ops


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 8192])
    ap.add_argument("--methods", nargs="+", default=list(cholesky.METHODS), choices=cholesky.METHODS)
    ap.add_argument("--dtype", default="float64", choices=("float64", "float32"))
    ap.add_argument("--rows", type=int, default=64, help="m, the QP's rows")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/qp_linalg_cpu.json")
    a = ap.parse_args()
    dtype = jnp.dtype(a.dtype)
    n, m = 25, a.rows
    rng = np.random.default_rng(0)
    rows = []
    print(f"device {jax.devices()[0]}  jax {jax.__version__}  {dtype.name}", flush=True)
    for B in a.sizes:
        M = rng.normal(size=(B, n, n))
        K = jnp.asarray(M @ M.transpose(0, 2, 1) + n * np.eye(n), dtype)
        W = jnp.asarray(rng.normal(size=(B, m, n)), dtype)
        omega = jnp.asarray(rng.uniform(size=(B, m)), dtype)
        r = jnp.asarray(rng.normal(size=(B, n)), dtype)
        z = jnp.asarray(rng.normal(size=(B, m)), dtype)
        args = (K, W, omega, r, z)
        with jax.default_matmul_precision("highest"):
            for name, op in operations(a.methods).items():
                fn = jax.jit(jax.vmap(op))
                first, best = best_time(fn, args, a.reps)
                row = dict(operation=name, B=B, dtype=dtype.name, ms=1e3 * best, ns_per_problem=1e9 * best / B,
                           compile_s=first - best)
                rows.append(row)
                print(f"{name:34s} B={B:6d} {row['ms']:9.3f} ms {row['ns_per_problem']:9.1f} ns/problem "
                      f"compile {row['compile_s']:6.2f} s", flush=True)
    meta = dict(**vm.device(), device=str(jax.devices()[0]), dtype=dtype.name,
                versions=vm.versions(("vfi_jax", "jax", "jaxlib", "numpy")), n=n, m=m,
                date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    lines = ["| operation | B | ms | ns / problem | compile s |", "|---|---|---|---|---|"]
    lines += [f"| {r['operation']} | {r['B']:,} | {r['ms']:.3f} | {r['ns_per_problem']:.1f} | {r['compile_s']:.2f} |"
              for r in rows]
    print("\n" + "\n".join(lines))
    with open(a.out, "w") as f:
        json.dump(dict(meta=meta, rows=rows), f, indent=1)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
