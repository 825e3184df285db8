"""MuJoCo scenes of the scenarios (``vfi_jax.sim.scene``). Oracles: MuJoCo itself
(collisions, distances), and the volume of random points for the obstacle solids."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from vfi_jax import environment as envm
from vfi_jax import scenario as scm
from vfi_jax.config import scenario as scfg
from vfi_jax.sim.scene import obstacle_solids, scene_to_mjcf
from vfi_jax.sim.validate import qpos_of


@pytest.mark.parametrize("name", scfg.builtin_scenarios())
def test_every_scenario_exports_a_scene_whose_start_touches_without_penetrating(name, sim):
    sc = scfg.load_scenario(name)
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
