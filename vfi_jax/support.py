"""Generalised support polygon (Bretl & Lall 2008) as the planes of a vertical prism
(paper eq. 10) and its centroid line l_cent (§4.2) — batched in JAX.

The region is the set of CoM (x, y) positions for which contact forces f_i in the
linearised friction cones hold the robot in static equilibrium::

    Σ f_i = (0, 0, m g),   Σ p_i × f_i = m g (c_y, −c_x, τ_z = 0)

It does not depend on the mass (we normalise m g = 1) nor on the configuration q, only
on the stance: contact points p_i, outward surface normals n_i, friction μ_i.

Method (a conservative inner approximation, exact in the limit)
----------------------------------------------------------------
Forces are f_i = Σ_k λ_ik u_ik with λ ≥ 0 and K generators
u_ik = n_i + μ_i (cos θ_k t1_i + sin θ_k t2_i) on the cone boundary (the *inscribed*
pyramid, so every force used is inside the true Coulomb cone; n_i · u_ik = 1, so Σ_k λ_ik
is the normal force of foot i in units of m g).

1. For D directions a_j evenly spaced on the circle, an LP gives the support point
   c_j = argmax a_jᵀ c over the region. All c_j lie in the (convex) region, and taken in
   angular order they trace its boundary counter-clockwise, so their hull — the polygon
   through them in order — is an inner approximation.
2. One refinement round (Bretl's iterative projection): along the outward normal of each
   edge (c_j, c_{j+1}) another LP returns w_j, the region's support point in that
   direction; inserting it gives the polygon c_0, w_0, c_1, w_1, … (2D vertices). Where
   w_j lies on the edge the edge was already exact.

Consecutive vertices closer than ``merge_tol`` are merged (they are one true vertex seen
through LP round-off) and only edges between the remaining vertices give planes. Opposing contacts
(chimneys, walls) can make the region unbounded through internal squeeze forces; an
optional per-foot normal-force cap (physical: actuator torques) bounds it, and a box of
half-size ``box`` around the contact centroid keeps every LP bounded.

All LPs of a batch of stances are solved in one call of :func:`vfi_jax.qp.solve_qp`.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from vfi_jax import dq
from vfi_jax.qp import Status, solve_qp


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SupportPolygon:
    """Support region of one stance (batch axes lead every field).

    Attributes:
        vertices: (M, 2) polygon vertices (m), counter-clockwise; M = 2 D.
        planes: (M, 8) vertical planes n + εd of the prism (eq. 10), normals (x, y, 0)
            pointing outward: the CoM is inside iff ⟨p_C, n⟩ − d ≤ 0 for every real plane.
        mask: (M,) bool, real planes (edges longer than the tolerance).
        centroid: (3,) area centroid (x, y, 0) of the polygon (m).
        centroid_line: (8,) the vertical line l_cent through the centroid (§4.2).
        area: () polygon area (m²).
        feasible: () bool, static equilibrium is possible at all (every LP solved).
    """

    vertices: jax.Array
    planes: jax.Array
    mask: jax.Array
    centroid: jax.Array
    centroid_line: jax.Array
    area: jax.Array
    feasible: jax.Array


@dataclass(frozen=True)
class SupportParams:
    """Discretisation of the support polygon computation.

    Attributes:
        n_directions: D, first-round LP directions (the polygon has 2D vertices).
        n_generators: K, friction-pyramid edges per contact.
        max_normal_force: per-foot normal-force cap in units of m g (inf: none).
        box: half-size (m) of the square around the contact centroid that bounds the LPs.
        edge_tol: edges shorter than this (m) count as degenerate in the refinement.
        merge_tol: consecutive vertices closer than this (m) are merged (LP round-off).
        tol: LP tolerance (None: the QP solver default for the dtype).
    """

    n_directions: int = 16
    n_generators: int = 8
    max_normal_force: float = float("inf")
    box: float = 5.0
    edge_tol: float = 1e-6
    merge_tol: float = 1e-5
    tol: float | None = None


def _tangent_basis(n):
    """Two unit tangents (..., 3) orthogonal to unit normals n (..., 3), smooth except
    where the helper axis flips."""
    helper = jnp.where(jnp.abs(n[..., 2:3]) < 0.9, jnp.array([0.0, 0.0, 1.0]), jnp.array([1.0, 0.0, 0.0]))
    t1 = jnp.cross(helper, n)
    t1 = t1 / jnp.linalg.norm(t1, axis=-1, keepdims=True)
    return t1, jnp.cross(n, t1)


def generators(normals, friction, K):
    """Cone generators u_ik (N, K, 3) of the inscribed friction pyramid."""
    t1, t2 = _tangent_basis(normals)
    th = 2.0 * jnp.pi * jnp.arange(K) / K
    tang = jnp.cos(th)[:, None] * t1[:, None, :] + jnp.sin(th)[:, None] * t2[:, None, :]
    return normals[:, None, :] + friction[:, None, None] * tang


def _lp_data(points, normals, in_contact, friction, params: SupportParams):
    """Equality/inequality data of the equilibrium LP over λ (N K,) for one stance.

    Returns (A (4, NK), b (4,), C (N + 2, NK), l, u, ub (NK,), G (2, NK)), where G λ = c
    is the CoM position the forces balance.
    """
    N, K = points.shape[0], params.n_generators
    u = generators(normals, friction, K)  # (N, K, 3)
    torque = jnp.cross(points[:, None, :], u)  # (N, K, 3), per unit λ
    u, torque = u.reshape(N * K, 3), torque.reshape(N * K, 3)
    A = jnp.concatenate([u.T, torque[:, 2:3].T], axis=0)  # Σf = (0,0,1), τ_z = 0
    b = jnp.array([0.0, 0.0, 1.0, 0.0], points.dtype)
    G = jnp.stack([-torque[:, 1], torque[:, 0]])  # c = (−τ_y, τ_x) for m g = 1
    foot_rows = jnp.repeat(jnp.eye(N, dtype=points.dtype), K, axis=1)  # Σ_k λ_ik
    w = in_contact.astype(points.dtype)
    centre = jnp.sum(points[:, :2] * w[:, None], 0) / jnp.maximum(jnp.sum(w), 1.0)
    C = jnp.concatenate([foot_rows, G], axis=0)
    inf = jnp.full((N,), jnp.inf, points.dtype)
    l = jnp.concatenate([-inf, centre - params.box])
    cap = jnp.full((N,), params.max_normal_force, points.dtype)
    u_ = jnp.concatenate([cap, centre + params.box])
    ub = jnp.repeat(jnp.where(in_contact, jnp.inf, 0.0), K)  # no force from lifted feet
    return A, b, C, l, u_, ub, G


def _support_points(lp, dirs, tol):
    """Support points (D, 2) of the region along directions ``dirs`` (D, 2), and whether
    all of them are usable. A point is usable when its LP is solved, or stopped at the
    iteration limit with the equilibrium satisfied (primal residual ≤ 1e-9): it is then a
    feasible force distribution, so its CoM lies in the region and the polygon stays an
    inner approximation (degenerate edge directions converge slowly)."""
    A, b, C, l, u, ub, G = lp
    nk = A.shape[1]
    P = jnp.zeros((nk, nk), A.dtype)
    lb = jnp.zeros(nk, A.dtype)
    # without refinement (solve_qp's default): a batch of 64 stances' polygons took 1.79 s with it
    # and 1.19 s without (VM, 2 cores, 2026-12-24), and these LPs never needed it (tests/test_support.py)
    res = jax.vmap(lambda a: solve_qp(P, -(a @ G), A, b, C, l, u, lb, ub, tol=tol, max_iter=_LP_ITER,
                                      refine=False))(dirs)
    feasible_point = (res.status == Status.MAX_ITER) & (res.primal_residual <= 1e-9)
    return res.x @ G.T, jnp.all((res.status == Status.SOLVED) | feasible_point)


_LP_ITER = 100


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _edges(v, edge_tol):
    """Outward vertical planes (M, 8) of the CCW polygon v (M, 2) with edges v_i → v_{i+1},
    their mask (edges longer than edge_tol) and 2D normals (M, 2)."""
    e = jnp.roll(v, -1, axis=0) - v
    L = jnp.linalg.norm(e, axis=-1)
    n2 = jnp.stack([e[:, 1], -e[:, 0]], -1) / jnp.where(L > 0, L, 1.0)[:, None]
    return _vertical_planes(n2, v), L > edge_tol, n2


def _vertical_planes(n2, v):
    zeros = jnp.zeros(v.shape[:-1] + (1,), v.dtype)
    return dq.plane(jnp.concatenate([n2, zeros], -1), jnp.concatenate([v, zeros], -1))


def _merge(v, tol):
    """Merge consecutive vertices closer than ``tol`` (solver round-off around one true
    vertex). Returns the vertices with merged ones replaced by the vertex they merged into
    (M, 2), the planes (M, 8) of the edges between kept vertices and their mask (M,)."""
    def keep_step(last, vi):
        keep = jnp.sum((vi - last) ** 2) > tol**2
        new_last = jnp.where(keep, vi, last)
        return new_last, (keep, new_last)

    _, (kept, merged) = jax.lax.scan(keep_step, v[0], v[1:])
    kept = jnp.concatenate([jnp.array([True]), kept])
    merged = jnp.concatenate([v[:1], merged])
    kept = kept.at[-1].set(kept[-1] & (jnp.sum((merged[-1] - v[0]) ** 2) > tol**2))
    M = v.shape[0]
    idx = jnp.arange(M)
    cand = jnp.where(kept, idx, 2 * M)
    suffix = jax.lax.cummin(cand[::-1])[::-1]
    nxt = jnp.concatenate([suffix[1:], jnp.array([2 * M])])
    nxt = jnp.where(nxt >= 2 * M, jnp.min(cand), nxt)
    e = v[nxt] - v
    L = jnp.linalg.norm(e, axis=-1)
    n2 = jnp.stack([e[:, 1], -e[:, 0]], -1) / jnp.where(L > 0, L, 1.0)[:, None]
    return merged, _vertical_planes(n2, v), kept & (L > tol)


def _area_centroid(v):
    """Shoelace area and area centroid of a CCW polygon v (M, 2) (repeated vertices ok)."""
    x, y = v[:, 0], v[:, 1]
    xn, yn = jnp.roll(x, -1), jnp.roll(y, -1)
    cr = x * yn - xn * y
    area = 0.5 * jnp.sum(cr)
    safe = jnp.where(jnp.abs(area) > 1e-14, area, 1.0)
    cx = jnp.sum((x + xn) * cr) / (6.0 * safe)
    cy = jnp.sum((y + yn) * cr) / (6.0 * safe)
    mean = jnp.mean(v, axis=0)
    c = jnp.where(jnp.abs(area) > 1e-14, jnp.stack([cx, cy]), mean)
    return area, c


def support_polygon(points, normals, in_contact, friction, params: SupportParams = SupportParams()):
    """Support polygon of one stance (vmap for batches; see :func:`support_polygons`).

    Args:
        points: (N, 3) contact points (m), world frame, gravity along −z.
        normals: (N, 3) unit outward normals of the contact surfaces.
        in_contact: (N,) bool; feet not in contact carry no force.
        friction: (N,) μ of each contact.
    """
    dtype = points.dtype
    tol = params.tol
    lp = _lp_data(points, normals, in_contact, friction, params)
    D = params.n_directions
    th = 2.0 * jnp.pi * jnp.arange(D, dtype=dtype) / D
    dirs = jnp.stack([jnp.cos(th), jnp.sin(th)], -1)
    c, ok1 = _support_points(lp, dirs, tol)
    # refinement along each edge's outward normal; where the answer is not beyond the edge
    # (the edge is exact, or degenerate) the edge midpoint keeps the polygon simple
    nxt = jnp.roll(c, -1, axis=0)
    _, real_edge, n_edge = _edges(c, params.edge_tol)
    w, ok2 = _support_points(lp, n_edge, tol)
    beyond = jnp.sum((w - c) * n_edge, -1) > params.edge_tol
    # exact support points give an edge normal between the two directions; a near-
    # degenerate edge from solver round-off may not, and is then treated as exact
    a_next = jnp.roll(dirs, -1, axis=0)
    between = (_cross2(dirs, n_edge) >= 0) & (_cross2(n_edge, a_next) >= 0)
    w = jnp.where((real_edge & beyond & between)[:, None], w, 0.5 * (c + nxt))
    v = jnp.stack([c, w], axis=1).reshape(2 * D, 2)
    v, planes, mask = _merge(v, params.merge_tol)
    area, cen = _area_centroid(v)
    cen3 = jnp.concatenate([cen, jnp.zeros(1, dtype)])
    feasible = ok1 & ok2 & (jnp.sum(in_contact) > 0)
    return SupportPolygon(
        vertices=v,
        planes=planes,
        mask=mask & feasible,
        centroid=cen3,
        centroid_line=dq.line(jnp.array([0.0, 0.0, 1.0], dtype), cen3),
        area=jnp.where(feasible, area, 0.0),
        feasible=feasible,
    )


def support_polygons(points, normals, in_contact, friction, params: SupportParams = SupportParams()):
    """Support polygons of a batch of stances: arrays (B, N, ...) → SupportPolygon with a
    leading batch axis B. One jitted call solves all B × 2D LPs."""
    return _batched(points, normals, in_contact, friction, params)


@jax.jit(static_argnames=("params",))
def _batched(points, normals, in_contact, friction, params):
    return jax.vmap(lambda p, n, c, f: support_polygon(p, n, c, f, params))(points, normals, in_contact, friction)


def com_margin(polygon: SupportPolygon, com):
    """Signed distance (m) of the CoM (..., 3) to the polygon boundary: max over real
    planes of ⟨p_C, n⟩ − d; negative inside, positive outside (eq. 10)."""
    d = jnp.sum(com[..., None, :] * dq.plane_normal(polygon.planes), -1) - dq.plane_offset(polygon.planes)
    return jnp.max(jnp.where(polygon.mask, d, -jnp.inf), axis=-1)
