"""(8) by exact distances (``posture.collision: capsules``): the case the point model gets
wrong, a tibia lying across a box's edge with both its endpoints clear, and the rows of the
trunk box and of the boxes' edges against MuJoCo's distances on the exported scene."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vfi_jax import environment as envm
from vfi_jax import robot as rb
from vfi_jax import scenario as scm
from vfi_jax.config import scenario as scfg
from vfi_jax.posture.rows import constraint_margins


@pytest.fixture(scope="module")
def flat():
    return scfg.load_scenario("flat_ground")


def _edge_under_the_tibia(sc, gap):
    """flat_ground's start with the L1 tibia turned to 37° below the horizontal, and a box
    whose edge (along x) lies ``gap`` (m) from the tibia's axis at its middle, the box on the
    far side of the edge in y and z, 6 cm long in x: the tibia's endpoints lie beyond the
    box's x extent, so no face of the box is active for either of them (Π_obj)."""
    q = np.asarray(scm.start_configuration(sc, 0)).copy()
    q[9] = -0.99
    kin = rb.forward_kinematics(sc.robot, q)
    a, b = np.asarray(kin.segments[sc.robot.segment_names.index("L1_tibia_link")])
    u = (b - a) / np.linalg.norm(b - a)
    w = np.array([0.0, -u[2], u[1]]) / np.hypot(u[1], u[2])
    w = w if w[2] > 0 else -w
    edge = 0.5 * (a + b) - gap * w
    lo, hi = edge - [0.03, 0, 0], edge + [0.03, 0, 0]
    for k in (1, 2):
        lo[k], hi[k] = (edge[k] - 0.15, edge[k]) if w[k] > 0 else (edge[k], edge[k] + 0.15)
    env = envm.make_environment(list(sc.faces) + envm.box_obstacle(lo, hi, "edge"), sc.surfaces)
    return jnp.asarray(q), env, (a, b, lo, hi)


@pytest.mark.parametrize("gap", [0.005, 0.03])
def test_a_tibia_across_a_box_edge_is_kept_clear(flat, gap):
    """With the edge 5 mm from the tibia's axis (its capsule, r = 12 mm, overlaps the box by
    7 mm) the point model's rows see nothing (every active face is clear), the capsule
    model's are violated by r + d_safe − 5 mm; at 3 cm both are clear."""
    q, env, (a, b, lo, hi) = _edge_under_the_tibia(flat, gap)
    assert not np.any((a >= lo) & (a <= hi)) or a[0] < lo[0]  # the knee beyond the box's x extent
    assert b[0] > hi[0]
    st = scm.start_stance(flat, scm.start_configuration(flat, 0))
    g = {}
    for mode in ("points", "capsules"):
        sc = scm.with_params(flat, collision=mode)
        problem = dataclasses.replace(sc.problem, env=env)
        g[mode] = float(jax.jit(constraint_margins)(problem, q, st, 0, 0, 3)["collision"])
    assert g["points"] <= 0.0
    if gap < 0.012:
        assert g["capsules"] == pytest.approx(0.012 - gap + flat.params.d_safe, abs=1e-9)
    else:
        assert g["capsules"] <= 0.0


def test_capsule_rows_against_mujoco_in_chimney_walking(rng):
    """The exact rows at 40 random postures about chimney_walking's start, 6 cm up (its four box
    obstacles, no single faces): the largest violation of (8) equals, within 1e-9, the
    worst clearance MuJoCo measures between a robot geom of the exported scene (link
    capsules, foot spheres, trunk box) and an obstacle geom, less that geom's clearance
    (``d_safe``; feet ``foot_d_safe``), wherever no geom pierces a box. The tibia geoms are
    cut back to where they leave their foot sphere, as the rows' are (the two hold the same
    points as the whole tibia)."""
    from vfi_jax.sim.scene import load_sim_config, scene_to_mjcf

    # self-collision as the starts' test below has it (it does not enter (8)): one compile for both
    sc = scm.with_params(scfg.load_scenario("chimney_walking"), collision="capsules", self_collision="capsules")
    assert bool(np.all(np.asarray(sc.env.face_of_box)[np.asarray(sc.env.obstacle_mask)]))
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, load_sim_config()))
    for leg in sc.robot.leg_names:  # the rows' tibias end where they leave the foot sphere
        g = model.geom(f"{leg}_tibia_link").id
        cut = np.sqrt(float(sc.robot.foot_radius[0]) ** 2 - model.geom_size[g, 0] ** 2)
        assert np.allclose(model.geom_pos[g], [model.geom_size[g, 1], 0, 0])  # along the body's x, knee at 0
        model.geom_size[g, 1] -= cut / 2
        model.geom_pos[g, 0] -= cut / 2
    data = mujoco.MjData(model)
    obstacles = [model.geom(f"obstacle_{k}").id for k in range(4)]
    robot = [(model.geom(n).id, sc.params.foot_d_safe if n.endswith("_foot") else sc.params.d_safe)
             for n in (*rb.capsule_names(sc.robot), "torso")]
    q0 = np.asarray(scm.start_configuration(sc, 0))
    st = scm.start_stance(sc, q0)
    margins = jax.jit(constraint_margins)
    checked = 0
    for _ in range(40):
        q = q0.copy()
        q[7:] += rng.normal(size=18) * 0.3
        q[4:7] += rng.normal(size=3) * [0.05, 0.05, 0.03] + [0.0, 0.0, 0.06]  # feet lifted off the floor
        data.qpos[:] = np.r_[q[4:7], q[0:4], q[7:]]
        mujoco.mj_kinematics(model, data)
        dist = np.array([[mujoco.mj_geomDistance(model, data, g, k, 10.0, None) for k in obstacles] for g, _ in robot])
        if np.min(dist) <= 0.0:
            continue
        worst = np.max(np.array([c for _, c in robot])[:, None] - dist)
        m = float(margins(sc.problem, jnp.asarray(q), st, 0, 0, 0)["collision"])
        assert m == pytest.approx(worst, abs=1e-9)
        checked += 1
    assert checked >= 10


@pytest.mark.parametrize("name", ["chimney_walking", pytest.param("gap_crossing", marks=pytest.mark.slow)])
def test_the_starts_are_valid_under_the_exact_models(name):
    """With both exact models every constraint group holds at the mean start: the feet
    stand on their boxes with the tibias cut back at the foot spheres (a whole tibia capsule
    ends 4 mm above the surface, inside d_safe, and failed every first call)."""
    sc = scm.with_params(scfg.load_scenario(name), collision="capsules", self_collision="capsules")
    q0 = scm.start_configuration(sc, None)
    m = jax.jit(constraint_margins)(sc.problem, q0, scm.start_stance(sc, q0), 0, 0, 0)
    assert all(float(v) <= 0.0 for v in m.values()), m
