"""VFI rows (8)–(17): q̇ = 0 is always feasible with the slack caps (the paper's
feasibility design), and each row's left side W q̇ is the rate of its violation g, so a
step towards the forbidden region makes it grow — checked by central differences along
configuration steps of eq. (18)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfi_jax import constraints as C
from vfi_jax import dq
from vfi_jax import environment as envm
from vfi_jax.config.robot import DEFAULT_ROBOT, load_robot
from vfi_jax.robot import (
    home_configuration,
    integrate_configuration,
    kinematics_and_jacobians,
)

ROBOT = load_robot(DEFAULT_ROBOT)
ETA, B = 3.0, 1e-3


def _random_q(rng, n):
    q0 = np.asarray(home_configuration(ROBOT))
    qs = np.tile(q0, (n, 1))
    qs[:, 7:] += rng.normal(scale=0.15, size=(n, 18))
    qs[:, 4:7] += rng.normal(scale=0.02, size=(n, 3))
    r = np.array([1.0, 0, 0, 0]) + rng.normal(scale=0.05, size=(n, 4))
    qs[:, :4] = r / np.linalg.norm(r, axis=-1, keepdims=True)
    return jnp.asarray(qs)


def _tangent(rng, q):
    v = rng.normal(size=25)
    r = np.asarray(q[:4])
    v[:4] -= (v[:4] @ r) * r  # (12)
    return jnp.asarray(v)


_square = np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]])
PRISM = dq.plane(
    jnp.asarray([[0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0], [1.0, 0, 0]]),
    jnp.asarray(np.c_[_square, np.zeros(4)]),
)
FLOOR = dq.plane(jnp.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]), jnp.array([[0.0, 0.0, -0.02], [0.0, 0.45, 0.0]]))
R_DES = jnp.asarray([np.cos(0.05), 0.0, np.sin(0.05), 0.0])


@jax.jit
def _families(q, targets):
    """Every row family at q, from kinematics and Jacobians at q."""
    kin, jac = kinematics_and_jacobians(ROBOT, q)
    pts = jnp.concatenate([kin.points, kin.segments.reshape(-1, 3)])
    J_pts = jnp.concatenate([jac.points, jac.segments.reshape(-1, 3, 25)])
    rad = jnp.concatenate([ROBOT.point_radius, jnp.repeat(ROBOT.segment_radius, 2)])
    active = jnp.ones((pts.shape[0], 2), bool)
    J_rot = jnp.zeros((4, 25)).at[:, :4].set(jnp.eye(4))
    x_axis = dq.rotate(q[:4], jnp.array([1.0, 0, 0]))
    J_x = jnp.zeros((3, 25)).at[:, :4].set(jax.jacfwd(lambda r: dq.rotate(r, jnp.array([1.0, 0, 0])))(q[:4]))
    pairs = ((0, 1), (1, 2), (3, 4), (0, 3))
    return {
        "collision (8)": C.collision(pts, J_pts, rad, 0.005, FLOOR, active, ETA, B),
        "self (9)": C.self_collision(kin.feet, jac.feet, pairs, 0.05, ETA, B),
        "balance (10)": C.balance(kin.com, jac.com, PRISM, jnp.ones(4, bool), 0.005, ETA, B),
        "sliding (11)": C.no_sliding(kin.feet, jac.feet, targets, jnp.ones(6, bool), 0.004, ETA, B),
        "tilt (14)": C.tilt(q[:4], J_rot, R_DES, 0.3, ETA, 0.01),
        "boundary (15)": C.boundary(kin.feet[0], jac.feet[0], PRISM, jnp.ones(4, bool), ETA, B),
        "blocking (16)": C.blocking_foot(kin.feet[1], jac.feet[1], targets[0], x_axis, J_x, ETA, B, True),
        "placement (17)": C.placement(kin.feet[0], jac.feet[0], FLOOR[0], 0.004, ETA, B),
    }


def test_zero_velocity_satisfies_every_row_with_its_slack(rng):
    for q in _random_q(rng, 20):
        targets = _feet(q) + rng.normal(scale=0.004, size=(6, 3))
        for name, rows in _families(q, targets).items():
            w, s_max = np.asarray(rows.w), np.asarray(rows.s_max)
            assert np.all(s_max >= 0), name
            # W·0 ≤ w + s for some s ∈ [0, s_max]  ⇔  0 ≤ w + s_max
            assert np.all(w + s_max >= -1e-15), name
            # and outside the buffer the slack is not needed (cap 0)
            free = np.asarray(rows.violation) < -B * 10
            assert np.all(s_max[free & (w > 0)] == 0), name
        lo, hi = C.velocity_bounds(q, jnp.full(25, -1.0), jnp.full(25, 1.0), ETA, B)
        assert np.all(np.asarray(lo) <= 0) and np.all(np.asarray(hi) >= 0)


_step = jax.jit(integrate_configuration)


@jax.jit
def _feet(q):
    return kinematics_and_jacobians(ROBOT, q)[0].feet


def test_row_left_side_is_the_rate_of_its_violation(rng):
    """W v = d g(q ⊕ t v)/dt at t = 0 for tangent v; so a step that moves towards the
    forbidden region (g grows) makes W v > 0, for every family."""
    eps = 1e-6
    checked = 0
    for q in _random_q(rng, 8):
        targets = _feet(q) + rng.normal(scale=0.004, size=(6, 3))
        fam = _families(q, targets)
        for _ in range(3):
            v = _tangent(rng, q)
            fp = _families(_step(q, v, eps), targets)
            fm = _families(_step(q, v, -eps), targets)
            for name in fam:
                rate = (np.asarray(fp[name].violation) - np.asarray(fm[name].violation)) / (2 * eps)
                Wv = np.asarray(fam[name].W) @ np.asarray(v)
                np.testing.assert_allclose(Wv, rate, rtol=1e-5, atol=1e-7, err_msg=name)
                grow = rate > 1e-3
                assert np.all(Wv[grow] > 0), name
                checked += int(np.sum(grow))
    assert checked > 50


def test_masked_rows_change_nothing():
    rows = C.keep_out(jnp.array([-0.5, 0.2]), jnp.ones((2, 3)), ETA, B, jnp.array([False, True]))
    np.testing.assert_array_equal(rows.W[0], 0.0)
    assert float(rows.w[0]) == C.BIG and float(rows.s_max[0]) == 0.0
    assert float(rows.violation[0]) == -np.inf
    assert float(rows.violation[1]) == pytest.approx(-0.2)


def test_keep_out_slack_turns_the_row_into_do_not_approach():
    """Inside the buffer (0 ≤ d̃ < b) the capped slack leaves −J q̇ ≤ 0 (§3)."""
    d = jnp.array([0.4 * B])
    rows = C.keep_out(d, jnp.array([[1.0, 0.0]]), ETA, B)
    np.testing.assert_allclose(rows.w + rows.s_max, 0.0, atol=1e-18)
    rows = C.keep_in(-d, jnp.array([[1.0, 0.0]]), ETA, B)
    np.testing.assert_allclose(rows.w + rows.s_max, 0.0, atol=1e-18)


def test_activation_from_the_environment_feeds_collision_rows():
    env = envm.make_environment(envm.box_obstacle([-1, -1, -1], [1, 1, 0.0]), [])
    pts = jnp.array([[0.0, 0.0, 0.1], [2.0, 0.0, -0.5]])
    active = envm.active_obstacles(env, pts)
    rows = C.collision(pts, jnp.zeros((2, 3, 4)), jnp.zeros(2), 0.0, env.obstacles, active, ETA, B)
    # the first point sees only the top face, the second only the +x side face
    assert int(np.sum(rows.mask[:6])) == 1 and int(np.sum(rows.mask[6:])) == 1
    np.testing.assert_allclose(np.asarray(rows.violation)[np.asarray(rows.mask)], [-0.1, -1.0])


@pytest.mark.parametrize("k", [0, 1, 7, 40, 41, 60])
def test_nearest_keeps_the_k_rows_closest_to_their_boundary_in_their_order(rng, k):
    n, nq = 41, 25
    d = np.abs(rng.normal(scale=0.1, size=n))
    d[:3] = -0.02  # the three violated rows
    mask = rng.random(n) > 0.3
    mask[:3] = True
    rows = C.keep_out(jnp.asarray(d), jnp.asarray(rng.normal(size=(n, nq))), 4.0, 1e-3, jnp.asarray(mask))
    got = C.nearest(rows, k)
    g = np.where(mask, -d, -np.inf)
    want = np.arange(n) if k in (0,) or k >= n else np.sort(np.argsort(-g, kind="stable")[:k])
    assert got.W.shape[0] == len(want)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(rows)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[want])
    if k >= 3:  # a violated row is always kept
        assert np.all(np.isin([0, 1, 2], want))
