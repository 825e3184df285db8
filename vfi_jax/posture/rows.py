"""The constraint rows (8)–(17) of one stage at one configuration, in named groups
(``ROW_GROUPS``), and the non-inflated check of a configuration against them.

The robot's collision primitives (points, segment endpoints, feet) meet the obstacle
faces in (8); the feet each other in (9); the CoM the support polygon without the FOI in
(10) (while lifting, the check uses the polygon with it instead); the stance feet keep
their contacts in (11); the torso tilt is bounded in (14); the FOI keeps inside the target
patch in (15) (placement, and transition once inside), behind its blocking foot in (16),
and within the placement height of π_con in (17) (placement). With a finite
``torque_ratio`` the check also bounds the static joint torques (``vfi_jax.torques``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import constraints as C
from vfi_jax import dq, geometry
from vfi_jax.environment import active_obstacles
from vfi_jax.guide import desired_orientation
from vfi_jax.posture.call import Call, feet_onehot, foi_distances, prepare
from vfi_jax.posture.types import LIFT, PLACE, TRANSITION, PostureParams, Problem, Stance
from vfi_jax.robot import POS, ROT, Robot, capsule_radius, capsules, kinematics_and_jacobians
from vfi_jax.support import com_margin
from vfi_jax.torques import torque_ratio


def _is_foot_body(robot: Robot, body: int) -> bool:
    return body > 0 and (body - 1) % 4 == 3  # bodies: torso, then coxa, femur, tibia, foot per leg


def _collision_primitives(robot: Robot, kin, jac, params: PostureParams):
    """Robot points for (8): collision points, both endpoints of every collision segment,
    and the feet. Returns points (N, 3), Jacobians (N, 3, n), radii (N,), clearances (N,)
    and a mask (N,). Feet use ``foot_d_safe``; a segment endpoint at its leg's foot point
    is covered by the (larger) foot sphere and masked."""
    non_foot = jnp.array([i for i, b in enumerate(robot.point_body) if not _is_foot_body(robot, b)], int)
    ends = kin.segments.reshape(-1, 3)
    seg_leg = jnp.repeat(jnp.array([max((b - 1) // 4, 0) for b in robot.segment_body], int), 2)
    seg_rad = jnp.repeat(robot.segment_radius, 2)
    at_foot = (jnp.sum((ends - kin.feet[seg_leg]) ** 2, -1) < 1e-18) & (seg_rad <= robot.foot_radius[seg_leg])
    pts = jnp.concatenate([kin.points[non_foot], ends, kin.feet])
    jps = jnp.concatenate([jac.points[non_foot], jac.segments.reshape(-1, 3, jac.segments.shape[-1]), jac.feet])
    rad = jnp.concatenate([robot.point_radius[non_foot], seg_rad, robot.foot_radius])
    n_body = non_foot.shape[0] + ends.shape[0]
    dsafe = jnp.concatenate([jnp.full(n_body, params.d_safe), jnp.full(robot.n_legs, params.foot_d_safe)])
    mask = jnp.concatenate([jnp.ones(non_foot.shape[0], bool), ~at_foot, jnp.ones(robot.n_legs, bool)])
    return pts, jps, rad, dsafe, mask


_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
_EDGES = np.array([(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(_CORNERS[i] != _CORNERS[j]) == 1])


def _outside_the_feet(robot: Robot, feet, ends, J_ends):
    """Capsules (n_c, 2, 3) and their Jacobians (n_c, 2, 3, n) with every segment that ends
    at its leg's foot point (``feet`` (n_legs, 3): the tibia) cut back to where it leaves the
    foot sphere, √(r_f² − r_s²) from the foot point. The foot sphere and the cut capsule hold
    the same points as the whole capsule, but a foot standing on a surface now leaves its
    tibia d_safe clear of it."""
    n_seg = len(robot.segment_names)
    leg = np.array([max((b - 1) // 4, 0) for b in robot.segment_body], int)
    r_f, r_s = robot.foot_radius[leg], robot.segment_radius
    at_foot = (jnp.sum((ends[:n_seg, 1] - feet[leg]) ** 2, -1) < 1e-18) & (r_s <= r_f)
    cut = jnp.zeros(ends.shape[0], ends.dtype).at[:n_seg].set(
        jnp.where(at_foot, jnp.sqrt(jnp.maximum(r_f**2 - r_s**2, 0.0)), 0.0))
    v = ends[:, 0] - ends[:, 1]
    length = jnp.linalg.norm(v, axis=-1)
    u = v / jnp.where(length > 0, length, 1.0)[:, None]
    J_u = jnp.einsum("cij,cjn->cin", jnp.eye(3) - u[:, :, None] * u[:, None, :], J_ends[:, 0] - J_ends[:, 1]) / \
        jnp.where(length > 0, length, 1.0)[:, None, None]
    end = ends[:, 1] + cut[:, None] * u
    J_end = J_ends[:, 1] + cut[:, None, None] * J_u
    return ends.at[:, 1].set(end), J_ends.at[:, 1].set(J_end)


def _box_collision(robot: Robot, p: PostureParams, env, q, kin, jac):
    """(8) against each box obstacle by exact distances (``collision: capsules``): every
    capsule (links, ``d_safe``; feet, ``foot_d_safe``), the trunk box's 12 edges and each box's
    12 edges against the trunk, (24 + 12 + 12) · K rows."""
    nq, K = q.shape[0], env.boxes.shape[0]
    lo, hi = env.boxes[:, 0], env.boxes[:, 1]
    ends, J_ends = _outside_the_feet(robot, kin.feet, capsules(kin), capsules(jac))
    d, J = geometry.segment_box(ends[:, None, 0], J_ends[:, None, 0], ends[:, None, 1], J_ends[:, None, 1], lo, hi)
    n_seg = len(robot.segment_names)
    clear = jnp.concatenate([jnp.full(n_seg, p.d_safe), jnp.full(robot.n_legs, p.foot_d_safe)])
    blocks = [((d - capsule_radius(robot)[:, None] - clear[:, None]).reshape(-1), J.reshape(-1, nq),
               jnp.broadcast_to(env.box_mask, d.shape).reshape(-1))]
    half = 0.5 * robot.torso_box
    corner = lambda z, c: dq.rotate(z[:4], c) + z[4:7]  # noqa: E731  a trunk point, from the torso coordinates
    local = _CORNERS * half
    world = jax.vmap(corner, (None, 0))(q[:7], local)
    J_world = jnp.zeros((8, 3, nq), q.dtype).at[..., :7].set(jax.vmap(jax.jacfwd(corner), (None, 0))(q[:7], local))
    e0, e1 = _EDGES[:, 0], _EDGES[:, 1]
    d, J = geometry.segment_box(world[e0, None], J_world[e0, None], world[e1, None], J_world[e1, None], lo, hi)
    blocks.append(((d - p.d_safe).reshape(-1), J.reshape(-1, nq), jnp.broadcast_to(env.box_mask, d.shape).reshape(-1)))
    box_corners = lo[:, None] + (_CORNERS[None] > 0) * (hi - lo)[:, None]  # (K, 8, 3)
    zero = jnp.zeros((K, 12, 3, nq), q.dtype)
    J_r = jnp.zeros((4, nq), q.dtype).at[:, :4].set(jnp.eye(4, dtype=q.dtype))
    J_p = jnp.zeros((3, nq), q.dtype).at[:, 4:7].set(jnp.eye(3, dtype=q.dtype))
    d, J = geometry.segment_posed_box(box_corners[:, e0], zero, box_corners[:, e1], zero, q[ROT], q[POS], J_r, J_p,
                                      half)
    blocks.append(((d - p.d_safe).reshape(-1), J.reshape(-1, nq), jnp.repeat(env.box_mask, 12)))
    dd, JJ, mm = (jnp.concatenate(x) for x in zip(*blocks))
    return C.keep_out(dd, JJ, p.eta_d, p.b_d, mm)


def _self_collision(robot: Robot, p: PostureParams, q, kin, jac, nearest: bool):
    """(9): the feet's 15 pairs (``self_collision: feet``), or the robot's capsule pairs
    (``capsules``; with ``nearest`` only the ``self_collision_rows`` nearest to contact)."""
    if p.self_collision == "feet" or not robot.self_collision_pairs:
        pairs = tuple((i, j) for i in range(robot.n_legs) for j in range(i + 1, robot.n_legs))
        rho = 2.0 * jnp.max(robot.foot_radius) + p.foot_clearance
        return C.self_collision(kin.feet, jac.feet, pairs, rho, p.eta_d, p.b_d)
    n_seg = len(robot.segment_names)
    feet = [min(ab) >= n_seg for ab in robot.self_collision_pairs]
    clearance = jnp.where(jnp.array(feet), p.foot_clearance, p.d_safe)
    rows = C.self_collision_capsules(capsules(kin), capsules(jac), capsule_radius(robot), robot.self_collision_pairs,
                                     q[ROT], q[POS], 0.5 * robot.torso_box, clearance, p.eta_d, p.b_d)
    return C.nearest(rows, p.self_collision_rows) if nearest else rows


def configuration_limits(robot: Robot) -> tuple[jax.Array, jax.Array]:
    """(q_min, q_max), each (25,): ±inf for the torso coordinates, the joint limits after."""
    free = jnp.full(7, jnp.inf, robot.joint_lower.dtype)
    return jnp.concatenate([-free, robot.joint_lower]), jnp.concatenate([free, robot.joint_upper])


def _x_axis(r):
    """The torso x axis (3,) in the world, of the torso quaternion r (4,)."""
    return dq.rotate(r, jnp.array([1.0, 0.0, 0.0], r.dtype))


ROW_GROUPS = ("collision", "self_collision", "balance", "no_sliding", "tilt", "boundary", "blocking_foot",
              "placement")  # the blocks of _row_blocks, in order: eqs. (8), (9), (10), (11), (14), (15), (16), (17)


def _row_blocks(problem: Problem, call: Call, q, kin, jac, stage, inside=None, nearest: bool = False):
    """The row blocks (8)–(17) at q (25,) for ``stage``, in ``ROW_GROUPS`` order, and whether
    the FOI is inside Π_bound (``inside`` overrides it). With ``nearest`` the collision block
    holds only the ``collision_rows`` rows nearest to their boundary (the QP's rows)."""
    p, env, robot = problem.params, problem.env, problem.robot
    n_legs, nq = robot.n_legs, q.shape[0]
    foi = feet_onehot(call.foot, n_legs)
    stage = jnp.asarray(stage)
    moving = stage >= TRANSITION
    eta, b = p.eta_d, p.b_d

    pts, J_pts, rad, dsafe, pmask = _collision_primitives(robot, kin, jac, p)
    active = active_obstacles(env, pts) & pmask[:, None]
    if p.collision == "capsules":  # the boxes' faces give way to exact distances
        active = active & ~env.face_of_box[None, :]
    rows = [C.collision(pts, J_pts, rad, dsafe, env.obstacles, active, eta, b)]
    if p.collision == "capsules":
        rows[0] = C.stack([rows[0], _box_collision(robot, p, env, q, kin, jac)])
    if nearest:
        rows[0] = C.nearest(rows[0], p.collision_rows)

    rows.append(_self_collision(robot, p, q, kin, jac, nearest))

    # (10): Π_balance = Π_without in every stage (§4.2); while lifting the FOI still
    # carries load, so the check uses Π_with (extra check below) instead of these rows.
    bal = C.balance(kin.com, jac.com, call.without_foi.planes, call.without_foi.mask, problem.balance_margin,
                    eta, b)
    rows.append(bal)

    in_contact = call.stance.in_contact & ~(foi & moving)
    sliding = C.no_sliding_box if p.contact_rows == "linear" else C.no_sliding
    rows.append(sliding(kin.feet, jac.feet, call.stance.feet, in_contact, p.r_sphere, eta, b))

    r = q[ROT]
    J_rot = jnp.zeros((4, nq), q.dtype).at[:, :4].set(jnp.eye(4, dtype=q.dtype))
    r_des = desired_orientation(problem.guide, q[POS])
    rows.append(C.tilt(r, J_rot, r_des, p.tilt_max, eta, p.tilt_buffer))

    p_F, J_F = kin.feet[call.foot], jac.feet[call.foot]
    bounds = env.bounds[call.surface]
    _, d_bound, bmask = foi_distances(env, call, p_F)
    if inside is None:
        inside = jnp.all((d_bound <= 0.0) | ~bmask)
    use_boundary = (stage == PLACE) | ((stage == TRANSITION) & inside)
    rows.append(C.boundary(p_F, J_F, bounds, bmask, eta, b, use_boundary))

    blocker = jnp.asarray(p.blocking)[call.foot]
    has_blocker = (blocker >= 0) & call.stance.in_contact[jnp.clip(blocker, 0)] & moving
    x_axis = _x_axis(r)
    J_x = jnp.zeros((3, nq), q.dtype).at[:, :4].set(jax.jacfwd(_x_axis)(r))
    rows.append(C.blocking_foot(p_F, J_F, call.stance.feet[jnp.clip(blocker, 0)], x_axis, J_x, eta, b, has_blocker))

    place = C.placement_slab if p.contact_rows == "linear" else C.placement
    rows.append(place(p_F, J_F, call.contact_plane, p.contact_height, eta, b, stage == PLACE))
    return rows, inside


def stage_rows(problem: Problem, call: Call, q, kin, jac, stage, inside=None, nearest: bool = True):
    """The rows (8)–(17) at q (25,) for ``stage``: (rows, check mask, extra check value, whether
    the FOI is inside Π_bound). ``inside`` overrides the latter (the validity check of a
    step keeps the boundary rows of the configuration the step started from). By default
    the QP's rows: of (8) only the ``collision_rows`` nearest; ``nearest=False``: all."""
    rows, inside = _row_blocks(problem, call, q, kin, jac, stage, inside, nearest)
    lifting = jnp.asarray(stage) == LIFT
    bal = rows[2]
    n_bal = bal.W.shape[0]
    check = jnp.ones(sum(r_.W.shape[0] for r_ in rows), bool)
    start = sum(r_.W.shape[0] for r_ in rows[:2])
    check = check.at[start:start + n_bal].set(jnp.broadcast_to(~lifting, (n_bal,)))
    extra = jnp.where(lifting, com_margin(call.with_foi, kin.com) + problem.balance_margin, -jnp.inf)
    return C.stack(rows), check, extra, inside


def constraint_margins(problem: Problem, q, stance: Stance, foot, surface, stage) -> dict:
    """For inspection (notebooks/posture_call.ipynb): per group of ``ROW_GROUPS``, the
    largest non-inflated violation g (()) of its rows at q (25,) in ``stage`` (g ≤ 0 holds; the
    closer to 0, the closer the group is to active; units of the group's distance: m,
    m² or rad); -inf for a group with no real rows. Pure and jittable."""
    call = prepare(problem, stance, jnp.asarray(foot), jnp.asarray(surface))
    kin, jac = kinematics_and_jacobians(problem.robot, q)
    rows, _ = _row_blocks(problem, call, q, kin, jac, stage)
    return {name: jnp.max(jnp.where(r.mask, r.violation, -jnp.inf)) for name, r in zip(ROW_GROUPS, rows)}


def holding_torque_ratio(problem: Problem, call: Call, kin, jac, stage):
    """() the torque ratio (``vfi_jax.torques``) at ``kin``/``jac`` of the contacts that hold the
    robot in ``stage``: all of the stance while lifting, all but the FOI after (as
    ``vfi_jax.sim.validate`` holds them), at the feet's contact points (centre − r n)."""
    p, robot, stance = problem.params, problem.robot, call.stance
    holding = stance.in_contact & ~(feet_onehot(call.foot, robot.n_legs) & (jnp.asarray(stage) != LIFT))
    points = kin.feet - robot.foot_radius[:, None] * stance.normals
    mu = p.friction_margin * problem.env.friction[jnp.clip(stance.surface, 0)]
    return torque_ratio(robot, kin, jac, points, stance.normals, holding, mu, p.support.n_generators,
                        p.support.max_normal_force)[0]


def is_valid(problem, call, q, kin, jac, stage, inside=None):
    """() bool: the non-inflated check of q (25,) for ``stage`` (tolerance 1e-12 for round-off),
    and, with a finite ``torque_ratio``, the static joint torques (:func:`holding_torque_ratio`)."""
    rows, check, extra, _ = stage_rows(problem, call, q, kin, jac, stage, inside, nearest=False)
    g = jnp.where(check & rows.mask, rows.violation, -jnp.inf)
    lim = C.joint_limit_violation(q, *configuration_limits(problem.robot))
    ok = (jnp.max(g) <= 1e-12) & (extra <= 1e-12) & (lim <= 1e-12)
    if math.isfinite(problem.params.torque_ratio):
        ok = ok & (holding_torque_ratio(problem, call, kin, jac, stage) <= problem.params.torque_ratio)
    return ok
