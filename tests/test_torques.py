"""Static joint torques (``vfi_jax.torques``) against MuJoCo: the gravity load and the contact
levers against ``mj_rne`` and ``mj_jac`` on the exported scene, the LP's torque ratio against
``vfi_jax.sim.validate.static_torque_ratio`` (MuJoCo's kinematics, SciPy's HiGHS), and the
posture generator's ``torque_ratio`` check."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vfi_jax import robot as rb
from vfi_jax import scenario as scm
from vfi_jax.config import scenario as scfg
from vfi_jax.posture import PostureStatus, generate_posture_jit
from vfi_jax.posture.call import prepare
from vfi_jax.posture.rows import holding_torque_ratio, is_valid
from vfi_jax.posture.types import LIFT, PLACE
from vfi_jax.robot import kinematics_and_jacobians
from vfi_jax.sim.scene import load_sim_config, scene_to_mjcf
from vfi_jax.sim.validate import qpos_of, static_torque_ratio
from vfi_jax.torques import GRAVITY, joint_levers, torque_ratio

K = 8  # the planner's pyramid edges (SupportParams.n_generators)


@pytest.fixture(scope="module")
def flat():
    sc = scfg.load_scenario("flat_ground")
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, load_sim_config()))
    return sc, model


def _poses(sc, n, seed):
    """n configurations near the start of flat_ground: joints moved by up to ±0.25 rad."""
    rng = np.random.default_rng(seed)
    q0 = np.asarray(scm.start_configuration(sc, 0))
    q = np.tile(q0, (n, 1))
    q[:, 7:] += rng.uniform(-0.25, 0.25, (n, q0.size - 7))
    return q


def _mujoco(model, q):
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_of(q)
    mujoco.mj_fwdPosition(model, data)
    return data


def test_gravity_load_and_levers_are_mujocos(flat):
    """g_j = M g ∂z_C/∂θ_j is MuJoCo's gravity force (``mj_rne`` at rest), and the lever of each
    joint of a leg (the torque of a unit force at its contact point) is MuJoCo's point Jacobian column."""
    sc, model = flat
    robot = sc.problem.robot
    legs = sc.problem.robot.leg_names
    dofs = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    weight = float(np.sum(model.body_mass)) * GRAVITY
    assert weight == pytest.approx(float(jnp.sum(robot.body_mass)) * GRAVITY, rel=1e-12)
    for q in _poses(sc, 6, 1):
        kin, jac = rb.kinematics_and_jacobians(robot, jnp.asarray(q))
        data = _mujoco(model, q)
        bias = np.zeros(model.nv)
        mujoco.mj_rne(model, data, 0, bias)
        np.testing.assert_allclose(weight * np.asarray(jac.com[2, 7:]), bias[dofs], rtol=0, atol=1e-9)
        points = np.asarray(kin.feet) - np.asarray(robot.foot_radius)[:, None] * np.array([0.0, 0.0, 1.0])
        levers = np.asarray(joint_levers(kin, jnp.asarray(points)))  # (legs, 3 joints, 3)
        for i, leg in enumerate(legs):
            J = np.zeros((3, model.nv))
            mujoco.mj_jac(model, data, J, None, points[i], int(model.site_bodyid[model.site(f"foot_{leg}").id]))
            np.testing.assert_allclose(levers[i], J[:, dofs[3 * i:3 * i + 3]].T, rtol=0, atol=1e-9)


def test_torque_ratio_is_the_oracles(flat):
    """The LP's optimum against HiGHS's on MuJoCo's kinematics, over random postures, contact
    subsets, friction and force caps — including stances that cannot hold the robot (+∞ both)."""
    sc, model = flat
    robot = sc.problem.robot
    legs = robot.leg_names
    rng = np.random.default_rng(2)
    weight = float(np.sum(model.body_mass)) * GRAVITY
    sites = [model.site(f"foot_{leg}").id for leg in legs]
    up = np.tile([0.0, 0.0, 1.0], (len(legs), 1))
    ratio = jax.jit(lambda q, pts, hold, mu, cap: torque_ratio(robot, *rb.kinematics_and_jacobians(robot, q), pts,
                                                              jnp.asarray(up), hold, mu, K, cap)[0])
    finite = infinite = 0
    for q in _poses(sc, 24, 3):
        hold = rng.random(len(legs)) < 0.7
        hold[rng.integers(len(legs))] = True
        mu = rng.uniform(0.2, 1.0, len(legs))
        cap = float(rng.choice([0.5, 1.0]))
        kin = rb.forward_kinematics(robot, jnp.asarray(q))
        pts = np.asarray(kin.feet) - np.asarray(robot.foot_radius)[:, None] * up
        ours = float(ratio(jnp.asarray(q), jnp.asarray(pts), jnp.asarray(hold), jnp.asarray(mu), cap))
        data = _mujoco(model, q)
        use = np.flatnonzero(hold)
        want, _, _ = static_torque_ratio(model, data, [model.site_bodyid[sites[f]] for f in use], pts[use], up[use],
                                         mu[use], cap * weight, edges=K)
        if np.isfinite(want):
            finite += 1
            assert ours == pytest.approx(want, abs=1e-6), (hold, mu, cap)
        else:
            infinite += 1
            assert ours == np.inf, (hold, mu, cap, ours)
    assert finite >= 12 and infinite >= 1, (finite, infinite)


def _oracle_ratio(sc, model, q, holds):
    """The oracle's torque ratio at q (25,) with the feet ``holds`` (list of leg indices) holding."""
    robot = sc.problem.robot
    weight = float(np.sum(model.body_mass)) * GRAVITY
    sites = [model.site(f"foot_{leg}").id for leg in robot.leg_names]
    cap, mu = float(sc.params.support.max_normal_force), float(sc.problem.env.friction[0])
    data = _mujoco(model, np.asarray(q))
    up = np.tile([0.0, 0.0, 1.0], (len(holds), 1))
    pts = data.site_xpos[[sites[f] for f in holds]] - np.asarray(robot.foot_radius)[holds, None] * up
    return static_torque_ratio(model, data, [model.site_bodyid[sites[f]] for f in holds], pts, up,
                               np.full(len(holds), mu), cap * weight, edges=K)[0]


def _worst_ratio(sc, model, stance, res, foot):
    """The oracle's largest torque ratio over the samples of a call's trajectory, with the
    contacts that hold at each: all while lifting, all but ``foot`` after."""
    out, legs = 0.0, range(sc.problem.robot.n_legs)
    for k in range(int(res.length)):
        stage = int(res.trajectory_stage[k])
        holds = [f for f in legs if bool(stance.in_contact[f]) and (stage == LIFT or f != foot)]
        out = max(out, _oracle_ratio(sc, model, res.trajectory[k], holds))
    return out


def _with_ratio(sc, ratio):
    return dataclasses.replace(sc.problem, params=dataclasses.replace(sc.problem.params, torque_ratio=ratio))


def test_the_validity_check_bounds_the_holding_contacts_torque_ratio(flat):
    """``rows.holding_torque_ratio`` is the oracle's ratio (MuJoCo, HiGHS) with every stance foot
    holding while lifting and all but the FOI after, at the start posture with one foot g out of
    the stance and each other foot as the FOI; and ``rows.is_valid`` with a finite
    ``torque_ratio`` R refuses exactly the cases the row checks accept whose ratio is above R (R:
    between the middle two of those cases' distinct ratios). The whole call's behaviour is the slow test
    below."""
    sc, model = flat
    q0 = scm.start_configuration(sc, 0)
    full = scm.start_stance(sc, q0)
    legs = list(range(sc.problem.robot.n_legs))
    cases = [(g, f, stage, [h for h in legs if h != g and (stage == LIFT or h != f)])
             for g in (0, 1) for f in legs if f != g for stage in (LIFT, PLACE)]
    want = [_oracle_ratio(sc, model, q0, holds) for *_, holds in cases]

    def check(problem):
        @jax.jit
        def run(stance, foot, stage):
            call = prepare(problem, stance, foot, jnp.asarray(0))
            kin, jac = kinematics_and_jacobians(problem.robot, q0)
            return holding_torque_ratio(problem, call, kin, jac, stage), is_valid(problem, call, q0, kin, jac, stage)
        return run

    def args(g, f, stage):
        stance = dataclasses.replace(full, in_contact=full.in_contact.at[g].set(False))
        return stance, jnp.asarray(f), jnp.asarray(stage)

    rows_only = check(_with_ratio(sc, np.inf))
    valid_rows = [bool(rows_only(*args(*c[:3]))[1]) for c in cases]
    distinct = np.unique(np.round([w for w, v in zip(want, valid_rows) if v], 6))
    assert distinct.size >= 2, distinct
    k = distinct.size // 2 - 1
    R = float(distinct[k] + distinct[k + 1]) / 2  # between two of the ratios, so no case is a tie
    with_torques = check(_with_ratio(sc, R))
    refused = accepted = 0
    for (g, f, stage, _), w, v in zip(cases, want, valid_rows):
        ours, valid = with_torques(*args(g, f, stage))
        assert float(ours) == pytest.approx(w, rel=1e-6, abs=1e-9), (g, f, stage, float(ours), w)
        assert bool(valid) == (v and w <= R), (g, f, stage, w, R, v)
        refused += v and w > R
        accepted += bool(valid)
    assert refused >= 2 and accepted >= 2, (refused, accepted)


@pytest.mark.slow
def test_the_generator_keeps_the_torque_ratio(flat):
    """A call with ``torque_ratio`` keeps every sample of its trajectory within it (the
    oracle's ratio, MuJoCo and HiGHS), where the same call without the check goes beyond."""
    sc, model = flat
    q0 = scm.start_configuration(sc, 0)
    stance = scm.start_stance(sc, q0)
    free = generate_posture_jit(sc.problem, q0, stance, 0, 0)
    assert int(free.status) == PostureStatus.SUCCESS
    limit = 0.97 * _worst_ratio(sc, model, stance, free, 0)
    held = generate_posture_jit(_with_ratio(sc, limit), q0, stance, 0, 0)
    assert int(held.length) > 1 and _worst_ratio(sc, model, stance, held, 0) <= limit + 1e-6


@pytest.mark.slow
def test_a_start_beyond_the_torque_ratio_is_refused(flat):
    """A limit the start configuration already breaks fails the call at once (INVALID_START)."""
    sc, _ = flat
    q0 = scm.start_configuration(sc, 0)
    stance = scm.start_stance(sc, q0)
    assert int(generate_posture_jit(_with_ratio(sc, 1e-3), q0, stance, 0, 0).status) == PostureStatus.INVALID_START
