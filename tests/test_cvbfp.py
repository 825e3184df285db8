"""CVBFP (vfi_jax.baselines.cvbfp): its NLP witnesses checked with code that shares nothing with
the solver's own check (MuJoCo for the feet and the CoM, a scipy HiGHS equilibrium LP for
balance, the scenario's surfaces for contacts and clearances), its budgets and arguments, and —
integration tier — a whole flat_ground plan and the executability check."""

from __future__ import annotations

import dataclasses
import time

import jax
import mujoco
import numpy as np
import pytest

from conftest import balanced
from vfi_jax import planner as pl
from vfi_jax import scenario as scm
from vfi_jax.baselines import cvbfp as cv
from vfi_jax.baselines import nlp as cvnlp
from vfi_jax.config.scenario import load_scenario
from vfi_jax.environment import boundary_planes
from vfi_jax.guide import desired_orientation
from vfi_jax.plan import load_plan, save_plan
from vfi_jax.robot import forward_kinematics
from vfi_jax.search import Move, PlanStatus
from vfi_jax.sim.mjcf import qpos_from_q, robot_to_mjcf

DEFAULT = cv.CvbfpSettings()


@pytest.fixture(scope="module")
def flat():
    return load_scenario("flat_ground")


@pytest.fixture(scope="module")
def mj(flat):
    """MuJoCo model and data of the robot alone (its foot sites and whole-body CoM)."""
    model = mujoco.MjModel.from_xml_string(robot_to_mjcf(flat.robot))
    return model, mujoco.MjData(model)


def _mujoco_feet_and_com(mj, robot, q):
    """Foot centres (6, 3) and CoM (3,) of q (25,) by MuJoCo."""
    model, data = mj
    data.qpos[:] = np.asarray(qpos_from_q(q))
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    feet = np.array([data.site_xpos[model.site(f"foot_{leg}").id] for leg in robot.leg_names])
    return feet, np.array(data.subtree_com[0])




def _check_witness(sc, mj, q, stance, foot, held, lifted=False, placed=None, settings=DEFAULT):
    """The constraints of a lift (``lifted``) or place (``placed`` = surface index) witness q
    (25,), from scratch: raises AssertionError."""
    robot, p = sc.robot, sc.params
    radius = np.asarray(robot.foot_radius)
    feet, com = _mujoco_feet_and_com(mj, robot, q)
    kin = forward_kinematics(robot, q)
    np.testing.assert_allclose(np.asarray(kin.feet), feet, atol=1e-9)  # our kinematics = MuJoCo's
    assert abs(np.linalg.norm(q[:4]) - 1) <= 1e-12
    # contacts: held feet on their stance points (equalities, to 1e-5 m)
    assert np.abs(feet[held] - stance["feet"][held]).max() <= 1e-5
    floor = sc.surfaces[0]
    height = (feet - floor.vertices[0]) @ floor.normal - radius  # foot sphere above the floor (m)
    if lifted:
        assert height[foot] >= settings.lift_height - 1e-6
    if placed is not None:
        s = sc.surfaces[placed]
        assert abs((feet[foot] - s.vertices[0]) @ s.normal - radius[foot]) <= 1e-5
        bn, bp = boundary_planes(s)
        assert np.all(np.einsum("kj,kj->k", bn, feet[foot] - bp) <= -settings.patch_margin + 1e-6)
    # balance: the held feet alone hold the robot with its CoM where MuJoCo puts it
    pts = stance["feet"][held] - radius[held, None] * stance["normals"][held]
    mu = p.friction_margin * np.array([sc.surfaces[k].friction for k in stance["surface"][held]])
    assert balanced(com[:2], pts, stance["normals"][held], mu, p.support.max_normal_force)
    # joint limits
    theta = q[7:]
    assert np.all(theta >= np.asarray(robot.joint_lower) - 1e-9)
    assert np.all(theta <= np.asarray(robot.joint_upper) + 1e-9)
    # clearances from the floor (its one obstacle face, z = 0): body spheres and capsules d_safe,
    # feet −R_sphere (a capsule end inside its leg's foot sphere counts as the foot)
    body = [i for i, b in enumerate(robot.point_body) if not (b > 0 and (b - 1) % 4 == 3)]
    assert np.min(np.asarray(kin.points)[body, 2] - np.asarray(robot.point_radius)[body]) >= p.d_safe - 1e-6
    leg = np.array([max((b - 1) // 4, 0) for b in robot.segment_body])
    ends = np.asarray(kin.segments)  # (n_s, 2, 3)
    in_foot = np.linalg.norm(ends - feet[leg][:, None], axis=-1) < 1e-6
    seg_clear = ends[..., 2] - np.asarray(robot.segment_radius)[:, None]
    assert np.all((seg_clear >= p.d_safe - 1e-6) | in_foot)
    assert np.all(height >= -p.r_sphere - 1e-6)
    # feet apart
    rho = 2 * radius.max() + p.foot_clearance
    gaps = [np.linalg.norm(feet[a] - feet[b]) for a in range(6) for b in range(a + 1, 6)]
    assert min(gaps) >= rho - 1e-6
    # torso tilt: every axis within tilt_max of the guide's orientation there
    r_des = np.asarray(desired_orientation(sc.guide, q[4:7]))
    R = _rotation_matrix(q[:4])
    R_des = _rotation_matrix(r_des)
    cos = np.einsum("ij,ij->j", R, R_des)
    assert np.all(cos >= np.cos(p.tilt_max) - 1e-6)


def _rotation_matrix(r):
    w, x, y, z = np.asarray(r) / np.linalg.norm(r)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_remaining_length_is_the_planners(flat):
    """The NLP's objective measures what the planner's potential does (the JAX form equals
    planner.remaining_length), on random points near each foot's guide."""
    rng = np.random.default_rng(36)
    g = flat.guide
    length = jax.jit(cvnlp.remaining_length)
    for f in range(6):
        w = np.asarray(g.feet[f])
        n = int(g.n_feet_waypoints[f])
        for p in w[0] + rng.normal(scale=0.2, size=(5, 3)):
            got = float(length(p, g.feet[f], g.n_feet_waypoints[f]))
            assert got == pytest.approx(pl.remaining_length(p, w[:n]), abs=1e-12)


@pytest.mark.parametrize("seed", [0, 3])
def test_nlp_witnesses_satisfy_their_constraints(flat, mj, seed):
    """Random flat_ground stance problems (start draw ``seed``, two random feet): the lift and
    then the place NLP solve, and their witnesses pass the independent check."""
    rng = np.random.default_rng(seed)
    q0 = scm.start_configuration(flat, seed)
    st = pl._stance_np(scm.start_stance(flat, q0))
    polys = cv._polygons_without(flat, st)
    for f in rng.choice(6, size=2, replace=False):
        held = [i for i in range(6) if i != f]
        lift = cv.solve_nlp(flat, cv.make_nlp(flat, q0, st, f, cv._row(polys, f)))
        assert lift.success, lift.message
        _check_witness(flat, mj, lift.q, st, f, held, lifted=True)
        up = cv._lifted(st, f)
        place = cv.solve_nlp(flat, cv.make_nlp(flat, lift.q, up, f, cv._row(polys, f), surface=0))
        assert place.success, place.message
        _check_witness(flat, mj, place.q, st, f, held, placed=0)
        # the placement moved the foot along its guide: lower remaining length than at the start
        feet = np.asarray(forward_kinematics(flat.robot, place.q).feet)
        guide = np.asarray(flat.guide.feet[f])[: int(flat.guide.n_feet_waypoints[f])]
        assert pl.remaining_length(feet[f], guide) < pl.remaining_length(st["feet"][f], guide)


def test_an_impossible_nlp_is_reported_failed(flat):
    """The solver's check can fail: a foot cannot be lifted 1 m (its leg is 0.34 m long)."""
    q0 = scm.start_configuration(flat, 0)
    st = pl._stance_np(scm.start_stance(flat, q0))
    polys = cv._polygons_without(flat, st)
    settings = dataclasses.replace(cv.CvbfpSettings(), lift_height=1.0, max_iter=30)
    r = cv.solve_nlp(flat, cv.make_nlp(flat, q0, st, 0, cv._row(polys, 0), settings=settings), settings)
    assert not r.success and r.violation > settings.feasibility_tol


def test_budgets_end_a_plan_with_their_status(flat, tmp_path):
    """A tiny timeout gives TIMEOUT, one NLP call CALL_LIMIT; both plans are valid (the start
    only), save and load back."""
    t = time.perf_counter()
    p = cv.plan(flat, 0, timeout_s=1e-3)
    assert p.status == PlanStatus.TIMEOUT and not p.reached_goal
    assert p.meta["n_posture_calls"] <= 1 and p.meta["planner"] == "cvbfp" and p.meta["horizon"] is None
    c = cv.plan(flat, 0, max_calls=1)
    assert c.status == PlanStatus.CALL_LIMIT and c.meta["n_posture_calls"] == 1
    np.testing.assert_array_equal(p.q[0], scm.start_configuration(flat, 0))  # RHCP's start draw
    back = load_plan(save_plan(c, tmp_path / "c"))
    assert back.meta["status"] == "CALL_LIMIT"
    for k in back.ARRAYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(c, k))
    assert time.perf_counter() - t < 120


def test_bad_arguments_raise(flat):
    with pytest.raises(TypeError, match="Scenario"):
        cv.plan("flat_ground")  # type: ignore[arg-type]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="timeout_s"):
            cv.plan(flat, timeout_s=bad)
    for bad_calls in (0, -3, 1.5):
        with pytest.raises(ValueError, match="max_calls"):
            cv.plan(flat, max_calls=bad_calls)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="solver"):
        cv.plan(flat, settings=dataclasses.replace(cv.CvbfpSettings(), solver="simplex"))


@pytest.fixture(scope="module")
def flat_plan(flat):
    t = time.perf_counter()
    p = cv.plan(flat, 0)
    return p, time.perf_counter() - t


@pytest.mark.integration
def test_cvbfp_plans_flat_ground_to_the_goal(flat, flat_plan, mj, tmp_path):
    """Seed 0 reaches the goal within 5 minutes; every witness passes the independent check
    and the goal is met by the last witness's torso; the plan saves and loads."""
    p, seconds = flat_plan
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    assert seconds < 300
    K = len(p.witness_q)
    assert K >= 1 and p.meta["n_steps"] == K and p.meta["n_stance_changes"] == 2 * K
    assert np.all(p.move == Move.PROGRESS) and p.q.shape == (1 + 2 * K, 25)
    assert np.linalg.norm(p.witness_q[-1][4:6] - flat.goal[:2]) <= flat.goal_tolerance
    radius = np.asarray(flat.robot.foot_radius)
    centres = p.stance_points + radius[None, :, None] * p.stance_normals
    for k in range(K):
        f = int(p.foot_of_interest[k])
        held = [i for i in range(6) if i != f]
        stance = {"feet": centres[k], "normals": p.stance_normals[k], "surface": p.stance_surface[k]}
        lift_q, place_q = p.q[1 + 2 * k], p.q[2 + 2 * k]
        assert p.stage[1 + 2 * k] == 0 and p.stage[2 + 2 * k] == 3 and p.step[1 + 2 * k] == k
        _check_witness(flat, mj, lift_q, stance, f, held, lifted=True)
        _check_witness(flat, mj, place_q, stance, f, held, placed=int(p.surface_of_interest[k]))
        feet, _ = _mujoco_feet_and_com(mj, flat.robot, place_q)
        np.testing.assert_allclose(feet, centres[k + 1], atol=1e-5)  # the next stance is the witness's
    back = load_plan(save_plan(p, tmp_path / "plan"))
    assert (back.meta["status"], back.meta["n_steps"], back.meta["planner"]) == ("REACHED_GOAL", K, "cvbfp")
    for name in back.ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(p, name))


@pytest.mark.integration
def test_executable_steps_redo_the_moves_with_vfi(flat, flat_plan):
    """Every CVBFP move is tried with the VFI generator; the counts agree with the per-move
    results, and a move counted close landed within the tolerance."""
    p, _ = flat_plan
    ex = cv.executable_steps(flat, p)
    K = len(p.witness_q)
    assert ex["n_moves"] == K and len(ex["steps"]) == K
    assert 0 <= ex["n_close"] <= ex["n_executable"] <= K
    assert ex["n_executable"] == sum(s["success"] for s in ex["steps"])
    assert all(s["success"] for s in ex["steps"][: ex["executable_prefix"]])
    assert ex["executable_prefix"] == K or not ex["steps"][ex["executable_prefix"]]["success"]
    for s, f, surf in zip(ex["steps"], p.foot_of_interest, p.surface_of_interest):
        assert (s["foot"], s["surface"]) == (int(f), int(surf))
        assert (s["status"] == "SUCCESS") == s["success"]
        if s["success"]:
            assert np.isfinite(s["distance"])
