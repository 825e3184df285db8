"""A balance controller for the physics replay: torso pose feedback through regulated
contact forces (docs/validation.md, "The force controller").

Every control period the controller reads the simulated state and asks for the wrench
on the robot that returns its torso to the plan (a PD law on the torso's position and
orientation error, plus the weight), distributes that wrench over the holding contacts
(``distribute_wrench``: forces inside their friction pyramids and the servos' torque
limit, each normal force at least ``min_normal`` · weight — on walls always, elsewhere
where that costs no friction — as little friction as possible), and turns the forces into
joint torques τ = g(q) − Σ J_iᵀ f_i. The legs that hold are torque-controlled (the replay
tells their position servos to stay where they are), except those the distribution leaves
(almost) unloaded, whose servos hold their feet (a leg with no force to push is limp);
the other legs track the plan with their servos, gravity compensated. So the contact
forces are the controller's, not whatever the servos' compliance leaves, and a wall
contact stays loaded.

The LP's fixed weights, per unit of force in weights (m g = 1): friction 1, a shortfall
of a floor foot's ``min_normal`` 0.5 (cheaper than friction: near a support edge the
far feet may go light rather than the others push sideways), the load of a foot being
unloaded 10, a missed wrench 100.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.optimize import linprog

from vfi_jax.sim.validate import PYRAMID_EDGES, pyramid_wrenches


def distribute_wrench(points, normals, mu, wrench, min_normal=None, max_normal=None, load_cost=None,
                      min_normal_cost=None, torque_map=None, torque_bounds=None, slack=None):
    """Contact forces (N, 3) with the total wrench ``wrench`` (6,) [force; torque about
    the origin], each a non-negative combination a_i n_i + Σ_e λ_ie g_ie of its contact
    normal and the 16 edges g = n + μ t of its inscribed friction pyramid (the
    validator's cone), that use as little friction as possible: an LP (SciPy HiGHS)
    minimising Σ λ + Σ_i load_cost_i N_i, N_i = a_i + Σ_e λ_ie the normal force of
    contact i. Optional: ``min_normal`` / ``max_normal`` (N,) bounds on N_i,
    ``min_normal_cost`` (N,) (a finite cost c_i makes N_i ≥ min_normal_i soft: each unit
    short costs c_i; default hard), ``load_cost`` (N,) (a positive cost unloads a foot as
    far as the balance allows),
    ``torque_map`` (n, 3N) and ``torque_bounds`` ((n,), (n,)): lo ≤ torque_map @ f.ravel()
    ≤ hi (joint torque limits).

    ``slack`` None: the wrench must be met exactly; returns (forces, 0.0), or (None, inf)
    if no distribution exists. ``slack`` w > 0: the wrench may be missed at a cost of w per
    unit of L1 error; returns (forces, L1 error), or (None, inf) if the bounds alone
    exclude every distribution. Scale the units so the numbers are near 1 (the callers
    use the robot's weight as the unit of force, m as the unit of length)."""
    N, E = len(points), PYRAMID_EDGES
    normals = np.asarray(normals, float)
    W = pyramid_wrenches(points, normals, mu)  # (6, N·E)
    n_f, n_s = N + N * E, 12 if slack is not None else 0
    short_cost = np.broadcast_to(np.asarray(np.inf if min_normal_cost is None else min_normal_cost, float), (N,))
    soft = np.isfinite(short_cost) & (min_normal is not None)
    # x = [a (N), λ (N·E), s+ s− (the wrench error, if slack), σ (N: how far N_i is short of min_normal)]
    nx = n_f + n_s + N
    col = lambda m, at=0: np.c_[np.zeros((len(m), at)), m, np.zeros((len(m), nx - at - m.shape[1]))]  # noqa: E731
    normal_part = np.r_[normals.T, np.cross(points, normals).T]  # (6, N)
    A_eq = col(np.c_[normal_part, W])
    if n_s:
        A_eq += col(np.c_[np.eye(6), -np.eye(6)], n_f)
    load = np.c_[np.eye(N), np.kron(np.eye(N), np.ones(E))]  # (N, n_f): N_i
    cost = np.r_[np.zeros(N), np.ones(N * E), np.full(n_s, float(slack or 0.0)),
                 np.where(soft, short_cost, 0.0)]
    if load_cost is not None:
        cost[:n_f] += np.asarray(load_cost, float) @ load
    rows, rhs = [], []
    if max_normal is not None:
        b = np.broadcast_to(np.asarray(max_normal, float), (N,))
        rows.append(col(load)[np.isfinite(b)]), rhs.append(b[np.isfinite(b)])
    if min_normal is not None:  # −N_i − σ_i ≤ −min_i
        rows.append(-col(load) - col(np.eye(N), n_f + n_s)), rhs.append(-np.broadcast_to(np.asarray(min_normal, float), (N,)))
    if torque_map is not None:
        forces = np.zeros((3 * N, n_f))  # (a, λ) → the stacked forces
        for i in range(N):
            forces[3 * i:3 * i + 3, i] = normals[i]
            forces[3 * i:3 * i + 3, N + i * E:N + (i + 1) * E] = W[:3, i * E:(i + 1) * E]
        rows += [col(torque_map @ forces), col(-torque_map @ forces)]
        rhs += [np.asarray(torque_bounds[1], float), -np.asarray(torque_bounds[0], float)]
    bounds = [(0, None)] * (n_f + n_s) + [(0, None) if sf else (0, 0) for sf in soft]
    r = linprog(cost, A_ub=np.vstack(rows) if rows else None, b_ub=np.concatenate(rhs) if rows else None,
                A_eq=A_eq, b_eq=np.asarray(wrench, float), bounds=bounds, method="highs")
    if r.status != 0:
        return None, np.inf
    lam = r.x[N:n_f].reshape(N, E)
    f = r.x[:N, None] * normals + np.einsum("ie,iej->ij", lam, W[:3].T.reshape(N, E, 3))
    return f, float(np.sum(r.x[n_f:n_f + n_s]))


def _rotation_error(q_target, q):
    """World-frame rotation vector (rad) that turns unit quaternion ``q`` into ``q_target``."""
    qe, neg, v = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_negQuat(neg, q)
    mujoco.mju_mulQuat(qe, q_target, neg)
    mujoco.mju_quat2Vel(v, qe, 1.0)
    return v


def force_to_torque(model, data, sites) -> np.ndarray:
    """(nv − 6, 3N): the joint torques J_iᵀ f_i of forces f_i (N, 3) stacked, at the N
    ``sites`` (MuJoCo's site Jacobians at ``data``'s posture; the free joint's rows left out)."""
    jac = np.zeros((3, model.nv))
    out = np.zeros((model.nv - 6, 3 * len(sites)))
    for a, site in enumerate(sites):
        mujoco.mj_jacSite(model, data, jac, None, site)
        out[:, 3 * a:3 * a + 3] = jac[:, 6:].T
    return out


def balance_torques(model, data, sites, holding, target, normals, mu, settings, cap, torque_limit, unload=-1):
    """Joint torques (nv − 6,) N m, the L1 wrench error (in weights) and each holding
    foot's normal force (len(holding),) in weights, of one control update: the wrench that
    returns the torso to ``target`` distributed over the holding feet
    (``distribute_wrench``), τ = g(q) − Σ J_iᵀ f_i.

    ``sites`` the foot site ids, ``holding`` the indices of the holding feet, ``target``
    (p (3,), r (4,), v (3,)) the planned torso pose and velocity now, ``normals`` (6, 3)
    and ``mu`` (6,) each foot's contact normal and friction, ``cap`` the largest normal
    force of a foot (a fraction of the weight), ``torque_limit`` (N m) the largest joint
    torque the distribution may ask for, ``unload`` a holding foot to carry as little as
    the balance allows (the foot about to lift; -1: none). ``settings``: the ``control``
    section (gains ``kp`` N/m, ``kd`` N s/m, ``kr`` N m/rad, ``kw`` N m s/rad;
    ``min_normal`` a fraction of the weight, hard on surfaces with n_z ≤ ``steep_nz``,
    soft elsewhere, none for the foot being unloaded). Needs ``mj_forward`` (or
    ``mj_step``) to have run on ``data``."""
    torso = model.body("torso").id
    weight = float(np.sum(model.body_mass)) * -model.opt.gravity[2]
    p, r, v = data.qpos[:3], data.qpos[3:7], data.qvel[:3]
    omega = data.xmat[torso].reshape(3, 3) @ data.qvel[3:6]  # free joint: body-frame angular velocity
    force = np.array([0.0, 0.0, weight]) + settings["kp"] * (target[0] - p) + settings["kd"] * (target[2] - v)
    torque = settings["kr"] * _rotation_error(target[1], r) - settings["kw"] * omega
    gravity = data.qfrc_bias[6:].copy()
    if not holding:
        return gravity, np.inf, np.zeros(0)
    jt = force_to_torque(model, data, [sites[h] for h in holding])
    lifting = np.array([h == unload for h in holding])
    steep = normals[holding, 2] <= settings["steep_nz"]  # walls: gravity does not press these feet on
    args = dict(min_normal=np.where(lifting, 0.0, min(settings["min_normal"], cap)),
                min_normal_cost=np.where(steep, np.inf, 0.5), max_normal=cap,
                load_cost=10.0 * lifting, slack=100.0)
    pts = data.site_xpos[[sites[h] for h in holding]] - data.subtree_com[torso]
    wrench = np.r_[force, torque] / weight
    f, err = distribute_wrench(pts, normals[holding], mu[holding], wrench, torque_map=jt,
                               torque_bounds=((gravity - torque_limit) / weight, (gravity + torque_limit) / weight), **args)
    if f is None:  # gravity alone past the limit: distribute without the torque rows
        f, err = distribute_wrench(pts, normals[holding], mu[holding], wrench, **args)
    return gravity - jt @ (weight * f.ravel()), err, np.einsum("ij,ij->i", f, normals[holding])
