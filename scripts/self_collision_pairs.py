"""The capsule pairs the self-collision rows (9) keep apart, from a sweep of the joint
ranges (as MoveIt's setup assistant builds its allowed-collision matrix): every pair of
``robot.candidate_self_collision_pairs`` whose clearance comes below ``--within`` metres in
any of ``--samples`` configurations drawn uniformly within the joint limits (the torso
fixed: a pair's clearance depends on its legs' joints only). Prints the pairs as the robot
YAML's ``self_collision.pairs`` and a table of each kept pair's least clearance and the
share of samples below ``--within``.

    python scripts/self_collision_pairs.py                     # Corin, 200,000 samples, 1 cm
    python scripts/self_collision_pairs.py --robot my_robot.yaml --within 0.02
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import robot as rb
from vfi_jax.config.robot import DEFAULT_ROBOT, load_robot
from vfi_jax.constraints import capsule_clearances


def least_clearances(robot, pairs, samples: int, seed: int = 0, chunk: int = 10_000):
    """Per pair of ``pairs``: the least clearance (m) over ``samples`` uniform joint
    configurations, and the fraction of them below each threshold of (0, 0.01, 0.02) m."""
    lo, hi = np.asarray(robot.joint_lower), np.asarray(robot.joint_upper)
    rng = np.random.default_rng(seed)
    radius = rb.capsule_radius(robot)
    half = 0.5 * robot.torso_box
    r0, p0 = jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.zeros(3)

    @jax.jit
    def clear(theta):
        def one(t):
            kin = rb.forward_kinematics(robot, jnp.concatenate([r0, p0, t]))
            ends = rb.capsules(kin)
            return capsule_clearances(ends, jnp.zeros(ends.shape + (7,)), radius, pairs, r0, p0, half)[0]
        return jax.vmap(one)(theta)

    least = np.full(len(pairs), np.inf)
    below = np.zeros((3, len(pairs)))
    for start in range(0, samples, chunk):
        c = np.asarray(clear(jnp.asarray(rng.uniform(lo, hi, (min(chunk, samples - start), len(lo))))))
        least = np.minimum(least, c.min(axis=0))
        below += np.stack([(c < t).sum(axis=0) for t in (0.0, 0.01, 0.02)])
    return least, below / samples


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default=DEFAULT_ROBOT)
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--within", type=float, default=0.01, help="keep pairs that come this close (m)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    robot = load_robot(args.robot)
    pairs = rb.candidate_self_collision_pairs(robot)
    least, share = least_clearances(robot, pairs, args.samples, args.seed)
    names = rb.capsule_names(robot) + ("torso",)
    kept = [k for k in range(len(pairs)) if least[k] < args.within]
    print(f"# {len(kept)} of {len(pairs)} candidate pairs come within {args.within} m in {args.samples} samples")
    print("| pair | least clearance m | share < 0 | share < 1 cm |")
    print("|---|---|---|---|")
    for k in kept:
        a, b = (names[i] for i in pairs[k])
        print(f"| {a} – {b} | {least[k]:.4f} | {share[0, k]:.4f} | {share[1, k]:.4f} |")
    print("self_collision:\n  pairs:")
    for k in kept:
        a, b = (names[i] for i in pairs[k])
        print(f"    - [{a}, {b}]")


if __name__ == "__main__":
    main()
