"""The posture-generator call (paper §3–5.1): ``generate_posture`` and its batched form
``expand``, one jit-compiled, vmappable function.

``generate_posture(problem, q0, stance, foot, surface)`` moves the foot of interest (FOI)
``foot`` from its contact in ``stance`` onto contact surface ``surface`` with a sequence
of QPs (6) over q̇, and returns the new stance, its witness posture and the whole-body
trajectory. One while loop runs it (``vfi_jax.batching.while_loop``: vmapped, unfinished
calls are compacted); each iteration is one attempt (``_step``):

1. build the stage's task Ψ and rows (8)–(17) at the current q and solve QP (6);
2. integrate with eq. (18) at the current τ (τ_max after every accepted step);
3. correct the contact drift with QP (19) and integrate again;
4. check the non-inflated constraints at the result: accept, or back τ off by Δτ (η_o =
   τ_η/τ, the QP is re-solved) — below τ_min the call fails (§5.1).

The stages and their switching criteria: ``vfi_jax.posture.stages``; the rows:
``vfi_jax.posture.rows``. Nothing raises inside; failures are ``PostureStatus`` codes, and
the trajectory buffer of a failed call holds the motion up to the failure with
``success = False``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from vfi_jax import batching, dq, geometry
from vfi_jax import constraints as C
from vfi_jax.devices import spread
from vfi_jax.environment import plane_distance
from vfi_jax.guide import foot_potential
from vfi_jax.posture.call import Call, feet_onehot, prepare
from vfi_jax.posture.rows import configuration_limits, is_valid, stage_rows
from vfi_jax.posture.stages import advance, foi_in_contact, stage_potential, task
from vfi_jax.posture.types import (
    DATA_PARAMS,
    LIFT,
    PLACE,
    SHIFT,
    TRANSITION,
    PostureResult,
    PostureStatus,
    Problem,
    Stance,
)
from vfi_jax.qp import Status as QPStatus
from vfi_jax.qp import default_tolerance, solve_posture_qp
from vfi_jax.robot import integrate_configuration, kinematics_and_jacobians


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _State:
    """The loop state of one call: q (25,) and its ``Kinematics`` kin and Jacobians jac;
    stage () int, stage_steps (4,) accepted steps per stage, tau () (s), status () int;
    traj (T, 25) and traj_stage (T,) the accepted samples, length () of them; attempts,
    qp_solves, backoffs () counters; U_prev () the last accepted stage potential (m²),
    stall () stalled steps in a row; warm (25 + rows,) the warm start (q̇, s) of QP (6)."""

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
    """QP (19) at q⁺ (25,): pull the contact feet back to their stance points, then
    integrate; (q (25,), whether the QP result was usable)."""
    p, robot = problem.params, problem.robot
    kin, jac = kinematics_and_jacobians(robot, q_plus)
    foi = feet_onehot(call.foot, robot.n_legs)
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


def _step(problem: Problem, call: Call, s: _State) -> _State:
    """One attempt (items 1–4 of the module docstring) from state ``s``."""
    p, robot = problem.params, problem.robot
    stage = advance(problem, call, s)
    entered = stage != s.stage
    U_prev = jnp.where(entered, jnp.inf, s.U_prev)
    stall_prev = jnp.where(entered, 0, s.stall)
    eta_o = p.tau_eta / s.tau

    rows, _, _, inside = stage_rows(problem, call, s.q, s.kin, s.jac, stage)
    J_task, e_task, U = task(problem, call, s.q, s.kin, s.jac, stage, inside, eta_o)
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
    valid = qp_ok & drift_ok & is_valid(problem, call, q_new, kin_new, jac_new, stage, inside)

    # shifting / placement convergence on the accepted step
    tracked = (stage == SHIFT) | (stage == PLACE)
    U_new = stage_potential(problem, call, q_new, kin_new, stage)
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

    # the lifting and transition limits are failures; shifting just ends (advance)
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
    in_contact = foi_in_contact(problem, call, kin)
    status = jnp.where((status == PostureStatus.RUNNING) & place_end,
                       jnp.where(in_contact, PostureStatus.SUCCESS, PostureStatus.NOT_IN_CONTACT), status)
    warm = jnp.where(accept & qp_ok, jnp.concatenate([res.qd, res.s]), s.warm)
    return _State(
        q=q, kin=kin, jac=jac, stage=stage, stage_steps=stage_steps,
        tau=jnp.where(accept | shift_blocked, p.tau_max, tau),
        status=status.astype(s.status.dtype), traj=traj, traj_stage=traj_stage, length=length,
        attempts=s.attempts + 1, qp_solves=s.qp_solves + 2, backoffs=s.backoffs + (~accept).astype(s.backoffs.dtype),
        U_prev=jnp.where(accept & tracked, U_new, U_prev), stall=stall, warm=warm,
    )


def initial_state(problem: Problem, call: Call, q0) -> _State:
    """The loop state before the first attempt of ``call`` from q0 (25,): stage LIFT at
    τ_max, status RUNNING, or INVALID_START / NO_SUPPORT when the start is not valid or the
    stance without the FOI cannot hold the robot."""
    p, robot = problem.params, problem.robot
    kin, jac = kinematics_and_jacobians(robot, q0)
    T, nq = p.trajectory_length, q0.shape[0]
    ok_start = call.stance.in_contact[call.foot] & is_valid(problem, call, q0, kin, jac, LIFT)
    status0 = jnp.where(ok_start, PostureStatus.RUNNING, PostureStatus.INVALID_START)
    status0 = jnp.where(ok_start & ~call.without_foi.feasible, PostureStatus.NO_SUPPORT, status0)
    n_rows = stage_rows(problem, call, q0, kin, jac, LIFT)[0].W.shape[0]
    return _State(
        q=q0, kin=kin, jac=jac, stage=jnp.asarray(LIFT), stage_steps=jnp.zeros(4, jnp.int32),
        tau=jnp.asarray(p.tau_max, q0.dtype), status=jnp.asarray(status0, jnp.int32),
        traj=jnp.tile(q0, (T, 1)), traj_stage=jnp.zeros(T, jnp.int32), length=jnp.asarray(1, jnp.int32),
        attempts=jnp.asarray(0, jnp.int32), qp_solves=jnp.asarray(0, jnp.int32),
        backoffs=jnp.asarray(0, jnp.int32), U_prev=jnp.asarray(jnp.inf, q0.dtype),
        stall=jnp.asarray(0, jnp.int32), warm=jnp.zeros(nq + n_rows, q0.dtype),
    )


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
    p = problem.params
    if any(getattr(p, name) is not None for name in DATA_PARAMS):
        raise ValueError(f"a Problem's params carry {', '.join(DATA_PARAMS)} as None (their values are the Problem's "
                         "own fields): build it with make_problem, or replace its params from problem.params")
    q0 = jnp.asarray(q0)
    foot, surface = jnp.asarray(foot), jnp.asarray(surface)
    call = prepare(problem, stance, foot, surface)
    s0 = initial_state(problem, call, q0)
    # vmapped (``expand``), the calls that are still running are gathered into smaller
    # batches as the others finish (``qp_compact``; vfi_jax.batching, docs/posture.md)
    running = lambda ops, s: s.status == PostureStatus.RUNNING  # noqa: E731
    if p.qp_compact:
        s = batching.while_loop(running, lambda ops, s: _step(ops[0], ops[1], s), (problem, call), s0)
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
    traj = jnp.where((jnp.arange(s.traj.shape[0]) < s.length)[:, None], s.traj, s.q)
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
    return expand_jit(problem, q, stance, feet, surfaces, devices=devices)


@functools.partial(jax.jit, static_argnames="devices")
def expand_jit(problem, q, stance, feet, surfaces, devices="auto"):
    """``expand`` itself, jitted (``devices`` static): ``.lower(...).compile()`` gives an
    AOT-compiled expand (the planner's)."""
    calls = jax.vmap(generate_posture, in_axes=(None, 0, 0, 0, 0))
    return spread(calls, (problem, q, stance, feet, surfaces), (False, True, True, True, True), devices)


@functools.partial(jax.jit, static_argnames="devices")
def expand_mixed_jit(problems, which, q, stance, feet, surfaces, devices="auto"):
    """``expand`` over the rows of several problems of one shape and parameters (several
    scenarios padded alike, ``vfi_jax.scenario.pad_to_common``): ``problems`` a Problem
    whose array leaves have a leading axis S (:func:`stack_problems`), ``which`` (B,) int the
    problem of each row; the other arguments and the result as ``expand``'s."""
    calls = jax.vmap(generate_posture, in_axes=(0, 0, 0, 0, 0))
    rows = jax.tree.map(lambda x: x[which], problems)
    return spread(calls, (rows, q, stance, feet, surfaces), (True,) * 5, devices)


def stack_problems(problems) -> Problem:
    """S problems of one shape and parameters → one Problem whose array leaves have a
    leading axis S (:func:`expand_mixed_jit`). Raises ``ValueError`` where they differ in
    structure (parameters, waypoint counts) or shapes."""
    problems = list(problems)
    if len({jax.tree.structure(p) for p in problems}) != 1 or len(
            {tuple(leaf.shape for leaf in jax.tree.leaves(p)) for p in problems}) != 1:
        raise ValueError("stack_problems: the problems differ in parameters or shapes (pad them alike first)")
    return jax.tree.map(lambda *x: jnp.stack(x), *problems)


generate_posture_jit = jax.jit(generate_posture)  # one call, jitted (README's example)
