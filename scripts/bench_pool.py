"""Plans per hour, sequential against pooled (vfi_jax.pool), in one run; prints a table, writes JSON.

    python scripts/bench_pool.py --scenarios flat_ground --draws 1 8 32 --horizons 1 \\
        --max-calls 120 --out benchmarks/pool_cpu.json                      # the 2-core CPU
    python scripts/bench_pool.py --draws 1 8 32 130 --horizons 1 2 --qp-backend cuda \\
        --min-batch 64 --out benchmarks/pool_gpu.json                      # one GPU

For each horizon and each N of ``--draws``, one pool plans N start draws of every scenario
given (all of them together, as an experiment would), and the same plans are made one after
another with ``planner.plan``. Sequential planning of one draw does not depend on the others,
so its rate is measured once per horizon, on the first ``--sequential`` draws of each
scenario (all N where N is smaller), and the table says on how many plans; plans per hour count planning time without
compiling (compile time is listed apart: it is paid once per compiled shape and process,
and the pool compiles one shape per batch size it uses).

Columns: plans; sequential plans/h (from how many plans); pooled plans/h; their ratio;
posture calls/s of the pool (compiling excluded); calls/s over the rounds in which at least
64 plans were active; mean calls per batch and the batches' fill (calls / batch sizes);
pooled wall time and compile time (s; with ``--precompile`` the parallel compile before
the pool is in the JSON as ``precompile_s``); peak device memory (GiB, GPU only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
import typing
from pathlib import Path

import jax

from vfi_jax import machine as vm
from vfi_jax import planner, pool, qp
from vfi_jax.api import jobs
from vfi_jax.cli import batch_sizes
from vfi_jax.config.scenario import builtin_scenarios, load_scenario
from vfi_jax.scenario import with_params


def _peak_gib() -> float | None:
    stats = jax.devices()[0].memory_stats() or {}
    return stats["peak_bytes_in_use"] / 2**30 if "peak_bytes_in_use" in stats else None


def _pooled(todo, a) -> dict:
    rounds: list[pool.RoundInfo] = []
    t = time.perf_counter()
    def on_round(r):
        rounds.append(r)
        if a.log:
            print(f"   round {len(rounds)}: {r.planned} plans, {r.calls} calls in {r.batches} batches ({r.padded} "
                  f"lanes), {r.seconds:.2f} s (compile {r.compile_s:.1f}, calls {r.posture_s:.2f}), "
                  f"done {r.done}, queued {r.queued}", flush=True)

    plans = pool.plan_many(todo, slots=a.slots, sizes=a.batches, on_round=on_round, mix=a.pad)
    wall = time.perf_counter() - t
    compile_s = sum(r.compile_s for r in rounds)
    calls = sum(r.calls for r in rounds)
    busy = [r for r in rounds if r.planned >= 64]
    busy_s = sum(r.seconds - r.compile_s for r in busy)
    batches, padded = sum(r.batches for r in rounds), sum(r.padded for r in rounds)
    errors = [p for p in plans if isinstance(p, pool.PlanError)]
    return {
        "plans": len(plans), "errors": len(errors), "error_messages": sorted({e.error for e in errors}),
        "reached_goal": sum(bool(p.reached_goal) for p in plans), "wall_s": wall, "compile_s": compile_s,
        "plans_per_h": 3600 * len(plans) / max(wall - compile_s, 1e-9),
        "plans_per_h_with_compile": 3600 * len(plans) / wall, "posture_calls": calls,
        "calls_per_s": calls / max(wall - compile_s, 1e-9), "rounds": len(rounds),
        "posture_s": sum(r.posture_s for r in rounds),
        "host_s": sum(r.seconds - r.compile_s - r.posture_s for r in rounds),
        "calls_per_s_64_active": sum(r.calls for r in busy) / busy_s if busy_s > 0 else None,
        "rounds_64_active": len(busy), "mean_calls_per_batch": calls / max(batches, 1),
        "batch_fill": calls / max(padded, 1), "peak_memory_gib": _peak_gib(),
        "statuses": {s: sum(p.meta["status"] == s for p in plans) for s in sorted({p.meta["status"] for p in plans})},
    }


def _sequential(todo) -> dict:
    plans, t = [], 0.0
    for j in todo:  # each plan's wall time, its assembly included as in the pool, less compiling
        start = time.perf_counter()
        plans.append(planner.plan(j.scenario, j.seed))
        t += time.perf_counter() - start - plans[-1].meta["compile_time_s"]
    return {"plans": len(plans), "planning_s": t, "compile_s": sum(p.meta["compile_time_s"] for p in plans),
            "plans_per_h": 3600 * len(plans) / max(t, 1e-9),
            "posture_calls": sum(p.meta["n_posture_calls"] for p in plans),
            "calls_per_s": sum(p.meta["n_posture_calls"] for p in plans) / max(t, 1e-9),
            "reached_goal": sum(p.reached_goal for p in plans)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=None, help="default: every built-in scenario")
    ap.add_argument("--draws", type=int, nargs="+", default=[1, 8, 32, 130], help="N, start draws per scenario")
    ap.add_argument("--horizons", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--sequential", type=int, default=8,
                    help="draws per scenario planned one after another for the sequential rate (0: none)")
    ap.add_argument("--max-calls", type=int, default=None, help="per-plan posture-call budget (default: none)")
    ap.add_argument("--timeout", type=float, default=None, help="per-plan timeout (s; default: the scenario's)")
    ap.add_argument("--qp-backend", choices=typing.get_args(qp.Backend), default=None)
    ap.add_argument("--pad", action="store_true", help="pad the scenarios to common shapes (fewer compiles)")
    ap.add_argument("--precompile", action="store_true",
                    help="compile every batch size of every scenario in parallel first (pool.precompile)")
    ap.add_argument("--compile-processes", type=int, default=None, metavar="N",
                    help="with --precompile: at most N compiling processes (default: one per compile, up to the "
                         "cores; each holds its own GPU memory while XLA autotunes, and 8-12 ran an H100 out of it)")
    ap.add_argument("--slots", type=int, default=pool.SLOTS)
    ap.add_argument("--batches", type=batch_sizes, default="8,1024,2", metavar="MIN,MAX,RATIO",
                    help="the pool's batch sizes (vfi-jax plan --batches)")
    ap.add_argument("--log", action="store_true", help="print every round")
    ap.add_argument("--out", default="benchmarks/pool.json")
    a = ap.parse_args()
    if a.precompile and a.compile_processes != 1:
        # before anything touches the GPU: a parent that preallocates 75 % of it leaves the compiling children
        # too little (H200, batches up to 16,384: out of memory in XLA's autotuner, 2026-12-25)
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    scenarios = [load_scenario(n) for n in a.scenarios or builtin_scenarios()]
    if a.qp_backend is not None:
        scenarios = [with_params(sc, qp_backend=a.qp_backend) for sc in scenarios]
    overrides = {k: v for k, v in (("max_posture_calls", a.max_calls), ("timeout_s", a.timeout)) if v is not None}
    rows, seqs = [], {}
    print(f"{'k':>2s} {'N':>4s} {'plans':>5s} {'seq/h':>8s} {'(of)':>4s} {'pool/h':>8s} {'ratio':>6s} {'calls/s':>8s} "
          f"{'≥64 act':>8s} {'per batch':>9s} {'fill':>5s} {'wall s':>7s} {'compile':>7s} {'GiB':>5s}", flush=True)
    for k in a.horizons:
        for n in a.draws:
            todo = jobs(scenarios, range(n), k, pad=a.pad, **overrides)
            warm = (pool.precompile([j.scenario for j in todo], a.batches, a.compile_processes, mix=a.pad)
                    if a.precompile else 0.0)
            if a.precompile:
                print(f"   precompiled {len(a.batches.sizes)} sizes in {warm:.0f} s", flush=True)
            pooled = dict(_pooled(todo, a), precompile_s=warm)
            m = min(n, a.sequential)
            if m and (k not in seqs or seqs[k]["plans"] < m * len(scenarios)):  # measured once per horizon
                seqs[k] = _sequential(jobs(scenarios, range(m), k, pad=a.pad, **overrides))
            seq = seqs.get(k)
            ratio = pooled["plans_per_h"] / seq["plans_per_h"] if seq else None
            rows.append({"horizon": k, "draws": n, "scenarios": [sc.name for sc in scenarios], "pooled": pooled,
                         "sequential": seq, "ratio": ratio})
            busy = pooled["calls_per_s_64_active"]
            print(f"{k:2d} {n:4d} {pooled['plans']:5d} "
                  + (f"{seq['plans_per_h']:8.0f} {seq['plans']:4d} " if seq else f"{'-':>8s} {'-':>4s} ")
                  + f"{pooled['plans_per_h']:8.0f} " + (f"{ratio:6.2f} " if ratio else f"{'-':>6s} ")
                  + f"{pooled['calls_per_s']:8.1f} " + (f"{busy:8.1f} " if busy else f"{'-':>8s} ")
                  + f"{pooled['mean_calls_per_batch']:9.1f} {pooled['batch_fill']:5.2f} {pooled['wall_s']:7.0f} "
                  f"{pooled['compile_s']:7.0f} "
                  + (f"{pooled['peak_memory_gib']:5.1f}" if pooled["peak_memory_gib"] is not None else "    -")
                  + f"   (host {pooled['host_s']:.0f} s, calls {pooled['posture_s']:.0f} s)", flush=True)
            _write(a, rows)  # after every row: an interrupted benchmark keeps what it measured
    print(f"wrote {a.out}")


def _write(a, rows):
    args = {k: (dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v) for k, v in vars(a).items()}
    result = {"machine": vm.device(), "versions": vm.versions(), "dtype": "float64",
              "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "args": args, "rows": rows}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(a.out + ".partial")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(a.out)


if __name__ == "__main__":
    main()
