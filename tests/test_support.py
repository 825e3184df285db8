"""Support polygons against an independent oracle: Bretl & Lall's iterative projection
with scipy's HiGHS LP (written here from the equilibrium equations, sharing no code with
``vfi_jax.support``), and the convex hull of the feet on flat ground."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from conftest import contact_wrench_matrix
from vfi_jax import support

K = 8


# ---------------------------------------------------------------------------------
# Oracle
# ---------------------------------------------------------------------------------


def _oracle_lp(points, normals, friction, cap, box):
    """Equilibrium LP over per-generator force magnitudes, as scipy data."""
    W = contact_wrench_matrix(points, normals, friction, K)  # (6, NK) wrench per unit λ
    A_eq = np.vstack([W[:3], W[5:6]])
    b_eq = np.array([0, 0, 1.0, 0])
    G = np.vstack([-W[4], W[3]])  # CoM (x, y) = (−τ_y, τ_x)
    N = len(points)
    A_ub, b_ub = [], []
    if np.isfinite(cap):
        for i in range(N):
            row = np.zeros(N * K)
            row[i * K:(i + 1) * K] = 1.0
            A_ub.append(row)
            b_ub.append(cap)
    centre = points[:, :2].mean(0)
    for j in range(2):
        A_ub += [G[j], -G[j]]
        b_ub += [centre[j] + box, -(centre[j] - box)]
    return A_eq, b_eq, np.array(A_ub), np.array(b_ub), G


def _oracle_polygon(points, normals, friction, cap=np.inf, box=5.0):
    A_eq, b_eq, A_ub, b_ub, G = _oracle_lp(points, normals, friction, cap, box)

    def support_point(a):
        r = linprog(-(a @ G), A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
        return None if r.status != 0 else G @ r.x

    verts = [support_point(np.array([np.cos(t), np.sin(t)])) for t in (0.1, 0.1 + 2 * np.pi / 3, 0.1 + 4 * np.pi / 3)]
    if any(v is None for v in verts):
        return None
    final = [False] * 3
    while not all(final):
        i = final.index(False)
        a, b = verts[i], verts[(i + 1) % len(verts)]
        e = b - a
        if np.linalg.norm(e) < 1e-12:
            final[i] = True
            continue
        n = np.array([e[1], -e[0]]) / np.linalg.norm(e)
        w = support_point(n)
        if n @ w - n @ a > 1e-9:
            verts.insert(i + 1, w)
            final.insert(i + 1, False)
        else:
            final[i] = True
    return np.array(verts)


def _area(v):
    x, y = v[:, 0], v[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def _inside(poly, pts, tol):
    e = np.roll(poly, -1, 0) - poly
    n = np.stack([e[:, 1], -e[:, 0]], -1)
    L = np.linalg.norm(n, axis=-1)
    keep = L > 1e-12
    n = n[keep] / L[keep, None]
    d = np.einsum("kj,ikj->ik", n, pts[:, None, :] - poly[keep][None])
    return np.all(d <= tol, axis=-1)


# ---------------------------------------------------------------------------------
# Stances
# ---------------------------------------------------------------------------------


def _ground_stance(rng, tilt=0.0):
    ang = np.deg2rad([50, 90, 130, -50, -90, -130]) + rng.normal(scale=0.1, size=6)
    r = 0.3 + rng.normal(scale=0.03, size=6)
    pts = np.stack([r * np.cos(ang), r * np.sin(ang), rng.normal(scale=0.02, size=6)], -1)
    nrm = np.tile([0.0, 0.0, 1.0], (6, 1)) + tilt * rng.normal(size=(6, 3))
    return pts, nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)


def _chimney_stance(rng, half_width=0.32):
    x = np.array([0.25, 0.0, -0.25, 0.25, 0.0, -0.25]) + rng.normal(scale=0.03, size=6)
    y = np.array([half_width] * 3 + [-half_width] * 3)
    z = rng.normal(scale=0.05, size=6)
    nrm = np.array([[0, -1.0, 0]] * 3 + [[0, 1.0, 0]] * 3)
    return np.stack([x, y, z], -1), nrm


def _ours(pts, nrm, mu, in_contact=None, **kw):
    in_contact = np.ones(len(pts), bool) if in_contact is None else in_contact
    params = support.SupportParams(n_generators=K, **kw)
    sp = support.support_polygon(jnp.asarray(pts), jnp.asarray(nrm), jnp.asarray(in_contact), jnp.full(len(pts), mu),
                                 params)
    return sp


def _check_inner(sp, oracle, coverage=0.99):
    assert bool(sp.feasible)
    v = np.asarray(sp.vertices)
    area_o = _area(oracle)
    assert np.all(_inside(oracle, v, 1e-7)), "every vertex lies in the exact region"
    assert float(sp.area) <= area_o + 1e-7
    assert float(sp.area) >= coverage * area_o, (float(sp.area), area_o)


def test_flat_ground_gives_the_convex_hull_of_the_feet(rng):
    for _ in range(5):
        pts, nrm = _ground_stance(rng)
        pts[:, 2] = 0.0
        sp = _ours(pts, nrm, 2.0)
        hull = ConvexHull(pts[:, :2])
        np.testing.assert_allclose(float(sp.area), hull.volume, rtol=1e-6)
        # centroid = area centroid of the hull
        poly = pts[hull.vertices, :2]
        x, y = poly[:, 0], poly[:, 1]
        cr = x * np.roll(y, -1) - np.roll(x, -1) * y
        c = np.array([np.sum((x + np.roll(x, -1)) * cr), np.sum((y + np.roll(y, -1)) * cr)]) / (3 * np.sum(cr))
        np.testing.assert_allclose(sp.centroid[:2], c, atol=1e-6)


@pytest.mark.parametrize("mu", [0.4, 0.7, 1.0])
def test_uneven_ground_inner_approximation(rng, mu):
    for _ in range(3):
        pts, nrm = _ground_stance(rng, tilt=0.3)
        _check_inner(_ours(pts, nrm, mu), _oracle_polygon(pts, nrm, [mu] * 6))


def test_chimney_with_force_cap_is_bounded_and_matches(rng):
    for _ in range(3):
        pts, nrm = _chimney_stance(rng)
        sp = _ours(pts, nrm, 1.0, max_normal_force=1.0)
        oracle = _oracle_polygon(pts, nrm, [1.0] * 6, cap=1.0)
        _check_inner(sp, oracle)
        box_area = (2 * support.SupportParams().box) ** 2
        assert float(sp.area) < 0.1 * box_area, "bounded by the cap, not by the LP box"
        smaller = _ours(pts, nrm, 1.0, max_normal_force=0.5)
        assert float(smaller.area) < float(sp.area), "a lower cap shrinks the region"


def test_chimney_without_cap_is_only_bounded_by_the_box(rng):
    pts, nrm = _chimney_stance(rng)
    sp = _ours(pts, nrm, 1.0, box=2.0)
    assert float(sp.area) > 0.9 * 16.0 * 0.5  # a large part of the 4 m × 4 m box


def test_lifted_foot_and_mixed_surfaces(rng):
    pts, nrm = _ground_stance(rng)
    pts[0] = [0.2, 0.32, 0.1]  # L1 on a wall beside the robot
    nrm[0] = [0, -1.0, 0]
    lifted = np.array([True, True, True, True, False, True])
    sp = _ours(pts, nrm, 0.8, in_contact=lifted, max_normal_force=2.0)
    keep = lifted
    oracle = _oracle_polygon(pts[keep], nrm[keep], [0.8] * 5, cap=2.0)
    _check_inner(sp, oracle)


def test_infeasible_stance_is_reported(rng):
    pts, nrm = _chimney_stance(rng)
    sp = _ours(pts, nrm, 0.1, max_normal_force=1.0)  # 6 × 0.1 × 1 < m g
    assert not bool(sp.feasible)
    assert not np.any(sp.mask)
    assert _oracle_polygon(pts, nrm, [0.1] * 6, cap=1.0) is None


def test_com_margin_agrees_with_oracle_containment(rng):
    pts, nrm = _ground_stance(rng, tilt=0.2)
    sp = _ours(pts, nrm, 0.7)
    oracle = _oracle_polygon(pts, nrm, [0.7] * 6)
    q = rng.uniform(-0.4, 0.4, size=(400, 2))
    margin = np.asarray(support.com_margin(sp, jnp.asarray(np.c_[q, np.zeros(400)])))
    inside = _inside(oracle, q, 0.0)
    assert np.all(inside[margin < -1e-9]), "inside our polygon ⇒ inside the exact region"
    far = np.asarray([np.all(_inside(oracle, q[i:i+1], -0.01)) for i in range(len(q))])
    assert np.all(margin[far] < 0), "well inside the exact region ⇒ inside ours"


def test_batched_equals_single(rng):
    stances = [_ground_stance(rng, 0.2) for _ in range(3)] + [_chimney_stance(rng)]
    P = np.stack([s[0] for s in stances])
    Nn = np.stack([s[1] for s in stances])
    params = support.SupportParams(n_generators=K, max_normal_force=1.0)
    mu = jnp.full((4, 6), 0.9)
    sb = support.support_polygons(jnp.asarray(P), jnp.asarray(Nn), jnp.ones((4, 6), bool), mu, params)
    for i in range(4):
        s1 = support.support_polygon(jnp.asarray(P[i]), jnp.asarray(Nn[i]), jnp.ones(6, bool), mu[i], params)
        np.testing.assert_allclose(sb.vertices[i], s1.vertices, atol=1e-9)
        np.testing.assert_array_equal(sb.mask[i], s1.mask)
