"""Guide paths: closest points against dense sampling, the potential's Jacobian against
finite differences and the analytic form of vfi_math.md §4, desired orientations."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import random_unit_quaternions
from vfi_jax import dq, guide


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
    """Inside a segment J_U is U_F's derivative (finite differences); everywhere it is the
    analytic form of §4.4 with p_U moving along the segment (ŝŝᵀ), also where the
    projection is clamped to a waypoint — there the true derivative of the clamped
    potential would lose the progress term (see the next test)."""
    beta, gamma = 2.0, 0.7
    wp = jnp.asarray(np.array([[0.0, 0, 0], [0.4, 0.1, 0], [0.8, 0.0, 0.1], [1.2, 0.2, 0.1]]))
    # a foot driven by a random linear map of q (so J_F is not the identity)
    A = jnp.asarray(rng.normal(size=(3, 5)))
    U_of_q = jax.jit(lambda q: guide.foot_potential(A @ q, wp, 4, beta, gamma))
    UJ = jax.jit(lambda q: guide.foot_potential_and_jacobian(A @ q, A, wp, 4, beta, gamma))
    n_interior = n_clamped = 0
    for _ in range(60):
        q = jnp.asarray(rng.normal(scale=0.3, size=5))
        U, J = UJ(q)
        c = guide.closest_point(A @ q, wp, 4)
        k = int(c.segment)
        sdir = (wp[k + 1] - wp[k]) / jnp.linalg.norm(wp[k + 1] - wp[k])
        P = jnp.outer(sdir, sdir)
        pF = A @ q
        J_line = 2.0 * (pF - c.point) @ (jnp.eye(3) - P) @ A
        J_prog = 2.0 * (c.point - c.end) @ P @ A
        np.testing.assert_allclose(J, beta * J_line + gamma * J_prog, rtol=1e-9, atol=1e-12)
        if 1e-6 < float(c.s) < 1 - 1e-6:
            n_interior += 1
            h = 1e-6
            fd = np.array([(U_of_q(q + h * e) - U_of_q(q - h * e)) / (2 * h) for e in np.eye(5)])
            np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-8)
        else:
            n_clamped += 1
    assert n_interior >= 10 and n_clamped >= 5, (n_interior, n_clamped)


def test_potential_gradient_at_a_waypoint_points_along_the_path():
    """A foot on (or a round-off behind) its first waypoint is pulled along the path: the
    regression that stalled every placement that started on its guide's first waypoint."""
    wp = jnp.asarray(guide._pad(np.array([[0.0, 0.3, 0.016], [0.2, 0.3, 0.016]]), 3))
    for dx in (0.0, -1e-17, -1e-9):
        g = jax.grad(guide.foot_potential)(jnp.array([dx, 0.3, 0.016]), wp, 2, 1.0, 0.5)
        np.testing.assert_allclose(g, [-2 * 0.5 * 0.2, 0.0, 0.0], atol=1e-8)


def test_potential_decreases_along_the_path():
    wp = jnp.asarray(np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]))
    U = [float(guide.foot_potential(jnp.array([x, 0.1, 0.0]), wp, 3, 1.0, 1.0)) for x in np.linspace(0, 2, 21)]
    assert np.all(np.diff(U[:10]) < 0) and np.all(np.diff(U[10:]) < 0)


def _descend(wp, handover, steps=400, rate=0.25):
    """A foot on the plane z = 0 following −∇U_F with a damped step (the placement
    stage's task, without constraints); returns its path (steps + 1, 3)."""
    grad = jax.jit(jax.grad(lambda p: guide.foot_potential(p, wp, wp.shape[0], 1.0, 0.5, handover)))
    p, path = jnp.array([0.02, 0.01, 0.0]), []
    for _ in range(steps):
        path.append(p)
        g = grad(p).at[2].set(0.0)
        p = p - rate * g / jnp.maximum(1.0, 10.0 * jnp.linalg.norm(g))  # ≤ 2.5 cm per step
    return np.array(path + [p])


def test_waypoint_handover_carries_a_descending_foot_past_interior_waypoints():
    """With the paper's U_F (handover 0) a foot descending U_F parks in front of the first
    interior waypoint (x = 0.3, U_F → 0 there); with a 2 cm handover it passes both interior
    waypoints, turns the corner and ends at the guide's end."""
    wp = jnp.asarray(np.array([[0.0, 0, 0], [0.3, 0, 0], [0.6, 0.1, 0], [0.9, 0.1, 0]]))
    paper = _descend(wp, 0.0)
    assert 0.27 < paper[-1, 0] < 0.3 and abs(paper[-1, 1]) < 0.01, paper[-1]
    ours = _descend(wp, 0.02)
    np.testing.assert_allclose(ours[-1], [0.9, 0.1, 0.0], atol=5e-3)
    assert np.all(np.diff(ours[:, 0]) > -1e-9)  # never turns back


def test_waypoint_handover_is_the_next_segment_within_its_distance_only():
    """Within the handover distance of an interior waypoint U_F is the next segment's
    (β D(p_F, w_{k+1}) + γ L_{k+1}² while p_F is behind it); farther away, at the last
    waypoint, on a one-segment guide, or with handover 0 it is the paper's, bit for bit."""
    wp = jnp.asarray(np.array([[0.0, 0, 0], [0.3, 0, 0], [0.3, 0.4, 0]]))
    U = lambda p, h, n=3: float(guide.foot_potential(jnp.asarray(p), wp, n, 2.0, 0.5, h))
    p = [0.29, -0.002, 0.0]  # 1 cm before the corner, behind the next segment's start
    np.testing.assert_allclose(U(p, 0.02), 2.0 * (0.01**2 + 0.002**2) + 0.5 * 0.4**2, rtol=1e-12)
    np.testing.assert_allclose(U(p, 0.0), 2.0 * 0.002**2 + 0.5 * 0.01**2, rtol=1e-12)
    far = [0.25, 0.002, 0.0]  # 5 cm before it: the paper's
    assert U(far, 0.02) == U(far, 0.0)
    end = [0.302, 0.39, 0.0]  # 1 cm before the last waypoint: nothing to hand over to
    assert U(end, 0.02) == U(end, 0.0)
    one = [0.29, -0.002, 0.0]  # the same point on the first segment alone (n_real = 2)
    assert U(one, 0.02, 2) == U(one, 0.0, 2)
    grad_one = lambda h: np.asarray(jax.grad(lambda q: guide.foot_potential(q, wp, 2, 2.0, 0.5, h))(jnp.asarray(one)))
    assert np.array_equal(grad_one(0.02), grad_one(0.0))
    g = jax.grad(lambda q: guide.foot_potential(q, wp, 3, 2.0, 0.5, 0.02))(jnp.asarray(p))
    # p_U moves with p_F along the next segment (straight-through), so the line term
    # keeps only its x part and the progress term pulls along +y
    np.testing.assert_allclose(g, [-2 * 2.0 * 0.01, -2 * 0.5 * 0.4, 0.0], atol=1e-12)


def test_a_foot_is_handed_on_past_a_waypoint_only_once_no_other_foot_is_behind_it():
    """slowest_progress: the smallest guide progress σ of the other contact feet (feet
    out of contact and the foot itself do not count; none left: +inf). foot_potential
    hands a foot on past an interior waypoint only where the waypoint's σ is at most that
    pace plus the handover distance over the guide's length (a foot within the handover
    distance of its own waypoint has come as far), and is otherwise the paper's U_F, bit
    for bit."""
    paths = [np.array([[0.0, y, 0], [0.5, y, 0], [1.0, y, 0]]) for y in (0.3, 0.2, 0.1, -0.1, -0.2, -0.3)]
    g = guide.make_guide(paths, np.array([[0.0, 0, 0], [1.0, 0, 0]]), np.tile([1.0, 0, 0, 0], (2, 1)))
    x = np.array([0.49, 0.8, 0.6, 0.2, 0.7, 0.9])
    feet = jnp.asarray(np.stack([x, [0.3, 0.2, 0.1, -0.1, -0.2, -0.3], np.zeros(6)], axis=1))
    slowest = lambda f, m: float(guide.slowest_progress(g, feet, jnp.asarray(m), f))
    all_on = np.ones(6, bool)
    np.testing.assert_allclose(slowest(0, all_on), 0.2, atol=1e-12)  # foot 3, the slowest other
    np.testing.assert_allclose(slowest(3, all_on), 0.49, atol=1e-12)  # itself excluded
    np.testing.assert_allclose(slowest(0, all_on & (np.arange(6) != 3)), 0.6, atol=1e-12)  # out of contact
    assert slowest(0, np.arange(6) == 0) == np.inf
    p = jnp.asarray(feet[0])  # 1 cm before the interior waypoint, whose σ is 0.5
    U = lambda h, pace=jnp.inf: float(guide.foot_potential(p, jnp.asarray(paths[0]), 3, 1.0, 0.5, h, pace))
    paper = U(0.0)
    assert U(0.02, 0.47) == paper  # another foot more than 2 cm (σ 0.02) behind: wait
    assert U(0.02, 0.49) != paper and U(0.02, 0.49) == U(0.02)  # within 2 cm of it: handed on
    np.testing.assert_allclose(U(0.02, 0.49), 1.0 * 0.01**2 + 0.5 * 0.5**2, atol=1e-12)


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


def _dense(wp, m=4001):
    """Dense samples of a polyline with their arclengths."""
    ts = np.linspace(0, 1, m)
    pts = np.concatenate([wp[k] + ts[:, None] * (wp[k + 1] - wp[k]) for k in range(len(wp) - 1)])
    seg = np.repeat(np.linalg.norm(np.diff(wp, axis=0), axis=-1), m)
    start = np.repeat(np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=-1))[:-1]]), m)
    return pts, start + np.tile(ts, len(wp) - 1) * seg


def test_path_fraction_and_point_at_fraction_match_dense_arclength(rng):
    frac, at = jax.jit(guide.path_fraction), jax.jit(guide.point_at_fraction)
    for _ in range(30):
        n = int(rng.integers(2, 6))
        wp = _random_polyline(rng, n)
        padded = jnp.asarray(guide._pad(wp, 6))
        pts, arc = _dense(wp)
        total = arc[-1]
        p = rng.normal(size=3)
        sigma = float(frac(jnp.asarray(p), padded, n))
        nearest = np.argmin(np.sum((pts - p) ** 2, axis=-1))
        assert abs(sigma - arc[nearest] / total) < 2e-3
        target = rng.uniform()
        i = np.argmin(np.abs(arc - target * total))
        np.testing.assert_allclose(at(padded, n, target), pts[i], atol=2e-3 * total)
        np.testing.assert_allclose(at(padded, n, 0.0), wp[0], atol=1e-12)
        np.testing.assert_allclose(at(padded, n, 1.0), wp[-1], atol=1e-12)


def test_torso_target_follows_the_mean_progress_of_the_masked_feet():
    """Straight guides along x: feet at 25 % and 75 % of theirs put the torso at 50 %."""
    line = lambda y: np.array([[0.0, y, 0.0], [1.0, y, 0.0]])
    feet_paths = [line(y) for y in (0.2, 0.25, 0.3, -0.2, -0.25, -0.3)]
    g = guide.make_guide(feet_paths, np.array([[0.0, 0.0, 0.1], [2.0, 0.0, 0.5]]), np.tile([1.0, 0, 0, 0], (2, 1)))
    feet = np.array([[0.25, 0.2, 0], [0.75, 0.25, 0], [0.9, 0.3, 0], [0.25, -0.2, 0], [0.75, -0.25, 0], [0.0, -0.3, 0]])
    mask = jnp.array([True, True, False, True, True, False])
    np.testing.assert_allclose(guide.torso_target(g, jnp.asarray(feet), mask), [1.0, 0.0, 0.3], atol=1e-12)
    none = guide.torso_target(g, jnp.asarray(feet), jnp.zeros(6, bool))
    np.testing.assert_allclose(none, [0.0, 0.0, 0.1], atol=1e-12)
