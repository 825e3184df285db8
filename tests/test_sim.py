"""MuJoCo scenes, the independent plan validator, the physics replay and rendering.

Oracles: MuJoCo itself (collisions, kinematics), SciPy's convex hull for the support
region on flat ground, the test-suite's own equilibrium LP (conftest) for the balance
margin, and hand-built corrupted plans that must fail with the right check named."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from conftest import contact_wrench_matrix
from vfi_jax import cli
from vfi_jax import environment as envm
from vfi_jax import scenario as scm
from vfi_jax.plan import save_plan
from vfi_jax.sim.report import validate_plan
from vfi_jax.sim.scene import load_sim_config, obstacle_solids, scene_to_mjcf
from vfi_jax.sim.control import distribute_wrench
from vfi_jax.sim.replay import sample_times, slip_velocity, swing_offsets
from vfi_jax.sim.validate import balance_margin, qpos_of, support_region


@pytest.fixture(scope="module")
def sim():
    return load_sim_config()


KINEMATIC_CHECKS = ["contact_drift", "contact_on_surface", "penetration", "joint_limits", "unit_quaternion", "balance"]


def _failed(report):
    return {c["name"] for c in report["checks"] if not c["passed"]}


def _check(report, name):
    return next(c for c in report["checks"] if c["name"] == name)


# --- scenes -------------------------------------------------------------------------


@pytest.mark.parametrize("name", scm.builtin_scenarios())
def test_every_scenario_exports_a_scene_whose_start_touches_without_penetrating(name, sim):
    sc = scm.load_scenario(name)
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    assert model.nu == 18 and model.nq == 25
    for s, sname in zip(sc.surfaces, sc.surface_names):
        g = model.geom(f"surface_{sname}")
        assert g.friction[0] == pytest.approx(s.friction) and g.priority[0] == 1
        np.testing.assert_allclose(model.site(f"surface_{sname}").pos, np.mean(s.vertices, axis=0), atol=1e-12)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_of(scm.start_configuration(sc, 0))
    mujoco.mj_forward(model, data)
    depth = [-c.dist for c in data.contact[:data.ncon]]
    assert max(depth, default=0.0) <= 1e-9
    # each start foot touches a patch geom: MuJoCo's distance from the foot sphere is ~0
    for leg in sc.robot.leg_names:
        foot = model.geom(f"{leg}_foot").id
        d = min(mujoco.mj_geomDistance(model, data, foot, model.geom(f"surface_{n}").id, 0.1, None)
                for n in sc.surface_names)
        assert abs(d) <= 1e-6, (leg, d)


def test_obstacle_solids_are_the_faces_halfspace_intersections(rng):
    # a box obstacle (six faces → one solid) and a tilted half-space clipped to the bounds
    box = envm.box_obstacle([0.0, 0.0, 0.0], [0.2, 0.1, 0.3], "b")
    n = np.array([0.3, 0.0, 1.0]) / np.linalg.norm([0.3, 0.0, 1.0])
    tilted = envm.Face(n, np.zeros(3), (), "slope")
    lo, hi = np.array([-1.0, -1, -1]), np.array([1.0, 1, 1])
    solids = obstacle_solids(box + [tilted], lo, hi)
    assert len(solids) == 2
    b = solids[0]
    np.testing.assert_allclose(b.min(axis=0), [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(b.max(axis=0), [0.2, 0.1, 0.3], atol=1e-12)
    # the tilted solid: every vertex behind the plane and in the bounds, and the volume of
    # the hull equals the fraction of random points of the box that are behind the plane
    v = solids[1]
    assert np.all(v @ n <= 1e-9) and np.all(v >= lo - 1e-9) and np.all(v <= hi + 1e-9)
    x = rng.uniform(lo, hi, size=(200_000, 3))
    frac = np.mean(x @ n <= 0)
    assert ConvexHull(v).volume == pytest.approx(frac * 8.0, rel=0.01)


# --- the balance LP -----------------------------------------------------------------


def test_support_region_on_flat_ground_is_the_convex_hull_of_the_feet(rng):
    for _ in range(5):
        pts = np.c_[rng.uniform(-0.3, 0.3, size=(5, 2)), np.zeros(5)]
        region = support_region(pts, np.tile([0, 0, 1.0], (5, 1)), [2.0] * 5, n_directions=64)
        hull = ConvexHull(pts[:, :2])
        assert ConvexHull(region).volume == pytest.approx(hull.volume, rel=1e-6)
        # every LP vertex lies on the hull's boundary
        eq = hull.equations
        assert np.all(np.max(region @ eq[:, :2].T + eq[:, 2], axis=1) >= -1e-9)


def _oracle_balanced(c, pts, nrm, mu, cap=np.inf):
    W = contact_wrench_matrix(pts, nrm, mu, 16)
    b = np.array([0, 0, 1.0, c[1], -c[0], 0.0])
    A_ub = np.kron(np.eye(len(pts)), np.ones(16)) if np.isfinite(cap) else None
    r = linprog(np.zeros(W.shape[1]), A_ub=A_ub, b_ub=np.full(len(pts), cap) if A_ub is not None else None,
                A_eq=W, b_eq=b, bounds=(0, None), method="highs")
    return r.status == 0


def test_balance_margin_hand_cases_and_sign_against_an_oracle_lp(rng):
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    up = np.tile([0, 0, 1.0], (4, 1))
    assert balance_margin([0.5, 0.5], sq, up, [0.7] * 4) == pytest.approx(0.5, abs=1e-9)
    assert balance_margin([1.2, 0.5], sq, up, [0.7] * 4) == pytest.approx(-0.2, abs=1e-9)
    assert balance_margin([1.2, 1.3], sq, up, [0.7] * 4) == pytest.approx(-0.5, abs=1e-9)
    # stances between two walls with a normal-force cap (chimney-like), random CoMs
    agree = 0
    for _ in range(40):
        y = 0.25
        pts = np.array([[x, s * y, z] for x, s, z in zip(rng.uniform(-0.2, 0.2, 4), [1, 1, -1, -1],
                                                         rng.uniform(0.0, 0.1, 4))])
        nrm = np.array([[0, -s, 0.0] for s in [1, 1, -1, -1]])
        c = rng.uniform(-0.3, 0.3, 2)
        m = balance_margin(c, pts, nrm, [1.0] * 4, cap=1.5)
        inside = _oracle_balanced(c, pts, nrm, [1.0] * 4, cap=1.5)
        assert (m >= -1e-9) == inside, (c, m)
        agree += 1
    assert agree == 40


# --- the validator on a real plan ---------------------------------------------------


def test_the_flat_ground_plan_passes_validation(flat, sim):
    sc, p = flat
    report = validate_plan(p, sc, sim, physics=False)
    assert report["verdict"] == "PASS", report["summary"]
    assert [c["name"] for c in report["checks"]] == KINEMATIC_CHECKS
    assert _check(report, "balance")["worst"] > 0.0  # strictly inside


def _corrupted(p, **arrays):
    d = {k: getattr(p, k) for k in p.ARRAYS}
    d.update(arrays)
    return type(p)(**d, meta=p.meta)


@pytest.fixture(scope="module")
def short(flat):
    """The flat plan cut after its first two steps (a valid plan: the corruption tests
    validate it in a few seconds instead of the whole plan's LPs)."""
    sc, p = flat
    return sc, p.first_steps(2)


def test_the_first_two_steps_pass_the_physics_replay(short, sim):
    """The whole flat plan's replay is scripts/validate_all.py's (docs/validation.md); CI
    replays its first two steps: a lift, a swing and a placement of two feet."""
    sc, p = short
    report = validate_plan(p, sc, sim, physics=True)
    assert report["verdict"] == "PASS", report["summary"]
    assert [c["name"] for c in report["checks"]] == KINEMATIC_CHECKS + [
        "simulation", "torso_position", "torso_orientation", "contact_slip"]
    assert 0.0 < _check(report, "simulation")["worst"] < 0.2  # the torso's top speed (m/s)


def _mid_contact_foot(p):
    """A sample in the middle of step 1, its step, holding stance and a holding foot."""
    rows = np.flatnonzero(p.step == 1)
    i = int(rows[len(rows) // 2])
    k = 1
    before = k if p.move[k] != 2 else k + 1
    f = next(f for f in range(6) if f != p.foot_of_interest[k] and p.stance_in_contact[before, f])
    return i, k, before, f


def test_a_contact_foot_moved_5_cm_fails_contact_drift(short, sim):
    sc, p = short
    _, _, before, f = _mid_contact_foot(p)
    sp = p.stance_points.copy()
    sp[before, f] += [0.05, 0.0, 0.0]  # the stance says the foot is 5 cm ahead of where it is
    r = validate_plan(_corrupted(p, stance_points=sp), sc, sim, physics=False)
    assert "contact_drift" in _failed(r)
    assert _check(r, "contact_drift")["worst"] == pytest.approx(0.05, abs=0.005)
    assert _check(r, "contact_drift")["where"]["foot"] == sc.robot.leg_names[f]


def test_a_com_outside_the_support_region_fails_balance(short, sim):
    sc, p = short
    # the same plan for a robot carrying its trunk mass 1 m ahead (the whole-robot CoM
    # moves 0.34 m forward, beyond the front feet): only balance breaks
    robot = dataclasses.replace(sc.robot, body_com=sc.robot.body_com.at[0].set(np.array([1.0, 0.0, 0.0])))
    r = validate_plan(p, dataclasses.replace(sc, robot=robot), sim, physics=False)
    assert _failed(r) == {"balance"}
    assert _check(r, "balance")["worst"] < -0.05


def _move_foot(model, q, f, leg, delta, iters=20):
    """q with foot f (named leg) moved by delta (m) through its own leg's three joints
    (Gauss-Newton on MuJoCo's site Jacobian; the torso and other legs unchanged)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_of(q)
    site = model.site(f"foot_{leg}").id
    mujoco.mj_kinematics(model, data)
    target = data.site_xpos[site] + delta
    jac = np.zeros((3, model.nv))
    for _ in range(iters):
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jac, None, site)
        step = np.linalg.lstsq(jac[:, 6 + 3 * f:9 + 3 * f], target - data.site_xpos[site], rcond=None)[0]
        data.qpos[7 + 3 * f:10 + 3 * f] += step
    out = np.asarray(q, float).copy()
    out[7:] = data.qpos[7:]
    return out


def test_a_foot_pushed_2_cm_into_the_floor_fails_penetration(short, sim):
    sc, p = short
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    i, _, _, f = _mid_contact_foot(p)
    q = p.q.copy()
    q[i] = _move_foot(model, p.q[i], f, sc.robot.leg_names[f], np.array([0.0, 0.0, -0.02]))
    r = validate_plan(_corrupted(p, q=q), sc, sim, physics=False)
    pen = _check(r, "penetration")
    assert not pen["passed"] and pen["where"]["sample"] == i
    assert pen["where"]["geom"] == f"{sc.robot.leg_names[f]}_foot"
    assert pen["where"]["depth"] == pytest.approx(0.02, abs=0.002)


def test_a_joint_past_its_limit_fails_joint_limits(short, sim):
    sc, p = short
    q = p.q.copy()
    i = len(q) // 3
    q[i, 7 + 4] = float(sc.robot.joint_upper[4]) + 0.05
    r = validate_plan(_corrupted(p, q=q), sc, sim, physics=False)
    jl = _check(r, "joint_limits")
    assert not jl["passed"] and jl["where"] == {"sample": i, "joint": sc.robot.joint_names[4]}
    assert jl["worst"] == pytest.approx(0.05, abs=1e-12)


def test_physics_replay_fails_a_plan_for_a_robot_that_cannot_follow_it(short, sim):
    sc, p = short
    # the plan replayed on a robot carrying its trunk mass 0.5 m ahead: it tips over
    robot = dataclasses.replace(sc.robot, body_com=sc.robot.body_com.at[0].set(np.array([0.5, 0.0, 0.0])))
    r = validate_plan(p, dataclasses.replace(sc, robot=robot), sim, physics=True)
    assert "torso_orientation" in _failed(r)  # it pitches forward (the force controller keeps its position)
    assert _check(r, "torso_orientation")["worst"] > 0.3
    assert "simulation" not in _failed(r)  # a fall, not a diverging simulation


def test_a_diverging_simulation_fails_the_simulation_check(short, sim):
    sc, p = short
    # servos 100× stiffer than MX-64s at a 10 ms step: the integrator is unstable and the
    # torso runs away (gap_crossing seed 1 diverges so at default settings, finite and
    # without a MuJoCo warning: the speed bound is what sees it)
    stiff = dataclasses.replace(sim, scene={**sim.scene, "timestep": 0.01},
                                actuator={**sim.actuator, "kp": 3000.0, "force_limit": 1e4},
                                control={**sim.control, "mode": "servo"})  # every servo tracking
    r = validate_plan(p, sc, stiff, physics=True)
    s = _check(r, "simulation")
    assert not s["passed"] and s["worst"] > sim.replay["max_speed"]
    assert s["where"]["stopped_at"] < sim.replay["settle_s"]  # stopped at once, not run to the end
    assert s["where"]["cause"] == "speed"


@pytest.mark.parametrize("mode", ["force", "servo"])
def test_a_mujoco_instability_warning_fails_the_simulation_check(short, sim, monkeypatch, mode):
    from vfi_jax.sim import replay

    sc, p = short
    sim = dataclasses.replace(sim, control={**sim.control, "mode": mode})
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    # NaN joint torques make qacc NaN: MuJoCo warns, resets the state to time 0 and goes on
    if mode == "servo":
        monkeypatch.setattr(replay, "feedforward", lambda plan, *a, **k: (np.full((len(plan.q), 18), np.nan), 0))
    else:
        monkeypatch.setattr(replay, "balance_torques", lambda model, d, sites, holding, *a, **k: (np.full(model.nv - 6, np.nan), 0.0, np.ones(len(holding))))
    checks, _ = replay.replay_checks(p, model, sc, sim)
    s = next(c for c in checks if c.name == "simulation")
    assert not s.passed and s.where["cause"] == "warning mjWARN_BADQACC"
    assert 0.0 < s.where["stopped_at"] <= 2 * model.opt.timestep  # the first step, not the reset time


def test_a_diverging_replay_says_where_in_the_plan_it_stopped(short, sim, monkeypatch):
    """The simulation check of a replay that diverges mid-plan names the sample, step and
    stage being executed: here the force controller's torques turn NaN from the middle
    sample's time on."""
    from vfi_jax.sim import replay

    sc, p = short
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    times = replay.sample_times(p, sim)
    k = len(times) // 2
    t_bad = sim.replay["settle_s"] + times[k]
    real = replay.balance_torques

    def nan_late(model, d, sites, holding, *a, **kw):
        tau, miss, normal = real(model, d, sites, holding, *a, **kw)
        return (np.full_like(tau, np.nan) if d.time >= t_bad else tau), miss, normal

    monkeypatch.setattr(replay, "balance_torques", nan_late)
    checks, _ = replay.replay_checks(p, model, sc, sim)
    s = next(c for c in checks if c.name == "simulation")
    assert not s.passed and s.where["cause"] == "warning mjWARN_BADQACC"
    assert s.where["sample"] in (k, k + 1), (s.where, k)
    assert s.where["step"] == p.step[s.where["sample"]] and s.where["stage"] == p.stage[s.where["sample"]]


# --- the replay's force controller -----------------------------------------------


def _tangential(f, n):
    return np.linalg.norm(f - (f @ n)[..., None] * n if f.ndim == 1 else f - np.sum(f * n, 1)[:, None] * n, axis=-1)


def _meets(f, points, wrench):
    return np.r_[f.sum(0), np.cross(points, f).sum(0)] - wrench


def test_distribute_wrench_uses_no_friction_where_vertical_forces_suffice(rng):
    for _ in range(20):
        pts = np.c_[rng.uniform(-0.3, 0.3, (5, 2)), np.zeros(5)]
        up = np.tile([0.0, 0.0, 1.0], (5, 1))
        com = pts[:, :2].mean(0)  # inside the hull: vertical forces alone can hold it
        # oracle: an LP over vertical forces only, sharing nothing with the code under test
        A = np.r_[np.ones((1, 5)), pts[:, 1:2].T - com[1], -(pts[:, 0:1].T - com[0])]
        assert linprog(np.zeros(5), A_eq=A, b_eq=[1.0, 0.0, 0.0], bounds=(0, None)).status == 0
        rel = pts - np.r_[com, 0.0]
        f, err = distribute_wrench(rel, up, [0.7] * 5, np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        assert err == 0.0 and np.abs(_meets(f, rel, [0, 0, 1, 0, 0, 0])).max() < 1e-9
        assert _tangential(f, up).max() < 1e-9 and f[:, 2].min() > -1e-12


def test_distribute_wrench_on_two_walls_keeps_cones_bounds_and_torque_limits(rng):
    # a body held up between two walls by friction alone (chimney): normals ±y
    pts = np.array([[0.1, -0.2, 0.0], [-0.1, -0.2, 0.0], [0.1, 0.2, 0.0], [-0.1, 0.2, 0.0]])
    normals = np.array([[0, 1.0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, -1.0, 0]])
    mu = np.full(4, 0.8)
    wrench = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    f, err = distribute_wrench(pts, normals, mu, wrench, min_normal=0.7, max_normal=2.0)
    n = np.sum(f * normals, 1)
    assert err == 0.0 and np.abs(_meets(f, pts, wrench)).max() < 1e-9
    assert n.min() >= 0.7 - 1e-9 and n.max() <= 2.0 + 1e-9
    assert np.all(_tangential(f, normals) <= mu * n + 1e-9)  # inside the exact cone
    # joint-torque rows: a random map, bounds around another distribution (pressing harder)
    # that exclude the least-friction one
    M = rng.normal(size=(6, 12))
    other, _ = distribute_wrench(pts, normals, mu, wrench, min_normal=1.5, max_normal=2.0)
    lo, hi = M @ other.ravel() - 0.01, M @ other.ravel() + 0.01
    assert not np.all((M @ f.ravel() >= lo) & (M @ f.ravel() <= hi))
    f2, _ = distribute_wrench(pts, normals, mu, wrench, min_normal=0.7, max_normal=2.0, torque_map=M, torque_bounds=(lo, hi))
    assert np.all(M @ f2.ravel() >= lo - 1e-8) and np.all(M @ f2.ravel() <= hi + 1e-8)
    assert np.abs(_meets(f2, pts, wrench)).max() < 1e-9
    # too little friction to hold the weight: no exact distribution; with slack, the error
    assert distribute_wrench(pts, normals, np.full(4, 0.1), wrench, max_normal=2.0)[0] is None
    f3, err3 = distribute_wrench(pts, normals, np.full(4, 0.1), wrench, max_normal=2.0, slack=100.0)
    assert err3 == pytest.approx(1.0 - 4 * 0.1 * 2.0, abs=1e-6)  # the friction at the caps holds 0.8 of it


def test_distribute_wrench_soft_minimum_gives_way_before_friction():
    # the CoM 1 cm inside the edge between feet 0 and 1: feet 2, 3 can carry little
    pts = np.array([[0.0, -0.01, 0], [0.2, -0.01, 0], [0.0, 0.29, 0], [0.2, 0.29, 0]]) - [0.1, 0.0, 0.0]
    up = np.tile([0.0, 0.0, 1.0], (4, 1))
    w = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    hard, _ = distribute_wrench(pts, up, [0.7] * 4, w, min_normal=0.2)
    soft, _ = distribute_wrench(pts, up, [0.7] * 4, w, min_normal=0.2, min_normal_cost=0.5)
    assert hard is None or _tangential(hard, up).max() > 1e-6  # hard: only with friction, if at all
    assert _tangential(soft, up).max() < 1e-9 and np.abs(_meets(soft, pts, w)).max() < 1e-9
    # a foot to unload carries as little as the balance allows
    f, _ = distribute_wrench(pts, up, [0.7] * 4, w, load_cost=[0, 0, 0, 10.0])
    assert f[3, 2] < 1e-9


def test_balance_torques_reports_the_normal_forces_of_its_distribution(short, sim):
    from vfi_jax.sim.control import balance_torques

    sc, p = short
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_of(p.q[0])
    mujoco.mj_forward(model, data)
    sites = [model.site(f"foot_{leg}").id for leg in p.meta["leg_names"]]
    target = (data.qpos[:3].copy(), data.qpos[3:7].copy(), np.zeros(3))  # hold still: the weight alone
    tau, err, normal = balance_torques(model, data, sites, list(range(6)), target, p.stance_normals[0],
                                       np.full(6, 0.7), sim.control, 1.0, 6.0)
    assert err < 1e-9 and normal.shape == (6,) and normal.min() > -1e-12
    assert normal.sum() == pytest.approx(1.0, abs=1e-6)  # flat floor, no friction: they carry the weight
    # the torques are g(q) − Σ J_iᵀ f_i of those forces: forces from the torques, per leg
    weight = float(np.sum(model.body_mass)) * -model.opt.gravity[2]
    jac = np.zeros((3, model.nv))
    for f in range(6):
        mujoco.mj_jacSite(model, data, jac, None, sites[f])
        J = jac[:, 6 + 3 * f:9 + 3 * f]
        force = np.linalg.solve(J.T, data.qfrc_bias[6 + 3 * f:9 + 3 * f] - tau[3 * f:3 * f + 3])
        assert force @ p.stance_normals[0, f] == pytest.approx(weight * normal[f], abs=1e-6)


@pytest.mark.parametrize("load", [0.0, 1.0])
def test_holding_legs_the_force_controller_leaves_unloaded_hold_their_feet(short, sim, monkeypatch, load):
    """A holding leg given (almost) no normal force is servo-held: its targets keep the
    foot where it was when it went light, pressed ``preload`` into its surface (a
    torque-controlled leg with nothing to push would be limp and its foot would wander);
    a loaded one is torque-controlled, its servo told to stay where it is."""
    from vfi_jax.sim import replay

    sc, p = short
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    real = replay.balance_torques
    monkeypatch.setattr(replay, "balance_torques", lambda model, d, sites, holding, *a, **k: (
        *real(model, d, sites, holding, *a, **k)[:2], np.full(len(holding), load)))
    use, before, moving = replay.holding_contacts(p)[1]  # settling commands sample 0 → 1's start
    feet = [f for f in use if f != moving]
    sites = [model.site(f"foot_{p.meta['leg_names'][f]}").id for f in feet]
    seen = []

    class Enough(Exception):
        pass

    step_real = mujoco.mj_step

    def step(m, d):  # each step's servo targets, joint angles and held feet, 0.2 s of settling
        seen.append((d.ctrl.copy(), d.qpos.copy(), d.site_xpos[sites].copy()))
        if len(seen) == 200:
            raise Enough
        step_real(m, d)

    monkeypatch.setattr(replay.mujoco, "mj_step", step)
    with pytest.raises(Enough):
        replay.replay_checks(p, model, sc, sim)
    joints = [3 * f + j for f in feet for j in range(3)]
    ctrl, qpos = np.array([c for c, _, _ in seen]), np.array([q for _, q, _ in seen])
    if load >= sim.control["hold_below"]:
        assert np.abs(ctrl[:, joints] - qpos[:, 7:][:, joints]).max() < 1e-12
        return
    assert np.abs(ctrl[:, joints] - qpos[:, 7:][:, joints]).max() > 1e-4  # not torque-controlled
    # the first targets put each foot preload into its surface, where it stood (MuJoCo FK)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos[0]
    data.qpos[7:] = ctrl[0]
    mujoco.mj_kinematics(model, data)
    for j, f in enumerate(feet):
        n = p.stance_normals[before, f]
        moved = data.site_xpos[sites[j]] - seen[0][2][j]
        assert moved @ n == pytest.approx(-sim.replay["preload"], abs=2e-4)
        assert np.linalg.norm(moved - (moved @ n) * n) < 2e-4
    # and the held feet stay put while the robot settles on them
    drift = np.array([s[2] for s in seen]) - seen[0][2]
    assert np.linalg.norm(drift, axis=-1).max() < 2e-3


def test_slip_velocity_is_zero_for_rolling_and_the_sliding_speed_for_sliding():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="b" pos="0 0 0.05"><freejoint/>'
        '<geom type="sphere" size="0.05"/><site name="c"/></body></worldbody></mujoco>')
    data = mujoco.MjData(model)
    up = np.array([0.0, 0.0, 1.0])
    for qvel, expected in (([0.3, 0, 0, 0, 6.0, 0], [0.0, 0.0, 0.0]),   # rolls along x: ω_y r = v_x
                           ([0.3, 0, 0, 0, 0, 0], [0.3, 0.0, 0.0]),     # slides along x
                           ([0, 0, 0, 0, 6.0, 0], [-0.3, 0.0, 0.0]),    # spins in place: the contact slides back
                           ([0, 0, 0.2, 0, 0, 0], [0.0, 0.0, 0.0])):    # lifts off: nothing tangential
        data.qvel[:] = qvel
        mujoco.mj_forward(model, data)
        v = slip_velocity(model, data, model.site("c").id, 0.05, up)
        assert np.allclose(v, expected, atol=1e-12), (qvel, v)


def test_swing_offsets_lift_the_swinging_foot_by_the_swing_height(short, sim):
    sc, p = short
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    times = sample_times(p, sim)
    off = swing_offsets(p, model, times, 0.01)
    data = mujoco.MjData(model)
    qpos = qpos_of(p.q)
    for k in range(len(p.foot_of_interest)):
        f = int(p.foot_of_interest[k])
        free = np.where((p.step == k) & (p.stage >= 2))[0]
        others = [j for j in range(18) if j // 3 != f]
        assert np.all(off[:, others][p.step == k] == 0.0)  # only the foot of interest's leg
        mid = free[np.argmin(np.abs(times[free] - 0.5 * (times[free[0] - 1] + times[free[-1]])))]
        heights = []
        for extra in (0.0, 1.0):
            data.qpos[:] = qpos[mid]
            data.qpos[7:] += extra * off[mid]
            mujoco.mj_kinematics(model, data)
            heights.append(data.site_xpos[model.site(f"foot_{sc.robot.leg_names[f]}").id] @ p.stance_normals[k + 1, f])
        assert heights[1] - heights[0] == pytest.approx(0.01, abs=1e-3)  # sin(π/2) · 1 cm at mid-swing
        assert np.all(off[free[-1], 3 * f:3 * f + 3] == pytest.approx(0.0, abs=1e-12))  # set down at the end


def test_friction_use_script_finds_no_friction_needed_on_flat_ground(short, tmp_path):
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "friction_use.py"
    spec = importlib.util.spec_from_file_location("friction_use", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    sc, p = short
    save_plan(p, tmp_path / "plan")
    out = tmp_path / "f.json"
    assert script.main([str(tmp_path / "plan"), "--every", "10", "--out", str(out)]) == 0
    steps = json.loads(out.read_text())["plans"][0]["steps"]
    assert len(steps) == len(p.foot_of_interest)
    assert all(s["worst"] == 0.0 for s in steps)  # the CoM inside the feet: vertical forces hold it
    # with the normal forces capped at a sixth of the weight no stance of ≤ 6 feet holds at all
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, load_sim_config()))
    sites = [model.site(f"foot_{leg}").id for leg in p.meta["leg_names"]]
    from vfi_jax.sim.validate import holding_contacts
    h = holding_contacts(p)[5]
    assert script.least_friction(model, mujoco.MjData(model), sites, p, 5, h, 0.9 / len(h[0]), 6.0) == np.inf


# --- the commands -------------------------------------------------------------------


def test_validate_and_render_commands(flat, tmp_path, capsys):
    _, p = flat
    assert cli.main(["export-scene", "wall_walking", "-o", str(tmp_path / "ww.xml")]) == 0
    assert mujoco.MjModel.from_xml_path(str(tmp_path / "ww.xml")).nu == 18
    assert cli.main(["export-scene", "no_such_scenario", "-o", str(tmp_path / "x.xml")]) == 2
    assert not (tmp_path / "x.xml").exists()
    save_plan(p, tmp_path / "plan")
    assert cli.main(["validate", str(tmp_path / "plan"), "--no-physics", "-q"]) == 0
    out = capsys.readouterr().out
    assert f"PASS {tmp_path / 'plan'}" in out and (tmp_path / "plan" / "validation.json").is_file()
    assert cli.main(["validate", str(tmp_path / "missing")]) == 2
    assert cli.main(["render", str(tmp_path / "plan"), "--width", "161"]) == 2
    rc = cli.main(["render", str(tmp_path / "plan"), "--out", str(tmp_path / "r"), "--width", "160",
                   "--height", "120", "--speed", "40", "--fps", "10", "--overlay"])
    assert rc == 0
    from matplotlib.image import imread

    pngs = sorted((tmp_path / "r").glob("keyframe_*.png"))
    assert len(pngs) == len(p.witness_q) + 1
    for f in pngs:
        img = imread(f)
        assert img.shape[:2] == (120, 160) and img[..., :3].std() > 0.01  # not blank
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(tmp_path / "r" / "plan.mp4"))
    meta = reader.__next__()
    assert tuple(meta["size"]) == (160, 120)
    assert sum(1 for _ in reader) >= 2


def test_validate_all_script_tables_every_plan_under_a_folder(short, tmp_path, capsys):
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "validate_all.py"
    spec = importlib.util.spec_from_file_location("validate_all", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main([str(tmp_path / "none"), "--out", str(tmp_path / "x.json")]) == 2
    sc, p = short
    for name in ("b-plan", "a-plan"):
        save_plan(p, tmp_path / "plans" / name)
    out = tmp_path / "v.json"
    assert script.main([str(tmp_path / "plans"), "--no-physics", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [Path(r["plan"]).name for r in d["reports"]] == ["a-plan", "b-plan"]
    assert all(r["verdict"] == "PASS" and not r["physics"] for r in d["reports"])
    assert all(c["passed"] is True for r in d["reports"] for c in r["checks"])  # JSON booleans, not "True"
    assert d["versions"]["mujoco"] == mujoco.__version__ and d["dtypes"] == [p.meta["dtype"]]
    out_lines = capsys.readouterr().out.splitlines()
    rows = [line for line in out_lines if line.startswith("| a-plan")]
    assert len(rows) == 1 and "| pass |" in rows[0]
    # a broken plan is an ERROR row; the others are still validated
    (tmp_path / "plans" / "b-plan" / "plan.npz").write_bytes(b"not a plan")
    assert script.main([str(tmp_path / "plans"), "--no-physics", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [r["verdict"] for r in d["reports"]] == ["PASS", "ERROR"]
    assert any(line.startswith("| b-plan | — | ERROR |") for line in capsys.readouterr().out.splitlines())
    # both replay controllers, one report each
    assert script.main([str(tmp_path / "plans" / "a-plan"), "--controllers", "force", "servo", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [(r["controller"], r["physics"]) for r in d["reports"]] == [("force", True), ("servo", True)]
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| . |")]
    assert [row[1] for row in rows] == ["force", "servo"]  # the plan folder itself: named "."
