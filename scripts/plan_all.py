"""Plan every scenario for several seeds and horizons, all plans searched together in one
pool (vfi_jax.pool); print a table and write JSON.

    python scripts/plan_all.py                                  # all scenarios, seeds 0-4, horizon 1
    python scripts/plan_all.py --scenarios flat_ground --horizons 1 2 3 --seeds 0 1 2
    python scripts/plan_all.py --plans-dir out/plans            # also keep every plan (for `validate`)
    python scripts/plan_all.py --jsonl out/exp.jsonl --label h1  # one line per plan, as it finishes
    python scripts/plan_all.py --scenarios chimney_walking --timeout 1e9 --max-calls 700  # a load-independent budget
    python scripts/plan_all.py --planner paper --horizons 2 --scenarios my_scene.yaml      # the paper's method

Rows are printed as plans end, so their order is that of the pool, not of the arguments.
Each row: scenario, seed, horizon, status, executed steps, stance changes (lift + place
= 2), planning time (compile time excluded and listed separately: one compile per
scenario and batch size, shared by its plans), posture calls and QP solves, and the two
budgets the plan ran under (``timeout_s``, ``max_posture_calls``). The JSON
holds the rows plus the machine, versions, device and dtype (benchmarks/plan_all_*.json).
``--jsonl`` appends each row, with ``label``, machine and versions, to a JSONL file as
soon as its plan ends, so an interrupted experiment keeps what it finished; that is the
experiment format ``vfi_jax.stats.load_runs`` reads (notebooks/analyse_experiment.ipynb).
"""

from __future__ import annotations

import argparse
import json
import os
import time
import typing
from pathlib import Path

import numpy as np

from vfi_jax import machine as vm
from vfi_jax import pool, qp
from vfi_jax.api import jobs
from vfi_jax.cli import batch_sizes
from vfi_jax.config.scenario import builtin_scenarios, load_scenario
from vfi_jax.plan import Plan, save_plan
from vfi_jax.runs import RunWriter, plan_name, record
from vfi_jax.scenario import with_params
from vfi_jax.search import SEARCH_TARGETS


def _summary(rows):
    out = {}
    for r in rows:
        out.setdefault((r["scenario"], r["horizon"]), []).append(r)
    table = []
    for (name, k), rs in out.items():
        ok = [r for r in rs if r["reached_goal"]]
        ran = [r for r in rs if r["status"] != "ERROR"]
        table.append({
            "scenario": name, "horizon": k, "plans": len(rs), "reached_goal": len(ok),
            "stance_changes_mean": float(np.mean([r["n_stance_changes"] for r in ok])) if ok else None,
            "planning_time_s_mean": float(np.mean([r["planning_time_s"] - r["compile_time_s"] for r in ran]))
            if ran else None,
            "posture_calls_mean": float(np.mean([r["n_posture_calls"] for r in ran])) if ran else None,
            "statuses": sorted({r["status"] for r in rs}),
        })
    return table


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=None, help="default: every built-in scenario")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--planner", default=None,
                    help="a planner file (name or path) for every scenario, e.g. paper (default: each scenario's own)")
    ap.add_argument("--horizons", type=int, nargs="+", default=[1])
    ap.add_argument("--timeout", type=float, default=None,
                    help="per-plan wall-clock limit (s); default: the scenario's")
    ap.add_argument("--max-calls", type=int, default=None,
                    help="per-plan posture-call budget (CALL_LIMIT): unlike --timeout it does not depend on "
                         "the machine's load; default: the scenario's (none)")
    ap.add_argument("--batch-size", type=int, default=None,
                    help="one batch size for the pool, --batches B,B,2 (default: --batches)")
    ap.add_argument("--deepening", type=int, default=None,
                    help="layers searched beyond the horizon where it finds no progress (default: the scenario's)")
    ap.add_argument("--target", choices=SEARCH_TARGETS, default=None,
                    help="search.target, the node a branch is scored by: its horizon leaf or its best node "
                         "in the tree (default: the scenario's)")
    ap.add_argument("--balance-weight", type=float, default=None,
                    help="search.balance_weight (default: the scenario's)")
    ap.add_argument("--qp-backend", choices=typing.get_args(qp.Backend), default=None,
                    help="posture QP backend, qp.backend (default: the scenario's)")
    ap.add_argument("--plans-dir", default=None, help="save each plan under DIR/<scenario>-h<k>-s<seed>/")
    ap.add_argument("--out", default="benchmarks/plan_all_cpu.json")
    ap.add_argument("--jsonl", default=None, help="append one JSON line per finished plan to this file")
    ap.add_argument("--label", default="", help="label of this experiment arm, stored in each JSONL line")
    ap.add_argument("--pad", action="store_true", help="pad the scenarios alike: shared batches (docs/pool.md)")
    ap.add_argument("--precompile", action="store_true",
                    help="compile every batch size of every scenario first, in parallel processes (pool.precompile)")
    ap.add_argument("--compile-processes", type=int, default=None, metavar="N",
                    help="with --precompile: at most N compiling processes (default: one per compile, up to the "
                         "cores; each holds its own GPU memory while XLA autotunes, and 8-12 ran an H100 out of it)")
    ap.add_argument("--slots", type=int, default=pool.SLOTS, help="plans searched at once (vfi_jax.pool)")
    ap.add_argument("--batches", type=batch_sizes, default="8,1024,2", metavar="MIN,MAX,RATIO",
                    help="the pool's batch sizes (vfi-jax plan --batches)")
    a = ap.parse_args()
    if a.precompile and a.compile_processes != 1:
        # before anything touches the GPU: a parent that preallocates 75 % of it leaves the compiling children
        # too little (H200, batches up to 16,384: out of memory in XLA's autotuner, 2026-12-25)
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    names = a.scenarios or builtin_scenarios()
    if a.batch_size is not None:
        a.batches = batch_sizes(f"{a.batch_size},{a.batch_size},2")
    overrides = {key: value for key, value in (("timeout_s", a.timeout), ("batch_size", a.batch_size),
                                               ("max_posture_calls", a.max_calls), ("deepening", a.deepening),
                                               ("target", a.target), ("balance_weight", a.balance_weight))
                 if value is not None}
    scenarios = [load_scenario(n, planner=a.planner) for n in names]
    if a.qp_backend is not None:
        scenarios = [with_params(sc, qp_backend=a.qp_backend) for sc in scenarios]
    todo = jobs(scenarios, a.seeds, a.horizons, pad=a.pad, **overrides)
    if a.precompile:
        warm = pool.precompile([j.scenario for j in todo], a.batches, a.compile_processes, mix=a.pad)
        print(f"precompiled {len(a.batches.sizes)} batch sizes in {warm:.0f} s", flush=True)
    writer = RunWriter(a.jsonl, a.plans_dir, a.label) if a.jsonl else None
    rows = []
    print(f"{'scenario':18s} {'k':>2s} {'seed':>4s} {'status':13s} {'steps':>5s} {'changes':>7s} "
          f"{'plan s':>7s} {'compile s':>9s} {'calls':>6s} {'QPs':>8s}")
    for _, p in pool.pooled(todo, slots=a.slots, sizes=a.batches, mix=a.pad):  # each plan as it ends
        row = writer.write(p) if writer else record(p, a.label)
        if not writer and a.plans_dir and isinstance(p, Plan):
            save_plan(p, Path(a.plans_dir) / plan_name(p.meta))
        rows.append(row)
        if row["status"] == "ERROR":
            print(f"{row['scenario']:18s} {row['horizon']:2d} {row['seed']:4d} ERROR  {row['error']}", flush=True)
            continue
        print(f"{row['scenario']:18s} {row['horizon']:2d} {row['seed']:4d} {row['status']:13s} {row['n_steps']:5d} "
              f"{row['n_stance_changes']:7d} {row['planning_time_s'] - row['compile_time_s']:7.1f} "
              f"{row['compile_time_s']:9.1f} {row['n_posture_calls']:6d} {row['n_qp_solves']:8d}", flush=True)
    machine, versions = vm.device(), vm.versions()
    result = {
        "machine": machine, "versions": versions,
        "dtype": "float64", "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "rows": rows, "summary": _summary(rows),
    }
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {a.out}")
    for s in result["summary"]:
        print(f"{s['scenario']:18s} k={s['horizon']}: {s['reached_goal']}/{s['plans']} reached goal, "
              f"stance changes {s['stance_changes_mean']}, plan time {s['planning_time_s_mean']} s")


if __name__ == "__main__":
    main()
