"""``vfi-jax validate``: the kinematic checks (``vfi_jax.sim.validate``) and the physics
replay (``vfi_jax.sim.replay``) of a saved plan, as a JSON report, a per-step table and a
one-line verdict."""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from vfi_jax.config.scenario import load_scenario
from vfi_jax.plan import load_plan
from vfi_jax.search import Move
from vfi_jax.sim.replay import replay_checks
from vfi_jax.sim.scene import load_sim_config, scene_to_mjcf
from vfi_jax.sim.validate import kinematic_checks


def plan_scenario(plan):
    """The scenario a plan was made on: its recorded source file if it still exists, else
    the built-in scenario of its name; planned with its recorded planner file likewise, else
    the built-in preset of its name."""
    src, pre = plan.meta.get("scenario_source"), plan.meta.get("preset_source")
    return load_scenario(src if src and Path(src).is_file() else plan.meta["scenario"],
                         planner=pre if pre and Path(pre).is_file() else plan.meta.get("preset"))


# the per-step columns of ``step_table`` (check name, heading, scale to the unit shown)
STEP_COLUMNS = (("penetration", "pen. mm", 1e3), ("self_collision", "self mm", 1e3), ("torques", "torque", 1.0),
                ("balance", "bal. mm", 1e3), ("contact_drift", "drift mm", 1e3), ("contact_slip", "slip mm", 1e3),
                ("torso_position", "torso cm", 1e2), ("torso_orientation", "torso rad", 1.0))


def step_rows(plan, checks) -> list[dict]:
    """Per step of ``plan``: its foot of interest and move, the worst value of every per-step
    check in that step (``Check.per_step``; None: not evaluated there) and the checks it fails."""
    legs = plan.meta["leg_names"]
    stepped = [c for c in checks if c.per_step]
    return [{"step": k, "foot": legs[int(plan.foot_of_interest[k])], "move": Move(int(plan.move[k])).name,
             "values": {c.name: c.per_step[k] for c in stepped},
             "failed": [c.name for c in stepped if c.fails(c.per_step[k])]} for k in range(len(plan.witness_q))]


def step_table(report: dict) -> str:
    """The report's ``steps`` as a text table (penetration beyond its allowance, self-collision
    depth, torque ratio, balance margin, drift, and the replay's slip and torso errors)."""
    shown = [col for col in STEP_COLUMNS if report["steps"] and col[0] in report["steps"][0]["values"]]
    head = f"{'step':>4} {'foot':>4} {'move':>8} " + " ".join(f"{h:>9}" for _, h, _ in shown) + "  failed"
    lines = [head]
    for row in report["steps"]:
        cells = [row["values"][name] for name, _, _ in shown]
        text = " ".join(f"{'-':>9}" if v is None else f"{v * scale:9.3g}" for v, (_, _, scale) in zip(cells, shown))
        lines.append(f"{row['step']:4d} {row['foot']:>4} {row['move'].lower():>8} {text}  {', '.join(row['failed'])}")
    return "\n".join(lines)


def validate_plan(plan, scenario=None, sim=None, physics=True, name=None) -> dict:
    """Check ``plan`` (a Plan or a path); returns the report dict: ``verdict``
    ("PASS"/"FAIL"), ``checks`` (each check's name, passed, worst, tolerance, unit,
    where, detail; kinematic first, then the replay's), ``summary`` (the one-line
    verdict, naming the plan as ``name``, its path, or its scenario and seed, and its first
    failing step), ``steps`` (:func:`step_rows`: each step's worst values and failed checks), the
    scenario, settings and MuJoCo version."""
    source = None
    if not hasattr(plan, "meta"):
        source = str(plan)
        plan = load_plan(plan)
    scenario = scenario if scenario is not None else plan_scenario(plan)
    sim = sim or load_sim_config()
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(scenario, sim))
    t0 = time.perf_counter()
    checks = kinematic_checks(plan, model, scenario, sim)
    t1 = time.perf_counter()
    if physics:
        checks += replay_checks(plan, model, scenario, sim)[0]
    t2 = time.perf_counter()
    failed = [c for c in checks if not c.passed]
    steps = step_rows(plan, checks)
    first = next((r for r in steps if r["failed"]), None)
    shown = ("sample", "step", "stance", "foot", "geom", "joint", "stopped_at")
    where = lambda c: ", ".join(f"{k} {v}" for k, v in c.where.items() if k in shown)
    name = name or source or f"{plan.meta['scenario']} seed {plan.meta['seed']}"
    if failed:
        summary = f"FAIL {name}: " + "; ".join(
            f"{c.name}: {c.where['cause']} ({where(c)})" if c.where.get("cause", "speed") != "speed"
            else f"{c.name} {c.worst:.4g} {c.unit} > {c.tolerance:.4g} ({where(c)})" for c in failed)
        if first is not None:
            summary += f"; first failing step {first['step']} ({first['foot']}: {', '.join(first['failed'])})"
    else:
        summary = f"PASS {name}: {len(checks)} checks" + ("" if physics else " (kinematic only)")
    return {
        "verdict": "FAIL" if failed else "PASS", "summary": summary, "plan": name if source is None else source,
        "scenario": plan.meta["scenario"], "seed": plan.meta.get("seed"), "dtype": plan.meta.get("dtype"),
        "physics": physics,
        "checks": [c.as_dict() for c in checks], "steps": steps, "settings": sim.__dict__,
        "time_s": {"kinematic": t1 - t0, "replay": t2 - t1}, "mujoco": mujoco.__version__,
    }


def write_report(report: dict, path) -> Path:
    """Write the report as JSON, all or nothing (a temporary file moved into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".validation-", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(report, f, indent=2, default=lambda o: o.item() if isinstance(o, np.generic) else str(o))
            f.write("\n")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path
