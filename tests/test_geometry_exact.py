"""Exact capsule and box distances (``geometry.segment_segment``, ``geometry.segment_box``)
against MuJoCo's own ``mj_geomDistance`` on random, edge, corner and degenerate cases, and
their Jacobians against central finite differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vfi_jax import geometry

TOL = 1e-9
_XML = """<mujoco><worldbody>
<geom name="a" type="capsule" size="0.02 0.1" contype="0" conaffinity="0"/>
<geom name="b" type="capsule" size="0.03 0.1" contype="0" conaffinity="0"/>
<geom name="box" type="box" size="0.1 0.1 0.1" contype="0" conaffinity="0"/>
<geom name="sa" type="sphere" size="0.02" contype="0" conaffinity="0"/>
<geom name="sb" type="sphere" size="0.03" contype="0" conaffinity="0"/>
</worldbody></mujoco>"""
RA, RB = 0.02, 0.03


@pytest.fixture(scope="module")
def mj():
    model = mujoco.MjModel.from_xml_string(_XML)
    return model, mujoco.MjData(model)


def _place_segment(mj, name, p0, p1):
    """Pose geom ``name`` as the capsule p0–p1, or as a sphere at p0 when they coincide;
    returns its geom id."""
    model, data = mj
    if np.allclose(p0, p1):
        gid = model.geom("s" + name).id
        data.geom_xpos[gid], data.geom_xmat[gid] = p0, np.eye(3).ravel()
        return gid
    gid = model.geom(name).id
    z = (p1 - p0) / np.linalg.norm(p1 - p0)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    data.geom_xpos[gid], data.geom_xmat[gid] = 0.5 * (p0 + p1), np.stack([x, np.cross(z, x), z], 1).ravel()
    model.geom_size[gid, 1] = 0.5 * np.linalg.norm(p1 - p0)
    return gid


def _place_box(mj, lower, upper):
    model, data = mj
    gid = model.geom("box").id
    data.geom_xpos[gid], data.geom_xmat[gid] = 0.5 * (lower + upper), np.eye(3).ravel()
    model.geom_size[gid] = 0.5 * (upper - lower)
    return gid


def _mj_distance(mj, g1, g2):
    return mujoco.mj_geomDistance(*mj, g1, g2, 10.0, np.zeros(6))


def _segment_pairs(rng, n):
    """Random segment pairs (n, 4, 3) with the hard cases mixed in: parallel, collinear,
    crossing projections, a point against a segment, two points."""
    a0, a1, b0, b1 = (rng.normal(size=(n, 3)) * 0.2 for _ in range(4))
    k = n // 6
    b1[:k] = b0[:k] + (a1[:k] - a0[:k]) * rng.uniform(-2, 2, (k, 1))  # parallel
    b0[k:2 * k] = a0[k:2 * k] + 0.3 * (a1[k:2 * k] - a0[k:2 * k])  # collinear, overlapping
    b1[k:2 * k] = a0[k:2 * k] + 1.4 * (a1[k:2 * k] - a0[k:2 * k])
    b0[k:2 * k] += 0.07 * rng.normal(size=(k, 3))
    a1[2 * k:3 * k] = a0[2 * k:3 * k]  # a point
    a1[3 * k:4 * k], b1[3 * k:4 * k] = a0[3 * k:4 * k], b0[3 * k:4 * k]  # two points
    return a0, a1, b0, b1


def test_segment_segment_against_mujoco(mj, rng):
    """Capsule–capsule (and sphere) distances within 1e-9 of ``mj_geomDistance``, on
    pairs apart by up to ~0.6 m, including parallel, collinear and point cases."""
    a0, a1, b0, b1 = _segment_pairs(rng, 1200)
    Z = np.zeros((len(a0), 3, 1))
    d, _ = geometry.segment_segment(a0, Z, a1, Z, b0, Z, b1, Z)
    clear = np.asarray(d) - RA - RB
    ref = np.array([_mj_distance(mj, _place_segment(mj, "a", *s), _place_segment(mj, "b", *t))
                    for s, t in zip(zip(a0, a1), zip(b0, b1))])
    keep = ref > 0  # MuJoCo reports a penetration depth where they overlap; ours is 0 there
    assert keep.mean() > 0.6
    np.testing.assert_allclose(clear[keep], ref[keep], atol=TOL, rtol=0)
    assert np.all(clear[~keep] <= TOL)


def _box_cases(rng, n):
    """Segments (n, 2, 3) and boxes (n, 2, 3) [lower, upper]: random, and segments lying
    across an edge or near a corner of their box (its closest feature an edge or corner)."""
    lower = rng.normal(size=(n, 3)) * 0.1
    upper = lower + rng.uniform(0.05, 0.4, (n, 3))
    p0, p1 = rng.normal(size=(n, 3)) * 0.3, rng.normal(size=(n, 3)) * 0.3
    k = n // 3
    # across the edge x = upper, z = upper (along y): both endpoints beside the box
    mid = np.stack([upper[:k, 0], 0.5 * (lower[:k, 1] + upper[:k, 1]), upper[:k, 2]], -1)
    out = np.array([1.0, 0.0, 1.0]) / np.sqrt(2) * rng.uniform(0.041, 0.08, (k, 1))
    run = np.array([1.0, 0.0, -1.0]) / np.sqrt(2) * rng.uniform(0.1, 0.3, (k, 1))
    p0[:k], p1[:k] = mid + out - run, mid + out + run
    # near the corner (upper, upper, upper), in random directions out of it
    corner = upper[k:2 * k] + np.abs(rng.normal(size=(k, 3))) * 0.05
    p0[k:2 * k] = corner
    p1[k:2 * k] = corner + rng.normal(size=(k, 3)) * 0.05
    p1[2 * k:2 * k + k // 4] = p0[2 * k:2 * k + k // 4]  # points (spheres)
    return p0, p1, lower, upper


def test_segment_box_against_mujoco(mj, rng):
    """Capsule–box (and sphere–box) distances within 1e-9 of ``mj_geomDistance`` wherever
    the segment stays out of the box (its capsule may overlap it: MuJoCo's negative depth
    then agrees too), edge and corner cases included; 0 where the segment meets the box."""
    p0, p1, lower, upper = _box_cases(rng, 1200)
    Z = np.zeros((len(p0), 3, 1))
    d, _ = geometry.segment_box(p0, Z, p1, Z, lower, upper)
    clear = np.asarray(d) - RA
    ref = np.array([_mj_distance(mj, _place_segment(mj, "a", a, b), _place_box(mj, lo, hi))
                    for a, b, lo, hi in zip(p0, p1, lower, upper)])
    # where a segment passes through its box, MuJoCo's capsule–box depth is not a distance
    # (3 % of these cases report a positive one), so those are told apart by sampling
    s = np.linspace(0.0, 1.0, 4001)[:, None]
    meets = np.array([np.any(np.all((a + s * (b - a) >= lo) & (a + s * (b - a) <= hi), axis=-1))
                      for a, b, lo, hi in zip(p0, p1, lower, upper)])
    keep = ~meets
    assert keep.mean() > 0.5 and keep[:400].mean() > 0.95  # the edge cases are clear of the box
    np.testing.assert_allclose(clear[keep], ref[keep], atol=TOL, rtol=0)
    assert np.all(np.asarray(d)[meets] <= 1e-15)


def test_a_link_across_a_box_edge_is_seen(rng):
    """A tibia capsule (r = 12 mm) lying across a box's edge 5 mm from it, both endpoints
    10 cm clear: the exact distance says it overlaps by 7 mm, the two endpoint rows against
    the box's faces (the point model, eq. 8 with Π_obj) see nothing wrong."""
    from vfi_jax import environment as envm

    lower, upper = np.zeros(3), np.array([0.4, 0.4, 0.2])
    mid = np.array([0.4, 0.2, 0.2])
    out, run = np.array([1.0, 0.0, 1.0]) / np.sqrt(2), np.array([1.0, 0.0, -1.0]) / np.sqrt(2)
    p0, p1 = mid + 0.005 * out - 0.15 * run, mid + 0.005 * out + 0.15 * run
    Z = np.zeros((3, 1))
    d, _ = geometry.segment_box(p0, Z, p1, Z, lower, upper)
    assert float(d) - 0.012 == pytest.approx(-0.007, abs=1e-12)
    env = envm.make_environment(envm.box_obstacle(lower, upper, "box"), [])
    ends = jnp.asarray(np.stack([p0, p1]))
    active = envm.active_obstacles(env, ends)
    face_d = envm.plane_distance(ends[:, None, :], env.obstacles[None])
    assert bool(jnp.all(jnp.where(active, face_d, jnp.inf) >= 0.012 + 0.05))  # every active face far


def _moving(q, base, k):
    """A robot point (3,) moved by q (6,): rotated by an angle k[:3]·q[:3] about the axis
    k[3:6] and shifted by k[6:9] ∘ q[3:] — non-linear in q, so the Jacobian is not constant."""
    ang = q[:3] @ k[:3]
    ax = k[3:6] / jnp.linalg.norm(k[3:6])
    c, s = jnp.cos(ang), jnp.sin(ang)
    return base * c + jnp.cross(ax, base) * s + ax * (ax @ base) * (1 - c) + q[3:] * k[6:9]


def _with_jacobians(q, bases, ks):
    """Moved points (m, 3) and their Jacobians (m, 3, 6) w.r.t. q (6,)."""
    pts = jax.vmap(_moving, (None, 0, 0))(q, bases, ks)
    return pts, jax.vmap(jax.jacfwd(_moving), (None, 0, 0))(q, bases, ks)


def _ss(q, bases, ks):
    p, J = _with_jacobians(q, bases, ks)
    return geometry.segment_segment(p[0], J[0], p[1], J[1], p[2], J[2], p[3], J[3])


def _sb(q, bases, ks, lower, upper):
    p, J = _with_jacobians(q, bases, ks)
    return geometry.segment_box(p[0], J[0], p[1], J[1], lower, upper)


def _fd_error(fn, q, args):
    """J of fn (q, *args) → (d, J), batched over the cases, against central differences of d:
    the largest |J − J_fd| over the cases away from contact (d > 0.1 mm, where the distance
    is smooth) and the share of such cases."""
    h = 1e-6
    d, J = jax.jit(jax.vmap(fn))(q, *args)
    steps = jnp.eye(q.shape[1]) * h
    fd = jax.jit(jax.vmap(lambda q, *a: jax.vmap(lambda e: (fn(q + e, *a)[0] - fn(q - e, *a)[0]) / (2 * h))(steps)))(
        q, *args)
    smooth = np.asarray(d) > 1e-4
    return float(np.max(np.abs(np.asarray(J)[smooth] - np.asarray(fd)[smooth]))), float(smooth.mean())


def test_exact_distance_jacobians_match_finite_differences(rng):
    """J of both distances within 1e-6 of central differences, the closest features being
    interiors, endpoints, edges and corners (the oracle tests' kinds of cases)."""
    n = 300
    q = jnp.asarray(rng.normal(size=(n, 6)) * 0.1)
    ks = jnp.asarray(rng.normal(size=(n, 4, 9)))
    a0, a1, b0, b1 = _segment_pairs(rng, n)
    err, share = _fd_error(_ss, q, (jnp.asarray(np.stack([a0, a1, b0, b1], 1)), ks))
    assert share > 0.5 and err < 1e-6, (err, share)
    p0, p1, lower, upper = _box_cases(rng, n)
    err, share = _fd_error(_sb, q, (jnp.asarray(np.stack([p0, p1], 1)), ks[:, :2], jnp.asarray(lower),
                                    jnp.asarray(upper)))
    assert share > 0.5 and err < 1e-6, (err, share)


def _quat_to_mat(r):
    w, x, y, z = r
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_segment_posed_box_against_mujoco(mj, rng):
    """A capsule against a rotated, shifted box (the torso's): within 1e-9 of
    ``mj_geomDistance`` wherever the segment stays out of the box, edge and corner cases
    included (the static cases, posed by a random rigid motion)."""
    from conftest import random_unit_quaternions

    p0, p1, lower, upper = _box_cases(rng, 600)
    r = random_unit_quaternions(rng, len(p0))
    shift = rng.normal(size=(len(p0), 3)) * 0.3
    centre, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    R = np.stack([_quat_to_mat(x) for x in r])
    w0 = np.einsum("kij,kj->ki", R, p0 - centre) + shift  # the segment moved with the box
    w1 = np.einsum("kij,kj->ki", R, p1 - centre) + shift
    Z, Z4 = np.zeros((len(p0), 3, 1)), np.zeros((len(p0), 4, 1))
    d, _ = geometry.segment_posed_box(w0, Z, w1, Z, r, shift, Z4, Z, half)
    model, data = mj
    gid = model.geom("box").id
    ref = []
    for a, b, Rk, t, h in zip(w0, w1, R, shift, half):
        g = _place_segment(mj, "a", a, b)
        data.geom_xpos[gid], data.geom_xmat[gid] = t, Rk.ravel()
        model.geom_size[gid] = h
        ref.append(_mj_distance(mj, g, gid))
    static, _ = geometry.segment_box(p0, Z, p1, Z, lower, upper)
    np.testing.assert_allclose(d, static, atol=1e-12)  # the same pair, seen from the box
    clear = static > 1e-12
    assert clear.mean() > 0.5
    np.testing.assert_allclose(np.asarray(d)[clear] - RA, np.asarray(ref)[clear], atol=TOL, rtol=0)


def _pb(q, bases, ks, r0, A, half):
    """A segment moved by q and a box whose pose moves with q too: r = normalise(r0 + A q[:4] ·
    0.3), p = q[3:] ∘ k — the Jacobians J_r, J_p of that map."""
    p, J = _with_jacobians(q, bases, ks)
    pose = lambda z: (lambda rr: (rr / jnp.linalg.norm(rr), z[3:] * ks[0, 6:9] + 0.1))(r0 + 0.3 * A @ z)  # noqa: E731
    r, t = pose(q)
    J_r, J_p = jax.jacfwd(pose)(q)
    return geometry.segment_posed_box(p[0], J[0], p[1], J[1], r, t, J_r, J_p, half)


def test_segment_posed_box_jacobian_matches_finite_differences(rng):
    """J of the moving-box distance within 1e-6 of central differences, segment and box both
    moving with q."""
    n = 300
    q = jnp.asarray(rng.normal(size=(n, 6)) * 0.1)
    ks = jnp.asarray(rng.normal(size=(n, 2, 9)))
    p0, p1, lower, upper = _box_cases(rng, n)
    r0 = jnp.asarray(rng.normal(size=(n, 4)))
    A = jnp.asarray(rng.normal(size=(n, 4, 6)))
    err, share = _fd_error(_pb, q, (jnp.asarray(np.stack([p0, p1], 1)), ks, r0, A, jnp.asarray(0.5 * (upper - lower))))
    assert share > 0.5 and err < 1e-6, (err, share)
