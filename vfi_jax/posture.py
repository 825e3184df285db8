"""The posture generator (paper §3–5.1): lift, shift, transition and placement stages as
one jit-compiled, vmappable function.

``generate_posture(problem, q0, stance, foot, surface)`` moves the foot of interest (FOI)
``foot`` from its contact in ``stance`` onto contact surface ``surface`` with a sequence
of QPs (6) over q̇, and returns the new stance, its witness posture and the whole-body
trajectory. One while loop runs it (``vfi_jax.batching.while_loop``: vmapped, unfinished
calls are compacted); each iteration is one attempt:

1. build the stage's task Ψ and rows (8)–(17) at the current q and solve QP (6);
2. integrate with eq. (18) at the current τ (τ_max after every accepted step);
3. correct the contact drift with QP (19) and integrate again;
4. check the non-inflated constraints at the result: accept, or back τ off by Δτ (η_o =
   τ_η/τ, the QP is re-solved) — below τ_min the call fails (§5.1).

Stages switch on their criteria at the start of an iteration (so a stage whose criterion
already holds is skipped): lifting ends when the CoM is b_d inside Π_without (§4.2);
shifting — our addition, the paper's torso moves only for balance — moves the torso
towards its place on the torso guide for the stance (``guide.torso_target``) with the FOI
still down and the CoM kept in Π_without, and ends within ``shift_tol`` of it, on a
stall, or after ``shift_steps`` steps (0: no shifting, the paper's generator); transition
ends when the FOI is b_d inside Π_bound and within the placement height of π_con
(§4.3); placement when the potential U_F stops decreasing (§4.4), and succeeds if the foot
is then in contact inside the patch.

Nothing raises inside; failures are ``PostureStatus`` codes, and the trajectory buffer of
a failed call holds the motion up to the failure with ``success = False``.
"""

from __future__ import annotations

import enum
import functools
import typing
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

from vfi_jax import batching
from vfi_jax import config as cfg
from vfi_jax import constraints as C
from vfi_jax import dq, geometry
from vfi_jax.devices import spread
from vfi_jax.environment import Environment, active_obstacles, contact_line, plane_distance
from vfi_jax.guide import GuidePath, desired_orientation, foot_potential, slowest_progress, torso_target
from vfi_jax.qp import Status as QPStatus
from vfi_jax.qp import Backend, cholesky, default_tolerance, solve_posture_qp
from vfi_jax.robot import POS, ROT, Robot, integrate_configuration, kinematics_and_jacobians
from vfi_jax.support import SupportParams, com_margin, support_polygon

LIFT, SHIFT, TRANSITION, PLACE = 0, 1, 2, 3
DEFAULT_PLANNER = cfg.packaged("planner", "default.yaml")


class PostureStatus(enum.IntEnum):
    """Outcome of one posture-generator call (``PostureResult.status``)."""

    SUCCESS = 0
    TAU_MIN = 1  # no valid step down to τ_min (§5.1)
    STEP_LIMIT = 2  # a stage's evaluation limit was reached
    QP_FAILURE = 3  # the QP solver did not return a solution
    NOT_IN_CONTACT = 4  # placement converged with the foot off the surface
    NO_SUPPORT = 5  # no static equilibrium without the FOI: it cannot be lifted
    TRAJECTORY_FULL = 6  # the trajectory buffer is full
    INVALID_START = 7  # q0 violates the non-inflated constraints or the FOI is not in contact
    RUNNING = -1  # internal: the loop has not finished


@dataclass(frozen=True)
class PostureParams:
    """Gains, limits and tolerances of the posture generator (``configs/planner``).

    Units: m, rad, s. See docs/posture.md for the measured choice of each value.
    """

    eta_d: float = 4.0  # VFI gain η_d (1/s)
    b_d: float = 1e-3  # buffer b_d (m; angles: tilt_buffer)
    d_safe: float = 5e-3  # clearance of robot bodies from obstacle faces (m)
    r_sphere: float = 4e-3  # R_sphere, no-sliding radius (m); feet may sink this far
    foot_clearance: float = 0.01  # extra clearance between feet in (9) (m)
    balance_margin: float = 5e-3  # CoM kept this far inside the support polygon (m)
    friction_margin: float = 1.0  # κ: support polygons use κ μ, so a stance never needs more than κ of the friction (ours)
    tilt_max: float = 0.35  # maximum torso tilt from the guide's orientation (rad)
    tilt_buffer: float = 0.01  # (rad)
    contact_height: float = 2e-3  # h of (17): the placed foot centre within h of π_con (m); ≤ R_sphere/√3 (see load)
    tau_max: float = 0.1  # (s)
    tau_min: float = 0.02  # (s)
    delta_tau: float = 0.02  # (s)
    tau_eta: float = 0.5  # η_o = τ_η / τ
    task_speed: float = 0.2  # cap on the point speed a task asks for (m/s), see _task
    lam: float = 0.05  # damping λ of (7)
    alpha: float = 10.0  # slack weight α of (7)
    beta: float = 1.0  # β of U_F
    gamma: float = 0.5  # γ of U_F
    waypoint_handover: float = 0.02  # U_F hands a foot on to the next guide segment this close to an interior waypoint no other foot is behind (m; 0: the paper's)
    lift_steps: int = 60  # evaluation limits (accepted steps per stage)
    shift_steps: int = 40  # at most this many shifting steps (0: no shifting stage)
    shift_tol: float = 5e-3  # shifting ends this close to the torso target (m)
    transition_steps: int = 150
    place_steps: int = 150
    max_attempts: int = 800  # QP (6) solves per call
    place_tol: float = 1e-7  # decrease (m²) of U_F (placement) or ‖p − p*‖² (shifting) under which a step "stalls"
    place_stall: int = 5  # consecutive stalled steps that end placement or shifting
    trajectory_length: int = 400  # T, samples in the trajectory buffer
    blocking: tuple = (-1, 0, 1, -1, 3, 4)  # blocking foot of each leg (-1: none), §4.3
    contact_rows: str = "linear"  # "linear": (11) as a cube, (17) as a slab; "squared": as printed
    qp_backend: str = "ipm"  # vfi_jax.qp.solve_posture_qp's backend: ipm, pallas, cuda (GPU) or jaxopt_osqp
    qp_linalg: str = "auto"  # Newton-matrix factorisation of the IPM (vfi_jax.qp.cholesky; "auto": qp's default)
    qp_compact: bool = True  # vmapped batches compact their unfinished calls and QP solves (vfi_jax.batching)
    qp_restart: bool = False  # restart a QP stopped by its iteration cap with robust steps (vfi_jax.qp)
    support: SupportParams = field(default_factory=lambda: SupportParams(max_normal_force=1.0))

    @property
    def foot_d_safe(self) -> float:
        """Feet may sink R_sphere into a surface (their stance tolerance), so that a
        released foot starts valid and a placed one may rest on its surface."""
        return -self.r_sphere


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Problem:
    """Everything a posture-generator call needs besides the node: robot, environment,
    guide path and parameters (static)."""

    robot: Robot
    env: Environment
    guide: GuidePath
    params: PostureParams = field(metadata=dict(static=True), default=PostureParams())


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Stance:
    """Contacts of the feet (leading batch axes allowed).

    Attributes:
        feet: (6, 3) stance positions p_d of the foot centres (m): on the contact plane,
            one foot radius off the surface.
        normals: (6, 3) outward unit normals of the contact surfaces.
        in_contact: (6,) bool.
        surface: (6,) int surface index (-1: none).
    """

    feet: jax.Array
    normals: jax.Array
    in_contact: jax.Array
    surface: jax.Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PostureResult:
    """Result of one call (leading batch axes under ``expand``).

    Attributes:
        status: () int, a ``PostureStatus``. success: () bool.
        q: (25,) final configuration — the witness posture when successful.
        stance: the new stance (the FOI on the target surface when successful).
        trajectory: (T, 25) accepted configurations, q0 first; rows past ``length``
            repeat the last one. trajectory_stage: (T,) int stage of each sample.
        length: () int, valid samples. stage: () int, the stage reached.
        qp_solves: () int, QPs (6) and (19) solved. backoffs: () int, τ reductions.
        stage_steps: (4,) accepted steps per stage (lift, shift, transition, place). potential: () final U_F (m²).
    """

    status: jax.Array
    success: jax.Array
    q: jax.Array
    stance: Stance
    trajectory: jax.Array
    trajectory_stage: jax.Array
    length: jax.Array
    stage: jax.Array
    qp_solves: jax.Array
    backoffs: jax.Array
    stage_steps: jax.Array
    potential: jax.Array


# ---------------------------------------------------------------------------------
# Per-call data (fixed during the call)
# ---------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _Call:
    stance: Stance
    foot: jax.Array
    surface: jax.Array
    with_foi: object  # SupportPolygon
    without_foi: object
    contact_plane: jax.Array  # (8,) π_con shifted by the foot radius
    foot_radius: jax.Array
    torso_target: jax.Array  # (3,) p*, the shifting stage's torso position (m)
    pace: jax.Array  # () σ up to which U_F may hand the FOI on past its guide's waypoints (guide.slowest_progress)


def _foi_distances(env: Environment, call, p_F):
    """Signed distance (m) of the FOI centre p_F (3,) to the contact plane π_con, and to
    each boundary plane of the target patch (V,), with the boundary mask (V,)."""
    bounds, bmask = env.bounds[call.surface], env.bounds_mask[call.surface]
    d_c = plane_distance(p_F, call.contact_plane)
    return d_c, plane_distance(p_F, bounds), bmask


def _feet_onehot(foot, n):
    return jnp.arange(n) == foot


def _foot_plane(env: Environment, surface, radius):
    """The plane of foot centres in contact with ``surface``: π_con shifted by radius."""
    pi = env.surfaces[surface]
    return pi.at[4].add(radius)


def _prepare(problem: Problem, stance: Stance, foot, surface) -> _Call:
    p = problem.params
    n_legs = stance.feet.shape[0]
    mu = p.friction_margin * problem.env.friction[jnp.clip(stance.surface, 0)]
    contact_pts = stance.feet - problem.robot.foot_radius[:, None] * stance.normals
    with_foi = support_polygon(contact_pts, stance.normals, stance.in_contact, mu, p.support)
    without = stance.in_contact & ~_feet_onehot(foot, n_legs)
    without_foi = support_polygon(contact_pts, stance.normals, without, mu, p.support)
    r = problem.robot.foot_radius[foot]
    target = torso_target(problem.guide, stance.feet, without)
    slowest = slowest_progress(problem.guide, stance.feet, stance.in_contact, foot)
    return _Call(stance, foot, surface, with_foi, without_foi, _foot_plane(problem.env, surface, r), r, target, slowest)


# ---------------------------------------------------------------------------------
# Rows and tasks of one stage at one configuration
# ---------------------------------------------------------------------------------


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


def configuration_limits(robot: Robot):
    """(q_min, q_max) (25,): ±inf for the torso coordinates, the joint limits after."""
    free = jnp.full(7, jnp.inf, robot.joint_lower.dtype)
    return jnp.concatenate([-free, robot.joint_lower]), jnp.concatenate([free, robot.joint_upper])


def _x_axis(r):
    return dq.rotate(r, jnp.array([1.0, 0.0, 0.0], r.dtype))


ROW_GROUPS = ("collision", "self_collision", "balance", "no_sliding", "tilt", "boundary", "blocking_foot",
              "placement")  # the blocks of _row_blocks, in order: eqs. (8), (9), (10), (11), (14), (15), (16), (17)


def _row_blocks(problem: Problem, call: _Call, q, kin, jac, stage, inside=None):
    """The row blocks (8)–(17) at q for ``stage``, in ``ROW_GROUPS`` order, and whether
    the FOI is inside Π_bound (``inside`` overrides it)."""
    p, env, robot = problem.params, problem.env, problem.robot
    n_legs, nq = robot.n_legs, q.shape[0]
    foi = _feet_onehot(call.foot, n_legs)
    stage = jnp.asarray(stage)
    moving = stage >= TRANSITION
    eta, b = p.eta_d, p.b_d

    pts, J_pts, rad, dsafe, pmask = _collision_primitives(robot, kin, jac, p)
    active = active_obstacles(env, pts) & pmask[:, None]
    rows = [C.collision(pts, J_pts, rad, dsafe, env.obstacles, active, eta, b)]

    pairs = tuple((i, j) for i in range(n_legs) for j in range(i + 1, n_legs))
    rho = 2.0 * jnp.max(robot.foot_radius) + p.foot_clearance
    rows.append(C.self_collision(kin.feet, jac.feet, pairs, rho, eta, b))

    # (10): Π_balance = Π_without in every stage (§4.2); while lifting the FOI still
    # carries load, so the check uses Π_with (extra check below) instead of these rows.
    bal = C.balance(kin.com, jac.com, call.without_foi.planes, call.without_foi.mask, p.balance_margin, eta, b)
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
    _, d_bound, bmask = _foi_distances(env, call, p_F)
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


def _rows(problem: Problem, call: _Call, q, kin, jac, stage, inside=None):
    """All rows (8)–(17) at q for ``stage``: (rows, check mask, extra check value, whether
    the FOI is inside Π_bound). ``inside`` overrides the latter (the validity check of a
    step keeps the boundary rows of the configuration the step started from)."""
    p = problem.params
    rows, inside = _row_blocks(problem, call, q, kin, jac, stage, inside)
    lifting = jnp.asarray(stage) == LIFT
    bal = rows[2]
    n_bal = bal.W.shape[0]
    check = jnp.ones(sum(r_.W.shape[0] for r_ in rows), bool)
    start = sum(r_.W.shape[0] for r_ in rows[:2])
    check = check.at[start:start + n_bal].set(jnp.broadcast_to(~lifting, (n_bal,)))
    extra = jnp.where(lifting, com_margin(call.with_foi, kin.com) + p.balance_margin, -jnp.inf)
    return C.stack(rows), check, extra, inside


def constraint_margins(problem: Problem, q, stance: Stance, foot, surface, stage) -> dict:
    """For inspection (notebooks/posture_call.ipynb): per group of ``ROW_GROUPS``, the
    largest non-inflated violation g of its rows at q in ``stage`` (g ≤ 0 holds; the
    closer to 0, the closer the group is to active; units of the group's distance: m,
    m² or rad); -inf for a group with no real rows. Pure and jittable."""
    call = _prepare(problem, stance, jnp.asarray(foot), jnp.asarray(surface))
    kin, jac = kinematics_and_jacobians(problem.robot, q)
    rows, _ = _row_blocks(problem, call, q, kin, jac, stage)
    return {name: jnp.max(jnp.where(r.mask, r.violation, -jnp.inf)) for name, r in zip(ROW_GROUPS, rows)}


def _shift_error(call: _Call, q):
    """Torso position error p − p* (3,) of the shifting stage and its Jacobian (3, n)."""
    J = jnp.zeros((3, q.shape[0]), q.dtype).at[:, POS].set(jnp.eye(3, dtype=q.dtype))
    return q[POS] - call.torso_target, J


def _capped(e, grad_norm, speed):
    """Task error η_o x̃ (scalar) capped so that the point it moves (CoM, foot or torso)
    is asked for at most ``speed``: the minimum-norm point velocity solving
    ∇x̃ · ṗ = −e has norm |e| / ‖∇x̃‖."""
    return jnp.sign(e) * jnp.minimum(jnp.abs(e), speed * grad_norm)


def _task(problem: Problem, call: _Call, q, kin, jac, stage, inside, eta_o):
    """Task Jacobian (3, n) and scaled error (3,) of Ψ for ``stage`` (§4.2–4.4; rows a
    stage does not use are zero), and U_F.

    The errors are η_o x̃ as in the paper, but capped (``_capped``) at ``task_speed``: the
    squared distances of U_F and Ψ_L grow with the square of the distance, and a far guide
    end or centroid asked for 1–2 m/s — steps of 10–15 cm at τ_max whose linearisation
    then failed the check at every τ (seen on gap_crossing, docs/posture.md)."""
    p, env = problem.params, problem.env
    nq = q.shape[0]
    zero = (jnp.zeros(nq, q.dtype), jnp.zeros((), q.dtype))
    # lifting: D(p_C, l_cent) → 0
    D_L, J_L = geometry.point_line_sq(kin.com, jac.com, call.without_foi.centroid_line)
    # transition: D(p_F, π_con) → 0 and, outside the boundaries, D(p_F, l_con) → 0
    p_F, J_F = kin.feet[call.foot], jac.feet[call.foot]
    # Ψ_Tr drives the *signed* distance to π_con to zero rather than its square (§4.3
    # writes D̃): the square's gradient vanishes at the plane, and under the damping λ the
    # approach stalls millimetres short (docs/posture.md, measured on the wall test)
    d_c, J_c = geometry.point_plane(p_F, J_F, call.contact_plane)
    l_con = contact_line(env, call.surface)
    D_l, J_l = geometry.point_line_sq(p_F, J_F, l_con)
    # placement: U_F
    leg_path = problem.guide.feet[call.foot]
    U, g_U = jax.value_and_grad(foot_potential)(p_F, leg_path, problem.guide.n_feet_waypoints[call.foot], p.beta, p.gamma,
                                                p.waypoint_handover, call.pace)
    J_U = g_U @ J_F

    # shifting: the torso position → p* (a vector task: no squared-distance stall)
    e_S, J_S = _shift_error(call, q)

    def pick(lift, trans, place):
        return jnp.where(stage == LIFT, lift, jnp.where(stage == TRANSITION, trans, place))

    v = p.task_speed
    outside = (stage == TRANSITION) & ~inside
    sq_grad = lambda D: 2.0 * jnp.sqrt(jnp.maximum(D, 0.0))  # ‖∇D‖ of a squared distance
    row0 = pick(_capped(eta_o * D_L, sq_grad(D_L), v), _capped(eta_o * d_c, 1.0, v),
                _capped(eta_o * U, jnp.linalg.norm(g_U), v))
    J = jnp.stack([pick(J_L, J_c, J_U), jnp.where(outside, J_l, zero[0]), zero[0]])
    e = jnp.stack([row0, jnp.where(outside, _capped(eta_o * D_l, sq_grad(D_l), v), zero[1]), zero[1]])
    e_S = eta_o * e_S * jnp.minimum(1.0, v / jnp.maximum(eta_o * jnp.linalg.norm(e_S), 1e-300))
    shifting = stage == SHIFT
    J = jnp.where(shifting, J_S, J)
    e = jnp.where(shifting, e_S, e)
    return J, e, U


def _lift_done(problem, call, kin):
    return com_margin(call.without_foi, kin.com) + problem.params.balance_margin <= -problem.params.b_d


def _transition_done(problem, call, kin):
    p, env = problem.params, problem.env
    d_c, d_bound, bmask = _foi_distances(env, call, kin.feet[call.foot])
    inside = jnp.all((d_bound <= -p.b_d) | ~bmask)
    near = d_c**2 - p.contact_height**2 <= -C.sq_buffer_in(p.contact_height, p.b_d)
    return inside & near


def _shift_done(problem, call, q, stall, steps):
    p = problem.params
    near = jnp.sum(_shift_error(call, q)[0] ** 2) <= p.shift_tol**2
    return near | (stall >= p.place_stall) | (steps >= p.shift_steps)


def _advance(problem, call, s):
    """The stage of the next step from state ``s`` (stages whose criterion holds are skipped)."""
    stage = s.stage
    stage = jnp.where((stage == LIFT) & _lift_done(problem, call, s.kin), SHIFT, stage)
    # a stage entered now has no stall history yet
    stall = jnp.where(stage == s.stage, s.stall, 0)
    stage = jnp.where((stage == SHIFT) & _shift_done(problem, call, s.q, stall, s.stage_steps[SHIFT]), TRANSITION, stage)
    return jnp.where((stage == TRANSITION) & _transition_done(problem, call, s.kin), PLACE, stage)


def _stage_potential(problem, call, q, kin, stage):
    """What a stalled step fails to lower: ‖p − p*‖² when shifting, U_F otherwise (m²)."""
    p = problem.params
    U = foot_potential(kin.feet[call.foot], problem.guide.feet[call.foot],
                       problem.guide.n_feet_waypoints[call.foot], p.beta, p.gamma, p.waypoint_handover, call.pace)
    return jnp.where(stage == SHIFT, jnp.sum(_shift_error(call, q)[0] ** 2), U)


def _valid(problem, call, q, kin, jac, stage, inside=None):
    """Non-inflated check of q for ``stage`` (tolerance 1e-12 for round-off)."""
    rows, check, extra, _ = _rows(problem, call, q, kin, jac, stage, inside)
    g = jnp.where(check & rows.mask, rows.violation, -jnp.inf)
    lim = C.joint_limit_violation(q, *configuration_limits(problem.robot))
    return (jnp.max(g) <= 1e-12) & (extra <= 1e-12) & (lim <= 1e-12)


# ---------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _State:
    q: jax.Array
    kin: object
    jac: object
    stage: jax.Array
    stage_steps: jax.Array
    tau: jax.Array
    status: jax.Array
    traj: jax.Array
    traj_stage: jax.Array
    length: jax.Array
    attempts: jax.Array
    qp_solves: jax.Array
    backoffs: jax.Array
    U_prev: jax.Array
    stall: jax.Array
    warm: jax.Array


def _qp_usable(res):
    """Whether a QP (6)/(19) result is used. Solved ones are; so is an iterate where the
    solver stopped at its iteration limit or at a non-finite Newton step next to the
    optimum (the ill-conditioned last IPM steps of large QPs, docs/qp.md) when it is
    primal feasible (residual ≤ tol) and nearly stationary (dual residual ≤ min(10³ tol,
    10⁻³)): its q̇ keeps every VFI row, and the step is checked like any other."""
    tol = default_tolerance(res.qd.dtype)
    stopped = (res.status == QPStatus.MAX_ITER) | (res.status == QPStatus.NUMERICAL_ERROR)
    near = (res.primal_residual <= tol) & (res.dual_residual <= min(1e3 * tol, 1e-3))
    return (res.status == QPStatus.SOLVED) | (stopped & near)


def _drift(problem, call, q_plus, stage, eta_o, tau):
    """QP (19) at q⁺: pull the contact feet back to their stance points, then integrate."""
    p, robot = problem.params, problem.robot
    kin, jac = kinematics_and_jacobians(robot, q_plus)
    foi = _feet_onehot(call.foot, robot.n_legs)
    in_contact = call.stance.in_contact & ~(foi & (stage >= TRANSITION))
    D, J = geometry.point_point_sq(kin.feet, jac.feet, call.stance.feet)
    D = jnp.where(in_contact, D, 0.0)
    J = jnp.where(in_contact[:, None], J, 0.0)
    nq = q_plus.shape[0]
    a_eq, b_eq = C.unit_quaternion(q_plus)
    W = jnp.zeros((1, nq), q_plus.dtype)
    res = solve_posture_qp(
        J, eta_o * D, p.lam, 0.0, W, jnp.full(1, C.BIG), jnp.zeros(1),
        jnp.full(nq, -jnp.inf), jnp.full(nq, jnp.inf), a_eq, b_eq, backend=p.qp_backend,
        linalg=p.qp_linalg, compact=p.qp_compact, restart=p.qp_restart,
    )
    ok = _qp_usable(res)
    return integrate_configuration(q_plus, jnp.where(ok, res.qd, 0.0), tau), ok


def _step(problem: Problem, call: _Call, s: _State) -> _State:
    p, robot = problem.params, problem.robot
    stage = _advance(problem, call, s)
    entered = stage != s.stage
    U_prev = jnp.where(entered, jnp.inf, s.U_prev)
    stall_prev = jnp.where(entered, 0, s.stall)
    eta_o = p.tau_eta / s.tau

    rows, _, _, inside = _rows(problem, call, s.q, s.kin, s.jac, stage)
    J_task, e_task, U = _task(problem, call, s.q, s.kin, s.jac, stage, inside, eta_o)
    a_eq, b_eq = C.unit_quaternion(s.q)
    lo, hi = C.velocity_bounds(s.q, *configuration_limits(robot), p.eta_d, p.b_d)
    res = solve_posture_qp(
        J_task, e_task, p.lam, p.alpha, rows.W, rows.w, rows.s_max, lo, hi, a_eq, b_eq,
        x0=s.warm, backend=p.qp_backend, linalg=p.qp_linalg, compact=p.qp_compact, restart=p.qp_restart,
    )
    qp_ok = _qp_usable(res)
    q_plus = integrate_configuration(s.q, res.qd, s.tau)
    q_new, drift_ok = _drift(problem, call, q_plus, stage, eta_o, s.tau)
    kin_new, jac_new = kinematics_and_jacobians(robot, q_new)
    valid = qp_ok & drift_ok & _valid(problem, call, q_new, kin_new, jac_new, stage, inside)

    # shifting / placement convergence on the accepted step
    tracked = (stage == SHIFT) | (stage == PLACE)
    U_new = _stage_potential(problem, call, q_new, kin_new, stage)
    stalled = tracked & (U_prev - U_new < p.place_tol)
    stall = jnp.where(valid, jnp.where(stalled, stall_prev + 1, 0), stall_prev)

    accept = valid
    q = jnp.where(accept, q_new, s.q)
    kin = jax.tree.map(lambda a, b: jnp.where(accept, a, b), kin_new, s.kin)
    jac = jax.tree.map(lambda a, b: jnp.where(accept, a, b), jac_new, s.jac)
    T = s.traj.shape[0]
    idx = jnp.minimum(s.length, T - 1)
    traj = jnp.where(accept, s.traj.at[idx].set(q_new), s.traj)
    traj_stage = jnp.where(accept, s.traj_stage.at[idx].set(stage.astype(s.traj_stage.dtype)), s.traj_stage)
    length = s.length + accept.astype(s.length.dtype)
    stage_steps = s.stage_steps.at[stage].add(accept.astype(s.stage_steps.dtype))
    tau = jnp.where(accept, p.tau_max, s.tau - p.delta_tau)

    # the lifting and transition limits are failures; shifting just ends (_advance)
    limits = jnp.array([p.lift_steps, p.shift_steps + 1, p.transition_steps, p.place_steps])
    place_end = (stage == PLACE) & ((stall >= p.place_stall) | (stage_steps[PLACE] >= p.place_steps))
    status = s.status
    status = jnp.where(~qp_ok & (res.status != QPStatus.MAX_ITER), PostureStatus.QP_FAILURE, status)
    # no valid step down to τ_min fails the call — except when shifting, which just ends
    blocked = ~accept & (tau < p.tau_min - 1e-12)
    shift_blocked = blocked & (stage == SHIFT)
    stall = jnp.where(shift_blocked, p.place_stall, stall)
    status = jnp.where(blocked & ~shift_blocked, PostureStatus.TAU_MIN, status)
    status = jnp.where((stage < PLACE) & (stage_steps[stage] >= limits[stage]), PostureStatus.STEP_LIMIT, status)
    status = jnp.where(accept & (length >= T), PostureStatus.TRAJECTORY_FULL, status)
    status = jnp.where(s.attempts + 1 >= p.max_attempts, PostureStatus.STEP_LIMIT, status)
    # the end of placement decides success, unless something else failed first
    in_contact = _in_contact(problem, call, kin)
    status = jnp.where((status == PostureStatus.RUNNING) & place_end,
                       jnp.where(in_contact, PostureStatus.SUCCESS, PostureStatus.NOT_IN_CONTACT), status)
    warm = jnp.where(accept & qp_ok, jnp.concatenate([res.qd, res.s]), s.warm)
    return _State(
        q=q, kin=kin, jac=jac, stage=stage, stage_steps=stage_steps, tau=jnp.where(accept | shift_blocked, p.tau_max, tau),
        status=status.astype(s.status.dtype), traj=traj, traj_stage=traj_stage, length=length,
        attempts=s.attempts + 1, qp_solves=s.qp_solves + 2, backoffs=s.backoffs + (~accept).astype(s.backoffs.dtype),
        U_prev=jnp.where(accept & tracked, U_new, U_prev), stall=stall, warm=warm,
    )


def _in_contact(problem, call, kin):
    """The FOI rests on the target surface: within contact_height of π_con, inside Π_bound."""
    p, env = problem.params, problem.env
    d_c, d_bound, bmask = _foi_distances(env, call, kin.feet[call.foot])
    return (jnp.abs(d_c) <= p.contact_height + 1e-12) & jnp.all((d_bound <= 1e-12) | ~bmask)


def generate_posture(problem: Problem, q0, stance: Stance, foot, surface) -> PostureResult:
    """Move foot ``foot`` of ``stance`` onto surface ``surface`` from configuration ``q0``.

    Args:
        problem: robot, environment, guide path and parameters.
        q0: (25,) start configuration, satisfying the stance (feet within R_sphere).
        stance: the current stance; ``foot`` must be in contact in it.
        foot: () int, the FOI (index into the robot's legs).
        surface: () int, the target contact surface.
    Returns a :class:`PostureResult`. Pure; jit it, and vmap it through ``expand``.
    """
    p, robot = problem.params, problem.robot
    q0 = jnp.asarray(q0)
    foot, surface = jnp.asarray(foot), jnp.asarray(surface)
    call = _prepare(problem, stance, foot, surface)
    kin, jac = kinematics_and_jacobians(robot, q0)
    T, nq = p.trajectory_length, q0.shape[0]
    ok_start = stance.in_contact[foot] & _valid(problem, call, q0, kin, jac, LIFT)
    status0 = jnp.where(ok_start, PostureStatus.RUNNING, PostureStatus.INVALID_START)
    status0 = jnp.where(ok_start & ~call.without_foi.feasible, PostureStatus.NO_SUPPORT, status0)
    n_rows = _rows(problem, call, q0, kin, jac, LIFT)[0].W.shape[0]
    s0 = _State(
        q=q0, kin=kin, jac=jac, stage=jnp.asarray(LIFT), stage_steps=jnp.zeros(4, jnp.int32),
        tau=jnp.asarray(p.tau_max, q0.dtype), status=jnp.asarray(status0, jnp.int32),
        traj=jnp.tile(q0, (T, 1)), traj_stage=jnp.zeros(T, jnp.int32), length=jnp.asarray(1, jnp.int32),
        attempts=jnp.asarray(0, jnp.int32), qp_solves=jnp.asarray(0, jnp.int32),
        backoffs=jnp.asarray(0, jnp.int32), U_prev=jnp.asarray(jnp.inf, q0.dtype),
        stall=jnp.asarray(0, jnp.int32), warm=jnp.zeros(nq + n_rows, q0.dtype),
    )
    # vmapped (``expand``), the calls that are still running are gathered into smaller
    # batches as the others finish (``qp_compact``; vfi_jax.batching, docs/posture.md)
    running = lambda ops, s: s.status == PostureStatus.RUNNING  # noqa: E731
    if p.qp_compact:
        s = batching.while_loop(running, lambda ops, s: _step(*ops, s), (problem, call), s0)
    else:
        s = jax.lax.while_loop(lambda s: running(None, s), lambda s: _step(problem, call, s), s0)
    success = s.status == PostureStatus.SUCCESS
    # the new stance: the FOI's contact projected onto the contact plane
    p_F = s.kin.feet[foot]
    n_c = dq.plane_normal(call.contact_plane)
    d_c = plane_distance(p_F, call.contact_plane)
    placed = p_F - d_c * n_c
    new = Stance(
        feet=jnp.where(success, stance.feet.at[foot].set(placed), stance.feet),
        normals=jnp.where(success, stance.normals.at[foot].set(n_c), stance.normals),
        in_contact=stance.in_contact,
        surface=jnp.where(success, stance.surface.at[foot].set(surface.astype(stance.surface.dtype)), stance.surface),
    )
    U = foot_potential(p_F, problem.guide.feet[foot], problem.guide.n_feet_waypoints[foot], p.beta, p.gamma,
                       p.waypoint_handover, call.pace)
    traj = jnp.where((jnp.arange(T) < s.length)[:, None], s.traj, s.q)
    return PostureResult(
        status=s.status, success=success, q=s.q, stance=new, trajectory=traj,
        trajectory_stage=s.traj_stage, length=s.length, stage=s.stage, qp_solves=s.qp_solves,
        backoffs=s.backoffs, stage_steps=s.stage_steps, potential=U,
    )


def expand(problem: Problem, q, stance: Stance, feet, surfaces, devices="auto") -> PostureResult:
    """One posture-generator call per row: q (B, 25), stance fields (B, 6, ...), feet
    (B,), surfaces (B,) → a ``PostureResult`` with leading axis B (``jax.vmap``). The
    batch is split over ``devices`` of the default backend (all for "auto"; on a CPU one
    per core, ``vfi_jax.devices``)."""
    return _expand(problem, q, stance, feet, surfaces, devices=devices)


@functools.partial(jax.jit, static_argnames="devices")
def _expand(problem, q, stance, feet, surfaces, devices="auto"):
    calls = jax.vmap(generate_posture, in_axes=(None, 0, 0, 0, 0))
    return spread(calls, (problem, q, stance, feet, surfaces), (False, True, True, True, True), devices)


generate_posture_jit = jax.jit(generate_posture)


# ---------------------------------------------------------------------------------
# Configuration (configs/planner/*.yaml)
# ---------------------------------------------------------------------------------

_F, _P, _I = cfg.Float(), cfg.Float(positive=True), cfg.Int(min=1)
_POSTURE_FIELDS = {
    "eta_d": _P, "b_d": _P, "d_safe": cfg.Float(min=0.0), "r_sphere": _P,
    "foot_clearance": cfg.Float(min=0.0), "balance_margin": cfg.Float(min=0.0),
    "friction_margin": cfg.Float(positive=True, max=1.0),
    "tilt_max": cfg.Float(positive=True, max=3.14159), "tilt_buffer": _P, "contact_height": _P,
    "tau_max": _P, "tau_min": _P, "delta_tau": _P, "tau_eta": cfg.Float(positive=True, max=1.0),
    "task_speed": _P, "lam": cfg.Float(min=0.0), "alpha": cfg.Float(min=0.0), "beta": cfg.Float(min=0.0),
    "gamma": cfg.Float(min=0.0), "waypoint_handover": cfg.Float(min=0.0), "lift_steps": _I, "shift_steps": cfg.Int(min=0), "shift_tol": _P,
    "transition_steps": _I, "place_steps": _I,
    "max_attempts": _I, "place_tol": cfg.Float(min=0.0), "place_stall": _I,
    "trajectory_length": cfg.Int(min=2), "contact_rows": cfg.Str(choices=("linear", "squared")),
    "blocking": cfg.Table(cfg.Nullable(cfg.Str())),
}
POSTURE_SCHEMA = cfg.Record({k: cfg.Field(v, None) for k, v in _POSTURE_FIELDS.items()})
PLANNER_SCHEMA = cfg.Record({
    "posture": POSTURE_SCHEMA,
    "support": cfg.Field(cfg.Record({
        "n_directions": cfg.Field(cfg.Int(min=3), None), "n_generators": cfg.Field(cfg.Int(min=3), None),
        "max_normal_force": cfg.Field(cfg.Nullable(_P), None), "box": cfg.Field(_P, None),
    }), {}),
    "qp": cfg.Field(cfg.Record({
        "backend": cfg.Field(cfg.Str(choices=typing.get_args(Backend)), None),
        "linalg": cfg.Field(cfg.Str(choices=("auto",) + cholesky.METHODS), None),
        "compact": cfg.Field(cfg.Bool(), None),
        "restart": cfg.Field(cfg.Bool(), None),
    }), {}),
})


def posture_params_from_dict(data: dict, leg_names, source="<dict>") -> PostureParams:
    """PostureParams from a validated planner config (``PLANNER_SCHEMA``); missing keys
    keep the dataclass defaults; ``blocking`` names legs of ``leg_names``."""
    post = {k: v for k, v in data["posture"].items() if v is not None}
    if "blocking" in post:
        blocking = post.pop("blocking")
        unknown = [k for k in list(blocking) + [v for v in blocking.values() if v] if k not in leg_names]
        if unknown:
            raise cfg.ConfigError(source, "posture.blocking", f"unknown leg {unknown[0]!r} (legs: {', '.join(leg_names)})")
        post["blocking"] = tuple(leg_names.index(blocking[n]) if blocking.get(n) else -1 for n in leg_names)
    sup = {k: v for k, v in data.get("support", {}).items() if v is not None}
    if "max_normal_force" in data.get("support", {}) and data["support"]["max_normal_force"] is None:
        sup["max_normal_force"] = float("inf")
    for key in ("backend", "linalg", "compact", "restart"):
        if data.get("qp", {}).get(key) is not None:
            post[f"qp_{key}"] = data["qp"][key]
    if post.get("qp_restart") and post.get("qp_backend") in ("pallas", "cuda"):
        raise cfg.ConfigError(source, "qp.restart", f"the '{post['qp_backend']}' backend runs without restart; "
                              "expected false (or the ipm backend)")
    params = PostureParams(**post, support=SupportParams(**sup))
    # the witness must be a valid start for the next call, whose no-sliding rows (11)
    # centre the placed foot on its projection onto π_con: so h must fit inside them
    h_max = params.r_sphere / 3**0.5 if params.contact_rows == "linear" else params.r_sphere
    if params.contact_height > h_max:
        raise cfg.ConfigError(source, "posture.contact_height",
                              f"expected ≤ {h_max:.6g} m (R_sphere{'/√3' if params.contact_rows == 'linear' else ''}, "
                              f"so a placed foot satisfies (11) of the next call), got {params.contact_height}")
    if params.tau_min > params.tau_max:
        raise cfg.ConfigError(source, "posture.tau_min", f"expected τ_min ≤ τ_max = {params.tau_max}, got {params.tau_min}")
    return params


def load_posture_params(path=DEFAULT_PLANNER, leg_names=("L1", "L2", "L3", "R1", "R2", "R3"),
                        overrides=None, overrides_source=None) -> PostureParams:
    """Read a planner YAML (``configs/planner/default.yaml``) into :class:`PostureParams`;
    a bad file raises :class:`vfi_jax.config.ConfigError` naming the key. ``overrides``
    (a ``POSTURE_SCHEMA``-validated dict, e.g. a scenario's ``posture:`` section, read
    from ``overrides_source``) replaces the file's ``posture:`` values it sets."""
    data = cfg.load(path, PLANNER_SCHEMA)
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    if not given:
        return posture_params_from_dict(data, tuple(leg_names), str(path))
    data = {**data, "posture": {**data["posture"], **given}}
    return posture_params_from_dict(data, tuple(leg_names), f"{overrides_source} (over {path})")
