"""Kinematics: load Corin, forward kinematics, a distance and its Jacobian.

Loads the robot YAML (configs/robots/corin.yaml, schema-validated), puts Corin in its home
posture, computes forward kinematics (torso, feet, CoM), and the VFI distance of foot L1 to
the floor with its Jacobian w.r.t. q ∈ R²⁵ (docs/robot.md, docs/conventions.md). The Jacobian
is checked against central finite differences. Under a minute on 2 CPU cores, most of it
compiling.

    python examples/01_kinematics.py
"""

import jax.numpy as jnp
import numpy as np

import vfi_jax  # turns on float64; one JAX CPU device per core
from vfi_jax import dq, geometry
from vfi_jax.robot import kinematics_and_jacobians


def main():
    robot = vfi_jax.load_robot()  # the packaged Corin YAML; any robot YAML path works
    q = vfi_jax.home_configuration(robot)  # (25,): [qw qx qy qz, x y z (m), 18 joint angles (rad)]
    kin = vfi_jax.forward_kinematics(robot, q)  # every field (*batch, ...), world frame, m
    print("legs:", robot.leg_names, " torso height (m):", round(float(q[6]), 4))
    print("feet (6, 3) m:\n", np.asarray(kin.feet).round(3))
    print("CoM (3,) m:", np.asarray(kin.com).round(4) + 0.0)

    # The signed distance of foot L1's centre to the floor z = 0 (positive above it) and its
    # Jacobian: ḋ = J q̇. Feet Jacobians are (6, 3, 25); quaternion columns are ambient partials.
    kin, jac = kinematics_and_jacobians(robot, q)
    floor = dq.plane(jnp.array([0.0, 0.0, 1.0]), jnp.zeros(3))  # (8,): normal + ε offset
    d, J = geometry.point_plane(kin.feet[0], jac.feet[0], floor)  # () m, (25,)
    print(f"L1 above the floor: {float(d) * 1e3:.2f} mm (the foot radius); ∂d/∂z_torso = {float(J[6]):.3f}")

    # Central differences over the torso position and the joints (columns 4–24) in one batched call.
    h, cols = 1e-6, np.arange(4, 25)
    step = h * np.eye(25)[cols]  # (21, 25)
    z_plus = vfi_jax.forward_kinematics(robot, q + step).feet[:, 0, 2]  # (21,): the floor's normal is +z
    z_minus = vfi_jax.forward_kinematics(robot, q - step).feet[:, 0, 2]
    fd = (z_plus - z_minus) / (2 * h)
    print(f"max |J - finite difference| over columns 4–24: {float(jnp.max(jnp.abs(J[cols] - fd))):.1e}")


if __name__ == "__main__":
    main()
