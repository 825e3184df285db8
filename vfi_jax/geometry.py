"""VFI distance functions and their Jacobians (paper §2; Marinho et al. 2019 [10];
Quiroz-Omaña & Adorno 2019 [13]; ``shared/reference/vfi_math.md`` §3).

Each function takes a robot primitive, the Jacobian of that primitive w.r.t. the
configuration (n columns), and a static world primitive, and returns ``(d, J)`` with
``d`` the (squared or signed) distance, shape ``(...,)``, and ``J`` its Jacobian
``(..., n)`` so that ḋ = J q̇. World primitives are static (no residual term).

Primitive formats (see :mod:`vfi_jax.dq`)
-----------------------------------------
- point ``t`` (..., 3) in metres, Jacobian ``J_t`` (..., 3, n): ṫ = J_t q̇;
- Plücker line ``l + εm`` (..., 8), Jacobian ``J_line`` (..., 8, n) = ∂vec8(l + εm)/∂q;
- plane ``n + εd`` (..., 8), Jacobian ``J_plane`` (..., 8, n) = ∂vec8(π)/∂q; row 4 is ∂d/∂q.

Signs
-----
Plane distances are signed: ⟨t, n⟩ − d is **positive on the side the normal points
to**. Squared distances (prefix ``D``) are never negative. A VFI keep-out row for a
distance ``d`` with safe value ``d_safe`` is −J q̇ ≤ η (d − d_safe − b) + s (eq. 3, 5);
a keep-in row is J q̇ ≤ −η (d − d_safe + b) + s (eq. 4).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from vfi_jax import dq


def _rowvec_mat(v, m):
    """vᵀ M for v (..., k) and M (..., k, n) → (..., n)."""
    return jnp.einsum("...k,...kn->...n", v, m)


def _cross_jac(a, m):
    """[a]× M, the Jacobian of a × t for fixed a: (..., 3), (..., 3, n) → (..., 3, n)."""
    return jnp.einsum("...ij,...jn->...in", dq.cross_matrix3(a), m)


def point_point_sq(t, J_t, p):
    """Squared distance D = ‖t − p‖² between a robot point and a static point.

    Returns D (...,) in m² and J = 2 (t − p)ᵀ J_t (..., n).
    """
    diff = t - p
    return jnp.sum(diff**2, axis=-1), 2.0 * _rowvec_mat(diff, J_t)


def point_line_sq(t, J_t, l):
    """Squared distance D = ‖t × l − m‖² between a robot point and a static line.

    For a unit direction l this is the squared Euclidean distance to the line (m²).
    J = 2 (t × l − m)ᵀ (−[l]×) J_t (..., n).
    """
    ld, lm = dq.line_direction(l), dq.line_moment(l)
    res = jnp.cross(t, ld) - lm
    return jnp.sum(res**2, axis=-1), -2.0 * _rowvec_mat(res, _cross_jac(ld, J_t))


def point_plane(t, J_t, pi):
    """Signed distance d = ⟨t, n⟩ − d_π of a robot point to a static plane (m).

    Positive on the side the normal points to. J = nᵀ J_t (..., n).
    """
    n = dq.plane_normal(pi)
    return jnp.sum(t * n, axis=-1) - dq.plane_offset(pi), _rowvec_mat(n, J_t)


def plane_point(pi, J_plane, p):
    """Signed distance d = ⟨p, n⟩ − d_π of a static point to a robot plane (m).

    Positive on the side the (robot) plane normal points to.
    J = pᵀ J_n − J_d (..., n), with J_n = rows 1:4 and J_d = row 4 of ``J_plane``.
    """
    n = dq.plane_normal(pi)
    d = jnp.sum(p * n, axis=-1) - dq.plane_offset(pi)
    J = _rowvec_mat(p, J_plane[..., 1:4, :]) - J_plane[..., 4, :]
    return d, J


def line_point_sq(l, J_line, p):
    """Squared distance D = ‖p × l − m‖² between a robot line and a static point (m²).

    J = 2 (p × l − m)ᵀ ([p]× J_l − J_m) (..., n), with J_l, J_m the direction and
    moment rows (1:4 and 5:8) of ``J_line``.
    """
    ld, lm = dq.line_direction(l), dq.line_moment(l)
    res = jnp.cross(p, ld) - lm
    p_b = jnp.broadcast_to(p, res.shape)
    dres = _cross_jac(p_b, J_line[..., 1:4, :]) - J_line[..., 5:8, :]
    return jnp.sum(res**2, axis=-1), 2.0 * _rowvec_mat(res, dres)


def line_line_angle(l_r, J_line, l_w):
    """Angle distance f = ‖l_r − l_w‖² = 2 − 2 cos φ between the directions of a robot
    line and a static line (Quiroz-Omaña & Adorno, eq. 10) — dimensionless, in [0, 4].

    Monotone in φ ∈ [0, π], so an upper bound φ ≤ φ_max is f ≤ 2 − 2 cos φ_max; no acos.
    Pass the **world-frame** robot line. J = 2 (l_r − l_w)ᵀ J_l (..., n).
    """
    diff = dq.line_direction(l_r) - dq.line_direction(l_w)
    return jnp.sum(diff**2, axis=-1), 2.0 * _rowvec_mat(diff, J_line[..., 1:4, :])


def segment_plane(t1, J_1, t2, J_2, pi):
    """Signed distances of both endpoints of a robot segment to a static plane.

    The segment lies strictly on the positive side iff both distances are positive, so a
    keep-out constraint on a segment is two point–plane rows. Returns d (..., 2) in m and
    J (..., 2, n).
    """
    d1, j1 = point_plane(t1, J_1, pi)
    d2, j2 = point_plane(t2, J_2, pi)
    return jnp.stack([d1, d2], axis=-1), jnp.stack([j1, j2], axis=-2)


# ---------------------------------------------------------------------------------
# Exact distances between swept spheres (capsules) and boxes
# ---------------------------------------------------------------------------------
# A capsule is a segment a0–a1 with a radius; a sphere is a segment with a0 = a1. Its
# clearance to another body is the distance between the segment and that body less the
# radii. The distances below are the minimum over the closest features (a segment's
# interior, an endpoint, a box's face, edge or corner), so they see what the endpoints
# alone do not: a link lying across a box edge. By the envelope theorem their Jacobian is
# that of ‖c_a − c_b‖ with the closest points c_a, c_b held at their parameters:
# J = nᵀ (J_{c_a} − J_{c_b}), n = (c_a − c_b) / ‖c_a − c_b‖ (unique closest points assumed;
# at a tie any minimiser gives a valid one-sided rate).

_EPS = 1e-12  # squared length (m²) below which a segment is a point


def _safe_norm(v):
    """‖v‖ (...,) and v / ‖v‖ (..., 3), with a zero direction where v = 0."""
    n = jnp.sqrt(jnp.sum(v**2, axis=-1))
    return n, v / jnp.where(n > 0.0, n, 1.0)[..., None]


def _lerp_jac(J0, J1, s):
    """(1 − s) J0 + s J1 for s (...,), J (..., 3, n): the Jacobian of the point at s."""
    return (1.0 - s)[..., None, None] * J0 + s[..., None, None] * J1


def segment_segment_params(a0, a1, b0, b1):
    """Parameters (s, t) ∈ [0, 1]² (...,) of the closest points a0 + s (a1 − a0) and
    b0 + t (b1 − b0) of two segments (..., 3) (Ericson, *Real-Time Collision Detection*,
    §5.1.9; either segment may be a point)."""
    u, v, r = a1 - a0, b1 - b0, a0 - b0
    a, e = jnp.sum(u * u, -1), jnp.sum(v * v, -1)
    b, c, f = jnp.sum(u * v, -1), jnp.sum(u * r, -1), jnp.sum(v * r, -1)
    a_ok, e_ok = a > _EPS, e > _EPS
    a_, e_ = jnp.where(a_ok, a, 1.0), jnp.where(e_ok, e, 1.0)
    denom = a * e - b * b
    skew = denom > _EPS * (a + e) ** 2  # not parallel: the closest points of the lines, clamped
    s = jnp.where(skew, jnp.clip((b * f - c * e) / jnp.where(skew, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_
    s = jnp.where(t < 0.0, jnp.clip(-c / a_, 0.0, 1.0), jnp.where(t > 1.0, jnp.clip((b - c) / a_, 0.0, 1.0), s))
    t = jnp.clip(t, 0.0, 1.0)
    # a point against a segment, or two points
    s = jnp.where(a_ok, jnp.where(e_ok, s, jnp.clip(-c / a_, 0.0, 1.0)), 0.0)
    t = jnp.where(e_ok, jnp.where(a_ok, t, jnp.clip(f / e_, 0.0, 1.0)), 0.0)
    return s, t


def segment_segment(a0, J_a0, a1, J_a1, b0, J_b0, b1, J_b1):
    """Distance (m) between two robot segments a0–a1 and b0–b1 (..., 3), with Jacobians
    J (..., 3, n) of the four endpoints; a segment with equal endpoints is a point.

    Returns d (...,) ≥ 0 and J (..., n) = nᵀ (J_{c_a} − J_{c_b}), c the closest points.
    """
    s, t = segment_segment_params(a0, a1, b0, b1)
    ca = a0 + s[..., None] * (a1 - a0)
    cb = b0 + t[..., None] * (b1 - b0)
    d, n = _safe_norm(ca - cb)
    return d, _rowvec_mat(n, _lerp_jac(J_a0, J_a1, s) - _lerp_jac(J_b0, J_b1, t))


def segment_box_param(p0, p1, lower, upper):
    """Parameter s ∈ [0, 1] (...,) of the point of segment p0–p1 (..., 3) nearest to the
    axis-aligned box [lower, upper] (..., 3), exactly: the squared distance is convex and
    quadratic between the parameters where a coordinate crosses a face's plane, so the
    minimum is the best of each such piece's own minimum."""
    u = p1 - p0
    u_ = jnp.where(jnp.abs(u) > 0.0, u, 1.0)
    cross = jnp.concatenate([(lower - p0) / u_, (upper - p0) / u_], axis=-1)  # (..., 6)
    cross = jnp.where(jnp.concatenate([u, u], axis=-1) != 0.0, cross, 0.0)
    knots = jnp.sort(jnp.concatenate([jnp.zeros_like(cross[..., :1]), jnp.clip(cross, 0.0, 1.0),
                                      jnp.ones_like(cross[..., :1])], axis=-1), axis=-1)  # (..., 8)
    lo_k, hi_k = knots[..., :-1], knots[..., 1:]
    mid = 0.5 * (lo_k + hi_k)
    x_mid = p0[..., None, :] + mid[..., None] * u[..., None, :]  # (..., 7, 3)
    # on each piece a coordinate is below, inside or above the box's slab; the clamp target
    below, above = x_mid < lower[..., None, :], x_mid > upper[..., None, :]
    target = jnp.where(below, lower[..., None, :], upper[..., None, :])
    outside = below | above
    off = jnp.where(outside, p0[..., None, :] - target, 0.0)
    uu = jnp.where(outside, u[..., None, :], 0.0)
    den = jnp.sum(uu * uu, -1)
    s_star = jnp.where(den > 0.0, -jnp.sum(off * uu, -1) / jnp.where(den > 0.0, den, 1.0), lo_k)
    cand = jnp.clip(s_star, lo_k, hi_k)  # (..., 7) each piece's minimiser
    x = p0[..., None, :] + cand[..., None] * u[..., None, :]
    dist2 = jnp.sum((x - jnp.clip(x, lower[..., None, :], upper[..., None, :])) ** 2, -1)
    return jnp.take_along_axis(cand, jnp.argmin(dist2, axis=-1)[..., None], axis=-1)[..., 0]


def segment_box(p0, J_0, p1, J_1, lower, upper):
    """Distance (m) between a robot segment p0–p1 (..., 3) (a point when p0 = p1), with
    endpoint Jacobians J (..., 3, n), and a static axis-aligned box [lower, upper] (..., 3);
    0 where they meet. Returns d (...,) and J (..., n) = nᵀ J_{c}, c the segment's closest
    point."""
    s = segment_box_param(p0, p1, lower, upper)
    x = p0 + s[..., None] * (p1 - p0)
    d, n = _safe_norm(x - jnp.clip(x, lower, upper))
    return d, _rowvec_mat(n, _lerp_jac(J_0, J_1, s))


def segment_posed_box(p0, J_0, p1, J_1, r, p, J_r, J_p, half):
    """Distance (m) between a robot segment p0–p1 (..., 3) and a box of half extents
    ``half`` (3,) centred on a moving frame with unit quaternion r (..., 4) and origin p
    (..., 3) (the torso's box), its Jacobians J_r (..., 4, n) and J_p (..., 3, n); endpoint
    Jacobians J (..., 3, n). Exact as :func:`segment_box`, in the box's frame. Returns d
    (...,) and J (..., n) = nᵀ (J_x − J_c), x the segment's closest point and c the box's
    (a point fixed in the frame: ċ = ∂(r c_b r*)/∂r ṙ + ṗ, c_b its box coordinates)."""
    to_box = lambda x: dq.rotate(dq.qconj(r), x - p)  # noqa: E731
    l0, l1 = to_box(p0), to_box(p1)
    s = segment_box_param(l0, l1, -half, half)
    c_b = jnp.clip(l0 + s[..., None] * (l1 - l0), -half, half)
    x = p0 + s[..., None] * (p1 - p0)
    c = dq.rotate(r, c_b) + p
    d, n = _safe_norm(x - c)
    dc_dr = jnp.vectorize(jax.jacfwd(dq.rotate), signature="(4),(3)->(3,4)")(r, c_b)
    J_c = jnp.einsum("...ij,...jn->...in", dc_dr, J_r) + J_p
    return d, _rowvec_mat(n, _lerp_jac(J_0, J_1, s) - J_c)
