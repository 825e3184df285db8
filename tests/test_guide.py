"""Guide paths: closest points against dense sampling, the potential's Jacobian against
finite differences and the analytic form of vfi_math.md §4, desired orientations."""

from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp
import pytest

from vfi_jax import dq, guide

from conftest import random_unit_quaternions


def _random_polyline(rng, n):
    return np.cumsum(rng.normal(scale=0.3, size=(n, 3)), axis=0)


def test_closest_point_matches_dense_sampling(rng):
    fn = jax.jit(guide.closest_point)
    for _ in range(50):
        n = rng.integers(2, 6)
        W = 6
        wp = np.concatenate([_random_polyline(rng, n), np.zeros((0, 3))])
        padded = guide._pad(wp, W)
        p = rng.normal(size=3)
        c = fn(jnp.asarray(p), jnp.asarray(padded), n)
        ts = np.linspace(0, 1, 20001)
        dense = np.concatenate([wp[k] + ts[:, None] * (wp[k + 1] - wp[k]) for k in range(n - 1)])
        best = np.min(np.sum((dense - p) ** 2, axis=-1))
        np.testing.assert_allclose(np.sum((np.asarray(c.point) - p) ** 2), best, rtol=1e-6, atol=1e-12)
        k = int(c.segment)
        assert 0 <= k < n - 1, "padded segments are never chosen"
        np.testing.assert_allclose(c.end, wp[k + 1])


def test_single_waypoint_path(rng):
    wp = guide._pad(np.array([[1.0, 2.0, 3.0]]), 4)
    c = guide.closest_point(jnp.zeros(3), jnp.asarray(wp), 1)
    np.testing.assert_allclose(c.point, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(c.end, [1.0, 2.0, 3.0])


def test_potential_jacobian_matches_finite_differences_and_analytic_form(rng):
    beta, gamma = 2.0, 0.7
    wp = jnp.asarray(np.array([[0.0, 0, 0], [0.4, 0.1, 0], [0.8, 0.0, 0.1], [1.2, 0.2, 0.1]]))
    # a foot driven by a random linear map of q (so J_F is not the identity)
    A = jnp.asarray(rng.normal(size=(3, 5)))
    U_of_q = jax.jit(lambda q: guide.foot_potential(A @ q, wp, 4, beta, gamma))
    UJ = jax.jit(lambda q: guide.foot_potential_and_jacobian(A @ q, A, wp, 4, beta, gamma))
    for _ in range(30):
        q = jnp.asarray(rng.normal(scale=0.3, size=5))
        U, J = UJ(q)
        h = 1e-6
        fd = np.array([(U_of_q(q + h * e) - U_of_q(q - h * e)) / (2 * h) for e in np.eye(5)])
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-8)
        # analytic form (vfi_math §4): interior of segment → point–line + 2(pU − pT)ᵀ ŝŝᵀ
        c = guide.closest_point(A @ q, wp, 4)
        if 1e-6 < float(c.s) < 1 - 1e-6:
            k = int(c.segment)
            sdir = (wp[k + 1] - wp[k]) / jnp.linalg.norm(wp[k + 1] - wp[k])
            pF = A @ q
            perp = (pF - c.point)
            J_line = 2.0 * perp @ A
            J_prog = 2.0 * (c.point - c.end) @ jnp.outer(sdir, sdir) @ A
            np.testing.assert_allclose(J, beta * J_line + gamma * J_prog, rtol=1e-9, atol=1e-12)


def test_potential_decreases_along_the_path():
    wp = jnp.asarray(np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]))
    U = [float(guide.foot_potential(jnp.array([x, 0.1, 0.0]), wp, 3, 1.0, 1.0)) for x in np.linspace(0, 2, 21)]
    assert np.all(np.diff(U[:10]) < 0) and np.all(np.diff(U[10:]) < 0)


def test_desired_orientation_interpolates_waypoints(rng):
    q = random_unit_quaternions(rng, 3)
    g = guide.make_guide(
        feet=[np.zeros((1, 3))] * 6,
        torso=np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]),
        orientation=q,
    )
    o = g.orientation
    for x, expect in [(0.0, o[0]), (1.0, o[1]), (2.0, o[2]), (5.0, o[2])]:
        np.testing.assert_allclose(guide.desired_orientation(g, jnp.array([x, 0.3, 0.0])), expect, atol=1e-12)
    mid = guide.desired_orientation(g, jnp.array([0.5, 0.0, 0.0]))
    np.testing.assert_allclose(jnp.linalg.norm(mid), 1.0, atol=1e-14)
    # halfway: equal angles to both ends
    np.testing.assert_allclose(abs(mid @ o[0]), abs(mid @ o[1]), atol=1e-12)
    # the sign along the path is made consistent
    assert np.all(np.sum(np.asarray(o[1:]) * np.asarray(o[:-1]), -1) >= 0)


def test_make_guide_rejects_bad_shapes():
    with pytest.raises(ValueError, match="6 foot paths"):
        guide.make_guide([np.zeros((1, 3))] * 5, np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]))
    with pytest.raises(ValueError, match="one quaternion per torso waypoint"):
        guide.make_guide([np.zeros((1, 3))] * 6, np.zeros((2, 3)), np.array([[1.0, 0, 0, 0]]))


def test_torso_axis_lines_are_the_rotated_axes(rng):
    r = jnp.asarray(random_unit_quaternions(rng, 1)[0])
    lines = guide.torso_axis_lines(r)
    R = np.stack([dq.rotate(r, e) for e in np.eye(3)])
    np.testing.assert_allclose(dq.line_direction(lines), R, atol=1e-14)
