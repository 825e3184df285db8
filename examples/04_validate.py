"""Validate a saved plan in MuJoCo: kinematic checks and a physics replay.

Checks the plan that ``examples/03_plan.py`` wrote (or any plan folder) with an engine the
planner does not share code with: feet on their patches and within R_sphere of their stance
points, penetration, joint limits, the CoM in the support region (a SciPy LP), then a physics
replay under the force controller (torso error, slip, divergence), with the settings of
configs/sim/default.yaml (docs/validation.md). Prints every check and writes the JSON report
beside the plan, as ``vfi-jax validate PLAN`` does. Under a minute on 2 CPU cores for
flat_ground seed 0.

    python examples/04_validate.py [PLAN]
"""

import sys
from pathlib import Path

import vfi_jax
from vfi_jax.sim.report import validate_plan, write_report


def main(path="out/examples/flat_ground"):
    plan = vfi_jax.load_plan(path)
    report = validate_plan(plan, physics=True, name=str(path))  # the scenario is read from plan.json
    for c in report["checks"]:
        print(f"{c['name']:<20} {'pass' if c['passed'] else 'FAIL'}  worst {c['worst']:.3g} {c['unit']}"
              f"  (tolerance {c['tolerance']:.3g})")
    print(report["summary"])
    print(f"kinematic checks {report['time_s']['kinematic']:.1f} s, replay {report['time_s']['replay']:.1f} s")
    print("report:", write_report(report, Path(path) / "validation.json"))


if __name__ == "__main__":
    main(*sys.argv[1:2])
