"""Dual quaternion algebra on arrays, with the DQ Robotics conventions.

Storage
-------
- A quaternion ``a = a0 + î a1 + ĵ a2 + k̂ a3`` is an array ``(..., 4)`` = vec4(a).
- A dual quaternion ``h = P + ε D`` is an array ``(..., 8)`` = [vec4(P), vec4(D)].
- A point or direction is a 3-vector ``(..., 3)``; pure quaternions embed it as [0, v].

Every function broadcasts over leading axes, is pure and jit/vmap friendly.

Primitives (paper §2, ``shared/reference/vfi_math.md`` §1.3)
-----------------------------------------------------------
- Unit pose ``x = r + ε ½ p r`` (r ∈ S³, p the translation).
- Plücker line ``l + ε m``: l a unit direction, m = p × l for any point p on the line.
- Plane ``n + ε d``: n the unit normal, d = ⟨p, n⟩ for any point p in the plane, stored
  with the real part of the dual part equal to d: vec8 = [0, n, d, 0, 0, 0]. The signed
  distance of a point t is ⟨t, n⟩ − d, positive on the side the normal points to.

NaN safety: ``exp`` and ``log`` use Taylor branches inside double ``where`` so both
values and gradients are finite at zero rotation and at the identity.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# ----------------------------------------------------------------------------------
# Quaternions (..., 4)
# ----------------------------------------------------------------------------------


def _hamilton_tensor():
    """Structure constants H ``(4, 4, 4)`` of the Hamilton product: (ab)_k = Σ_ij a_i b_j H_ijk.
    Row i holds e_i b as a signed permutation of b (e_0 = 1, e_1 = î, e_2 = ĵ, e_3 = k̂)."""
    perm = [[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]]
    sign = [[1, 1, 1, 1], [-1, 1, -1, 1], [-1, 1, 1, -1], [-1, -1, 1, 1]]
    h = np.zeros((4, 4, 4))
    for i in range(4):
        for k in range(4):
            h[i, perm[i][k], k] = sign[i][k]
    return h


_HAMILTON = _hamilton_tensor()


def qmul(a, b):
    """Hamilton product ab of quaternions ``(..., 4)``.

    One outer product and one reduction against the structure tensor instead of sixteen
    scalar products: the kinematics traces this hundreds of times under vmap and jvp, and
    the short form makes ``kinematics_and_jacobians`` 3× faster to trace and 2× faster to
    compile, with the same run time (``docs/robot.md``, ``scripts/bench_compile.py``)."""
    ab = a[..., :, None] * b[..., None, :]
    return jnp.sum(ab[..., None] * jnp.asarray(_HAMILTON, ab.dtype), axis=(-3, -2))


def qconj(a):
    """Quaternion conjugate a* = a0 − a⃗ ``(..., 4)``."""
    return a * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=a.dtype)


def pure(v):
    """Embed 3-vectors ``(..., 3)`` as pure quaternions ``(..., 4)``."""
    return jnp.concatenate([jnp.zeros_like(v[..., :1]), v], axis=-1)


def cross_matrix3(v):
    """Skew matrix [v]× ``(..., 3, 3)`` with [v]× w = v × w."""
    z = jnp.zeros_like(v[..., 0])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return jnp.stack(
        [
            jnp.stack([z, -w, y], -1),
            jnp.stack([w, z, -x], -1),
            jnp.stack([-y, x, z], -1),
        ],
        axis=-2,
    )


def hamiplus4(a):
    """Left product matrix L(a) ``(..., 4, 4)``: vec4(ab) = L(a) vec4(b) (DQ Robotics)."""
    a0 = a[..., 0]
    v = a[..., 1:]
    eye = jnp.eye(3, dtype=a.dtype)
    top = jnp.concatenate([a0[..., None, None], -v[..., None, :]], axis=-1)
    bot = jnp.concatenate([v[..., :, None], a0[..., None, None] * eye + cross_matrix3(v)], axis=-1)
    return jnp.concatenate([top, bot], axis=-2)


def haminus4(b):
    """Right product matrix R(b) ``(..., 4, 4)``: vec4(ab) = R(b) vec4(a) (DQ Robotics)."""
    b0 = b[..., 0]
    v = b[..., 1:]
    eye = jnp.eye(3, dtype=b.dtype)
    top = jnp.concatenate([b0[..., None, None], -v[..., None, :]], axis=-1)
    bot = jnp.concatenate([v[..., :, None], b0[..., None, None] * eye - cross_matrix3(v)], axis=-1)
    return jnp.concatenate([top, bot], axis=-2)


def rotate(r, v):
    """Rotate 3-vectors ``v`` (..., 3) by unit quaternions ``r`` (..., 4): r v r*."""
    return qmul(qmul(r, pure(v)), qconj(r))[..., 1:]


# ----------------------------------------------------------------------------------
# Dual quaternions (..., 8)
# ----------------------------------------------------------------------------------


def primary(h):
    """Primary part P(h) ``(..., 4)``."""
    return h[..., :4]


def dual(h):
    """Dual part D(h) ``(..., 4)``."""
    return h[..., 4:]


def from_parts(p, d):
    """Dual quaternion P + εD ``(..., 8)`` from two quaternions ``(..., 4)``."""
    p, d = jnp.broadcast_arrays(p, d)
    return jnp.concatenate([p, d], axis=-1)


def mul(a, b):
    """Dual quaternion product ab = P_a P_b + ε(P_a D_b + D_a P_b) ``(..., 8)``."""
    pa, da, pb, db = primary(a), dual(a), primary(b), dual(b)
    return from_parts(qmul(pa, pb), qmul(pa, db) + qmul(da, pb))


def conj(h):
    """Conjugate h* = P* + εD* ``(..., 8)``."""
    return h * jnp.array([1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0], dtype=h.dtype)


def sharp(h):
    """Sharp h♯ = P − εD ``(..., 8)``."""
    return h * jnp.array([1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0], dtype=h.dtype)


def norm(h):
    """Dual-number norm ‖h‖ = ‖P‖ + ε ⟨P, D⟩/‖P‖ as a dual quaternion ``(..., 8)``.

    Matches ``DQ.norm()`` of DQ Robotics (which computes sqrt(h* h)); zero where P = 0.
    """
    pp = jnp.sum(primary(h) ** 2, axis=-1)
    pd = jnp.sum(primary(h) * dual(h), axis=-1)
    nz = pp > 0
    n0 = jnp.sqrt(jnp.where(nz, pp, 1.0))
    re = jnp.where(nz, n0, 0.0)
    du = jnp.where(nz, pd / n0, 0.0)
    z = jnp.zeros_like(re)
    return jnp.stack([re, z, z, z, du, z, z, z], axis=-1)


def inv(h):
    """Inverse h⁻¹ with h h⁻¹ = 1, for h with P ≠ 0 ``(..., 8)``.

    h* h = a + εb is a dual number, and h⁻¹ = h* (1/a − ε b/a²) (DQ Robotics ``inv``).
    """
    a = jnp.sum(primary(h) ** 2, axis=-1)
    b = 2.0 * jnp.sum(primary(h) * dual(h), axis=-1)
    z = jnp.zeros_like(a)
    scale = jnp.stack([1.0 / a, z, z, z, -b / a**2, z, z, z], axis=-1)
    return mul(conj(h), scale)


def hamiplus8(h):
    """Left product matrix ``(..., 8, 8)``: vec8(ab) = hamiplus8(a) vec8(b)."""
    lp, ld = hamiplus4(primary(h)), hamiplus4(dual(h))
    z = jnp.zeros_like(lp)
    return jnp.concatenate(
        [jnp.concatenate([lp, z], axis=-1), jnp.concatenate([ld, lp], axis=-1)], axis=-2
    )


def haminus8(h):
    """Right product matrix ``(..., 8, 8)``: vec8(ab) = haminus8(b) vec8(a)."""
    rp, rd = haminus4(primary(h)), haminus4(dual(h))
    z = jnp.zeros_like(rp)
    return jnp.concatenate(
        [jnp.concatenate([rp, z], axis=-1), jnp.concatenate([rd, rp], axis=-1)], axis=-2
    )


# ----------------------------------------------------------------------------------
# Poses
# ----------------------------------------------------------------------------------


def pose(r, p):
    """Unit pose x = r + ε ½ p r ``(..., 8)`` from a unit quaternion ``r`` (..., 4) and a
    translation ``p`` (..., 3) in metres."""
    return from_parts(r, 0.5 * qmul(pure(p), r))


def rotation(x):
    """Rotation part r = P(x) ``(..., 4)`` of a unit pose."""
    return primary(x)


def translation(x):
    """Translation t = 2 D(x) P(x)* of a unit pose, as a 3-vector ``(..., 3)`` (m)."""
    return 2.0 * qmul(dual(x), qconj(primary(x)))[..., 1:]


def rotation_quaternion(axis, angle):
    """Unit quaternion ``(..., 4)`` of a rotation by ``angle`` (rad) about a unit ``axis``."""
    angle = jnp.asarray(angle)
    half = 0.5 * angle[..., None]
    return jnp.concatenate([jnp.cos(half), jnp.sin(half) * axis], axis=-1)


def identity(dtype=jnp.float64):
    """The identity pose ``(8,)``."""
    return jnp.zeros(8, dtype).at[0].set(1.0)


def normalize_pose(x):
    """Project onto unit poses: renormalise r and rebuild D from (r, t), so |P| = 1 and
    ⟨P, D⟩ = 0 exactly ``(..., 8)``."""
    t = translation(x)
    r = primary(x)
    r = r / jnp.sqrt(jnp.sum(r**2, axis=-1, keepdims=True))
    return pose(r, t)


# ----------------------------------------------------------------------------------
# exp / log (DQ Robotics definitions, vfi_math.md §1.4)
# ----------------------------------------------------------------------------------

_TAYLOR = 1e-3


def _sinc_and_cos(phi2):
    """(sin φ / φ, cos φ) from φ² with a Taylor branch near 0 (double where)."""
    small = phi2 < _TAYLOR**2
    safe = jnp.where(small, 1.0, phi2)
    phi = jnp.sqrt(safe)
    sinc = jnp.where(small, 1.0 - phi2 / 6.0 + phi2**2 / 120.0, jnp.sin(phi) / phi)
    cos = jnp.where(small, 1.0 - phi2 / 2.0 + phi2**2 / 24.0, jnp.cos(phi))
    return sinc, cos


def exp(h):
    """Exponential of a pure dual quaternion h = h_P + ε h_D ``(..., 8)`` (DQ Robotics).

    exp(h) = e^{h_P} + ε h_D e^{h_P}, with e^{h_P} = cos φ + (sin φ/φ) h_P, φ = ‖h_P‖.
    The real parts of h are ignored (treated as zero), as exp is defined for pure h only.
    This is not the SE(3) screw exponential: it rotates by e^{h_P}, then translates by 2h_D.
    """
    vp = h[..., 1:4]
    sinc, cos = _sinc_and_cos(jnp.sum(vp**2, axis=-1))
    prim = jnp.concatenate([cos[..., None], sinc[..., None] * vp], axis=-1)
    hd = pure(h[..., 5:8])
    return from_parts(prim, qmul(hd, prim))


def log(x):
    """Logarithm of a unit pose ``(..., 8)``: log x = (θ/2) n + ε ½ t (DQ Robotics).

    r = cos(θ/2) + n sin(θ/2). The half angle is atan2(‖r⃗‖, r0) (= acos(r0) for unit r);
    no sign flip is applied, so x and −x have different logs (as in DQ Robotics), and
    exp(log x) = x for every unit x.
    """
    r = primary(x)
    v = r[..., 1:]
    c = r[..., 0]
    s2 = jnp.sum(v**2, axis=-1)
    # Near the identity (c > 0, |v| small): atan(s/c)/s = (1 − s²/(3c²) + …)/c.
    small = (s2 < _TAYLOR**2) & (c > 0.5)
    c_safe = jnp.where(small, c, 1.0)
    s = jnp.sqrt(jnp.where(small | (s2 == 0), 1.0, s2))
    ratio = jnp.where(small, (1.0 - s2 / (3.0 * c_safe**2)) / c_safe, jnp.arctan2(s, c) / s)
    lp = ratio[..., None] * v
    # r = −1 exactly (a 2π rotation): the axis is undefined; take k̂ as DQ Robotics does
    # for the identity, so that exp(log x) = x still holds.
    lp = jnp.where(((s2 == 0) & (c < 0))[..., None], jnp.array([0.0, 0.0, jnp.pi], v.dtype), lp)
    t = translation(x)
    return jnp.concatenate([jnp.zeros_like(c)[..., None], lp, jnp.zeros_like(c)[..., None], 0.5 * t], axis=-1)


# ----------------------------------------------------------------------------------
# Plücker lines and planes
# ----------------------------------------------------------------------------------


def line(direction, point):
    """Plücker line l + ε (p × l) ``(..., 8)`` through ``point`` (..., 3) along the unit
    ``direction`` (..., 3)."""
    direction, point = jnp.broadcast_arrays(direction, point)
    return from_parts(pure(direction), pure(jnp.cross(point, direction)))


def line_direction(l):
    """Unit direction l of a Plücker line ``(..., 3)``."""
    return l[..., 1:4]


def line_moment(l):
    """Moment m = p × l of a Plücker line ``(..., 3)``."""
    return l[..., 5:8]


def plane(normal, point):
    """Plane n + ε d ``(..., 8)`` with unit ``normal`` (..., 3) through ``point`` (..., 3);
    d = ⟨point, n⟩ is stored in the real part of the dual part."""
    normal, point = jnp.broadcast_arrays(normal, point)
    d = jnp.sum(normal * point, axis=-1, keepdims=True)
    zeros3 = jnp.zeros_like(normal)
    return jnp.concatenate([jnp.zeros_like(d), normal, d, zeros3], axis=-1)


def plane_normal(pi):
    """Unit normal n of a plane ``(..., 3)``."""
    return pi[..., 1:4]


def plane_offset(pi):
    """Signed offset d of a plane from the origin ``(...,)`` (m)."""
    return pi[..., 4]


def transform_line(x, l):
    """Line ``l`` expressed in frame ``x``, mapped to the reference frame: x l x* ``(..., 8)``."""
    return mul(mul(x, l), conj(x))


def transform_plane(x, pi):
    """Plane ``pi`` expressed in frame ``x``, mapped to the reference frame: x♯ π x*
    ``(..., 8)`` (DQ Robotics ``Adsharp``)."""
    return mul(mul(sharp(x), pi), conj(x))


def transform_point(x, p):
    """Point ``p`` (..., 3) expressed in frame ``x``, mapped to the reference frame (..., 3)."""
    return rotate(rotation(x), p) + translation(x)


# ----------------------------------------------------------------------------------
# Torso integration, paper eq. (18)
# ----------------------------------------------------------------------------------


def pose_velocity(r, p, r_dot, p_dot):
    """Pose derivative ẋ = ṙ + ε ½ (ṗ r + p ṙ) ``(..., 8)`` from the configuration rates
    vec4(ṙ) (..., 4) and ṗ (..., 3) (m/s)."""
    return from_parts(r_dot, 0.5 * (qmul(pure(p_dot), r) + qmul(pure(p), r_dot)))


def integrate_pose(x, x_dot, tau):
    """One step of eq. (18): x(t + τ) = exp(τ ẋ x*) x, renormalised ``(..., 8)``.

    τ ẋ x* = ½ τ [ω + ε(ṗ + p × ω)] with ω = 2 ṙ r*; its real parts are zero when ṙ is
    tangent to S³ (constraint (12)) and are zeroed here to absorb the QP's residual. The
    result is projected back onto unit poses. Exact for a pure translation, and for a pure
    rotation of a pose at the origin.
    """
    tau = jnp.asarray(tau)[..., None]
    h = tau * mul(x_dot, conj(x))
    h = h * jnp.array([0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0], dtype=h.dtype)
    return normalize_pose(mul(exp(h), x))
