"""Robot model and kinematics: conventions, Jacobians against finite differences, batching,
integration. (MuJoCo oracle tests are in test_mjcf.py, YAML errors in test_config.py.)"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfi_jax import dq
from vfi_jax.config.robot import DEFAULT_ROBOT, load_robot
from vfi_jax.robot import (
    Kinematics,
    forward_kinematics,
    home_configuration,
    integrate_configuration,
    kinematics_and_jacobians,
    kinematics_jacobians,
    random_configuration,
)

FIELDS = [f.name for f in dataclasses.fields(Kinematics)]


def _assert_close(actual, desired, atol, name=""):
    np.testing.assert_allclose(actual, desired, atol=atol, rtol=0, err_msg=name)


@pytest.fixture(scope="module")
def robot():
    return load_robot(DEFAULT_ROBOT)


@pytest.fixture(scope="module")
def fk(robot):
    return jax.jit(lambda q: forward_kinematics(robot, q))


@pytest.fixture(scope="module")
def fk_jac(robot):
    return jax.jit(lambda q: kinematics_and_jacobians(robot, q))


@pytest.fixture(scope="module")
def qs(robot):
    """12 random configurations (unit quaternions, joints within limits); one batch shape
    for all jitted calls keeps compile time down."""
    return np.asarray(random_configuration(robot, jax.random.key(2), (12,)))


def test_layout(robot):
    assert robot.name == "corin"
    assert robot.leg_names == ("L1", "L2", "L3", "R1", "R2", "R3")
    assert (robot.n_legs, robot.n_joints, robot.n_q) == (6, 18, 25)
    assert robot.joint_names[:3] == ("L1_coxa", "L1_femur", "L1_tibia")
    assert robot.joint_names[-1] == "R3_tibia"
    assert len(robot.body_names) == 25
    assert robot.body_names[robot.body_index("R2", "foot")] == "R2_foot"
    total = 1.58 + 6 * (0.0406 + 0.35 + 0.076 + 0.04)
    assert float(jnp.sum(robot.body_mass)) == pytest.approx(total)
    np.testing.assert_array_equal(robot.foot_radius, 0.016)
    middle = [robot.joint_names.index(n) for n in ("L2_coxa", "R2_coxa")]
    np.testing.assert_array_equal(np.asarray(robot.joint_upper)[middle], 0.84)
    # Every foot sphere is a collision point of its foot body, at the foot point.
    for leg in robot.leg_names:
        i = robot.point_names.index(f"{leg}_foot")
        assert robot.point_body[i] == robot.body_index(leg, "foot")
        assert float(robot.point_radius[i]) == 0.016


def test_default_robot_is_packaged():
    import importlib.resources

    assert (importlib.resources.files("vfi_jax.configs") / "robots" / "corin.yaml").is_file()
    assert DEFAULT_ROBOT.is_file()


def _foot(fk, q, leg=0):
    return np.asarray(fk(q).feet[leg])


def test_sign_conventions(robot, fk):
    """The signs stated in corin.yaml: q2 > 0 lifts the foot on every leg (from home and
    from a straight leg), q3 > 0 too (from a straight leg);
    q1 > 0 turns a leg counter-clockwise seen from above; θ = 0 is a straight, level leg
    along the hip yaw."""
    q = home_configuration(robot)
    straight = q.at[7:].set(0.0)
    for k, leg in enumerate(robot.leg_names):
        base = _foot(fk, q, k)
        assert _foot(fk, q.at[7 + 3 * k + 1].add(0.05), k)[2] > base[2] + 1e-3, leg
        for joint in (1, 2):  # from a straight, level leg
            lifted = _foot(fk, straight.at[7 + 3 * k + joint].add(0.05), k)
            assert lifted[2] > _foot(fk, straight, k)[2] + 1e-3, (leg, joint)
        hip = np.asarray(dq.translation(fk(q).joints[k, 0]))
        turned = _foot(fk, q.at[7 + 3 * k].add(0.05), k)
        before, after = base[:2] - hip[:2], turned[:2] - hip[:2]
        assert before[0] * after[1] - before[1] * after[0] > 0, leg  # counter-clockwise about +z
    straight = fk(straight)
    yaw = np.array([0.8726646259971648, np.pi / 2, 2.2689280275926285])
    yaw = np.concatenate([yaw, -yaw])
    for k in range(6):
        reach = np.asarray(straight.feet[k] - dq.translation(straight.joints[k, 0]))
        _assert_close(reach, 0.344 * np.array([np.cos(yaw[k]), np.sin(yaw[k]), 0.0]), 1e-15)


def test_home_configuration(robot, fk):
    q = home_configuration(robot)
    kin = fk(q)
    # Foot spheres rest on z = 0: their centres (the foot points) are one radius above it.
    np.testing.assert_allclose(kin.feet[:, 2], 0.016, atol=1e-15)
    # Legacy figures: body height about 0.10 m, hip-to-foot stance width about 0.21 m.
    assert float(q[6]) == pytest.approx(0.0997, abs=1e-4)
    hips = dq.translation(kin.joints[:, 0])
    width = np.linalg.norm(np.asarray(kin.feet - hips)[:, :2], axis=-1)
    np.testing.assert_allclose(width, 0.2096, atol=1e-4)
    assert float(kin.com[2]) > float(q[6])  # the femurs (0.35 kg each) sit above the hips
    q_raised = home_configuration(robot, ground=0.3)
    np.testing.assert_allclose(fk(q_raised).feet[:, 2], 0.316, atol=1e-15)


def test_links_and_primitives_follow_bodies(robot, fk, qs):
    q = qs[0]
    kin = jax.tree.map(lambda a: a[0], fk(qs))
    origins = np.asarray(dq.translation(kin.joints))
    np.testing.assert_allclose(kin.links[:, :, 0], origins, atol=1e-15)
    np.testing.assert_allclose(kin.links[:, :2, 1], origins[:, 1:], atol=1e-15)
    np.testing.assert_allclose(kin.links[:, 2, 1], kin.feet, atol=1e-15)
    lengths = np.linalg.norm(np.asarray(kin.links[..., 1, :] - kin.links[..., 0, :]), axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to([0.06, 0.15, 0.134], (6, 3)), atol=1e-14)
    for leg in range(6):
        foot = robot.point_names.index(f"{robot.leg_names[leg]}_foot")
        _assert_close(kin.points[foot], kin.feet[leg], 1e-15)
        for i, kind in enumerate(("coxa", "femur", "tibia")):
            s = robot.segment_names.index(f"{robot.leg_names[leg]}_{kind}_link")
            np.testing.assert_allclose(kin.segments[s], kin.links[leg, i], atol=1e-15)
    # Torso corners: the 8 points of the trunk box, rigidly attached to the torso.
    corners = np.asarray(kin.points[:8])
    local = np.asarray(dq.rotate(dq.qconj(q[:4]), corners - np.asarray(q[4:7])))
    _assert_close(np.abs(local), np.broadcast_to([0.115, 0.09, 0.035], (8, 3)), 1e-14)


def _tangent(r, v):
    return v - np.sum(v * r, axis=-1, keepdims=True) * r


def test_jacobians_match_central_differences(fk, fk_jac, qs):
    """Every Jacobian against central differences: joint and position columns along the
    coordinate axes; quaternion columns along directions tangent to S³, with FK evaluated
    on normalised quaternions (the true kinematics)."""
    rng = np.random.default_rng(7)
    q, h = qs, 1e-6
    n = len(q)
    kin, jac = fk_jac(q)
    # Directions: 4 random tangent quaternion rates, then the 3 + 18 unit vectors.
    dirs = np.zeros((n, 4 + 21, 25))
    dirs[:, :4, :4] = _tangent(q[:, None, :4], rng.normal(size=(n, 4, 4)))
    dirs[:, 4:, 4:] = np.eye(21)

    def normalised(qq):
        r = qq[..., :4] / np.linalg.norm(qq[..., :4], axis=-1, keepdims=True)
        return np.concatenate([r, qq[..., 4:]], -1)

    plus = fk(normalised(q[:, None] + h * dirs))
    minus = fk(normalised(q[:, None] - h * dirs))
    for name in FIELDS:
        j = np.asarray(getattr(jac, name))  # (n, ..., 25)
        predicted = np.einsum("n...k,ndk->nd...", j, dirs)
        fd = (np.asarray(getattr(plus, name)) - np.asarray(getattr(minus, name))) / (2 * h)
        scale = max(1.0, np.abs(fd).max())
        np.testing.assert_allclose(predicted, fd, atol=1e-8 * scale, rtol=0, err_msg=name)
        assert np.abs(predicted).max() > 1e-3, name  # not trivially zero


def test_jacobians_equal_dense_autodiff(robot, fk_jac, qs):
    """The structured Jacobian equals plain jax.jacfwd of forward_kinematics."""
    dense = jax.jit(jax.vmap(jax.jacfwd(lambda qi: forward_kinematics(robot, qi))))(qs)
    _, jac = fk_jac(qs)
    for name in FIELDS:
        _assert_close(getattr(jac, name), getattr(dense, name), 1e-14, name)


def test_quaternion_columns_are_ambient_partials(fk_jac, qs):
    """FK does not normalise r, and the quaternion columns are the plain partials
    ∂f/∂vec4(r) of its polynomial extension (vfi_math.md §4): world points are
    homogeneous of degree 2 in vec4(r) and poses of degree 1, so by Euler's identity
    J[..., :4] · r = 2 f for points and = x for poses."""
    q = qs * np.r_[np.full(4, 1.3), np.ones(21)]  # also off the sphere
    kin, jac = fk_jac(q)
    r = q[:, :4]
    for name in ("feet", "com", "links", "points", "segments"):
        j = np.asarray(getattr(jac, name))
        f = np.asarray(getattr(kin, name))
        euler = np.einsum("n...k,nk->n...", j[..., :4], r)
        np.testing.assert_allclose(euler, 2 * f, atol=1e-12, err_msg=name)
    for name in ("torso", "joints", "foot_poses"):
        j = np.asarray(getattr(jac, name))
        euler = np.einsum("n...k,nk->n...", j[..., :4], r)
        np.testing.assert_allclose(euler, np.asarray(getattr(kin, name)), atol=1e-14, err_msg=name)


def test_batched_equals_loop(robot, fk, fk_jac, qs):
    """Batched calls (1-D, 2-D, vmapped) equal a loop of single calls."""
    single_fk = fk
    single_jac = jax.jit(lambda qi: kinematics_jacobians(robot, qi))
    kin, jac = fk_jac(qs)
    kin_b = fk(qs)
    kin2 = fk(qs[:4].reshape(2, 2, 25))
    # 2-D batches of Jacobians go through the same flatten → vmap → unflatten: shapes only.
    shapes = jax.eval_shape(lambda q: kinematics_and_jacobians(robot, q), qs[:4].reshape(2, 2, 25))
    for got, want in zip(jax.tree.leaves(shapes), jax.tree.leaves((kin, jac))):
        assert got.shape == (2, 2) + want.shape[1:]
    vm = jax.jit(jax.vmap(lambda qi: forward_kinematics(robot, qi)))(qs)
    for i, qi in enumerate(qs):
        kin1, jac1 = single_fk(qi), single_jac(qi)
        for name in FIELDS:
            ref, dref = np.asarray(getattr(kin1, name)), np.asarray(getattr(jac1, name))
            for got in (kin, kin_b, vm):
                _assert_close(getattr(got, name)[i], ref, 1e-15, name)
            _assert_close(getattr(jac, name)[i], dref, 1e-15, name)
            if i < 4:
                _assert_close(getattr(kin2, name)[i // 2, i % 2], ref, 1e-15, name)


def test_vmap_over_robots(robot):
    """Topology is static, parameters are leaves: a batch of robots vmaps."""
    longer = dataclasses.replace(robot, dh_a=robot.dh_a * 1.1)
    robots = jax.tree.map(lambda a, b: jnp.stack([a, b]), robot, longer)
    q = home_configuration(robot)
    feet = jax.jit(jax.vmap(lambda rb: forward_kinematics(rb, q).feet))(robots)
    _assert_close(feet[0], jax.jit(lambda q: forward_kinematics(robot, q).feet)(q), 1e-15)
    np.testing.assert_allclose(feet[1], forward_kinematics(longer, q).feet, atol=1e-15)
    assert not np.allclose(feet[0], feet[1])


def test_integrate_configuration(fk, fk_jac, qs):
    rng = np.random.default_rng(5)
    q = qs
    q_dot = rng.normal(size=q.shape)
    q_dot[:, :4] = _tangent(q[:, :4], q_dot[:, :4])  # constraint (12)
    # Joints: θ + τ θ̇ exactly; torso quaternion back on S³.
    tau = np.linspace(0.01, 0.2, len(q))
    q_new = np.asarray(integrate_configuration(q, q_dot, tau))
    np.testing.assert_allclose(q_new[:, 7:], q[:, 7:] + tau[:, None] * q_dot[:, 7:], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(q_new[:, :4], axis=-1), 1.0, atol=1e-15)
    # Pure translation is exact.
    q_lin = q_dot.copy()
    q_lin[:, :4] = 0.0
    moved = np.asarray(integrate_configuration(q, q_lin, 0.3))
    np.testing.assert_allclose(moved[:, 4:7], q[:, 4:7] + 0.3 * q_dot[:, 4:7], atol=1e-14)
    np.testing.assert_allclose(moved[:, :4], q[:, :4], atol=1e-15)
    # First order: f(q ⊕ τ q̇) − f(q) = τ J q̇ + O(τ²), for tangent q̇.
    kin, jac = fk_jac(q)
    for t in (1e-4, 1e-5):
        step = fk(np.asarray(integrate_configuration(q, q_dot, t)))
        for name in ("feet", "com", "joints"):
            rate = (np.asarray(getattr(step, name)) - np.asarray(getattr(kin, name))) / t
            pred = np.einsum("n...k,nk->n...", np.asarray(getattr(jac, name)), q_dot)
            assert np.abs(rate - pred).max() < 200 * t, name


def test_float32_in_float32_out(robot):
    """A float32 robot and q give float32 kinematics and Jacobians (no silent promotion)."""
    robot32 = jax.tree.map(lambda a: a.astype(jnp.float32), robot)
    q = jax.ShapeDtypeStruct((3, 25), jnp.float32)
    for fn in (forward_kinematics, kinematics_and_jacobians):
        out = jax.eval_shape(lambda q, fn=fn: fn(robot32, q), q)
        assert {a.dtype for a in jax.tree.leaves(out)} == {jnp.dtype(jnp.float32)}, fn.__name__
    assert {a.dtype for a in jax.tree.leaves(robot)} == {jnp.dtype(jnp.float64)}


def test_angular_velocity_columns(fk, fk_jac, qs):
    """The 24-variable alternative of the docs: with vec4(ṙ) = ½ R(r) [0; ω] (tangent, so
    (12) holds), J[..., :4] ½ R(r)[:, 1:] ω is the rate of f when the torso turns at the
    world angular velocity ω."""
    rng = np.random.default_rng(11)
    omega = rng.normal(size=(len(qs), 3))
    r = qs[:, :4]
    basis = 0.5 * np.asarray(dq.haminus4(r))[:, :, 1:]  # (n, 4, 3)
    r_dot = np.einsum("nij,nj->ni", basis, omega)
    np.testing.assert_allclose(np.sum(r_dot * r, axis=-1), 0.0, atol=1e-15)
    h = 1e-6
    speed = np.linalg.norm(omega, axis=-1)

    def turned(t):
        rot = np.asarray(dq.rotation_quaternion(omega / speed[:, None], speed * t))
        q = qs.copy()
        q[:, :4] = np.asarray(dq.qmul(rot, r))
        return fk(q)

    plus, minus = turned(h), turned(-h)
    _, jac = fk_jac(qs)
    for name in ("feet", "com", "points"):
        pred = np.einsum("n...k,nk->n...", np.asarray(getattr(jac, name))[..., :4], r_dot)
        fd = (np.asarray(getattr(plus, name)) - np.asarray(getattr(minus, name))) / (2 * h)
        np.testing.assert_allclose(pred, fd, atol=1e-8, rtol=0, err_msg=name)
