"""VFI distance functions against DQ Robotics' DQ_Geometry / DQ_Kinematics, against
central finite differences, and their sign conventions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from dqrobotics import DQ
from dqrobotics.robot_modeling import DQ_Kinematics
from dqrobotics.utils import DQ_Geometry
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from conftest import random_poses, random_unit_vectors
from vfi_jax import dq, geometry

N = 1000
NQ = 7  # columns of the random primitive Jacobians
TOL = 1e-12


def _d(v):
    return DQ(np.asarray(v, dtype=float))


def _point(p):
    return _d(np.r_[0.0, p, 0.0, 0.0, 0.0, 0.0])


def _jac4(J3):
    """vec4 translation Jacobian (4, n) from a vec3 one (3, n)."""
    return np.vstack([np.zeros((1, J3.shape[1])), J3])


def _data(rng):
    pts = rng.normal(size=(N, 3))
    wpts = rng.normal(size=(N, 3))
    dirs = random_unit_vectors(rng, N)
    wdirs = random_unit_vectors(rng, N)
    J3 = rng.normal(size=(N, 3, NQ))
    J8 = rng.normal(size=(N, 8, NQ))
    J8[:, [0, 4], :] = 0.0  # a line/plane Jacobian has no real-part rows except d
    return pts, wpts, dirs, wdirs, J3, J8


def _assert_matches(ours, ref_d, ref_J):
    d, J = ours
    np.testing.assert_allclose(d, ref_d, atol=TOL, rtol=TOL)
    np.testing.assert_allclose(J, ref_J, atol=1e-11, rtol=1e-11)


def test_point_point_against_dqrobotics(rng):
    t, p, _, _, J3, _ = _data(rng)
    ref_d = [DQ_Geometry.point_to_point_squared_distance(_point(a), _point(b)) for a, b in zip(t, p)]
    ref_J = [
        DQ_Kinematics.point_to_point_distance_jacobian(_jac4(j), _point(a), _point(b))[0]
        for a, b, j in zip(t, p, J3)
    ]
    _assert_matches(geometry.point_point_sq(t, J3, p), ref_d, ref_J)


def test_point_line_against_dqrobotics(rng):
    t, p, _, wdir, J3, _ = _data(rng)
    lines = np.asarray(dq.line(wdir, p))
    ref_d = [DQ_Geometry.point_to_line_squared_distance(_point(a), _d(l)) for a, l in zip(t, lines)]
    ref_J = [
        DQ_Kinematics.point_to_line_distance_jacobian(_jac4(j), _point(a), _d(l))[0]
        for a, l, j in zip(t, lines, J3)
    ]
    _assert_matches(geometry.point_line_sq(t, J3, lines), ref_d, ref_J)


def test_point_plane_against_dqrobotics(rng):
    t, p, _, wdir, J3, _ = _data(rng)
    planes = np.asarray(dq.plane(wdir, p))
    ref_d = [DQ_Geometry.point_to_plane_distance(_point(a), _d(pl)) for a, pl in zip(t, planes)]
    ref_J = [
        DQ_Kinematics.point_to_plane_distance_jacobian(_jac4(j), _point(a), _d(pl))[0]
        for a, pl, j in zip(t, planes, J3)
    ]
    _assert_matches(geometry.point_plane(t, J3, planes), ref_d, ref_J)


def test_plane_point_against_dqrobotics(rng):
    pr, p, rdir, _, _, J8 = _data(rng)
    planes = np.asarray(dq.plane(rdir, pr))
    ref_d = [DQ_Geometry.point_to_plane_distance(_point(b), _d(pl)) for b, pl in zip(p, planes)]
    ref_J = [
        DQ_Kinematics.plane_to_point_distance_jacobian(j, _point(b))[0] for b, j in zip(p, J8)
    ]
    _assert_matches(geometry.plane_point(planes, J8, p), ref_d, ref_J)


def test_line_point_against_dqrobotics(rng):
    pr, p, rdir, _, _, J8 = _data(rng)
    lines = np.asarray(dq.line(rdir, pr))
    ref_d = [DQ_Geometry.point_to_line_squared_distance(_point(b), _d(l)) for b, l in zip(p, lines)]
    ref_J = [
        DQ_Kinematics.line_to_point_distance_jacobian(j, _d(l), _point(b))[0]
        for b, l, j in zip(p, lines, J8)
    ]
    _assert_matches(geometry.line_point_sq(lines, J8, p), ref_d, ref_J)


def test_line_line_angle_against_dqrobotics(rng):
    pr, p, rdir, wdir, _, J8 = _data(rng)
    lr = np.asarray(dq.line(rdir, pr))
    lw = np.asarray(dq.line(wdir, p))
    phi = np.array([DQ_Geometry.line_to_line_angle(_d(a), _d(b)) for a, b in zip(lr, lw)])
    ref_J = [
        DQ_Kinematics.line_to_line_angle_jacobian(j, _d(a), _d(b))[0] for a, b, j in zip(lr, lw, J8)
    ]
    _assert_matches(geometry.line_line_angle(lr, J8, lw), 2.0 - 2.0 * np.cos(phi), ref_J)


def test_segment_plane_is_two_point_plane_rows(rng):
    t1, t2, n, _, J1, _ = _data(rng)
    J2 = rng.normal(size=J1.shape)
    planes = np.asarray(dq.plane(n, rng.normal(size=(N, 3))))
    d, J = geometry.segment_plane(t1, J1, t2, J2, planes)
    d1, j1 = geometry.point_plane(t1, J1, planes)
    d2, j2 = geometry.point_plane(t2, J2, planes)
    np.testing.assert_array_equal(d, np.stack([d1, d2], -1))
    np.testing.assert_array_equal(J, np.stack([j1, j2], -2))
    assert d.shape == (N, 2) and J.shape == (N, 2, NQ)


# ---------------------------------------------------------------------------------
# Finite differences on a moving robot frame: q ∈ R^6 (rotation vector, translation)
# ---------------------------------------------------------------------------------


def _frame(q):
    """A smooth pose-valued function of q (6,): exp of a twist, as a kinematic chain would give."""
    h = jnp.concatenate([jnp.zeros(1), 0.5 * q[:3], jnp.zeros(1), 0.5 * q[3:]])
    return dq.exp(h)


LOCAL_POINT = jnp.array([0.2, -0.1, 0.3])
LOCAL_DIR = jnp.array([0.0, 0.6, 0.8])


def _robot_point(q):
    return dq.transform_point(_frame(q), LOCAL_POINT)


def _robot_line(q):
    return dq.transform_line(_frame(q), dq.line(LOCAL_DIR, LOCAL_POINT))


def _robot_plane(q):
    return dq.transform_plane(_frame(q), dq.plane(LOCAL_DIR, LOCAL_POINT))


def _central_fd(f, q, h=1e-6):
    """Central differences of a scalar f at q (n,) → (n,), all 2n evaluations batched."""
    steps = h * jnp.eye(q.shape[0])
    return (jax.vmap(f)(q + steps) - jax.vmap(f)(q - steps)) / (2 * h)


def test_jacobians_match_central_finite_differences(rng):
    wp = jnp.array([0.5, 0.4, -0.2])
    wl = dq.line(jnp.array([1.0, 0.0, 0.0]), wp)
    wpl = dq.plane(jnp.array([0.0, 0.0, 1.0]), wp)
    cases = {
        "point_point": (geometry.point_point_sq, _robot_point, wp),
        "point_line": (geometry.point_line_sq, _robot_point, wl),
        "point_plane": (geometry.point_plane, _robot_point, wpl),
        "plane_point": (geometry.plane_point, _robot_plane, wp),
        "line_point": (geometry.line_point_sq, _robot_line, wp),
        "line_angle": (geometry.line_line_angle, _robot_line, wl),
    }
    qs = jnp.asarray(rng.normal(size=(20, 6)))
    for name, (dist, prim, world) in cases.items():
        fn = jax.jit(lambda q, dist=dist, prim=prim, world=world: dist(prim(q), jax.jacfwd(prim)(q), world))
        _, J = jax.vmap(fn)(qs)
        fd = jax.vmap(lambda q, fn=fn: _central_fd(lambda qq: fn(qq)[0], q))(qs)
        np.testing.assert_allclose(J, fd, atol=1e-8, rtol=1e-7, err_msg=name)


def test_batched_equals_loop(rng):
    t, p, _, wdir, J3, _ = _data(rng)
    planes = np.asarray(dq.plane(wdir, p))
    d, J = jax.vmap(geometry.point_plane)(t[:20], J3[:20], planes[:20])
    for i in range(20):
        di, Ji = geometry.point_plane(t[i], J3[i], planes[i])
        np.testing.assert_allclose(d[i], di, atol=1e-15)
        np.testing.assert_allclose(J[i], Ji, atol=1e-15)


# ---------------------------------------------------------------------------------
# Signs: positive side of a plane = the side its normal points to
# ---------------------------------------------------------------------------------

finite = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, (3,), elements=finite)
unit3 = vec3.filter(lambda v: np.linalg.norm(v) > 1e-2).map(lambda v: v / np.linalg.norm(v))
offsets = st.floats(1e-3, 3.0)


@settings(max_examples=150, deadline=None)
@given(unit3, vec3, offsets)
def test_plane_distance_sign_follows_normal(n, p, s):
    pi = dq.plane(n, p)
    J = np.eye(3)
    d_plus, J_plus = geometry.point_plane(p + s * n, J, pi)
    d_minus, _ = geometry.point_plane(p - s * n, J, pi)
    assert d_plus > 0 > d_minus
    np.testing.assert_allclose(d_plus, s, atol=1e-12)
    # moving the point along the normal increases the distance at rate 1
    np.testing.assert_allclose(J_plus @ n, 1.0, atol=1e-12)
    # the robot-plane variant agrees in sign and value
    d_rp, _ = geometry.plane_point(pi, np.zeros((8, 3)), p + s * n)
    np.testing.assert_allclose(d_rp, s, atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(unit3, vec3, vec3)
def test_squared_distances_are_nonnegative_and_grow_away(l, p, t):
    line = dq.line(l, p)
    D, J = geometry.point_line_sq(t, np.eye(3), line)
    assert D >= 0
    # the Jacobian points away from the line: a small step along it increases D
    step = 1e-4 * np.asarray(J)
    if np.linalg.norm(step) > 1e-9:
        D2, _ = geometry.point_line_sq(t + step, np.eye(3), line)
        assert D2 > D
    Dp, Jp = geometry.point_point_sq(t, np.eye(3), p)
    # XLA flushes subnormal results to zero (t − p ≈ 5e-161 gave 0 against NumPy's 8.7e-321):
    # below the smallest normal float64 only the absolute error is meaningful
    np.testing.assert_allclose(Dp, np.sum((t - p) ** 2), rtol=1e-12, atol=np.finfo(np.float64).tiny)


@settings(max_examples=100, deadline=None)
@given(unit3, unit3)
def test_line_angle_is_monotone_in_the_angle(a, b):
    la, lb = dq.line(a, np.zeros(3)), dq.line(b, np.zeros(3))
    f, _ = geometry.line_line_angle(la, np.zeros((8, 1)), lb)
    cosphi = np.clip(a @ b, -1.0, 1.0)
    np.testing.assert_allclose(f, 2.0 - 2.0 * cosphi, atol=1e-12)
    assert -1e-12 <= f <= 4.0 + 1e-12


def test_posed_primitives_distance_sign(rng):
    """Distances of transformed planes keep the convention: points put on the normal side
    of a plane attached to a random frame have positive distance."""
    x, _, _ = random_poses(rng, 100)
    n = random_unit_vectors(rng, 100)
    p = rng.normal(size=(100, 3))
    pi_w = dq.transform_plane(x, dq.plane(n, p))
    above = dq.transform_point(x, p + 0.1 * n)
    d, _ = geometry.point_plane(above, np.zeros((100, 3, 1)), pi_w)
    np.testing.assert_allclose(d, 0.1, atol=1e-12)
