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
