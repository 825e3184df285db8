"""Environment planes: Π_obj(q) selection on non-convex free space, surface patches."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vfi_jax import environment as envm


def _ledge():
    """A ledge: a block below z = 0 for y < 0 (free space is the non-convex L above and
    beside it), plus an infinite back wall at x = 2 facing −x."""
    block = envm.convex_obstacle([([0, 0, 1], [0, 0, 0]), ([0, 1, 0], [0, 0, 0])], "ledge")
    wall = envm.Face(np.array([-1.0, 0, 0]), np.array([2.0, 0, 0]), (), "wall")
    floor = envm.rectangle_surface([0, -0.5, 0], [0, 0, 1], [1, 0, 0], (1.0, 0.5), 0.8, "top")
    return envm.make_environment(block + [wall], [floor], n_obstacles=4, n_activation=3)


def test_ledge_selection_by_region():
    env = _ledge()
    pts = jnp.array([
        [0.0, -0.3, 0.2],   # above the block: top face only
        [0.0, 0.3, -0.2],   # beside the block, below its top: side face only
        [0.0, 0.3, 0.2],    # above and beside: neither block face
        [0.0, -0.3, -0.2],  # inside the block: both (and both violated)
    ])
    act = np.asarray(envm.active_obstacles(env, pts))
    assert act.shape == (4, 4)
    np.testing.assert_array_equal(act[:, :2], [[True, False], [False, True], [False, False], [True, True]])
    assert act[:, 2].all(), "a face without activation planes is always active"
    assert not act[:, 3].any(), "padding is never active"


finite = st.floats(-1.0, 1.0, allow_nan=False)
points = arrays(np.float64, (3,), elements=finite)


@settings(max_examples=300, deadline=None)
@given(points)
def test_inside_iff_an_active_face_is_violated(p):
    """For a convex obstacle: a point is inside ⇔ some active face has negative distance;
    outside ⇒ every active face has non-negative distance (no false collisions)."""
    lo, hi = np.array([-0.3, -0.2, -0.4]), np.array([0.5, 0.1, 0.0])
    assume(np.min(np.abs(np.concatenate([p - lo, p - hi]))) > 1e-9)  # off the faces' planes
    env = envm.make_environment(envm.box_obstacle(lo, hi, "box"), [])
    act = np.asarray(envm.active_obstacles(env, jnp.asarray(p)[None]))[0]
    d = np.asarray(envm.plane_distance(jnp.asarray(p), env.obstacles))
    inside = bool(np.all(p > lo) and np.all(p < hi))
    violated = bool(np.any(act & (d < 0)))
    assert inside == violated


def test_surface_patch_and_contact_line():
    env = _ledge()
    inside = envm.inside_surface(env, 0, jnp.array([[0.0, -0.5, 0.0], [0.9, -0.9, 0.0], [1.2, -0.5, 0.0],
                                                    [0.0, 0.1, 0.0]]))
    np.testing.assert_array_equal(inside, [True, True, False, False])
    l = envm.contact_line(env, 0)
    np.testing.assert_allclose(l[1:4], [0, 0, 1])
    np.testing.assert_allclose(env.centroids[0], [0, -0.5, 0])
    np.testing.assert_allclose(env.friction[0], 0.8)


def test_bad_surfaces_are_rejected():
    with pytest.raises(ValueError, match="counter-clockwise"):
        envm.make_environment([], [envm.Surface(np.array([0, 0, 1.0]),
                                                np.array([[0, 0, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0.0]]))])
    with pytest.raises(ValueError, match="coplanar"):
        envm.make_environment([], [envm.Surface(np.array([0, 0, 1.0]), np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.2]]))])
    with pytest.raises(ValueError, match="non-zero finite"):
        envm.rectangle_surface([0, 0, 0], [0, 0, 0], [1, 0, 0], (1, 1))


def test_inset_surface_moves_every_edge_inward_by_the_margin():
    rect = envm.rectangle_surface([1.2, 0.0, 0.0], [0, 0, 1], [1, 0, 0], [0.4, 0.34])
    small = envm.inset_surface(rect, 0.03)
    np.testing.assert_allclose(small.vertices,
                               envm.rectangle_surface([1.2, 0, 0], [0, 0, 1], [1, 0, 0], [0.37, 0.31]).vertices,
                               atol=1e-12)
    # a tilted triangle: each inset vertex lies exactly m inside both edges it joins,
    # inside the third one, and in the patch's plane
    n = np.array([0.0, -1.0, 1.0]) / np.sqrt(2)
    tri = envm.Surface(n, np.array([[0.0, 0, 0], [1.0, 0, 0], [0.2, 0.5, 0.5]]), 0.7, "tri")
    m = 0.02
    ins = envm.inset_surface(tri, m)
    bn, bp = envm.boundary_planes(tri)
    signed = np.einsum("vkj,kj->vk", ins.vertices[:, None, :] - bp[None], bn)  # (vertex, edge)
    for k in range(3):
        np.testing.assert_allclose(signed[k, [k - 1, k]], -m, atol=1e-12)
        assert signed[k, (k + 1) % 3] < -m
    np.testing.assert_allclose((ins.vertices - tri.vertices[0]) @ n, 0, atol=1e-12)
    assert envm.inset_surface(tri, 0.0) is tri
    with pytest.raises(ValueError, match="too small"):
        envm.inset_surface(rect, 0.35)
