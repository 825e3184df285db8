"""VFI rows of the posture generator, eqs. (8)–(17) of the paper.

Every constraint family is a pure function returning :class:`Rows` — the linear
inequality on q̇ with its slack cap and what the non-inflated check needs — so that the
posture stage only stacks them (as mink's ``solve_ik`` stacks its limits).

The two VFI forms (paper §3, eqs. 3–5), for a distance d with d̃ = d − d_safe:

- keep out (safe while d̃ ≥ 0):  −J q̇ ≤ η_d (d̃ − b) + s,   0 ≤ s ≤ max(0, −η_d (d̃ − b));
- keep in  (safe while d̃ ≤ 0):   J q̇ ≤ −η_d (d̃ + b) + s,   0 ≤ s ≤ max(0,  η_d (d̃ + b)).

The slack caps are those of §3 (the per-type reading of eq. 13): they make q̇ = 0 always
feasible and, inside the buffer, turn the row into "do not get closer". Each row also
carries its *violation* g (g = −d̃ for keep-out, g = d̃ for keep-in): the configuration
respects the non-inflated boundary iff g ≤ 0 (§3, "terminate if the non-inflated
boundaries are crossed").

Buffers are lengths (m) for distance rows; rows on squared distances (11, 9, 17) use the
same length buffer mapped to the squared domain at the safe radius ρ:
b_D = (ρ + b)² − ρ² (keep out) or ρ² − (ρ − b)² (keep in). The tilt rows (14) use an
angle buffer mapped the same way through f(φ) = 2 − 2 cos φ.

Padded / inactive rows are W = 0, w = BIG, s_max = 0, g = −inf: they change nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import dq, geometry

BIG = 1e6  # right-hand side of an inactive row


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Rows:
    """A block of VFI rows W q̇ ≤ w + s with 0 ≤ s ≤ s_max.

    Attributes:
        W: (k, n) row Jacobians. w: (k,) right-hand sides. s_max: (k,) slack caps.
        violation: (k,) g, the non-inflated check is g ≤ 0 (m, m² or dimensionless).
        mask: (k,) bool, real rows.
    """

    W: jax.Array
    w: jax.Array
    s_max: jax.Array
    violation: jax.Array
    mask: jax.Array

    def masked(self, mask) -> Rows:
        """The same rows with ``mask`` (k,) or a scalar and-ed into their mask."""
        m = self.mask & mask
        return Rows(
            W=jnp.where(m[:, None], self.W, 0.0),
            w=jnp.where(m, self.w, BIG),
            s_max=jnp.where(m, self.s_max, 0.0),
            violation=jnp.where(m, self.violation, -jnp.inf),
            mask=m,
        )


def keep_out(d_tilde, J, eta, b, mask=True) -> Rows:
    """Rows −J q̇ ≤ η (d̃ − b) + s for d̃ ≥ 0 (eqs. 3, 5); d̃ (k,), J (k, n)."""
    mask = jnp.broadcast_to(mask, d_tilde.shape)
    rhs = eta * (d_tilde - b)
    return Rows(-J, rhs, jnp.maximum(0.0, -rhs), -d_tilde, mask).masked(True)


def keep_in(d_tilde, J, eta, b, mask=True) -> Rows:
    """Rows J q̇ ≤ −η (d̃ + b) + s for d̃ ≤ 0 (eq. 4 and its slack); d̃ (k,), J (k, n)."""
    mask = jnp.broadcast_to(mask, d_tilde.shape)
    rhs = -eta * (d_tilde + b)
    return Rows(J, rhs, jnp.maximum(0.0, -rhs), d_tilde, mask).masked(True)


def nearest(rows: Rows, k: int) -> Rows:
    """The k rows of ``rows`` closest to their boundary (largest violation g; masked rows
    have g = −inf, so real rows come first), in their order in ``rows`` (so that a QP's warm
    start meets the same rows in the same places while the set holds); all of them when k
    is 0 or covers the block. k is static: the block keeps a fixed size. A row that is
    violated (g > 0) is always among them unless more than k are."""
    if k <= 0 or k >= rows.W.shape[0]:
        return rows
    _, idx = jax.lax.top_k(rows.violation, k)
    idx = jnp.sort(idx)
    return jax.tree.map(lambda a: a[idx], rows)


def stack(blocks) -> Rows:
    """Concatenate row blocks into one fixed-size block."""
    return jax.tree.map(lambda *xs: jnp.concatenate(xs, axis=0), *blocks)


def sq_buffer_out(rho, b):
    """Squared-domain buffer (m²) of a keep-out row at safe radius ρ: (ρ + b)² − ρ²."""
    return (rho + b) ** 2 - rho**2


def sq_buffer_in(rho, b):
    """Squared-domain buffer (m²) of a keep-in row at safe radius ρ: ρ² − (ρ − b)²."""
    return rho**2 - jnp.maximum(rho - b, 0.0) ** 2


# ---------------------------------------------------------------------------------
# (8) collision with the selected obstacle faces Π_obj(q)
# ---------------------------------------------------------------------------------


def collision(points, J_points, radius, d_safe, planes, active, eta, b) -> Rows:
    """Eq. (8): every robot point (sphere centre) against every active face.

    Args:
        points: (N, 3) robot points, J_points (N, 3, n); radius (N,) sphere radii (m);
        d_safe: (N,) or scalar clearance (m).
        planes: (P, 8) obstacle faces (normals into free space);
        active: (N, P) bool, Π_obj(q) per point (``environment.active_obstacles``).
    Returns N·P rows, d̃ = ⟨t, n⟩ − d_π − radius − d_safe.
    """
    d, J = geometry.point_plane(points[:, None, :], J_points[:, None], planes[None])
    d_tilde = d - radius[:, None] - jnp.broadcast_to(d_safe, radius.shape)[:, None]
    return keep_out(d_tilde.reshape(-1), J.reshape(-1, J.shape[-1]), eta, b, active.reshape(-1))


# ---------------------------------------------------------------------------------
# (9) self-collision between feet
# ---------------------------------------------------------------------------------


def self_collision(feet, J_feet, pairs, rho, eta, b, mask=True) -> Rows:
    """Eq. (9) for point pairs: D = ‖t_a − t_b‖² ≥ ρ² for each (a, b) in ``pairs``
    (static tuple of index pairs into ``feet`` (N, 3)); J from both points' Jacobians."""
    ia = jnp.array([p[0] for p in pairs])
    ib = jnp.array([p[1] for p in pairs])
    diff = feet[ia] - feet[ib]
    D = jnp.sum(diff**2, -1)
    J = 2.0 * jnp.einsum("ki,kin->kn", diff, J_feet[ia] - J_feet[ib])
    return keep_out(D - rho**2, J, eta, sq_buffer_out(rho, b), mask)


def capsule_clearances(ends, J_ends, radius, pairs, r, p, half):
    """Clearances (k,) (m) of capsule pairs and their Jacobians (k, n): the exact distance
    less both radii (``geometry.segment_segment``; against the trunk box of half extents
    ``half`` (3,) at torso rotation r (4,) and position p (3,), ``geometry.segment_posed_box``),
    in the order of ``pairs``.

    Args: ends (n_c, 2, 3) capsule endpoints (``robot.capsules``), J_ends (n_c, 2, 3, n),
    radius (n_c,); pairs: static (a, b) capsule indices, b = −1 (``robot.TORSO_BOX``) for
    the trunk box (the torso's coordinates are q[0:7]).
    """
    n = J_ends.shape[-1]
    links = np.array([ab for ab in pairs if min(ab) >= 0], int).reshape(-1, 2)
    trunk = np.array([max(ab) for ab in pairs if min(ab) < 0], int)
    d_l, J_l = geometry.segment_segment(*(x for i in (links[:, 0], links[:, 1]) for e in (0, 1)
                                          for x in (ends[i, e], J_ends[i, e])))
    d_l = d_l - radius[links[:, 0]] - radius[links[:, 1]]
    J_r = jnp.zeros((4, n), ends.dtype).at[:, :4].set(jnp.eye(4, dtype=ends.dtype))
    J_p = jnp.zeros((3, n), ends.dtype).at[:, 4:7].set(jnp.eye(3, dtype=ends.dtype))
    d_t, J_t = geometry.segment_posed_box(ends[trunk, 0], J_ends[trunk, 0], ends[trunk, 1], J_ends[trunk, 1],
                                          r, p, J_r, J_p, half)
    links_first = [k for k, ab in enumerate(pairs) if min(ab) >= 0] + [k for k, ab in enumerate(pairs) if min(ab) < 0]
    order = np.argsort(links_first)
    return jnp.concatenate([d_l, d_t - radius[trunk]])[order], jnp.concatenate([J_l, J_t])[order]


def self_collision_capsules(ends, J_ends, radius, pairs, r, p, half, clearance, eta, b) -> Rows:
    """Eq. (9) for capsule pairs (two links or feet no joint joins, or one and the trunk): keep-out
    rows on :func:`capsule_clearances` − ``clearance`` (m, a scalar or one per pair) ≥ 0,
    one per pair in their order."""
    d, J = capsule_clearances(ends, J_ends, radius, pairs, r, p, half)
    return keep_out(d - clearance, J, eta, b)


# ---------------------------------------------------------------------------------
# (10) balance: CoM inside the support prism
# ---------------------------------------------------------------------------------


def balance(com, J_com, planes, plane_mask, margin, eta, b) -> Rows:
    """Eq. (10): the CoM (3,) inside the vertical prism ``planes`` (M, 8) (outward
    normals), at least ``margin`` (m) from its walls: d̃ = ⟨p_C, n⟩ − d + margin ≤ 0."""
    d, J = geometry.point_plane(com[None], J_com[None], planes)
    return keep_in(d + margin, J, eta, b, plane_mask)


# ---------------------------------------------------------------------------------
# (11) no sliding: contact feet inside spheres around their stance points
# ---------------------------------------------------------------------------------


def no_sliding(feet, J_feet, targets, in_contact, r_sphere, eta, b) -> Rows:
    """Eq. (11): D̃ = ‖p_i − p_{d_i}‖² − R_sphere² ≤ 0 for every foot in contact."""
    D, J = geometry.point_point_sq(feet, J_feet, targets)
    return keep_in(D - r_sphere**2, J, eta, sq_buffer_in(r_sphere, b), in_contact)


# ---------------------------------------------------------------------------------
# (12), (13) topology and limits
# ---------------------------------------------------------------------------------


def unit_quaternion(q):
    """Eq. (12): vec4(ṙ)ᵀ vec4(r) = 0 as (a_eq (1, n), b_eq (1,))."""
    a = jnp.zeros((1, q.shape[-1]), q.dtype).at[0, :4].set(q[:4])
    return a, jnp.zeros(1, q.dtype)


def velocity_bounds(q, q_min, q_max, eta, b):
    """Eq. (13): η (q_min − q + b) ≤ q̇ ≤ η (q_max − q − b), relaxed to keep q̇ = 0
    feasible inside the buffer (the bound then only forbids approaching the limit).
    Infinite limits (quaternion, position) give infinite bounds. Returns (lo, hi) (n,)."""
    lo = eta * (q_min - q + b)
    hi = eta * (q_max - q - b)
    lo = jnp.where(jnp.isfinite(q_min), jnp.minimum(lo, 0.0), -jnp.inf)
    hi = jnp.where(jnp.isfinite(q_max), jnp.maximum(hi, 0.0), jnp.inf)
    return lo, hi


def joint_limit_violation(q, q_min, q_max):
    """Largest joint-limit violation (rad; ≤ 0 inside the limits)."""
    lo = jnp.where(jnp.isfinite(q_min), q_min - q, -jnp.inf)
    hi = jnp.where(jnp.isfinite(q_max), q - q_max, -jnp.inf)
    return jnp.max(jnp.maximum(lo, hi))


# ---------------------------------------------------------------------------------
# (14) tilt
# ---------------------------------------------------------------------------------


def tilt(r, J_rot, r_desired, phi_max, eta, b_phi) -> Rows:
    """Eq. (14): the torso's x, y, z axes within φ_max of the desired ones, using the
    line-angle distance f = 2 − 2 cos φ (no acos); f̃ = f − (2 − 2 cos φ_max) ≤ 0.

    Args: r (4,) torso quaternion, J_rot (4, n) = ∂vec4(r)/∂q, r_desired (4,).
    """
    axes = jnp.eye(3, dtype=r.dtype)

    def world_lines(rr):
        return dq.line(dq.rotate(rr[None], axes), jnp.zeros((3, 3), r.dtype))

    lines = world_lines(r)
    J_lines = jnp.einsum("kij,jn->kin", jax.jacfwd(world_lines)(r), J_rot)
    desired = world_lines(r_desired)
    f, J = geometry.line_line_angle(lines, J_lines, desired)
    f_safe = 2.0 - 2.0 * jnp.cos(phi_max)
    b_f = f_safe - (2.0 - 2.0 * jnp.cos(jnp.maximum(phi_max - b_phi, 0.0)))
    return keep_in(f - f_safe, J, eta, b_f)


# ---------------------------------------------------------------------------------
# (15)–(17) the foot of interest
# ---------------------------------------------------------------------------------


def boundary(p_F, J_F, bounds, bounds_mask, eta, b, mask=True) -> Rows:
    """Eq. (15): the FOI stays inside the patch boundaries Π_bound (V, 8), d ≤ 0."""
    d, J = geometry.point_plane(p_F[None], J_F[None], bounds)
    return keep_in(d, J, eta, b, bounds_mask & mask)


def blocking_plane_distance(p_F, p_block, x_axis):
    """Signed distance (m) of the FOI ahead of the blocking foot along the torso x axis."""
    return jnp.sum((p_F - p_block) * x_axis)


def blocking_foot(p_F, J_F, p_block, x_axis, J_x_axis, eta, b, mask) -> Rows:
    """Eq. (16): the FOI does not cross in front of its blocking foot: the plane π_x
    through the blocking foot with normal = torso x axis; d = ⟨p_F − p_B, x⟩ ≤ 0.
    The plane turns with the torso, so J includes ∂x/∂q (p_B is a fixed contact)."""
    d = blocking_plane_distance(p_F, p_block, x_axis)
    J = x_axis @ J_F + (p_F - p_block) @ J_x_axis
    return keep_in(d[None], J[None], eta, b, jnp.atleast_1d(mask))


def placement(p_F, J_F, contact_plane, h, eta, b, mask=True) -> Rows:
    """Eq. (17): D̃ = D(p_F, π_con) − h² ≤ 0, the foot centre within h of the contact
    plane (the surface shifted by the foot radius)."""
    d, J = geometry.point_plane(p_F, J_F, contact_plane)
    return keep_in((d**2 - h**2)[None], (2.0 * d * J)[None], eta, sq_buffer_in(h, b), jnp.atleast_1d(mask))


# ---------------------------------------------------------------------------------
# First-order-effective forms of (11) and (17)
# ---------------------------------------------------------------------------------
# A squared distance has a zero gradient at its centre: at a stance point (11) and on the
# contact plane (17) the rows read 0·q̇ ≤ c and do not restrain the step at all, so a
# contact foot follows the torso until the check fails and τ backs off (the paper's
# drift correction (19) and small τ only soften this). The forms below bound the same
# quantities with linear distances, whose gradients never vanish.


def no_sliding_box(feet, J_feet, targets, in_contact, r_sphere, eta, b) -> Rows:
    """(11) as a cube: |(p_i − p_{d_i})_k| ≤ R_sphere/√3 for k = x, y, z — the cube
    inscribed in the no-sliding sphere, so it implies (11). 6 rows per foot."""
    half = r_sphere / jnp.sqrt(3.0)
    axes = jnp.concatenate([jnp.eye(3), -jnp.eye(3)]).astype(feet.dtype)  # (6, 3)
    d = jnp.einsum("kj,fj->fk", axes, feet - targets) - half  # (F, 6)
    J = jnp.einsum("kj,fjn->fkn", axes, J_feet)
    mask = jnp.repeat(in_contact, 6)
    return keep_in(d.reshape(-1), J.reshape(-1, J.shape[-1]), eta, b, mask)


def placement_slab(p_F, J_F, contact_plane, h, eta, b, mask=True) -> Rows:
    """(17) as the equivalent slab −h ≤ d(p_F, π_con) ≤ h: the same set as
    D(p_F, π_con) ≤ h², written as two linear keep-in rows."""
    d, J = geometry.point_plane(p_F, J_F, contact_plane)
    dd = jnp.stack([d - h, -d - h])
    JJ = jnp.stack([J, -J])
    return keep_in(dd, JJ, eta, b, jnp.broadcast_to(mask, (2,)))
