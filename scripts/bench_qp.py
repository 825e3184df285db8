"""Benchmark the batched posture QP solver against JAX and C baselines on one fixed set.

    python scripts/bench_qp.py                       # CPU: B = 1, 64, 1024, 8192
    python scripts/bench_qp.py --gpu --only ours     # GPU: adds B = 65,536, our solver only
    python scripts/bench_qp.py --sizes 1 64 --skip boxosqp qpax --out benchmarks/x.json

Problems: ``vfi_jax.qp.problems.random_posture_qps`` (n = 25 velocities + 48 slacks, 64 rows:
48 soft, 16 hard; one equality; bounds on everything), seed 20261214, the first B of one
65,536-problem draw (``DRAW``). Accuracy: max constraint violation over the batch, and the max
objective gap |f − f*| / max(1, |f*|) over the first ``--n-ref`` problems against
``reference_posture`` (quadprog / DAQP / Clarabel), computed here or read from
``--ref-file`` (a JSON list of f*, so a GPU machine without qpsolvers can report gaps).

Rows: ours (float64, float32; cold and warm start), ours through the generic path
(``qp.solve_qp`` on ``posture_general``, the same problems with a slack variable on every row,
with the slacks eliminated and without; float64) beside DAQP on that same form (``daqp_generic``),
jaxopt BoxOSQP under vmap (through
``backend="jaxopt_osqp"``), qpax (a generic dense JAX interior-point method), DAQP /
quadprog / OSQP / PIQP (dense) / ProxQP (dense, eps_abs 1e-8) / Clarabel one problem at a time
(qpsolvers, default settings otherwise; OSQP eps 1e-5 with polishing), and ProxQP's own batch
(``solve_in_parallel`` over ``--n-seq`` problems, a thread per core). The
sequential solvers' throughput does not depend on B: they run once on ``--n-seq``
problems. ``--cap NAME=B`` bounds the batch of a slow baseline (defaults: boxosqp 1024,
qpax 1024). Prints a table and writes JSON with machine, versions, dtype and device.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import devices as dev
from vfi_jax import machine as vm  # (importing vfi_jax turns float64 on)
from vfi_jax import qp
from vfi_jax.qp import cholesky
from vfi_jax.qp.backends import cuda as qp_cuda
from vfi_jax.qp.backends import pallas as qp_kernel
from vfi_jax.qp.problems import (
    posture_cost,
    posture_dense,
    posture_general,
    posture_violation,
    random_posture_qps,
    reference_posture,
    take,
)

SEED = 20261214
DRAW = 65536  # problems are the first B of one draw of this many (the draw depends on its size)
SEQUENTIAL = ("daqp", "quadprog", "osqp", "piqp", "proxqp", "clarabel")  # one problem at a time (qpsolvers)
BASELINES = ("ours", "generic", "boxosqp", "qpax", *SEQUENTIAL, "daqp_generic", "proxqp_parallel")


def timed(fn, reps):
    """(first-call seconds, best steady-state seconds, output)."""
    t = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        out = jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t)
    return first, best, out


def gap(probs, i, qd, s, f_ref) -> float:
    """Objective gap of problem i's solution (qd, s): |f − f*| / max(1, |f*|), relative where
    the optimum is large and absolute where it is small (some optima are ~1e-5, where a
    relative gap turns a solver's 1e-9 into 1e-4; until 2026-12-24 the gap was |f − f*| / |f*|)."""
    return abs(posture_cost(take(probs, i), qd, s) - f_ref[i]) / max(1.0, abs(f_ref[i]))


def accuracy(probs, qd, s, f_ref):
    """(max violation over the batch, max objective gap (:func:`gap`) over the reference set)."""
    B = qd.shape[0]
    viol = max(posture_violation(take(probs, i), qd[i], s[i]) for i in range(B))
    k = min(B, len(f_ref))
    return viol, max(gap(probs, i, qd[i], s[i], f_ref) for i in range(k))


def perturbed(probs, rng, scale=0.01):
    """The 'next step' of each problem: J, e, W, w moved by ~1 % (warm-start test)."""
    out = dict(probs)
    for key in ("J", "e", "W"):
        out[key] = probs[key] * (1 + scale * rng.normal(size=probs[key].shape))
    out["w"] = probs["w"] + scale * np.abs(probs["w"]).mean() * rng.normal(size=probs["w"].shape)
    out["s_max"] = np.where(probs["s_max"] > 0, np.maximum(-out["w"], 0), 0)
    return out


def bench_ours(probs, B, dtype, reps, f_ref, warm_probs, chunk, linalg="auto", warm=True, compact=True,
               restart=False, devices="auto", backend="ipm"):
    args = {k: jnp.asarray(v[:B], dtype) for k, v in probs.items()}
    opts = dict(chunk=chunk, linalg=linalg, compact=compact, restart=restart, devices=devices, backend=backend)
    first, best, r = timed(lambda: qp.solve_posture_qp(**args, **opts), reps)
    qd, s = np.asarray(r.qd, np.float64), np.asarray(r.s, np.float64)
    viol, worst = accuracy({k: v[:B] for k, v in probs.items()}, qd, s, f_ref)
    its = np.asarray(r.iterations)
    n_dev = dev.count(devices)
    kind = f", fused Pallas kernel, {qp_kernel.NUM_WARPS} warps" if backend == "pallas" else (
        f", CUDA kernel, a warp per problem, {qp_cuda.WARPS} per block"
        f"{f', maxrregcount {qp_cuda.MAXRREG}' if qp_cuda.MAXRREG else ''}" if backend == "cuda" else
        f"{'' if linalg == 'auto' else ', ' + linalg}{'' if compact else ', no compaction'}")
    name = (f"ours (chunk {chunk}{kind}"
            f"{', restart' if restart else ''}, {n_dev} device{'s' * (n_dev > 1)})")
    pallas = backend == "pallas"
    cuda = backend == "cuda"
    row = dict(solver=name, backend=backend, pallas_warps=qp_kernel.NUM_WARPS if pallas else None,
               cuda_warps=qp_cuda.WARPS if cuda else None, cuda_maxrreg=qp_cuda.MAXRREG if cuda else None,
               restart=restart, devices=n_dev, dtype=jnp.dtype(dtype).name, B=B,
               compile_s=first - best,
               qps=B / best, viol=viol, gap=worst, it_med=float(np.median(its)),
               it_max=int(its.max()), solved=float(np.mean(np.asarray(r.status) == 0)))
    if not warm:
        return row
    # warm start: from the solution of the same problem, and from the previous 'step'
    x_same = jnp.concatenate([r.qd, r.s], axis=-1)
    r_same = qp.solve_posture_qp(**args, x0=x_same, **opts)
    prev = {k: jnp.asarray(v[:B], dtype) for k, v in warm_probs.items()}
    rp = qp.solve_posture_qp(**prev, **opts)
    r_next = qp.solve_posture_qp(**args, x0=jnp.concatenate([rp.qd, rp.s], axis=-1), **opts)
    row.update(
        warm_same_it_med=float(np.median(np.asarray(r_same.iterations))),
        warm_same_it_max=int(np.max(np.asarray(r_same.iterations))),
        warm_next_it_med=float(np.median(np.asarray(r_next.iterations))),
        warm_next_it_max=int(np.max(np.asarray(r_next.iterations))),
        warm_solved=float(np.mean(np.asarray(r_next.status) == 0)),
    )
    return row


def bench_generic(probs, B, reps, f_ref, structure, devices="auto"):
    """Ours through the generic path, ``qp.solve_qp`` on ``posture_general`` (a slack on every
    row, slack boxes of exactly the slack a row needs), with ``structure`` "auto" (the slacks
    eliminated, ``kkt.Separable``) or "dense"; accuracy as the posture rows'."""
    sub = take(probs, slice(B))
    args = tuple(jnp.asarray(a) for a in posture_general(sub))
    first, best, r = timed(lambda: qp.solve_qp(*args, structure=structure, devices=devices), reps)
    n = probs["J"].shape[-1]
    x = np.asarray(r.x)
    viol, worst = accuracy(sub, x[:, :n], x[:, n:], f_ref)
    its = np.asarray(r.iterations)
    n_dev = dev.count(devices)
    return dict(solver=f"ours, generic solve_qp ({structure}, {n_dev} device{'s' * (n_dev > 1)})", dtype="float64",
                B=B, compile_s=first - best, qps=B / best, viol=viol, gap=worst, it_med=float(np.median(its)),
                it_max=int(its.max()), solved=float(np.mean(np.asarray(r.status) == 0)))


def bench_daqp_generic(probs, n_seq, f_ref, reps=3):
    """DAQP one problem at a time on the same generic form as ``bench_generic`` (all N = n + m
    variables, the [0, 0] slack boxes included), best of ``reps`` passes."""
    import qpsolvers

    sub = take(probs, slice(n_seq))
    general = posture_general(sub)
    one = [tuple(a[i] for a in general) for i in range(n_seq)]
    dt = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        xs = [qpsolvers.solve_qp(P, q, C, u, A, b, lb, ub, solver="daqp") for P, q, A, b, C, _, u, lb, ub in one]
        dt = min(dt, time.perf_counter() - t)
    n = probs["J"].shape[-1]
    ok = [x is not None for x in xs]
    good = [i for i in range(n_seq) if ok[i]]
    viol = max(posture_violation(take(sub, i), xs[i][:n], xs[i][n:]) for i in good)
    worst = max(gap(sub, i, xs[i][:n], xs[i][n:], f_ref) for i in good if i < len(f_ref))
    return dict(solver="daqp, generic form (qpsolvers)", dtype="float64", B=n_seq, compile_s=0.0, qps=n_seq / dt,
                viol=viol, gap=worst, it_med=None, it_max=None, solved=float(np.mean(ok)))


def bench_boxosqp(probs, B, reps, f_ref):
    args = {k: jnp.asarray(v[:B]) for k, v in probs.items()}
    first, best, r = timed(
        lambda: qp.solve_posture_qp(**args, backend="jaxopt_osqp", chunk=None), reps)
    viol, worst = accuracy({k: v[:B] for k, v in probs.items()}, np.asarray(r.qd), np.asarray(r.s), f_ref)
    its = np.asarray(r.iterations)
    return dict(solver="jaxopt BoxOSQP (tol 1e-3)", dtype="float64", B=B, compile_s=first - best,
                qps=B / best, viol=viol, gap=worst, it_med=float(np.median(its)),
                it_max=int(its.max()), solved=float(np.mean(np.asarray(r.status) == 0)))


def qpax_form(probs, B):
    """All B problems in one shape for qpax: x = (q̇, s) ∈ R^(n+m), Gx ≤ h with the bounds
    as rows; a hard row's slack is uncoupled, unbounded and costed (so it stays 0)."""
    J, W, sm = probs["J"][:B], probs["W"][:B], probs["s_max"][:B]
    n, m = J.shape[-1], W.shape[-2]
    soft = (sm > 0).astype(float)
    eye_n, eye_m = np.eye(n), np.eye(m)
    P = np.zeros((B, n + m, n + m))
    P[:, :n, :n] = 2 * (np.einsum("bki,bkj->bij", J, J) + probs["lam"][:B, None, None] ** 2 * eye_n)
    P[:, n:, n:] = 2 * np.where(soft > 0, probs["alpha"][:B, None] ** 2, 1.0)[:, :, None] * eye_m
    c = np.concatenate([2 * np.einsum("bki,bk->bi", J, probs["e"][:B]), np.zeros((B, m))], axis=1)
    Z = np.zeros((B, m, n))
    G = np.concatenate([
        np.concatenate([W, -soft[:, :, None] * eye_m], axis=2),      # W q̇ − s ≤ w
        np.concatenate([np.broadcast_to(eye_n, (B, n, n)), np.zeros((B, n, m))], axis=2),
        np.concatenate([-np.broadcast_to(eye_n, (B, n, n)), np.zeros((B, n, m))], axis=2),
        np.concatenate([Z, soft[:, :, None] * eye_m], axis=2),       # s ≤ s_max
        np.concatenate([Z, -soft[:, :, None] * eye_m], axis=2),      # −s ≤ 0
    ], axis=1)
    h = np.concatenate([probs["w"][:B], probs["qd_max"][:B], -probs["qd_min"][:B],
                        np.where(soft > 0, sm, 1.0), np.where(soft > 0, 0.0, 1.0)], axis=1)
    A = np.concatenate([probs["a_eq"][:B], np.zeros((B, probs["a_eq"].shape[1], m))], axis=2)
    return P, c, A, probs["b_eq"][:B], G, h


def bench_qpax(probs, B, reps, f_ref):
    import qpax

    n = probs["J"].shape[-1]
    fn = jax.jit(jax.vmap(lambda Q, c, A, b, G, h: qpax.solve_qp(Q, c, A, b, G, h, solver_tol=1e-8)))
    arrs = tuple(jnp.asarray(a) for a in qpax_form(probs, B))
    first, best, out = timed(lambda: fn(*arrs), reps)
    x = np.asarray(out[0])
    qd, s = x[:, :n], x[:, n:] * (probs["s_max"][:B] > 0)
    viol, worst = accuracy({k: v[:B] for k, v in probs.items()}, qd, s, f_ref)
    its = np.asarray(out[5])
    return dict(solver="qpax (tol 1e-8)", dtype="float64", B=B, compile_s=first - best, qps=B / best,
                viol=viol, gap=worst, it_med=float(np.median(its)), it_max=int(its.max()),
                solved=float(np.mean(np.asarray(out[4]))))


def bench_sequential(probs, name, n_seq, f_ref, reps=3):
    """One problem at a time in a Python loop (the throughput is per problem, B-free): the
    best of ``reps`` passes over the n_seq problems, as our rows are the best of reps calls
    (one pass takes ~0.1 s, and single passes on the 2-core VM spread 1,700-3,300 QP/s)."""
    import qpsolvers

    dense = [posture_dense(take(probs, i)) for i in range(n_seq)]
    n = probs["J"].shape[-1]
    solver, opts = {
        "daqp": ("daqp", {}),
        "quadprog": ("quadprog", {}),
        "osqp": ("osqp", dict(eps_abs=1e-5, eps_rel=1e-5, polishing=True)),
        "piqp": ("piqp", dict(backend="dense")),
        "proxqp": ("proxqp", dict(backend="dense", eps_abs=1e-8)),
        "clarabel": ("clarabel", {}),
    }[name]
    dt = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        xs = [qpsolvers.solve_qp(P, q, G, h, A, b, lb, ub, solver=solver, **opts)
              for P, q, G, h, A, b, lb, ub, _ in dense]
        dt = min(dt, time.perf_counter() - t)
    ok = [x is not None for x in xs]
    qd = np.stack([x[:n] if x is not None else np.zeros(n) for x in xs])
    s = np.stack([d[8] @ x[n:] if x is not None else np.zeros(d[8].shape[0])
                  for x, d in zip(xs, dense)])
    sub = {k: v[:n_seq] for k, v in probs.items()}
    good = [i for i in range(n_seq) if ok[i]]
    viol = max(posture_violation(take(sub, i), qd[i], s[i]) for i in good)
    worst = max(gap(sub, i, qd[i], s[i], f_ref) for i in good if i < len(f_ref))
    return dict(solver=name + " (qpsolvers)", dtype="float64",
                B=n_seq, compile_s=0.0, qps=n_seq / dt, viol=viol, gap=worst, it_med=None,
                it_max=None, solved=float(np.mean(ok)))


def bench_proxqp_parallel(probs, n_seq, f_ref, reps=3, threads=None):
    """ProxQP dense, ``n_seq`` problems solved together by ``solve_in_parallel`` (its own
    threads, one per core by default; eps_abs 1e-8). Box bounds become inequality rows: the
    batch interface takes no box constraints."""
    import proxsuite

    dense_qp = proxsuite.proxqp.dense
    probs_d = [posture_dense(take(probs, i)) for i in range(n_seq)]
    n = probs["J"].shape[-1]

    def batch():
        qps = dense_qp.BatchQP()
        for P, q, G, h, A, b, lb, ub, _ in probs_d:
            m = len(lb)
            C = np.vstack([G, np.eye(m)])
            lo = np.r_[np.full(len(h), -1e20), lb]
            hi = np.r_[h, ub]
            qp = qps.init_qp_in_place(m, len(b), len(lo))
            qp.settings.eps_abs = 1e-8
            qp.init(P, q, A, b, C, lo, hi)
        return qps

    dt = np.inf
    for _ in range(reps):
        qps = batch()  # the setup is not timed: DAQP's rows time the solve with its setup, so this favours ProxQP
        t = time.perf_counter()
        dense_qp.solve_in_parallel(qps, num_threads=threads or os.cpu_count())
        dt = min(dt, time.perf_counter() - t)
    solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    res = [qps.get(i).results for i in range(n_seq)]
    ok = [r.info.status == solved for r in res]
    xs = [r.x for r in res]
    qd = np.stack([x[:n] for x in xs])
    s = np.stack([d[8] @ x[n:] for x, d in zip(xs, probs_d)])
    sub = {k: v[:n_seq] for k, v in probs.items()}
    good = [i for i in range(n_seq) if ok[i]]
    viol = max(posture_violation(take(sub, i), qd[i], s[i]) for i in good) if good else np.inf
    worst = max((gap(sub, i, qd[i], s[i], f_ref) for i in good if i < len(f_ref)), default=np.inf)
    return dict(solver=f"proxqp solve_in_parallel ({threads or os.cpu_count()} threads)", dtype="float64",
                B=n_seq, compile_s=0.0, qps=n_seq / dt, viol=viol, gap=worst, it_med=float(np.median(
                    [r.info.iter for r in res])), it_max=int(max(r.info.iter for r in res)), solved=float(np.mean(ok)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--gpu", action="store_true", help="add B = 65,536 (default sizes)")
    ap.add_argument("--only", nargs="+", choices=BASELINES, default=None)
    ap.add_argument("--skip", nargs="+", choices=BASELINES, default=())
    ap.add_argument("--cap", nargs="+", default=["boxosqp=1024", "qpax=1024"],
                    help="NAME=B: largest batch for a baseline")
    ap.add_argument("--dtypes", nargs="+", default=["float64", "float32"])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--chunk", nargs="+", default=["auto"],
                    help="chunk settings of our solver to compare (int, 'none' or 'auto')")
    ap.add_argument("--linalg", nargs="+", default=["auto"], choices=("auto",) + cholesky.METHODS,
                    help="Newton-matrix factorisations of our solver to compare")
    ap.add_argument("--backend", nargs="+", default=["ipm"], choices=("ipm", "pallas", "cuda"),
                    help="our solver's backends: the XLA interior point, or the same method as one "
                         "fused Pallas kernel per problem (GPU; interpret mode on a CPU), or as one "
                         "CUDA kernel with a warp per problem (GPU and nvcc; vfi_jax.qp.backends.cuda)")
    ap.add_argument("--pallas-warps", type=int, nargs="+", default=[qp_kernel.NUM_WARPS],
                    help="warps per program of the fused kernel, one row each (GPU)")
    ap.add_argument("--cuda-warps", type=int, default=qp_cuda.WARPS,
                    help="warps (problems) per thread block of the CUDA kernel")
    ap.add_argument("--cuda-maxrreg", type=int, default=qp_cuda.MAXRREG or 0,
                    help="register cap of the CUDA kernel's build (nvcc -maxrregcount; 0: none)")
    ap.add_argument("--compact", nargs="+", default=["on"], choices=("on", "off"),
                    help="compaction of unfinished lanes (solve_qp's compact) to compare")
    ap.add_argument("--restart", nargs="+", default=["off"], choices=("on", "off"),
                    help="restart of lanes stopped by the cap (solve_qp's restart) to compare")
    ap.add_argument("--devices", nargs="+", default=["auto"], type=dev.parse,
                    help="device counts to split our solver's batch over (int or 'auto': all; "
                         "on a CPU one device per core, vfi_jax.devices)")
    ap.add_argument("--no-warm", action="store_true", help="skip the warm-start columns")
    ap.add_argument("--n-ref", type=int, default=300, help="problems with a reference optimum")
    ap.add_argument("--n-seq", type=int, default=300, help="problems for the sequential solvers")
    ap.add_argument("--ref-file", default=None, help="JSON list of reference optima f* to read")
    ap.add_argument("--save-ref", default=None, help="write the reference optima computed here")
    ap.add_argument("--out", default="benchmarks/qp_cpu.json")
    a = ap.parse_args()

    sizes = a.sizes or ([1, 64, 1024, 8192] + ([65536] if a.gpu else []))
    qp_cuda.WARPS, qp_cuda.MAXRREG = a.cuda_warps, a.cuda_maxrreg or None
    run = [b for b in (a.only or BASELINES) if b not in a.skip]
    caps = {k: int(v) for k, v in (c.split("=") for c in a.cap)}
    probs = random_posture_qps(np.random.default_rng(SEED), DRAW)
    warm_probs = perturbed(probs, np.random.default_rng(SEED + 1))
    if a.ref_file:
        with open(a.ref_file) as f:
            f_ref = json.load(f)[: a.n_ref]
    else:
        f_ref = [reference_posture(take(probs, i))[2] for i in range(a.n_ref)]
    if a.save_ref:
        with open(a.save_ref, "w") as f:
            json.dump(f_ref, f)

    rows = []
    print(f"device {jax.devices()[0]} ({jax.local_device_count()} local)  jax {jax.__version__}", flush=True)
    for B in sizes:
        if "ours" in run:
            for dt in a.dtypes:
                variants = [("ipm", None)] * ("ipm" in a.backend)
                variants += [("pallas", w) for w in a.pallas_warps] * ("pallas" in a.backend)
                variants += [("cuda", None)] * ("cuda" in a.backend)
                settings = itertools.product(variants, a.chunk, a.linalg, a.compact, a.restart, a.devices)
                for (be, warps), ch, la, co, re, nd in settings:
                    if be in ("pallas", "cuda") and (la != "auto" or co == "off" or re == "on"):
                        continue  # linalg, compaction and restart are the XLA path's options
                    if be == "pallas" and warps != qp_kernel.NUM_WARPS:
                        qp_kernel.NUM_WARPS = warps
                        jax.clear_caches()  # the kernel reads it when a call is traced
                    ch = None if ch == "none" else ch if ch == "auto" else int(ch)
                    rows.append(bench_ours(probs, B, jnp.dtype(dt), a.reps, f_ref, warm_probs, ch, la,
                                           warm=not a.no_warm, compact=co == "on", restart=re == "on",
                                           devices=nd, backend=be))
                    print(fmt(rows[-1]), flush=True)
        if "generic" in run and B <= caps.get("generic", B):
            for structure in ("auto", "dense"):
                for nd in a.devices:
                    rows.append(bench_generic(probs, B, a.reps, f_ref, structure, nd))
                    print(fmt(rows[-1]), flush=True)
        if "boxosqp" in run and B <= caps.get("boxosqp", B):
            rows.append(bench_boxosqp(probs, B, max(1, a.reps // 3), f_ref))
            print(fmt(rows[-1]), flush=True)
        if "qpax" in run and B <= caps.get("qpax", B):
            rows.append(bench_qpax(probs, B, max(1, a.reps // 3), f_ref))
            print(fmt(rows[-1]), flush=True)
    for name in SEQUENTIAL:
        if name in run:
            rows.append(bench_sequential(probs, name, a.n_seq, f_ref, a.reps))
            print(fmt(rows[-1]), flush=True)
    if "daqp_generic" in run:
        rows.append(bench_daqp_generic(probs, a.n_seq, f_ref, a.reps))
        print(fmt(rows[-1]), flush=True)
    if "proxqp_parallel" in run:
        rows.append(bench_proxqp_parallel(probs, a.n_seq, f_ref, a.reps))
        print(fmt(rows[-1]), flush=True)

    meta = dict(**vm.device(), device=str(jax.devices()[0]), versions=vm.versions(
                    ("vfi_jax", "jax", "jaxlib", "numpy", "jaxopt", "qpax", "qpsolvers", "daqp", "quadprog", "osqp",
                     "clarabel", "piqp", "proxsuite")),
                seed=SEED, n_ref=len(f_ref), problem="n=25+48 slacks, 64 rows (48 soft), 1 eq",
                date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    print()
    print(table(rows))
    with open(a.out, "w") as f:
        json.dump(dict(meta=meta, rows=rows), f, indent=1)
    print("wrote", a.out)


def fmt(r):
    it = "" if r["it_med"] is None else f"{r['it_med']:.0f}/{r['it_max']}"
    warm = ""
    if "warm_next_it_med" in r:
        warm = (f" warm(same {r['warm_same_it_med']:.0f}/{r['warm_same_it_max']}, "
                f"next {r['warm_next_it_med']:.0f}/{r['warm_next_it_max']})")
    return (f"{r['solver']:28s} {r['dtype']:8s} B={r['B']:6d} {r['qps']:12,.0f} QP/s "
            f"compile {r['compile_s']:6.2f}s viol {r['viol']:.1e} gap {r['gap']:.1e} "
            f"it {it} solved {r['solved']:.3f}{warm}")


def table(rows):
    head = ("| solver | dtype | B | QP/s | compile s | max viol | max gap | it med/max | "
            "solved | warm it (same / next step) |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        it = "–" if r["it_med"] is None else f"{r['it_med']:.0f} / {r['it_max']}"
        warm = "–"
        if "warm_next_it_med" in r:
            warm = (f"{r['warm_same_it_med']:.0f}/{r['warm_same_it_max']} · "
                    f"{r['warm_next_it_med']:.0f}/{r['warm_next_it_max']}")
        lines.append(f"| {r['solver']} | {r['dtype']} | {r['B']:,} | {r['qps']:,.0f} | "
                     f"{r['compile_s']:.2f} | {r['viol']:.1e} | {r['gap']:.1e} | {it} | "
                     f"{r['solved']:.3f} | {warm} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
