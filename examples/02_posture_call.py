"""One posture-generator call: foot L1 onto a wall, on the built-in wall scene.

The wall scene (``vfi_jax.scenes``) puts Corin at its home posture on a floor patch beside a
vertical wall (face at y = 0.36 m); L1's guide path runs onto a patch on the wall. One call of
the posture generator runs its stages — lift, shift the torso, transition, placement; a stage
whose goal already holds takes no step — each step a small QP with vector-field inequalities
(paper §4; docs/posture.md). It returns a status, the witness posture, the new stance and the
trajectory. ``vfi_jax.expand`` runs many such calls at once (a vmap of this function; an RHCP
layer is one batch). About 2 minutes on 2 CPU cores, almost all of it compiling the call once.

    python examples/02_posture_call.py
"""

import time

import jax
import numpy as np

import vfi_jax
from vfi_jax import posture as pm
from vfi_jax import scenes


def main():
    # problem (robot, environment, guide, params), q0 (25,), stance
    problem, q0, stance = scenes.wall_scene(vfi_jax.load_robot())
    foot = 0  # L1, index into problem.robot.leg_names
    generate = jax.jit(vfi_jax.generate_posture)
    t = time.perf_counter()
    res = jax.block_until_ready(generate(problem, q0, stance, foot, scenes.WALL))
    print(f"compile + call: {time.perf_counter() - t:.1f} s")

    status = pm.PostureStatus(int(res.status))
    print(f"{problem.robot.leg_names[foot]} onto the wall: {status.name}, "
          f"{int(res.qp_solves)} QP solves, {int(res.backoffs)} τ back-offs")
    print("accepted steps per stage (lift, shift, transition, place):", np.asarray(res.stage_steps))
    print("new foothold (m):", np.asarray(res.stance.feet[foot]).round(3),
          " surface normal:", np.asarray(res.stance.normals[foot]).round(3))
    print("torso moved (m):", np.asarray(res.q[4:7] - q0[4:7]).round(3))
    n = int(res.length)
    print(f"trajectory: {n} samples of q (25,), the witness posture last; final U_F {float(res.potential):.2e} m²")

    t = time.perf_counter()  # the compiled call again, e.g. from another start or stance
    jax.block_until_ready(generate(problem, q0, stance, foot, scenes.WALL))
    print(f"second call: {time.perf_counter() - t:.2f} s")


if __name__ == "__main__":
    main()
