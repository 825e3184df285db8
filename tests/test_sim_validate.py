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
from sim_helpers import KINEMATIC_CHECKS, check, failed
from vfi_jax.sim.report import validate_plan
from vfi_jax.sim.scene import scene_to_mjcf
from vfi_jax.sim.validate import balance_margin, qpos_of, support_region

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
    assert check(report, "balance")["worst"] > 0.0  # strictly inside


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
    # moves 0.34 m forward, beyond the front feet): only balance breaks
    robot = dataclasses.replace(sc.robot, body_com=sc.robot.body_com.at[0].set(np.array([1.0, 0.0, 0.0])))
    r = validate_plan(p, dataclasses.replace(sc, robot=robot), sim, physics=False)
    assert failed(r) == {"balance"}
    assert check(r, "balance")["worst"] < -0.05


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


def test_a_joint_past_its_limit_fails_joint_limits(short, sim):
    sc, p = short
    q = p.q.copy()
    i = len(q) // 3
    q[i, 7 + 4] = float(sc.robot.joint_upper[4]) + 0.05
    r = validate_plan(_corrupted(p, q=q), sc, sim, physics=False)
    jl = check(r, "joint_limits")
    assert not jl["passed"] and jl["where"] == {"sample": i, "joint": sc.robot.joint_names[4]}
    assert jl["worst"] == pytest.approx(0.05, abs=1e-12)
