"""The independent plan validator (``vfi_jax.sim.validate``, through
``vfi_jax.sim.report.validate_plan`` without physics).

Oracles: SciPy's convex hull for the support region on flat ground, the test-suite's own
equilibrium LP (conftest) for the balance margin, and hand-built corrupted plans that must
fail with the right check named."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from conftest import contact_wrench_matrix
from sim_helpers import KINEMATIC_CHECKS, KNOWN_FAILURES, check, failed, start_posture
from vfi_jax.sim.report import validate_plan
from vfi_jax.sim.scene import scene_to_mjcf
from vfi_jax.sim.validate import balance_margin, qpos_of, self_collision_pairs, static_torque_ratio, support_region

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


def test_the_flat_ground_plan_passes_every_kinematic_check(flat, sim):
    """The default planner's plan (exact collision models) keeps its legs apart and out of the
    floor; the report has a row per step whose worst values make up each check's worst."""
    sc, p = flat
    report = validate_plan(p, sc, sim, physics=False)
    assert failed(report) == KNOWN_FAILURES == set(), report["summary"]
    assert check(report, "self_collision")["worst"] <= 0.0
    assert [c["name"] for c in report["checks"]] == KINEMATIC_CHECKS
    assert check(report, "balance")["worst"] > 0.0  # strictly inside
    steps = report["steps"]
    assert [r["step"] for r in steps] == list(range(p.meta["n_steps"])) and not any(r["failed"] for r in steps)
    for c in report["checks"]:
        if c["per_step"]:
            values = [v for v in (r["values"][c["name"]] for r in steps) if v is not None]
            assert (min(values) if c["lower_is_worse"] else max(values)) == pytest.approx(c["worst"], abs=1e-12), c


def _corrupted(p, **arrays):
    d = {k: getattr(p, k) for k in p.ARRAYS}
    d.update(arrays)
    return type(p)(**d, meta=p.meta)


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
    assert "contact_drift" in failed(r)
    assert check(r, "contact_drift")["worst"] == pytest.approx(0.05, abs=0.005)
    assert check(r, "contact_drift")["where"]["foot"] == sc.robot.leg_names[f]


def test_a_com_outside_the_support_region_fails_balance(short, sim):
    sc, p = short
    # the same plan for a robot carrying its trunk mass 1 m ahead (the whole-robot CoM
    # moves 0.34 m forward, beyond the front feet): balance breaks, and with it the torque
    # check, since no static force distribution exists at all
    robot = dataclasses.replace(sc.robot, body_com=sc.robot.body_com.at[0].set(np.array([1.0, 0.0, 0.0])))
    r = validate_plan(p, dataclasses.replace(sc, robot=robot), sim, physics=False)
    assert failed(r) == KNOWN_FAILURES | {"balance", "torques"}
    assert check(r, "balance")["worst"] < -0.05 and check(r, "torques")["worst"] == np.inf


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
    pen = check(r, "penetration")
    assert not pen["passed"] and pen["where"]["sample"] == i
    assert pen["where"]["geom"] == f"{sc.robot.leg_names[f]}_foot"
    assert pen["where"]["depth"] == pytest.approx(0.02, abs=0.002)
    k = int(p.step[i])  # the per-step report puts it in that step, and in no other
    assert [row["step"] for row in r["steps"] if "penetration" in row["failed"]] == [k]
    assert r["steps"][k]["values"]["penetration"] == pytest.approx(pen["worst"], abs=1e-12)
    assert f"first failing step {k} (" in r["summary"]


def test_a_joint_past_its_limit_fails_joint_limits(short, sim):
    sc, p = short
    q = p.q.copy()
    i = len(q) // 3
    q[i, 7 + 4] = float(sc.robot.joint_upper[4]) + 0.05
    r = validate_plan(_corrupted(p, q=q), sc, sim, physics=False)
    jl = check(r, "joint_limits")
    assert not jl["passed"] and jl["where"] == {"sample": i, "joint": sc.robot.joint_names[4]}
    assert jl["worst"] == pytest.approx(0.05, abs=1e-12)


# --- joint torques ----------------------------------------------------------------------


def test_static_torques_are_the_virtual_work_of_gravity_and_the_contact_forces(short, sim):
    """At the start posture, with the six foot centres as contact points: the forces hold
    the robot's weight (Σ f = m g ẑ), and each joint's torque is what virtual work gives with
    MuJoCo's kinematics alone, by central differences: τ_j = ∂U/∂θ_j − Σ_i f_i · ∂p_i/∂θ_j, U
    the gravitational potential of MuJoCo's CoM, p_i the foot sites."""
    sc, p, model, data, sites = start_posture(short, sim)
    points = data.site_xpos[sites].copy()
    normals = np.tile([0.0, 0.0, 1.0], (6, 1))
    ratio, tau, f = static_torque_ratio(model, data, model.site_bodyid[sites], points, normals, [0.7] * 6)
    mass = float(np.sum(model.body_mass))
    weight = mass * -model.opt.gravity[2]
    np.testing.assert_allclose(f.sum(axis=0), [0.0, 0.0, weight], atol=1e-8)
    torso = model.body("torso").id
    q0, h = data.qpos.copy(), 1e-6
    fd = np.zeros(18)
    for j in range(18):
        side = []
        for s in (1.0, -1.0):
            data.qpos[:] = q0
            data.qpos[7 + j] += s * h
            mujoco.mj_fwdPosition(model, data)
            side.append((weight * data.subtree_com[torso][2], data.site_xpos[sites].copy()))
        fd[j] = (side[0][0] - side[1][0]) / (2 * h) - np.sum(f * (side[0][1] - side[1][1])) / (2 * h)
    np.testing.assert_allclose(tau, fd, atol=1e-6)
    limit = sc.robot.torque_limit
    assert ratio == pytest.approx(np.max(np.abs(tau)) / limit, abs=1e-9) and 0.0 < ratio < 1.0


def test_static_torques_are_the_least_worst_load_and_none_where_nothing_holds_the_robot(short, sim):
    """The optimum is no worse than another static distribution (the least total normal force,
    from a separate LP on MuJoCo's Jacobians); normal-force caps that cannot carry the weight
    leave no distribution, and ones above the optimum's loads change nothing; a single foot
    cannot hold the robot (inf)."""
    sc, p, model, data, sites = start_posture(short, sim)
    points = data.site_xpos[sites].copy()
    normals = np.tile([0.0, 0.0, 1.0], (6, 1))
    bodies = model.site_bodyid[sites]
    ratio, tau, f = static_torque_ratio(model, data, bodies, points, normals, [0.7] * 6)
    g = np.zeros(model.nv)
    mujoco.mj_rne(model, data, 0, g)
    J = np.zeros((6, 3, model.nv))
    for i, s in enumerate(sites):
        mujoco.mj_jacSite(model, data, J[i], None, s)
    # another distribution: forces (6 × 3) in the linearised friction box |f_x|, |f_y| ≤ μ f_z / √2
    # (inside the pyramid), base rows in equilibrium, least Σ f_z
    A_eq = np.concatenate([J[i].T[:6] for i in range(6)], axis=1)
    box = np.zeros((24, 18))
    for i in range(6):
        for r, (axis, sign) in enumerate([(0, 1), (0, -1), (1, 1), (1, -1)]):
            box[4 * i + r, 3 * i + axis], box[4 * i + r, 3 * i + 2] = sign, -0.7 / np.sqrt(2)
    lp = linprog(np.tile([0.0, 0.0, 1.0], 6), A_ub=box, b_ub=np.zeros(24), A_eq=A_eq, b_eq=g[:6],
                 bounds=[(None, None), (None, None), (0, None)] * 6, method="highs")
    assert lp.status == 0
    other = g[6:] - sum(J[i].T[6:] @ lp.x[3 * i:3 * i + 3] for i in range(6))
    assert ratio <= np.max(np.abs(other)) / sc.robot.torque_limit + 1e-9
    share = float(np.sum(model.body_mass)) * -model.opt.gravity[2] / 6  # the optimum loads every foot equally here
    np.testing.assert_allclose(f[:, 2], share, rtol=1e-6)
    below = static_torque_ratio(model, data, bodies, points, normals, [0.7] * 6, cap=0.99 * share)
    above = static_torque_ratio(model, data, bodies, points, normals, [0.7] * 6, cap=1.01 * share)
    assert below[0] == np.inf  # six caps that sum to less than the weight: no distribution
    assert above[0] == pytest.approx(ratio, abs=1e-9)
    assert static_torque_ratio(model, data, bodies[:1], points[:1], normals[:1], [0.7]) == (np.inf, None, None)


def test_a_robot_too_weak_for_its_plan_fails_the_torque_check(short, sim):
    """The short plan needs about 1.5 N m at its worst joint: with 6 N m servos it passes,
    with 0.5 N m ones only the torque check fails, naming the sample and joint."""
    sc, p = short
    r = validate_plan(p, sc, sim, physics=False)
    t = check(r, "torques")
    assert t["passed"] and 0.05 < t["worst"] < 1.0 and abs(t["where"]["torque"]) == pytest.approx(6.0 * t["worst"])
    weak = dataclasses.replace(sc, robot=dataclasses.replace(sc.robot, torque_limit=0.5))
    r = validate_plan(p, weak, sim, physics=False)
    assert failed(r) == KNOWN_FAILURES | {"torques"}
    w = check(r, "torques")
    assert w["worst"] == pytest.approx(t["worst"] * 6.0 / 0.5, rel=1e-6) and w["where"]["joint"]


# --- self-collision ---------------------------------------------------------------------


def _capsule_overlap(model, data, g1, g2, n=4001):
    """Overlap depth (m) of two capsule / sphere geoms by brute force, sharing nothing with
    MuJoCo's collision code: the least distance between their axis segments (a dense grid on
    one, the exact projection onto the other) minus both radii, negated."""
    def segment(g):
        c, R = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
        half = model.geom_size[g][1] if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        return c - half * R[:, 2], c + half * R[:, 2], model.geom_size[g][0]

    a0, a1, ra = segment(g1)
    b0, b1, rb = segment(g2)
    s = np.linspace(0.0, 1.0, n)[:, None]
    pa = a0 + s * (a1 - a0)
    d = b1 - b0
    u = np.clip((pa - b0) @ d / max(d @ d, 1e-300), 0.0, 1.0)[:, None] if d @ d > 0 else np.zeros((n, 1))
    dist = np.linalg.norm(pa - (b0 + u * d), axis=1).min()
    return ra + rb - dist


def test_self_collision_pairs_leave_out_only_bodies_a_joint_joins(short, sim):
    """The pair rule: every two robot geoms except those of one body or of parent and child;
    at the start posture none overlaps."""
    sc, p, model, data, _ = start_posture(short, sim)
    pairs = {(model.geom(a).name, model.geom(b).name) for a, b in self_collision_pairs(model)}
    names = lambda a, b: {(a, b), (b, a)} & pairs  # noqa: E731
    assert names("L2_femur_link", "L3_femur_link") and names("L1_tibia_link", "R1_foot")
    assert names("torso", "L1_femur_link") and names("L1_coxa_link", "L1_tibia_link")
    assert not names("torso", "L1_coxa_link") and not names("L1_coxa_link", "L1_femur_link")
    assert not names("L1_tibia_link", "L1_foot") and not names("L1_femur_link", "L1_tibia_link")
    robot = sum(model.geom_bodyid[g] != 0 for g in range(model.ngeom))
    assert len(pairs) == robot * (robot - 1) // 2 - 6 * 4  # 6 legs × 4 joints (coxa, femur, tibia, foot)
    fromto = np.zeros(6)
    assert min(mujoco.mj_geomDistance(model, data, a, b, 1.0, fromto) for a, b in self_collision_pairs(model)) > 0


def test_two_femurs_swung_into_each_other_fail_self_collision(short, sim):
    """A plan that stands still in its start posture has no overlap; with the middle left
    leg's coxa turned to the rear one's and the rear one's to the middle at one sample, their
    femurs cross: the check fails at that sample with the overlap a brute-force capsule
    distance gives (within 1e-6 m)."""
    sc, p, model, data, _ = start_posture(short, sim)
    legs = list(sc.robot.leg_names)
    q = np.repeat(p.q[:1], len(p.q), axis=0)
    still = check(validate_plan(_corrupted(p, q=q), sc, sim, physics=False), "self_collision")
    assert still["passed"] and still["worst"] == 0.0
    i = 3
    q[i, 7 + 3 * legs.index("L2")] = 0.84  # left legs swing backwards with q1 > 0 (docs/robot.md)
    q[i, 7 + 3 * legs.index("L3")] = -1.0
    data.qpos[:] = qpos_of(q[i])
    mujoco.mj_fwdPosition(model, data)
    g1, g2 = model.geom("L2_femur_link").id, model.geom("L3_femur_link").id
    mine = _capsule_overlap(model, data, g1, g2)
    fromto = np.zeros(6)
    assert -mujoco.mj_geomDistance(model, data, g1, g2, 1.0, fromto) == pytest.approx(mine, abs=1e-6)
    r = validate_plan(_corrupted(p, q=q), sc, sim, physics=False)
    c = check(r, "self_collision")
    assert not c["passed"] and c["where"]["sample"] == i and c["worst"] >= mine - 1e-9
