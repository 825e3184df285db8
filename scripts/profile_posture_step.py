"""Where one attempt of the posture generator spends its time: the parts of
``vfi_jax.posture.generator._step``, each jitted and vmapped over B lanes, timed alone.

The lanes are the first attempts of the wall scene's calls (``scenes.WALL_SCENE_PAIRS``: floor
steps, a wall step and an out-of-reach patch), at stage LIFT and, for the placement rows,
at PLACE. Parts, in the order ``_step`` runs them:

- ``kinematics``: ``kinematics_and_jacobians`` at q (run twice a step: at the start state
  of the loop it is carried, at the result of the drift QP it is new);
- ``rows+task``: the stage's VFI rows (8)–(17) and its task Ψ (``stage_rows``, ``task``);
- ``qp (6)``: the posture QP's solve alone, its rows and task given;
- ``drift (19)``: the contact-drift QP and its integration (kinematics included);
- ``is_valid``: the non-inflated constraints at the result (every collision row);
- ``step``: the whole attempt, for the sum's check.

    python scripts/profile_posture_step.py                        # CPU, B = 64 256
    python scripts/profile_posture_step.py --sizes 1024 8192 --qp-backend cuda --out benchmarks/posture_step_gpu.json

Prints a table and writes JSON with machine, versions and dtype.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import typing

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import constraints as C
from vfi_jax import machine as vm
from vfi_jax import qp, scenes
from vfi_jax.config.robot import load_robot
from vfi_jax.posture import generator as gen
from vfi_jax.posture.call import prepare
from vfi_jax.posture.rows import configuration_limits, is_valid, stage_rows
from vfi_jax.posture.stages import task
from vfi_jax.posture.types import LIFT, PLACE
from vfi_jax.robot import integrate_configuration, kinematics_and_jacobians

PAIRS = scenes.WALL_SCENE_PAIRS


def lanes(problem, q0, stance, B, stage):
    """B initial loop states (one per pair, cycled) at ``stage``, and their calls."""
    idx = np.arange(B) % len(PAIRS)
    feet = jnp.array([PAIRS[i][0] for i in idx])
    surfaces = jnp.array([PAIRS[i][1] for i in idx])

    def one(foot, surface):
        call = prepare(problem, stance, foot, surface)
        s = gen.initial_state(problem, call, q0)
        return call, dataclasses.replace(s, stage=jnp.asarray(stage))

    return jax.jit(jax.vmap(one))(feet, surfaces)


def parts(problem):
    """name → f(call, s, inputs) of one lane, each a part of ``_step`` at the state's stage
    (``inputs``: QP (6)'s, from :func:`qp_inputs`)."""
    p, robot = problem.params, problem.robot
    backend = dict(backend=p.qp_backend, linalg=p.qp_linalg, compact=p.qp_compact, restart=p.qp_restart)

    def rows_task(call, s):
        rows, _, _, inside = stage_rows(problem, call, s.q, s.kin, s.jac, s.stage)
        return rows, task(problem, call, s.q, s.kin, s.jac, s.stage, inside, p.tau_eta / s.tau)

    def qp6(call, s, inputs):
        J, e, W, w, s_max, lo, hi, a_eq, b_eq = inputs
        return qp.solve_posture_qp(J, e, p.lam, p.alpha, W, w, s_max, lo, hi, a_eq, b_eq, x0=s.warm, **backend).qd

    def drift(call, s, inputs):
        return gen._drift(problem, call, s.q, s.stage, p.tau_eta / s.tau, s.tau)

    def valid(call, s, inputs):
        return is_valid(problem, call, s.q, s.kin, s.jac, s.stage, True)

    def step(call, s, inputs):
        return gen._step(problem, call, s)

    return {
        "kinematics": lambda call, s, inputs: kinematics_and_jacobians(robot, s.q),
        "rows+task": lambda call, s, inputs: rows_task(call, s),
        "qp (6)": qp6,
        "drift (19)": drift,
        "is_valid": valid,
        "integrate": lambda call, s, inputs: integrate_configuration(s.q, s.warm[: s.q.shape[0]], s.tau),
        "step": step,
    }


def qp_inputs(problem):
    """f(call, s) → QP (6)'s inputs at the state, so that the QP's part times the solve alone."""
    p, robot = problem.params, problem.robot

    def inputs(call, s):
        rows, _, _, inside = stage_rows(problem, call, s.q, s.kin, s.jac, s.stage)
        J, e, _ = task(problem, call, s.q, s.kin, s.jac, s.stage, inside, p.tau_eta / s.tau)
        lo, hi = C.velocity_bounds(s.q, *configuration_limits(robot), p.eta_d, p.b_d)
        return (J, e, rows.W, rows.w, rows.s_max, lo, hi, *C.unit_quaternion(s.q))

    return inputs


def timed(fn, args, repeats):
    out = fn(*args)
    jax.block_until_ready(out)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--qp-backend", choices=typing.get_args(qp.Backend), default=None)
    ap.add_argument("--out", default="benchmarks/posture_step_cpu.json")
    a = ap.parse_args()
    problem, q0, stance = scenes.wall_scene(load_robot())
    if a.qp_backend is not None:
        problem = dataclasses.replace(problem, params=dataclasses.replace(problem.params, qp_backend=a.qp_backend))
    rows = []
    print(f"{'B':>6} {'stage':>6} " + " ".join(f"{n:>11}" for n in parts(problem)) + "   (ms a batch)")
    for B in a.sizes:
        for stage, name in ((LIFT, "lift"), (PLACE, "place")):
            call, state = lanes(problem, q0, stance, B, stage)
            args = (call, state, jax.jit(jax.vmap(qp_inputs(problem)))(call, state))
            ms = {n: 1e3 * timed(jax.jit(jax.vmap(f)), args, a.repeats) for n, f in parts(problem).items()}
            rows.append({"B": B, "stage": name, "ms": ms,
                         "share_of_step": {n: v / ms["step"] for n, v in ms.items() if n != "step"}})
            print(f"{B:>6} {name:>6} " + " ".join(f"{v:>11.2f}" for v in ms.values()), flush=True)
            result = {"machine": vm.device(), "versions": vm.versions(), "dtype": str(q0.dtype),
                      "qp_backend": problem.params.qp_backend, "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
                      "rows": rows}
            with open(a.out, "w") as f:  # after every row: a run cut short keeps what it measured
                json.dump(result, f, indent=2)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
