"""Static joint torques (issue 37): how hard Corin's actuators must work to hold a
configuration still on its contacts — one LP per configuration, in JAX.

At rest, with contact forces f_i at the contact points p_i, the joint torques are
(virtual work) τ = g(q) − Σ_i J_iᵀ f_i, where

- g_j = M g ∂z_C/∂θ_j is joint j's gravity load (M the robot's mass, z_C the height of its
  CoM: the CoM Jacobian's row z);
- J_iᵀ f_i has the entry (z_j × (p_i − o_j)) · f_i for each joint j of contact i's leg (o_j,
  z_j: the joint's origin and axis, ``Kinematics.joints``) and none for the others;

and the floating base asks Σ f_i = M g ẑ and Σ (p_i − p_C) × f_i = 0. Over forces in the
inscribed friction pyramids of ``vfi_jax.support`` (the same generators), each normal force at
most ``cap`` · M g, the LP

    minimise t  over λ ≥ 0, t   s.t.  the base equilibrium,  |τ_j| ≤ t · τ_limit,

gives the **torque ratio** t*: the least worst |τ_j| / τ_limit over the force distributions
that hold the robot, ≤ 1 where the actuators can hold q (+∞ where no distribution holds it).
``vfi_jax.sim.validate.static_torque_ratio`` computes the same with MuJoCo's kinematics and
SciPy's HiGHS, an oracle that shares no code with this one (tests/test_torques.py).

The posture generator keeps every accepted step's ratio within ``PostureParams.torque_ratio``
(a validity check, off at ∞: ``vfi_jax.posture.rows.is_valid``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from vfi_jax import dq
from vfi_jax.qp import Status, solve_qp
from vfi_jax.robot import Kinematics, Robot
from vfi_jax.support import generators

GRAVITY = 9.81  # m/s², as the MuJoCo scenes (vfi_jax.sim.scene)
_LP_ITER = 60


def joint_levers(kin: Kinematics, points) -> jax.Array:
    """(n_legs, 3, 3): z_j × (p_i − o_j) for the three joints j of each leg i, with p_i the
    contact point of leg i (``points`` (n_legs, 3), m) — the torque about joint j (N m) of a
    unit force at p_i is its dot product with the force."""
    poses = kin.joints  # (n_legs, 3, 8): coxa, femur, tibia frames, z = the joint axis
    r = dq.rotation(poses)
    axis = dq.rotate(r, jnp.broadcast_to(jnp.array([0.0, 0.0, 1.0], poses.dtype), r.shape[:-1] + (3,)))
    return jnp.cross(axis, points[:, None, :] - dq.translation(poses))


def torque_ratio(robot: Robot, kin: Kinematics, jac: Kinematics, points, normals, holding, friction,
                 n_generators: int = 8, cap: float = 1.0, tol: float = 1e-9):
    """The torque ratio t* of the module docstring at one configuration.

    Args:
        robot: the robot (its masses and ``torque_limit``, N m).
        kin, jac: ``kinematics_and_jacobians`` at the configuration q (25,).
        points: (n_legs, 3) contact points (m); normals (n_legs, 3) unit surface normals.
        holding: (n_legs,) bool, the contacts that may carry load.
        friction: (n_legs,) μ of each contact's surface.
        n_generators: edges of each inscribed friction pyramid; cap: the largest normal
            force of a contact, in weights (``SupportParams.max_normal_force``).
    Returns (ratio (), τ (n_joints,) N m of the optimal distribution, usable () bool): ratio
    is +∞ where the LP found no distribution (infeasible or unsolved). Pure, vmappable.
    """
    N, K = points.shape[0], n_generators
    weight = jnp.sum(robot.body_mass) * GRAVITY
    u = generators(normals, friction, K)  # (N, K, 3), unit normal component
    lam_force = u.reshape(N * K, 3).T  # (3, NK): Σ f / (M g) per unit λ
    lam_moment = jnp.cross((points - kin.com)[:, None, :], u).reshape(N * K, 3).T
    A = jnp.concatenate([lam_force, lam_moment], 0)
    A = jnp.concatenate([A, jnp.zeros((6, 1), A.dtype)], 1)  # t enters no equality
    b = jnp.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], A.dtype)
    levers = joint_levers(kin, points)  # (N, 3, 3)
    per_leg = jnp.einsum("ijc,ikc->ijk", levers, u)  # (N, 3, K): joint torque / (M g) per unit λ
    G = jnp.einsum("ijk,il->ijlk", per_leg, jnp.eye(N, dtype=A.dtype)).reshape(3 * N, N * K)
    g_hat = jac.com[2, 7:]  # (3N,): g_j / (M g)
    limit = jnp.full((3 * N, 1), robot.torque_limit / weight, A.dtype)
    foot_rows = jnp.concatenate([jnp.repeat(jnp.eye(N, dtype=A.dtype), K, axis=1), jnp.zeros((N, 1), A.dtype)], 1)
    C = jnp.concatenate([jnp.concatenate([-G, -limit], 1), jnp.concatenate([G, -limit], 1), foot_rows], 0)
    inf = jnp.full(2 * 3 * N + N, jnp.inf, A.dtype)
    hi = jnp.concatenate([-g_hat, g_hat, jnp.full(N, cap, A.dtype)])
    n = N * K + 1
    ub = jnp.concatenate([jnp.repeat(jnp.where(holding, jnp.inf, 0.0), K), jnp.full(1, jnp.inf)]).astype(A.dtype)
    cost = jnp.zeros(n, A.dtype).at[-1].set(1.0)
    res = solve_qp(jnp.zeros((n, n), A.dtype), cost, A, b, C, -inf, hi, jnp.zeros(n, A.dtype), ub, tol=tol,
                   max_iter=_LP_ITER, refine=False, structure="dense")
    ok = res.status == Status.SOLVED
    tau = weight * (g_hat - G @ res.x[:-1])
    return jnp.where(ok, res.x[-1], jnp.inf), tau, ok
