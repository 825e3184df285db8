"""The effect of each difference between the ``paper`` planner preset and ``default``, measured:
every variant planned on the same scenarios and start draws in one pool; prints a table,
writes JSON (and, with ``--jsonl``, one line per plan).

    python scripts/preset_effects.py --scenarios flat_ground stepping_stones --seeds 0 1 2 \\
        --max-calls 600 --out benchmarks/preset_effects_cpu.json

Variants: ``default``; for each key that ``configs/planner/paper.yaml`` sets, ``default`` with
that one key at the paper's value (written as a one-key preset over ``default``, so it
overrides the scenario's own value as the paper preset does), named ``<section>.<key>``; and
``paper`` itself; and any ``--extra NAME=PLANNER`` (a planner file or built-in name, e.g.
an earlier model to measure against). Each variant runs at its own horizon (``default``'s 1, ``search.horizon``'s
and ``paper``'s 2) unless ``--horizon`` sets one for all (then the ``search.horizon`` variant is
left out). A variant that leaves a scenario as default plans it (the scenario sets that value
already) is not planned again. A plan's budget is ``--max-calls`` posture calls (load-independent) and ``--timeout``.

Columns per variant and scenario: plans that reached the goal, mean stance changes of
those, mean posture calls and mean share of the pool's time (s, compile excluded) of all,
statuses. ``--table FILE.json`` prints the table of an earlier run's JSON and plans nothing.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from vfi_jax import machine as vm
from vfi_jax import pool
from vfi_jax.api import jobs
from vfi_jax.config import packaged
from vfi_jax.runs import RunWriter, record


def variants(tmp: Path, horizon: int | None) -> dict[str, str]:
    """Variant name → planner file: ``default``, one file per key of paper.yaml, ``paper``."""
    paper = yaml.safe_load(packaged("planner", "paper.yaml").read_text())
    out = {"default": "default"}
    for section in ("posture", "search"):
        for key, value in (paper.get(section) or {}).items():
            if section == "search" and key == "horizon" and horizon is not None:
                continue
            path = tmp / f"{section}.{key}.yaml"
            path.write_text(yaml.safe_dump({"base": "default", "preset": True, section: {key: value}}))
            out[f"{section}.{key}"] = str(path)
    out["paper"] = "paper"
    return out


def summary(rows: list[dict]) -> list[dict]:
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["variant"], r["scenario"]), []).append(r)
    table = []
    for (variant, name), rs in groups.items():
        ok = [r for r in rs if r.get("reached_goal")]
        ran = [r for r in rs if r["status"] != "ERROR"]
        table.append({
            "variant": variant, "scenario": name, "horizon": rs[0]["horizon"], "plans": len(rs),
            "reached_goal": len(ok),
            "stance_changes_mean": float(np.mean([r["n_stance_changes"] for r in ok])) if ok else None,
            "posture_calls_mean": float(np.mean([r["n_posture_calls"] for r in ran])) if ran else None,
            # a pooled plan's cost is its share of the pool's time (its own planning_time_s is latency)
            "pool_share_s_mean": float(np.mean([r["pool_share_s"] for r in ran])) if ran else None,
            "statuses": sorted({r["status"] for r in rs}),
        })
    return table


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["flat_ground", "stepping_stones"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--horizon", type=int, default=None, help="one horizon for every variant (default: each its own)")
    ap.add_argument("--max-calls", type=int, default=600, help="per-plan posture-call budget")
    ap.add_argument("--timeout", type=float, default=1e9, help="per-plan wall-clock limit (s)")
    ap.add_argument("--only", nargs="+", default=None, help="these variants only (names as in the table)")
    ap.add_argument("--batch", type=int, default=16, help="one batch size (one compile per variant and scenario)")
    ap.add_argument("--extra", nargs="+", default=[], metavar="NAME=PLANNER",
                    help="more variants: a name and a planner file (or built-in name)")
    ap.add_argument("--jsonl", default=None, help="append one line per plan, as it ends")
    ap.add_argument("--plans-dir", default=None, help="with --jsonl: save every plan under DIR/<variant>/")
    ap.add_argument("--out", default="benchmarks/preset_effects.json")
    ap.add_argument("--table", default=None, metavar="JSON", help="print the table of this earlier run and stop")
    a = ap.parse_args()
    if a.table:
        print_table(summary(json.loads(Path(a.table).read_text())["rows"]))
        return
    budgets = {"max_posture_calls": a.max_calls, "timeout_s": a.timeout}
    with tempfile.TemporaryDirectory() as tmp:
        extra = dict(e.split("=", 1) for e in a.extra)
        chosen = {k: v for k, v in {**variants(Path(tmp), a.horizon), **extra}.items()
                  if a.only is None or k in a.only or k in extra}
        todo, names, same = [], [], []
        base = {j.scenario.name: j.scenario for j in jobs(a.scenarios, [0], a.horizon, **budgets)}
        for name, planner in chosen.items():
            for j in jobs(a.scenarios, a.seeds, a.horizon, planner=planner, **budgets):
                ref = base[j.scenario.name]
                if name != "default" and (j.scenario.params, j.scenario.search) == (ref.params, ref.search):
                    same.append(f"{name} on {j.scenario.name}")  # the scenario already plans with that value
                    continue
                todo.append(j)
                names.append(name)
        for s_ in sorted(set(same)):
            print(f"same as default, not planned: {s_}")
        writers = {name: RunWriter(a.jsonl, a.plans_dir, name if a.plans_dir else "") for name in chosen} \
            if a.jsonl else {}
        rows = []
        print(f"{len(todo)} plans: {len(chosen)} variants x {len(a.scenarios)} scenarios x {len(a.seeds)} seeds",
              flush=True)
        for i, p in pool.pooled(todo, sizes=pool.Buckets(a.batch, a.batch, 2)):
            row = {"variant": names[i], **(writers[names[i]].write(p) if writers else record(p))}
            rows.append(row)
            print(f"{row['variant']:28s} {row['scenario']:16s} h{row['horizon']} s{row['seed']} {row['status']:13s} "
                  f"changes {row.get('n_stance_changes', '-')} calls {row.get('n_posture_calls', '-')}", flush=True)
    table = summary(rows)
    result = {"machine": vm.device(), "versions": vm.versions(), "dtype": "float64",
              "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "args": vars(a), "same_as_default": sorted(set(same)),
              "rows": rows, "summary": table}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(result, indent=2) + "\n")
    print_table(table)
    print(f"\nwrote {a.out}")


def print_table(table: list[dict]) -> None:
    print("\n| variant | scenario | horizon | reached goal | stance changes | posture calls | share s | statuses |")
    print("|---|---|---|---|---|---|---|---|")
    fmt = lambda x: "-" if x is None else f"{x:.1f}"  # noqa: E731
    for s in table:
        print(f"| {s['variant']} | {s['scenario']} | {s['horizon']} | {s['reached_goal']}/{s['plans']} | "
              f"{fmt(s['stance_changes_mean'])} | {fmt(s['posture_calls_mean'])} | {fmt(s['pool_share_s_mean'])} | "
              f"{', '.join(s['statuses'])} |")


if __name__ == "__main__":
    main()
