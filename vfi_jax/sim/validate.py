"""Independent checks of a saved plan with MuJoCo (``vfi-jax validate``; docs/validation.md).

Kinematics, contacts and the CoM come from MuJoCo on the scene of ``vfi_jax.sim.scene``
(not from ``vfi_jax.robot``), balance from a SciPy LP that shares no code with
``vfi_jax.support``. The checks, each with its worst value and where it occurred:

- ``contact_drift``: every contact foot (MuJoCo's ``foot_<leg>`` site) stays within
  R_sphere (plan.json ``sliding_radius``) of its stance point's foot centre
  p + r n, from its step's start to its end; the foot of interest is free in its own step.
- ``contact_on_surface``: every stance contact point lies on the top face of its patch
  geom and inside it; the stored normal is the geom's.
- ``penetration``: no robot geom penetrates an environment geom deeper than its
  tolerance (MuJoCo contacts): R_sphere + ``foot_penetration`` for the feet (the
  no-sliding sphere lets a foot sink R_sphere), ``link_penetration`` for the rest.
- ``self_collision``: no two robot geoms whose bodies a joint does not join (every
  pair of different legs, a leg's non-adjacent links, the torso and each leg beyond its
  coxa) overlap deeper than ``self_collision_tol`` (MuJoCo's ``mj_geomDistance``).
- ``joint_limits``: every hinge within MuJoCo's ``jnt_range``.
- ``unit_quaternion``: ‖r‖ = 1 for the torso rotation.
- ``balance``: MuJoCo's whole-robot CoM (``subtree_com`` of the torso) is in the support
  region of the contacts that hold the robot at that sample (all contacts while lifting,
  all but the foot of interest after): the worst value is the signed L1 distance to the
  region's boundary (positive inside), from an equilibrium LP over an inscribed 16-edge
  friction pyramid (between the planner's 8-edge pyramid and the exact cone) with the
  scenario's per-foot normal-force cap.
- ``torques``: the joints can hold every ``torque_stride``-th sample (and each step's
  last) still: over the static force distributions of the same contacts and pyramids, the
  least worst |τ_j| / limit_j, τ = g(q) − Σ J_iᵀ f_i (MuJoCo's gravity forces and point
  Jacobians at the foot contact points), is at most 1; limit_j is the actuator's torque
  limit (the robot YAML's ``actuator.torque_limit``).

The physics replay (``replay``) is in ``vfi_jax.sim.replay``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.optimize import linprog

from vfi_jax.sim.scene import scene_name, torque_limits

PYRAMID_EDGES = 16


@dataclass
class Check:
    """One check's outcome. ``worst`` is the value the tolerance applies to (a distance in
    m, an angle in rad, or a count), ``where`` the sample / step / foot of that value;
    ``per_step`` the same worst value within each step of the plan (None where the check has
    no value in a step; empty for checks that are not per sample), and ``lower_is_worse``
    whether the value fails below −tolerance (a margin) rather than above the tolerance."""

    name: str
    passed: bool
    worst: float
    tolerance: float
    unit: str
    where: dict = field(default_factory=dict)
    detail: str = ""
    per_step: list = field(default_factory=list)
    lower_is_worse: bool = False

    def fails(self, value) -> bool:
        """Whether ``value`` (one of ``per_step``) breaks the tolerance."""
        if value is None:
            return False
        return value < -self.tolerance if self.lower_is_worse else value > self.tolerance

    def as_dict(self):
        return dataclasses.asdict(self)


def by_step(plan, values, lower_is_worse=False) -> list:
    """Per step k of ``plan``, the worst of the per-sample ``values`` (T,) over the samples of
    step k (``plan.step``; NaN: not evaluated there): the largest, or with ``lower_is_worse``
    the smallest; None where step k has no evaluated sample."""
    values = np.asarray(values, float)
    out = []
    for k in range(len(plan.witness_q)):
        v = values[(plan.step == k) & ~np.isnan(values)]
        out.append(None if v.size == 0 else float(v.min() if lower_is_worse else v.max()))
    return out


def qpos_of(q):
    """Our q (..., 25) = [r, p, θ] → MuJoCo qpos (..., 25) [p, r, θ] (NumPy; vfi_jax.sim.mjcf's layout)."""
    q = np.asarray(q, float)
    return np.concatenate([q[..., 4:7], q[..., 0:4], q[..., 7:]], axis=-1)


def support_steps(plan):
    """Per step k (a list of K): (rows (n_k,) of the trajectory that belong to it, index
    of the stance that holds while it runs). A forward step starts from stance k; a back-up
    retraces step k's own motion backwards, so the stance it lifts from is the one it
    returns to, k + 1."""
    out = []
    for k in range(len(plan.witness_q)):
        before = k if plan.move[k] != 2 else k + 1  # Move.BACKUP
        rows = np.where(plan.step == k)[0]
        out.append((rows[rows > 0], before))
    return out


def holding_contacts(plan):
    """Per plan sample (a list of T): (the feet that hold the robot there, a list of leg
    indices; the index of their stance; the step's foot of interest or -1) — all contacts
    while lifting (stage 0), all but the foot of interest after. The start sample belongs
    to step 0 (or, in a plan of no steps, to the start stance)."""
    legs = len(plan.meta["leg_names"])
    out = [([f for f in range(legs) if plan.stance_in_contact[0, f]], 0, -1)] * len(plan.q)
    for k, (rows, before) in enumerate(support_steps(plan)):
        moving = plan.foot_of_interest[k]
        for i in (np.r_[0, rows] if k == 0 else rows):
            out[i] = ([f for f in range(legs) if plan.stance_in_contact[before, f]
                       and (plan.stage[i] == 0 or f != moving)], before, moving)
    return out


# ---------------------------------------------------------------------------------
# Balance: an equilibrium LP independent of vfi_jax.support
# ---------------------------------------------------------------------------------


def pyramid_wrenches(points, normals, mu, edges=PYRAMID_EDGES):
    """(6, N·edges): [g; p × g] of each edge g = n + μ (cos θ t1 + sin θ t2) of each
    contact's inscribed friction pyramid (unit weight: m g = 1), contact-major, for the
    contacts at ``points`` (N, 3) with unit ``normals`` (N, 3) and friction ``mu`` (N,)."""
    p = np.asarray(points, float).reshape(-1, 3)
    n = np.asarray(normals, float).reshape(-1, 3)
    h = np.where(np.abs(n[:, 2:]) < 0.9, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    t1 = np.cross(h, n)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    th = 2 * np.pi * np.arange(edges) / edges
    m = np.asarray(mu, float).reshape(-1, 1, 1)
    g = n[:, None] + m * (np.cos(th)[None, :, None] * t1[:, None] + np.sin(th)[None, :, None] * t2[:, None])
    return np.concatenate([g, np.cross(p[:, None], g)], axis=2).reshape(-1, 6).T


def balance_margin(com_xy, points, normals, mu, cap=np.inf):
    """Signed L1 distance (m) of ``com_xy`` (2,) to the boundary of the support region of
    the contacts at ``points`` (N, 3) with unit ``normals`` (N, 3) and friction ``mu`` (N,)
    (positive inside, negative outside; -inf if no CoM position balances).

    Inside: the largest r such that the four corners com ± r x̂, com ± r ŷ (a diamond)
    are all in equilibrium — one LP with a force distribution per corner. Outside: the
    smallest |δx| + |δy| that moves the CoM into equilibrium. Gravity is −ẑ, the forces
    lie in the pyramids, each foot's normal force (summed edge weights) ≤ ``cap`` m g.
    """
    W = pyramid_wrenches(points, normals, mu)
    N, n = len(points), W.shape[1]
    b = np.array([0.0, 0.0, 1.0, com_xy[1], -com_xy[0], 0.0])  # Σf = ẑ, Σ p×f = (c_y, −c_x, 0)
    B = np.zeros((6, 2))
    B[3, 1], B[4, 0] = 1.0, -1.0  # ∂b/∂c
    capped = np.isfinite(cap)
    corners = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], float)
    # inside: variables [λ¹ … λ⁴, r]
    A_eq = np.zeros((24, 4 * n + 1))
    for j, e in enumerate(corners):
        A_eq[6 * j:6 * j + 6, j * n:(j + 1) * n] = W
        A_eq[6 * j:6 * j + 6, -1] = -B @ e
    A_ub = np.c_[np.kron(np.eye(4 * N), np.ones(PYRAMID_EDGES)), np.zeros(4 * N)] if capped else None
    r = linprog(np.r_[np.zeros(4 * n), -1.0], A_ub=A_ub, b_ub=np.full(4 * N, cap) if capped else None,
                A_eq=A_eq, b_eq=np.tile(b, 4), bounds=(0, None), method="highs")
    if r.status == 0:
        return float(r.x[-1])
    # outside: variables [λ, a1..a4] with δ = (a1 − a2, a3 − a4)
    D = np.array([[1, -1, 0, 0], [0, 0, 1, -1]], float)
    A_ub = np.c_[np.kron(np.eye(N), np.ones(PYRAMID_EDGES)), np.zeros((N, 4))] if capped else None
    r = linprog(np.r_[np.zeros(n), np.ones(4)], A_ub=A_ub, b_ub=np.full(N, cap) if capped else None,
                A_eq=np.c_[W, -B @ D], b_eq=b, bounds=(0, None), method="highs")
    return -float(r.fun) if r.status == 0 else -np.inf


def support_region(points, normals, mu, cap=np.inf, n_directions=32):
    """Vertices (D, 2) of the support region of the contacts at ``points`` (N, 3) with unit
    ``normals`` (N, 3) and friction ``mu`` (N,) (for drawing): in each of
    ``n_directions`` horizontal directions d, the CoM position furthest along d that is
    still in equilibrium (one LP each, the pyramid of ``balance_margin``). Empty (0, 2)
    if no CoM position balances."""
    W = pyramid_wrenches(points, normals, mu)
    N, n = len(points), W.shape[1]
    B = np.zeros((6, 2))
    B[3, 1], B[4, 0] = 1.0, -1.0
    b0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    A_ub = np.c_[np.kron(np.eye(N), np.ones(PYRAMID_EDGES)), np.zeros((N, 2))] if np.isfinite(cap) else None
    out = []
    for th in 2 * np.pi * np.arange(n_directions) / n_directions:
        d = np.array([np.cos(th), np.sin(th)])
        r = linprog(np.r_[np.zeros(n), -d], A_ub=A_ub, b_ub=np.full(N, cap) if A_ub is not None else None,
                    A_eq=np.c_[W, -B], b_eq=b0, bounds=[(0, None)] * n + [(-10, 10)] * 2, method="highs")
        if r.status != 0:
            return np.zeros((0, 2))
        out.append(r.x[-2:])
    return np.array(out)


# ---------------------------------------------------------------------------------
# The kinematic checks
# ---------------------------------------------------------------------------------


def _top_face(model, data, name):
    """(outward normal (3,), a point on the patch (3,), boundary (normals (V, 3),
    points (V, 3))) of the patch ``name``, in world coordinates, from MuJoCo's model:
    the site ``surface_<name>`` gives the plane (its z axis the normal), the geom
    ``surface_<name>`` the polygon (a box's top corners, or a prism mesh's vertices on
    the plane)."""
    site = model.site(f"surface_{name}").id
    p0, R = data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3)
    n, u, w = R[:, 2], R[:, 0], R[:, 1]
    g = model.geom(f"surface_{name}")
    gpos, gR = data.geom_xpos[g.id], data.geom_xmat[g.id].reshape(3, 3)
    if g.type[0] == mujoco.mjtGeom.mjGEOM_BOX:
        hx, hy, hz = g.size
        corners = np.array([[-hx, -hy, hz], [hx, -hy, hz], [hx, hy, hz], [-hx, hy, hz]])
        verts = gpos + corners @ gR.T
    else:
        adr, num = model.mesh_vertadr[g.dataid[0]], model.mesh_vertnum[g.dataid[0]]
        v = model.mesh_vert[adr:adr + num] @ gR.T + gpos
        v = v[np.abs((v - p0) @ n) <= 1e-9]
        verts = v[np.argsort(np.arctan2((v - p0) @ w, (v - p0) @ u))]  # counter-clockwise about n
    e = np.roll(verts, -1, axis=0) - verts
    out = np.cross(e, n)
    return n, p0, (out / np.linalg.norm(out, axis=-1, keepdims=True), verts)


def _pose_pass(plan, model, data, tol):
    """MuJoCo's forward kinematics at every sample: the foot sites (T, 6, 3), the CoM
    (T, 3), the ``penetration`` check and the deepest penetration overall (m)."""
    legs = plan.meta["leg_names"]
    r_sphere = float(plan.meta["sliding_radius"])
    sites = [model.site(f"foot_{leg}").id for leg in legs]
    torso = model.body("torso").id
    feet_geoms = {model.geom(f"{leg}_foot").id for leg in legs}
    qpos = qpos_of(plan.q)
    T = len(qpos)
    feet = np.empty((T, len(legs), 3))
    com = np.empty((T, 3))
    pen = (-np.inf, {})  # (excess over tolerance, where)
    depth_worst = 0.0
    excess = np.zeros(T)
    for t in range(T):
        data.qpos[:] = qpos[t]
        mujoco.mj_fwdPosition(model, data)
        feet[t] = data.site_xpos[sites]
        com[t] = data.subtree_com[torso]
        for c in data.contact[:data.ncon]:
            g = c.geom1 if model.geom_bodyid[c.geom1] != 0 else c.geom2
            allowed = r_sphere + tol["foot_penetration"] if g in feet_geoms else tol["link_penetration"]
            depth_worst = max(depth_worst, -float(c.dist))
            excess[t] = max(excess[t], -float(c.dist) - allowed)
            if -c.dist - allowed > pen[0]:
                other = c.geom2 if g == c.geom1 else c.geom1
                pen = (-c.dist - allowed, {"sample": t, "step": int(plan.step[t]), "geom": model.geom(g).name,
                                           "with": model.geom(other).name, "depth": -float(c.dist),
                                           "allowed": allowed})
    check = Check("penetration", pen[0] <= 0, max(pen[0], 0.0), 0.0, "m", pen[1],
                  f"deepest robot–environment penetration beyond its allowance (deepest overall "
                  f"{depth_worst:.4g} m)", by_step(plan, excess))
    return feet, com, check


def _drift_check(plan, model, feet, tol) -> Check:
    """``contact_drift`` from the foot sites ``feet`` (T, 6, 3) of every sample."""
    legs = plan.meta["leg_names"]
    r_sphere = float(plan.meta["sliding_radius"])
    radius = np.array([model.geom(f"{leg}_foot").size[0] for leg in legs])
    centres = plan.stance_points + radius[None, :, None] * plan.stance_normals
    worst, where = 0.0, {}
    per_step: list = []
    for k, (rows, before) in enumerate(support_steps(plan)):
        moving = plan.foot_of_interest[k]
        per_step.append(None if len(rows) == 0 else 0.0)
        for f in range(len(legs)):
            if f == moving or not plan.stance_in_contact[before, f] or len(rows) == 0:
                continue
            d = np.linalg.norm(feet[rows, f] - centres[before, f], axis=-1)
            i = int(np.argmax(d))
            per_step[k] = max(per_step[k], float(d[i]))
            if d[i] > worst:
                worst, where = float(d[i]), {"sample": int(rows[i]), "step": k, "foot": legs[f]}
    return Check("contact_drift", worst <= r_sphere + tol["drift_tol"], worst, r_sphere + tol["drift_tol"], "m",
                 where, "contact foot centre to its stance point's foot centre", per_step)


def _surface_check(plan, model, data, tol) -> Check:
    """``contact_on_surface``: every stance contact point against its patch's top face."""
    legs, surfaces = plan.meta["leg_names"], plan.meta["surface_names"]
    faces = {}
    worst, where = 0.0, {}
    for k in range(len(plan.stance_points)):
        for f in range(len(legs)):
            if not plan.stance_in_contact[k, f]:
                continue
            s = surfaces[plan.stance_surface[k, f]]
            if s not in faces:
                faces[s] = _top_face(model, data, scene_name(s))
            n, p0, (bn, bp) = faces[s]
            x = plan.stance_points[k, f]
            err = max(abs((x - p0) @ n), float(np.max(np.einsum("kj,kj->k", bn, x - bp))),
                      float(np.linalg.norm(plan.stance_normals[k, f] - n)))
            if err > worst:
                worst, where = err, {"stance": k, "foot": legs[f], "surface": s}
    return Check("contact_on_surface", worst <= tol["surface_tol"], worst, tol["surface_tol"], "m", where,
                 "off the patch plane, outside its boundary, or normal differing from the patch geom's")


def _joint_checks(plan, model, tol) -> list[Check]:
    """``joint_limits`` and ``unit_quaternion``."""
    qpos = qpos_of(plan.q)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    excess = np.maximum(lo - qpos[:, 7:], qpos[:, 7:] - hi)
    t, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
    qerr = np.abs(np.linalg.norm(plan.q[:, :4], axis=-1) - 1.0)
    return [Check("joint_limits", excess[t, j] <= tol["joint_tol"], max(float(excess[t, j]), 0.0),
                  tol["joint_tol"], "rad", {"sample": int(t), "joint": model.joint(int(j) + 1).name},
                  "beyond the hinge range", by_step(plan, np.maximum(excess.max(axis=1), 0.0))),
            Check("unit_quaternion", qerr.max() <= 1e-9, float(qerr.max()), 1e-9, "",
                  {"sample": int(np.argmax(qerr))}, "| ‖r‖ − 1 |", by_step(plan, qerr))]


def _balance_check(plan, model, scenario, com, tol) -> Check:
    """``balance`` at every sample, of MuJoCo's CoM ``com`` (T, 3)."""
    surfaces = plan.meta["surface_names"]
    mu_of = {name: float(model.geom(f"surface_{scene_name(name)}").friction[0]) for name in surfaces}  # the scene's μ
    cap = float(scenario.params.support.max_normal_force)
    worst, where = np.inf, {}
    margins = np.empty(len(com))
    for i, (use, before, _) in enumerate(holding_contacts(plan)):
        mu = [mu_of[surfaces[plan.stance_surface[before, f]]] for f in use]
        m = balance_margin(com[i, :2], plan.stance_points[before, use], plan.stance_normals[before, use], mu, cap)
        margins[i] = m
        if m < worst:
            worst, where = m, {"sample": i, "step": int(plan.step[i]), "stage": int(plan.stage[i])}
    return Check("balance", worst >= -tol["balance_tol"], float(worst), tol["balance_tol"], "m", where,
                 "signed L1 distance of MuJoCo's CoM to the support region's boundary (positive inside)",
                 by_step(plan, margins, lower_is_worse=True), lower_is_worse=True)


# ---------------------------------------------------------------------------------
# Self-collision: robot geoms against robot geoms (MuJoCo's exact distances)
# ---------------------------------------------------------------------------------


def self_collision_pairs(model) -> list[tuple[int, int]]:
    """The robot geom pairs (geom ids) the ``self_collision`` check measures: every pair of
    robot geoms (bodies other than the world) whose bodies are neither one body nor parent
    and child — a joint keeps those in contact by construction, as MoveIt's collision matrix
    calls them adjacent. Nothing else is pruned: checking a pair that can never meet costs
    microseconds a sample."""
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    parent = model.body_parentid
    out = []
    for i, g1 in enumerate(geoms):
        for g2 in geoms[i + 1:]:
            b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
            if b1 != b2 and parent[b1] != b2 and parent[b2] != b1:
                out.append((g1, g2))
    return out


def _self_collision_check(plan, model, data, tol) -> Check:
    """``self_collision`` at every sample: the deepest overlap of a pair of
    :func:`self_collision_pairs` (``mj_geomDistance``, negative when the geoms overlap)."""
    pairs = self_collision_pairs(model)
    qpos = qpos_of(plan.q)
    fromto = np.zeros(6)
    worst, where = 0.0, dict[str, object]()
    deepest = np.zeros(len(qpos))
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_fwdPosition(model, data)
        for g1, g2 in pairs:
            depth = -mujoco.mj_geomDistance(model, data, g1, g2, 0.01, fromto)
            deepest[t] = max(deepest[t], depth)
            if depth > worst:
                worst, where = depth, {"sample": t, "step": int(plan.step[t]), "geom": model.geom(g1).name,
                                       "with": model.geom(g2).name}
    return Check("self_collision", worst <= tol["self_collision_tol"], float(worst), tol["self_collision_tol"], "m",
                 where, f"deepest overlap of two robot geoms not joined by a joint ({len(pairs)} pairs)",
                 by_step(plan, deepest))


# ---------------------------------------------------------------------------------
# Joint torques: the least worst actuator load of a static force distribution
# ---------------------------------------------------------------------------------


def static_torque_ratio(model, data, bodies, points, normals, mu, cap=np.inf, edges=PYRAMID_EDGES):
    """How hard the joints must work to hold the robot still at ``data``'s posture (after
    ``mj_fwdPosition``; sets ``data.qvel`` to zero): the least, over contact forces in the inscribed friction pyramids
    (``edges`` edges, :data:`PYRAMID_EDGES` by default) of the contacts at ``points`` (N, 3, on the foot ``bodies``
    (N,) ids) with unit ``normals`` (N, 3) and friction ``mu`` (N,), each normal force
    ≤ ``cap`` (N), of max_j |τ_j| / limit_j, where τ = g(q) − Σ J_iᵀ f_i are the hinge torques
    of the static equilibrium (g the gravity forces, ``mj_rne`` at zero velocity; J_i the
    point Jacobians) and limit_j the actuators' force range. Returns (ratio, τ (nv − 6,) N m,
    the forces f (N, 3) N) — (inf, None, None) where no distribution holds the robot at all. One LP (HiGHS):
    minimise t over (λ ≥ 0, t) with the free joint's six rows in equilibrium and
    |τ_j| ≤ t · limit_j."""
    nv = model.nv
    bias = np.zeros(nv)
    data.qvel[:] = 0.0
    mujoco.mj_rne(model, data, 0, bias)  # g(q): gravity, at zero velocity
    limit = torque_limits(model)
    dofs = model.jnt_dofadr[model.actuator_trnid[:, 0]]  # each actuator's hinge dof
    W = pyramid_wrenches(points, normals, mu, edges)[:3]  # (3, N·E) edge directions, contact-major
    E = edges
    G = np.zeros((nv, W.shape[1]))  # generalised force of each unit edge force
    jac = np.zeros((3, nv))
    for i, (body, p) in enumerate(zip(bodies, points)):
        mujoco.mj_jac(model, data, jac, None, np.asarray(p, float), int(body))
        G[:, i * E:(i + 1) * E] = jac.T @ W[:, i * E:(i + 1) * E]
    n = G.shape[1]
    Gj, bj = G[dofs], bias[dofs]
    lim = np.isfinite(limit)  # an actuator without a limit bounds nothing
    A_ub = [np.c_[-Gj[lim], -limit[lim]], np.c_[Gj[lim], -limit[lim]]]  # ±(g − Gλ) ≤ t · limit
    b_ub = [-bj[lim], bj[lim]]
    if np.isfinite(cap):
        A_ub.append(np.c_[np.kron(np.eye(len(points)), np.ones(E)), np.zeros(len(points))])
        b_ub.append(np.full(len(points), cap))
    base = np.setdiff1d(np.arange(nv), dofs)  # the free joint's rows: no actuator
    r = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.vstack(A_ub), b_ub=np.concatenate(b_ub),
                A_eq=np.c_[G[base], np.zeros(len(base))], b_eq=bias[base], bounds=(0, None), method="highs")
    if r.status != 0:
        return np.inf, None, None
    lam = r.x[:n]
    f = np.einsum("ie,jie->ij", lam.reshape(len(points), E), W.reshape(3, len(points), E))
    return float(r.x[-1]), bj - Gj @ lam, f


def _torque_check(plan, model, data, scenario, stride) -> Check:
    """``torques`` at every ``stride``-th sample (and each step's last): the least worst
    actuator load of a static force distribution over the contacts that hold the robot there
    (:func:`static_torque_ratio`, at MuJoCo's foot contact points)."""
    legs, surfaces = plan.meta["leg_names"], plan.meta["surface_names"]
    mu_of = {name: float(model.geom(f"surface_{scene_name(name)}").friction[0]) for name in surfaces}
    weight = float(np.sum(model.body_mass)) * -model.opt.gravity[2]
    cap = float(scenario.params.support.max_normal_force) * weight
    sites = [model.site(f"foot_{leg}").id for leg in legs]
    radius = np.array([model.geom(f"{leg}_foot").size[0] for leg in legs])
    qpos = qpos_of(plan.q)
    holding = holding_contacts(plan)
    last = np.r_[np.flatnonzero(np.diff(plan.step)), len(qpos) - 1]
    worst, where = 0.0, dict[str, object]()
    ratios = np.full(len(qpos), np.nan)
    for i in sorted(set(range(0, len(qpos), stride)) | set(last.tolist())):
        use, before, _ = holding[i]
        data.qpos[:] = qpos[i]
        mujoco.mj_fwdPosition(model, data)
        normals = plan.stance_normals[before, use]
        points = data.site_xpos[[sites[f] for f in use]] - radius[use, None] * normals
        mu = [mu_of[surfaces[plan.stance_surface[before, f]]] for f in use]
        ratio, tau, _ = static_torque_ratio(model, data, [model.site_bodyid[sites[f]] for f in use], points, normals,
                                         mu, cap)
        ratios[i] = ratio
        if ratio > worst or not where:
            j = -1 if tau is None else int(np.argmax(np.abs(tau) / torque_limits(model)))
            worst, where = ratio, {"sample": int(i), "step": int(plan.step[i]),
                                   **({"joint": model.joint(int(j) + 1).name, "torque": float(tau[j])}
                                      if tau is not None else {})}
    limit = float(np.min(torque_limits(model)))
    return Check("torques", worst <= 1.0, float(worst), 1.0, "", where,
                 f"least worst joint torque over static force distributions, as a fraction of the actuator limit "
                 f"({limit:.3g} N m)", by_step(plan, ratios))


def kinematic_checks(plan, model, scenario, sim) -> list[Check]:
    """The kinematic checks of the module docstring on ``plan`` (its ``q`` (T, 25)) with the
    scene ``model``, in the module docstring's order."""
    tol = sim.kinematic
    data = mujoco.MjData(model)
    feet, com, penetration = _pose_pass(plan, model, data, tol)
    return [_drift_check(plan, model, feet, tol), _surface_check(plan, model, data, tol), penetration,
            _self_collision_check(plan, model, data, tol), *_joint_checks(plan, model, tol),
            _balance_check(plan, model, scenario, com, tol), _torque_check(plan, model, data, scenario,
                                                                           tol["torque_stride"])]
