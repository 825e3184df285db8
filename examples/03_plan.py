"""Plan a scenario end to end: flat_ground, save the plan, load it back.

Loads the built-in scenario ``flat_ground`` (configs/scenarios/flat_ground.yaml: a 0.3 m walk on
flat ground), plans it with the receding-horizon contact planner (RHCP, horizon 1) from the
start drawn with seed 0, prints each executed step, and writes ``plan.npz`` + ``plan.json``
(docs/plan_format.md) to OUT (default ``out/examples/flat_ground``), which
``examples/04_validate.py`` checks in MuJoCo. A scenario name, a YAML path or a loaded
``Scenario`` can be planned. About 2–3 minutes on 2 CPU cores, most of it compiling the batched
posture generator once (a second plan in the same process skips that).

    python examples/03_plan.py [OUT]
"""

import sys

import numpy as np

import vfi_jax


def main(out="out/examples/flat_ground"):
    print("built-in scenarios:", ", ".join(vfi_jax.builtin_scenarios()))
    sc = vfi_jax.load_scenario("flat_ground")  # validated once; a ConfigError names file and key
    print(f"{sc.name}: {sc.description.split('. ')[0]}.")

    def progress(info):  # called after every executed step
        print(f"  step {info['step']}: {info['move']}, potential {info['potential']:.3f} m, "
              f"{info['posture_calls']} posture calls, {info['elapsed_s']:.0f} s")

    plan = vfi_jax.plan(sc, seed=0, horizon=1, progress=progress)
    m = plan.meta
    print(f"{plan.status.name}: {m['n_steps']} steps ({m['n_stance_changes']} stance changes), "
          f"{m['n_posture_calls']} posture calls, {m['planning_time_s'] - m['compile_time_s']:.1f} s planning "
          f"+ {m['compile_time_s']:.1f} s compiling")
    print(f"trajectory q {plan.q.shape}, witness postures {plan.witness_q.shape}, stances {plan.stance_points.shape}")

    path = vfi_jax.save_plan(plan, out)
    again = vfi_jax.load_plan(path)
    assert again.status == plan.status and np.array_equal(again.q, plan.q)
    print(f"saved to {path}/plan.npz and plan.json, and read back")


if __name__ == "__main__":
    main(*sys.argv[1:2])
