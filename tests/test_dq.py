"""Dual quaternion algebra against DQ Robotics (the paper authors' library) as oracle,
plus algebraic properties, NaN safety and the integration rule (18)."""

from __future__ import annotations

import dqrobotics as dqr
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from dqrobotics import DQ
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from conftest import random_poses, random_unit_quaternions, random_unit_vectors
from vfi_jax import dq

N = 1000
TOL = 1e-12


def _d(v):
    return DQ(np.asarray(v, dtype=float))


def _v8(h):
    return np.asarray(dqr.vec8(h))


def _oracle(fn, *batches):
    return np.stack([fn(*args) for args in zip(*batches)])


def test_mul_conj_sharp_agree_with_dqrobotics(rng):
    a, b = rng.normal(size=(N, 8)), rng.normal(size=(N, 8))
    np.testing.assert_allclose(
        dq.mul(a, b), _oracle(lambda x, y: _v8(_d(x) * _d(y)), a, b), atol=TOL, rtol=0
    )
    np.testing.assert_allclose(dq.conj(a), _oracle(lambda x: _v8(dqr.conj(_d(x))), a), atol=TOL)
    np.testing.assert_allclose(dq.sharp(a), _oracle(lambda x: _v8(dqr.sharp(_d(x))), a), atol=TOL)


def test_norm_and_inverse_agree_with_dqrobotics(rng):
    a = rng.normal(size=(N, 8))
    np.testing.assert_allclose(dq.norm(a), _oracle(lambda x: _v8(dqr.norm(_d(x))), a), atol=TOL)
    np.testing.assert_allclose(
        dq.inv(a), _oracle(lambda x: _v8(dqr.inv(_d(x))), a), atol=1e-10, rtol=1e-10
    )
    # and it is an inverse
    np.testing.assert_allclose(dq.mul(a, dq.inv(a)), np.tile(dq.identity(), (N, 1)), atol=1e-10)


def test_hamilton_matrices_agree_with_dqrobotics(rng):
    a = rng.normal(size=(200, 8))
    for ours, theirs, k in [
        (dq.hamiplus8, dqr.hamiplus8, 8),
        (dq.haminus8, dqr.haminus8, 8),
        (dq.hamiplus4, dqr.hamiplus4, 4),
        (dq.haminus4, dqr.haminus4, 4),
    ]:
        x = a[:, :k]
        ref = np.stack([np.asarray(theirs(_d(np.r_[v, np.zeros(8 - k)]))) for v in x])
        np.testing.assert_allclose(ours(x), ref, atol=TOL)
    # and they realise the products: vec8(ab) = H+(a) b = H-(b) a
    b = rng.normal(size=(200, 8))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", dq.hamiplus8(a), b), dq.mul(a, b), atol=TOL)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", dq.haminus8(b), a), dq.mul(a, b), atol=TOL)


def test_exp_agrees_with_dqrobotics(rng):
    h = rng.normal(size=(N, 8))
    h[:, 0] = h[:, 4] = 0.0
    h[:10, 1:4] = 0.0  # zero rotation exactly
    h[10:20, 1:4] *= 1e-5  # inside the Taylor branch
    np.testing.assert_allclose(dq.exp(h), _oracle(lambda x: _v8(dqr.exp(_d(x))), h), atol=TOL)


def test_log_translation_rotation_agree_with_dqrobotics(rng):
    x, _, _ = random_poses(rng, N)
    np.testing.assert_allclose(dq.log(x), _oracle(lambda v: _v8(dqr.log(_d(v))), x), atol=1e-11)
    np.testing.assert_allclose(
        dq.translation(x), _oracle(lambda v: _v8(dqr.translation(_d(v)))[1:4], x), atol=TOL
    )
    np.testing.assert_allclose(
        dq.rotation(x), _oracle(lambda v: _v8(dqr.rotation(_d(v)))[:4], x), atol=TOL
    )


def test_pose_from_rotation_and_translation(rng):
    x, r, p = random_poses(rng, N)
    ref = _oracle(lambda rr, pp: _v8(_d(np.r_[rr, 0, 0, 0, 0])
                                     + dqr.E_ * 0.5 * _d(np.r_[0, pp, 0, 0, 0, 0]) * _d(np.r_[rr, 0, 0, 0, 0])), r, p)
    np.testing.assert_allclose(x, ref, atol=TOL)
    np.testing.assert_allclose(dq.translation(x), p, atol=TOL)
    np.testing.assert_allclose(dq.rotation(x), r, atol=TOL)


def test_line_and_plane_transforms_agree_with_dqrobotics(rng):
    x, _, _ = random_poses(rng, N)
    dirs = random_unit_vectors(rng, N)
    pts = rng.normal(size=(N, 3))
    lines = np.asarray(dq.line(dirs, pts))
    planes = np.asarray(dq.plane(dirs, pts))
    np.testing.assert_allclose(
        dq.transform_line(x, lines), _oracle(lambda a, b: _v8(dqr.Ad(_d(a), _d(b))), x, lines), atol=TOL
    )
    np.testing.assert_allclose(
        dq.transform_plane(x, planes),
        _oracle(lambda a, b: _v8(dqr.Adsharp(_d(a), _d(b))), x, planes),
        atol=TOL,
    )
    # the constructions are the DQ Robotics primitives: unit pure lines, planes n + εd
    assert all(dqr.is_line(_d(v)) for v in lines[:50])
    assert all(dqr.is_plane(_d(v)) for v in planes[:50])


def test_transformed_primitives_keep_their_meaning(rng):
    """A point on a line/plane in the local frame stays on it after transformation."""
    x, _, _ = random_poses(rng, 200)
    n = random_unit_vectors(rng, 200)
    p = rng.normal(size=(200, 3))
    pw = dq.transform_point(x, p)
    lw = dq.transform_line(x, dq.line(n, p))
    piw = dq.transform_plane(x, dq.plane(n, p))
    np.testing.assert_allclose(jnp.cross(pw, dq.line_direction(lw)), dq.line_moment(lw), atol=TOL)
    np.testing.assert_allclose(
        jnp.sum(pw * dq.plane_normal(piw), -1), dq.plane_offset(piw), atol=TOL
    )


def test_batched_equals_loop(rng):
    a, b = rng.normal(size=(7, 3, 8)), rng.normal(size=(7, 3, 8))
    batched = dq.mul(a, b)
    loop = np.stack([[dq.mul(a[i, j], b[i, j]) for j in range(3)] for i in range(7)])
    np.testing.assert_array_equal(batched, loop)
    vm = jax.vmap(jax.vmap(dq.log))(dq.normalize_pose(a))
    np.testing.assert_allclose(vm, dq.log(dq.normalize_pose(a)), atol=0)
    # broadcasting: one pose against many points
    x, _, _ = random_poses(rng, 1)
    p = rng.normal(size=(5, 3))
    np.testing.assert_allclose(
        dq.transform_point(x[0], p), np.stack([dq.transform_point(x[0], pi) for pi in p]), atol=TOL
    )


# ---------------------------------------------------------------------------------
# NaN safety
# ---------------------------------------------------------------------------------


def test_exp_log_gradients_finite_at_zero_and_identity():
    zero = jnp.zeros(8)
    g_exp = jax.jacfwd(dq.exp)(zero)
    g_exp_rev = jax.jacrev(dq.exp)(zero)
    g_log = jax.jacfwd(dq.log)(dq.identity())
    g_log_rev = jax.jacrev(dq.log)(dq.identity())
    for g in (g_exp, g_exp_rev, g_log, g_log_rev):
        assert np.all(np.isfinite(g))
    # d exp(h)/dh at 0 is the identity on the imaginary parts
    np.testing.assert_allclose(g_exp[1:4, 1:4], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(g_log[1:4, 1:4], np.eye(3), atol=1e-15)
    # integrating a zero velocity has finite derivatives w.r.t. the velocity and τ
    x = dq.pose(jnp.array([1.0, 0, 0, 0]), jnp.array([0.3, -0.1, 0.2]))
    g = jax.jacfwd(lambda v: dq.integrate_pose(x, v, 0.1))(jnp.zeros(8))
    assert np.all(np.isfinite(g))


def test_exp_log_taylor_branches_are_continuous(rng):
    """Values on both sides of the Taylor switch agree to float64 precision."""
    axis = random_unit_vectors(rng, 20)
    for phi in (0.999e-3, 1.001e-3, 1e-8):
        h = np.zeros((20, 8))
        h[:, 1:4] = phi * axis
        ref = np.concatenate([np.cos(phi) * np.ones((20, 1)), np.sin(phi) * axis], 1)
        np.testing.assert_allclose(dq.exp(h)[:, :4], ref, atol=1e-16, rtol=1e-14)
        np.testing.assert_allclose(dq.log(dq.exp(h))[:, 1:4], h[:, 1:4], atol=1e-18, rtol=1e-12)


# ---------------------------------------------------------------------------------
# Integration rule (18)
# ---------------------------------------------------------------------------------


def _tangent_rdot(rng, r):
    w = rng.normal(size=r.shape)
    return w - np.sum(w * r, -1, keepdims=True) * r


def test_integrate_pose_matches_closed_form(rng):
    """exp(τ ẋ x*) x equals r⁺ = e^{τω/2} r, p⁺ = e^{τω/2} p e^{−τω/2} + τ(ṗ + p × ω)."""
    n = 500
    r = random_unit_quaternions(rng, n)
    p = rng.normal(size=(n, 3))
    rdot = _tangent_rdot(rng, r)
    pdot = rng.normal(size=(n, 3))
    tau = rng.uniform(1e-3, 0.2, size=n)
    x = dq.pose(r, p)
    x1 = dq.integrate_pose(x, dq.pose_velocity(r, p, rdot, pdot), tau)
    omega = 2.0 * np.asarray(dq.qmul(rdot, dq.qconj(r)))[:, 1:]
    e = np.asarray(dq.exp(np.concatenate([np.zeros((n, 1)), 0.5 * tau[:, None] * omega, np.zeros((n, 4))], 1)))[:, :4]
    r1 = dq.qmul(e, r)
    p1 = dq.rotate(e, p) + tau[:, None] * (pdot + np.cross(p, omega))
    np.testing.assert_allclose(dq.rotation(x1), r1, atol=1e-12)
    np.testing.assert_allclose(dq.translation(x1), p1, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(dq.rotation(x1), axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.sum(dq.rotation(x1) * dq.dual(x1), -1), 0.0, atol=1e-15)


def test_integrate_pose_exact_for_pure_translation_and_rotation(rng):
    r = random_unit_quaternions(rng, 100)
    p = rng.normal(size=(100, 3))
    v = rng.normal(size=(100, 3))
    tau = 0.37
    # pure translation: p⁺ = p + τ v, r unchanged
    x1 = dq.integrate_pose(dq.pose(r, p), dq.pose_velocity(r, p, np.zeros_like(r), v), tau)
    np.testing.assert_allclose(dq.translation(x1), p + tau * v, atol=1e-13)
    np.testing.assert_allclose(dq.rotation(x1), r, atol=1e-15)
    # pure rotation about a fixed axis at constant rate, torso at the origin
    axis = random_unit_vectors(rng, 100)
    rate = rng.uniform(-3, 3, size=100)
    rdot = 0.5 * np.asarray(dq.qmul(dq.pure(rate[:, None] * axis), r))  # ṙ = ½ ω r
    x1 = dq.integrate_pose(dq.pose(r, np.zeros(3)), dq.pose_velocity(r, np.zeros(3), rdot, np.zeros(3)), tau)
    exact = dq.qmul(dq.rotation_quaternion(axis, rate * tau), r)
    np.testing.assert_allclose(dq.rotation(x1), exact, atol=1e-14)
    np.testing.assert_allclose(dq.translation(x1), 0.0, atol=1e-15)


def test_integrate_pose_removes_off_tangent_residual(rng):
    """A ṙ with a radial component (a QP residual on (12)) still gives a unit pose."""
    r = random_unit_quaternions(rng, 50)
    rdot = _tangent_rdot(rng, r) + 1e-3 * r
    x1 = dq.integrate_pose(dq.pose(r, np.zeros(3)), dq.pose_velocity(r, np.zeros(3), rdot, np.ones(3)), 0.1)
    np.testing.assert_allclose(np.linalg.norm(dq.rotation(x1), axis=-1), 1.0, atol=1e-15)


# ---------------------------------------------------------------------------------
# Hypothesis properties
# ---------------------------------------------------------------------------------

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
dq_arrays = arrays(np.float64, (8,), elements=finite)
quat_arrays = arrays(np.float64, (4,), elements=finite).filter(lambda v: np.linalg.norm(v) > 1e-3)
vec3 = arrays(np.float64, (3,), elements=finite)


@settings(max_examples=200, deadline=None)
@given(dq_arrays, dq_arrays, dq_arrays)
def test_product_is_associative(a, b, c):
    lhs = dq.mul(dq.mul(a, b), c)
    rhs = dq.mul(a, dq.mul(b, c))
    np.testing.assert_allclose(lhs, rhs, atol=1e-9 * (1 + np.max(np.abs(lhs))))


@settings(max_examples=200, deadline=None)
@given(quat_arrays, vec3)
def test_unit_pose_times_conjugate_is_one(r, p):
    x = dq.pose(r / np.linalg.norm(r), p)
    np.testing.assert_allclose(dq.mul(x, dq.conj(x)), dq.identity(), atol=1e-12)
    np.testing.assert_allclose(dq.norm(x), dq.identity(), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(quat_arrays, vec3)
def test_exp_of_log_is_identity_map(r, p):
    x = dq.pose(r / np.linalg.norm(r), p)
    np.testing.assert_allclose(dq.exp(dq.log(x)), x, atol=1e-11)


@settings(max_examples=200, deadline=None)
@given(vec3, vec3)
def test_conjugate_reverses_products(a3, b3):
    a = dq.pose(dq.rotation_quaternion(jnp.array([0.0, 0.0, 1.0]), a3[0]), a3)
    b = dq.pose(dq.rotation_quaternion(jnp.array([1.0, 0.0, 0.0]), b3[1]), b3)
    np.testing.assert_allclose(dq.conj(dq.mul(a, b)), dq.mul(dq.conj(b), dq.conj(a)), atol=1e-12)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_dtype_is_preserved(dtype, rng):
    x, _, _ = random_poses(rng, 4)
    x = jnp.asarray(x, dtype)
    for out in (dq.mul(x, x), dq.exp(dq.log(x)), dq.conj(x), dq.transform_line(x, x)):
        assert out.dtype == dtype
