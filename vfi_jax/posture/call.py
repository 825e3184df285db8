"""The data of one posture-generator call that stays fixed during the call (``Call``):
the stance, the FOI and target surface, the support polygons with and without the FOI,
the contact plane π_con of the foot centre, the shifting stage's torso target and the
guide pace, built once by :func:`prepare`; and the FOI's distances to π_con and Π_bound."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from vfi_jax.environment import Environment, plane_distance
from vfi_jax.guide import slowest_progress, torso_target
from vfi_jax.posture.types import Problem, Stance
from vfi_jax.support import SupportPolygon, support_polygon


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Call:
    """One call's fixed data (leading batch axes under ``expand``): ``stance``; ``foot`` ()
    int, the FOI; ``surface`` () int, the target surface; ``with_foi``, ``without_foi``: the
    ``support.SupportPolygon`` of the stance with and without the FOI; ``contact_plane`` (8,);
    ``foot_radius`` () (m); ``torso_target`` (3,) (m); ``pace`` ()."""

    stance: Stance
    foot: jax.Array
    surface: jax.Array
    with_foi: SupportPolygon
    without_foi: SupportPolygon
    contact_plane: jax.Array  # (8,) π_con shifted by the foot radius
    foot_radius: jax.Array
    torso_target: jax.Array  # (3,) p*, the shifting stage's torso position (m)
    pace: jax.Array  # () σ up to which U_F may hand the FOI on past its guide's waypoints (guide.slowest_progress)


def foi_distances(env: Environment, call, p_F):
    """Signed distance (m) of the FOI centre p_F (3,) to the contact plane π_con, and to
    each boundary plane of the target patch (V,), with the boundary mask (V,)."""
    bounds, bmask = env.bounds[call.surface], env.bounds_mask[call.surface]
    d_c = plane_distance(p_F, call.contact_plane)
    return d_c, plane_distance(p_F, bounds), bmask


def feet_onehot(foot, n):
    """(n,) bool, true at leg ``foot`` (() int)."""
    return jnp.arange(n) == foot


def _foot_plane(env: Environment, surface, radius):
    """The plane of foot centres in contact with ``surface``: π_con shifted by radius."""
    pi = env.surfaces[surface]
    return pi.at[4].add(radius)


def prepare(problem: Problem, stance: Stance, foot, surface) -> Call:
    """The ``Call`` of moving ``foot`` (() int) of ``stance`` (feet (6, 3)) onto ``surface`` (() int)."""
    p = problem.params
    n_legs = stance.feet.shape[0]
    mu = p.friction_margin * problem.env.friction[jnp.clip(stance.surface, 0)]
    contact_pts = stance.feet - problem.robot.foot_radius[:, None] * stance.normals
    with_foi = support_polygon(contact_pts, stance.normals, stance.in_contact, mu, p.support)
    without = stance.in_contact & ~feet_onehot(foot, n_legs)
    without_foi = support_polygon(contact_pts, stance.normals, without, mu, p.support)
    r = problem.robot.foot_radius[foot]
    target = torso_target(problem.guide, stance.feet, without)
    slowest = slowest_progress(problem.guide, stance.feet, stance.in_contact, foot)
    return Call(stance, foot, surface, with_foi, without_foi, _foot_plane(problem.env, surface, r), r, target, slowest)
