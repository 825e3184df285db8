"""The stages of a posture-generator call (paper §4.2–4.4, plus shifting): each stage's
task Ψ, the criteria that end it, the potential a stalled step fails to lower, and the
placement's success test.

Stages switch on their criteria at the start of an iteration (so a stage whose criterion
already holds is skipped): lifting ends when the CoM is b_d inside Π_without (§4.2);
shifting — our addition, the paper's torso moves only for balance — moves the torso
towards its place on the torso guide for the stance (``guide.torso_target``) with the FOI
still down and the CoM kept in Π_without, and ends within ``shift_tol`` of it, on a
stall, or after ``shift_steps`` steps (0: no shifting, the paper's generator); transition
ends when the FOI is b_d inside Π_bound and within the placement height of π_con
(§4.3); placement when the potential U_F stops decreasing (§4.4), and succeeds if the foot
is then in contact inside the patch.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from vfi_jax import constraints as C
from vfi_jax import geometry
from vfi_jax.environment import contact_line
from vfi_jax.guide import foot_potential
from vfi_jax.posture.call import Call, foi_distances
from vfi_jax.posture.types import LIFT, PLACE, SHIFT, TRANSITION, Problem
from vfi_jax.robot import POS
from vfi_jax.support import com_margin


def _shift_error(call: Call, q):
    """Torso position error p − p* (3,) of the shifting stage and its Jacobian (3, n)."""
    J = jnp.zeros((3, q.shape[0]), q.dtype).at[:, POS].set(jnp.eye(3, dtype=q.dtype))
    return q[POS] - call.torso_target, J


def _capped(e, grad_norm, speed):
    """Task error η_o x̃ (scalar) capped so that the point it moves (CoM, foot or torso)
    is asked for at most ``speed``: the minimum-norm point velocity solving
    ∇x̃ · ṗ = −e has norm |e| / ‖∇x̃‖. ``speed`` (a static float) +∞: no cap, e itself (the
    paper's task; ∞ · 0 would be NaN)."""
    if math.isinf(speed):
        return e
    return jnp.sign(e) * jnp.minimum(jnp.abs(e), speed * grad_norm)


def task(problem: Problem, call: Call, q, kin, jac, stage, inside, eta_o):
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
    U, g_U = jax.value_and_grad(foot_potential)(p_F, leg_path, problem.guide.n_feet_waypoints[call.foot], p.beta,
                                                p.gamma, p.waypoint_handover, call.pace)
    J_U = g_U @ J_F

    # shifting: the torso position → p* (a vector task: no squared-distance stall)
    e_S, J_S = _shift_error(call, q)

    def pick(lift, trans, place):
        return jnp.where(stage == LIFT, lift, jnp.where(stage == TRANSITION, trans, place))

    v = p.task_speed
    outside = (stage == TRANSITION) & ~inside
    sq_grad = lambda D: 2.0 * jnp.sqrt(jnp.maximum(D, 0.0))  # noqa: E731 (‖∇D‖ of a squared distance)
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
    return com_margin(call.without_foi, kin.com) + problem.balance_margin <= -problem.params.b_d


def _transition_done(problem, call, kin):
    p, env = problem.params, problem.env
    d_c, d_bound, bmask = foi_distances(env, call, kin.feet[call.foot])
    inside = jnp.all((d_bound <= -p.b_d) | ~bmask)
    near = d_c**2 - p.contact_height**2 <= -C.sq_buffer_in(p.contact_height, p.b_d)
    return inside & near


def _shift_done(problem, call, q, stall, steps):
    p = problem.params
    near = jnp.sum(_shift_error(call, q)[0] ** 2) <= p.shift_tol**2
    return near | (stall >= p.place_stall) | (steps >= p.shift_steps)


def advance(problem, call, s):
    """The stage (() int) of the next step from state ``s`` (stages whose criterion holds are skipped)."""
    stage = s.stage
    stage = jnp.where((stage == LIFT) & _lift_done(problem, call, s.kin), SHIFT, stage)
    # a stage entered now has no stall history yet
    stall = jnp.where(stage == s.stage, s.stall, 0)
    stage = jnp.where((stage == SHIFT) & _shift_done(problem, call, s.q, stall, s.stage_steps[SHIFT]),
                      TRANSITION, stage)
    return jnp.where((stage == TRANSITION) & _transition_done(problem, call, s.kin), PLACE, stage)


def stage_potential(problem, call, q, kin, stage):
    """() what a stalled step at q (25,) fails to lower: ‖p − p*‖² when shifting, U_F otherwise (m²)."""
    p = problem.params
    U = foot_potential(kin.feet[call.foot], problem.guide.feet[call.foot],
                       problem.guide.n_feet_waypoints[call.foot], p.beta, p.gamma, p.waypoint_handover, call.pace)
    return jnp.where(stage == SHIFT, jnp.sum(_shift_error(call, q)[0] ** 2), U)


def foi_in_contact(problem, call, kin):
    """() bool: the FOI rests on the target surface, within contact_height of π_con, inside Π_bound."""
    p, env = problem.params, problem.env
    d_c, d_bound, bmask = foi_distances(env, call, kin.feet[call.foot])
    return (jnp.abs(d_c) <= p.contact_height + 1e-12) & jnp.all((d_bound <= 1e-12) | ~bmask)
