"""Self-collision (9) between capsules: the clearances of the robot YAML's pairs against
MuJoCo's ``mj_geomDistance`` on the exported robot (the geoms ``vfi-jax validate`` checks),
the pair list against a fresh sweep of the joint ranges, and the rows in the posture
generator (``posture.self_collision: capsules``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vfi_jax import robot as rb
from vfi_jax.config import ConfigError
from vfi_jax.config.robot import DEFAULT_ROBOT, load_robot
from vfi_jax.constraints import capsule_clearances
from vfi_jax.sim.mjcf import qpos_from_q, robot_to_mjcf


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _clearances(robot, pairs):
    radius, half = rb.capsule_radius(robot), 0.5 * robot.torso_box

    @jax.jit
    def clear(q):
        kin, jac = rb.kinematics_and_jacobians(robot, q)
        return capsule_clearances(rb.capsules(kin), rb.capsules(jac), radius, pairs, q[rb.ROT], q[rb.POS], half)
    return jax.vmap(clear)


def _random_q(robot, rng, n):
    from conftest import random_unit_quaternions

    lo, hi = np.asarray(robot.joint_lower), np.asarray(robot.joint_upper)
    r = random_unit_quaternions(rng, n)
    return np.concatenate([r, rng.normal(size=(n, 3)) * 0.2, rng.uniform(lo, hi, (n, len(lo)))], axis=1)


def test_capsule_clearances_match_mujoco_on_the_exported_robot(robot, rng):
    """Every listed pair at 60 random configurations (torso anywhere, joints anywhere in
    their limits): our clearance equals MuJoCo's distance between the same geoms within
    1e-9 wherever they are apart, and both say they overlap where ours is negative."""
    pairs = robot.self_collision_pairs
    assert len(pairs) > 100
    q = _random_q(robot, rng, 60)
    d, J = _clearances(robot, pairs)(jnp.asarray(q))
    assert J.shape == (60, len(pairs), 25)
    model = mujoco.MjModel.from_xml_string(robot_to_mjcf(robot))
    data = mujoco.MjData(model)
    names = rb.capsule_names(robot) + ("torso",)
    gids = [(model.geom(names[a]).id, model.geom(names[b]).id) for a, b in pairs]
    ref = np.empty(d.shape)
    for k, qk in enumerate(q):
        data.qpos[:] = qpos_from_q(qk)
        mujoco.mj_kinematics(model, data)
        ref[k] = [mujoco.mj_geomDistance(model, data, g1, g2, 10.0, None) for g1, g2 in gids]
    d = np.asarray(d)
    apart = d > 1e-9
    assert apart.mean() > 0.8 and (~apart).sum() > 10  # both kinds of case occur
    np.testing.assert_allclose(d[apart], ref[apart], atol=1e-9, rtol=0)
    assert np.all(ref[d < -1e-6] < 0)


def test_the_unlisted_pairs_never_meet(robot, rng):
    """The pairs the sweep left out (scripts/self_collision_pairs.py) stay apart at 20,000
    fresh uniform joint configurations, and the listed ones are candidates (bodies not
    joined by a joint)."""
    cands = rb.candidate_self_collision_pairs(robot)
    assert set(robot.self_collision_pairs) <= set(cands)
    left = tuple(p for p in cands if p not in set(robot.self_collision_pairs))
    assert len(left) > 50
    lo, hi = np.asarray(robot.joint_lower), np.asarray(robot.joint_upper)
    theta = rng.uniform(lo, hi, (20_000, len(lo)))
    q = np.concatenate([np.tile([1.0, 0, 0, 0, 0, 0, 0], (len(theta), 1)), theta], axis=1)
    d, _ = _clearances(robot, left)(jnp.asarray(q))
    assert float(jnp.min(d)) > 0.0


def test_a_bad_pair_is_an_error_naming_the_key(tmp_path):
    text = open(DEFAULT_ROBOT).read()
    text = text.replace("    - [L1_coxa_link, L1_tibia_link]", "    - [L1_coxa_link, L9_tibia]", 1)
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"self_collision\.pairs\[0\].*unknown capsule 'L9_tibia'"):
        load_robot(path)


@pytest.mark.slow  # two flat_ground plans and their checks, ~4 min on 2 cores
def test_capsule_rows_keep_the_legs_of_a_plan_apart():
    """flat_ground seed 0: with the feet-only (9) its middle and rear left femurs overlap by
    ~33 mm (MuJoCo's ``self_collision`` check fails); with ``self_collision: capsules`` the
    plan reaches the goal and every pair of the exported robot's geoms stays apart."""
    from vfi_jax import scenario as scm
    from vfi_jax.config import scenario as scfg
    from vfi_jax.planner import plan
    from vfi_jax.search import PlanStatus
    from vfi_jax.sim.scene import load_sim_config, scene_to_mjcf
    from vfi_jax.sim.validate import kinematic_checks

    sim = load_sim_config()
    worst = {}
    for mode in ("feet", "capsules"):
        sc = scm.with_params(scfg.load_scenario("flat_ground"), self_collision=mode)
        p = plan(sc, seed=0)
        assert p.status == PlanStatus.REACHED_GOAL
        model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
        check = next(c for c in kinematic_checks(p, model, sc, sim) if c.name == "self_collision")
        worst[mode] = (check.passed, check.worst)
    assert not worst["feet"][0] and worst["feet"][1] > 0.02, worst
    assert worst["capsules"][0] and worst["capsules"][1] <= 0.0, worst
