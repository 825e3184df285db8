"""The MJCF export against MuJoCo: structure, and our kinematics against mj_kinematics /
mj_comPos on the exported model for 256 random configurations (float64, 1e-9 m)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vfi_jax import dq
from vfi_jax.config.robot import load_robot
from vfi_jax.robot import (
    forward_kinematics,
    home_configuration,
    random_configuration,
)
from vfi_jax.sim.mjcf import q_from_qpos, qpos_from_q, robot_to_mjcf

N_CONFIGS = 256
TOL = 1e-9


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def model(robot):
    return mujoco.MjModel.from_xml_string(robot_to_mjcf(robot))


def _skewed(robot):
    """Corin with non-zero DH θ offsets and d, and a non-zero trunk CoM: exercises the
    parts of the DH convention and the MJCF mapping that Corin's own numbers leave zero."""
    rng = np.random.default_rng(3)
    return dataclasses.replace(
        robot,
        dh_theta=jnp.asarray(rng.uniform(-0.5, 0.5, (6, 3))),
        dh_d=jnp.asarray(rng.uniform(-0.03, 0.03, (6, 3))),
        body_com=robot.body_com.at[0].set(jnp.array([0.01, -0.02, 0.005])),
    )


def test_structure(robot, model):
    assert (model.nq, model.nv, model.nu) == (25, 24, 0)
    torso = model.body("torso")
    assert model.jnt_type[torso.jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE
    for j, name in enumerate(robot.joint_names):
        joint = model.joint(name)
        assert joint.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        assert joint.qposadr[0] == 7 + j  # qpos order = our θ order
        np.testing.assert_array_equal(joint.range, [robot.joint_lower[j], robot.joint_upper[j]])
        assert model.jnt_limited[joint.id]
    for b, name in enumerate(robot.body_names):
        body = model.body(name)
        np.testing.assert_array_equal(body.mass, [robot.body_mass[b]])
        np.testing.assert_allclose(body.ipos, robot.body_com[b], atol=1e-15)
        np.testing.assert_allclose(body.inertia, robot.body_inertia[b], atol=1e-15)
    total = float(np.sum(robot.body_mass))
    assert model.body_subtreemass[torso.id] == pytest.approx(total, abs=1e-12)
    for leg in robot.leg_names:
        site = model.site(f"foot_{leg}")
        assert model.site_bodyid[site.id] == model.body(f"{leg}_foot").id
        geom = model.geom(f"{leg}_foot")
        assert geom.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE and geom.size[0] == 0.016
    model.site("torso")
    for name in robot.segment_names:
        assert model.geom(name).type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE


def test_qpos_mapping(robot):
    q = np.asarray(random_configuration(robot, jax.random.key(0), (3,)))
    qpos = np.asarray(qpos_from_q(q))
    np.testing.assert_array_equal(qpos[:, :3], q[:, 4:7])
    np.testing.assert_array_equal(qpos[:, 3:7], q[:, :4])
    np.testing.assert_array_equal(q_from_qpos(qpos), q)


def _same_rotation(a, b):
    """Distance between unit quaternions up to sign (..., 4) → (...)."""
    return np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))


@pytest.mark.parametrize("variant", ["corin", "skewed"])
def test_kinematics_match_mujoco(robot, model, variant):
    """Foot sites, every body frame (position and orientation), joint anchors and axes,
    collision geoms and the whole-body CoM agree with MuJoCo to 1e-9 m."""
    if variant == "skewed":
        robot = _skewed(robot)
        model = mujoco.MjModel.from_xml_string(robot_to_mjcf(robot))
    q = np.asarray(random_configuration(robot, jax.random.key(1), (N_CONFIGS,)))
    kin = jax.tree.map(np.asarray, jax.jit(lambda q: forward_kinematics(robot, q))(q))
    data = mujoco.MjData(model)
    site_feet = [model.site(f"foot_{leg}").id for leg in robot.leg_names]
    bodies = [model.body(name).id for name in robot.body_names]
    joints = [model.joint(name).id for name in robot.joint_names]
    spheres = [model.geom(name).id for name in robot.point_names if name.endswith("_foot")]
    capsules = [model.geom(name).id for name in robot.segment_names]
    foot_points = [i for i, name in enumerate(robot.point_names) if name.endswith("_foot")]

    # Our body frames in MuJoCo's body order: torso, then per leg coxa, femur, tibia, foot.
    legs = np.concatenate([kin.joints, kin.foot_poses[:, :, None]], axis=2)
    ours = np.concatenate([kin.torso[:, None], legs.reshape(N_CONFIGS, -1, 8)], axis=1)
    axis_z = np.asarray(dq.rotate(dq.rotation(kin.joints), np.array([0.0, 0.0, 1.0])))
    axis_z = axis_z.reshape(N_CONFIGS, -1, 3)
    anchors = np.asarray(dq.translation(kin.joints)).reshape(N_CONFIGS, -1, 3)
    ours_pos = np.asarray(dq.translation(ours))

    err = dict.fromkeys(
        ["feet", "torso_site", "xpos", "xquat", "anchor", "axis", "spheres", "capsules", "com"], 0.0
    )
    for n in range(N_CONFIGS):
        data.qpos[:] = np.asarray(qpos_from_q(q[n]))
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        seg = kin.segments[n]
        half = 0.5 * (seg[:, 1] - seg[:, 0])
        mj_axis = data.geom_xmat[capsules].reshape(-1, 3, 3)[:, :, 2]
        mj_half = mj_axis * model.geom_size[capsules, 1:2]
        # A capsule's z may point either way along the segment.
        cap_err = np.minimum(np.abs(mj_half - half).max(-1), np.abs(mj_half + half).max(-1)).max()
        for key, value in {
            "feet": np.abs(data.site_xpos[site_feet] - kin.feet[n]).max(),
            "torso_site": np.abs(data.site_xpos[model.site("torso").id] - q[n, 4:7]).max(),
            "xpos": np.abs(data.xpos[bodies] - ours_pos[n]).max(),
            "xquat": _same_rotation(data.xquat[bodies], ours[n, :, :4]).max(),
            "anchor": np.abs(data.xanchor[joints] - anchors[n]).max(),
            "axis": np.abs(data.xaxis[joints] - axis_z[n]).max(),
            "spheres": np.abs(data.geom_xpos[spheres] - kin.points[n, foot_points]).max(),
            "capsules": max(np.abs(data.geom_xpos[capsules] - seg.mean(axis=1)).max(), cap_err),
            "com": np.abs(data.subtree_com[bodies[0]] - kin.com[n]).max(),
        }.items():
            err[key] = max(err[key], value)
    assert max(err.values()) < TOL, err


def test_home_keyframe_stands_on_the_ground(robot, model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    np.testing.assert_allclose(data.qpos, qpos_from_q(home_configuration(robot)), atol=0)
    mujoco.mj_kinematics(model, data)
    for leg in robot.leg_names:
        geom = model.geom(f"{leg}_foot")
        bottom = data.geom_xpos[geom.id, 2] - geom.size[0]
        assert abs(bottom) < 1e-12, leg
    # At qpos0 the legs are straight and level at the torso height: every geom is clear
    # of the ground (capsules and spheres reach down by their radius, the box by half
    # its height).
    mujoco.mj_resetData(model, data)
    mujoco.mj_kinematics(model, data)
    is_box = model.geom_type == mujoco.mjtGeom.mjGEOM_BOX
    reach = np.where(is_box, model.geom_size[:, 2], model.geom_size[:, 0])
    assert np.all(data.geom_xpos[:, 2] - reach > 0.03)
