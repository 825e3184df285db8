"""RHCP on a second scenario (wall_walking, to the wall) and Φ's balance term against an
independent LP: the integration tests of the planner beside test_planner.py's flat_ground
ones, in their own module so that CI's two workers share them (``--dist loadscope``)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from test_planner import check_plan

from vfi_jax import scenario as scm
from vfi_jax.config import scenario as scfg
from vfi_jax.planner import plan
from vfi_jax.search import PlanStatus


@pytest.mark.slow  # 15-18 s of planning each (slow tier: CI's 20 minutes)
def test_balance_term_is_the_weighted_distance_of_the_com_outside_the_other_feets_support():
    """Φ's balance term against an LP oracle that shares no code with vfi_jax.support
    (``sim.validate.balance_margin``: signed L1 distance, 16-edge pyramids): zero with the
    CoM inside the support of the feet other than the slowest, and between the L1
    distance / √2 and the L1 distance outside it (a Euclidean distance), torso pushed
    back from flat_ground's start stance."""
    from vfi_jax import planner as pl
    from vfi_jax.robot import forward_kinematics
    from vfi_jax.search import Node
    from vfi_jax.sim.validate import balance_margin

    sc = scm.with_search(scfg.load_scenario("flat_ground"), balance_weight=2.0)
    q0 = np.asarray(scm.start_configuration(sc, 0))
    stance = pl._stance_np(scm.start_stance(sc, q0))
    nodes = []
    for dx in (0.0, -0.15, -0.25):
        q = q0.copy()
        q[4] += dx
        nodes.append(Node(dx, 1.0, data=pl._Step(q=q, stance=stance)))
    pl.add_balance_term(sc, nodes)
    many = [Node(n.key, 1.0, data=n.data) for _ in range(11) for n in nodes]  # 33 nodes: a batch of 64
    pl.add_balance_term(sc, many)  # as the pool adds many plans' nodes in one call
    assert [n.potential for n in many] == [n.potential for n in nodes] * 11
    others = [f for f in range(6) if f != pl.slowest_foot(sc, stance)]
    r = np.asarray(sc.robot.foot_radius)[others, None]
    points = stance["feet"][others] - r * stance["normals"][others]
    mu = [sc.params.friction_margin * sc.friction] * len(others)
    for node in nodes:
        com = np.asarray(forward_kinematics(sc.robot, jnp.asarray(node.data.q)).com)
        l1 = balance_margin(com[:2], points, stance["normals"][others], mu, sc.params.support.max_normal_force)
        term = (node.potential - 1.0) / 2.0
        if node.key == 0.0:
            assert l1 > 0.02 and term == 0.0, (l1, term)
        else:  # the polygon is inner (8-edge pyramids): up to a few mm further out than the oracle's
            assert l1 < -0.01 and -l1 / np.sqrt(2) - 0.005 <= term <= -l1 + 0.005, (node.key, l1, term)
    off = [Node(0, 1.0, data=nodes[-1].data)]
    pl.add_balance_term(scm.with_search(sc, balance_weight=0.0), off)
    assert off[0].potential == 1.0


@pytest.fixture(scope="module")
def wall():
    """wall_walking at its goal (0.5 m ahead, past the pit's start) from the start of
    seed 3, the shortest of the five measured (8 steps, benchmarks/RESULTS.md and CHANGELOG.md), with at
    most 16 steps. (A goal of 0.2 m, used before the shifting stage, is now reached with
    every foot still on the floor.)"""
    sc = scfg.load_scenario("wall_walking")
    return sc, plan(sc, seed=3, max_steps=16)


@pytest.mark.slow  # a second scenario's compile and plan, ~110 s (slow tier: CI's 20 minutes)
def test_wall_walking_small_reaches_the_goal_on_the_wall(wall):  # ~2.5 min: 70 s compile + 70 s plan
    sc, p = wall
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    on_wall = p.stance_surface == sc.surface_names.index("wall")
    assert on_wall[-1].any(), p.stance_surface[-1]  # a foot ends on the wall
    check_plan(sc, p)
