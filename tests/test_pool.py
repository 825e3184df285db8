"""Plans searched together (``vfi_jax.pool.plan_many``: one posture call per round for all
the plans' layers) equal the plans made alone (``planner.plan``): the same steps, moves,
stances and counts, every array bit for bit, as the rows of a batched posture call do not
depend on each other. flat_ground, whose compiled expand call the planner's tests share."""

from __future__ import annotations

import numpy as np
import pytest

import vfi_jax
from vfi_jax.config.scenario import load_scenario
from vfi_jax.planner import plan
from vfi_jax.pool import _OwnClock, plan_many
from vfi_jax.search import Node, PlanStatus, searching

COUNTS = ("status", "n_steps", "n_backups", "n_sidesteps", "n_posture_calls", "n_qp_solves", "n_layers", "seed",
          "start_potential", "final_potential")


@pytest.fixture(scope="module")
def flat_sc():
    return load_scenario("flat_ground")


def _same(pooled, alone):
    assert {k: pooled.meta[k] for k in COUNTS} == {k: alone.meta[k] for k in COUNTS}
    for name in vfi_jax.Plan.ARRAYS:
        np.testing.assert_array_equal(getattr(pooled, name), getattr(alone, name), err_msg=name)


@pytest.mark.integration  # ~30 s; the pooled module's fast-tier share is the clock test below
def test_pooled_plans_equal_the_plans_made_alone(flat_sc):
    # ~35 s compiling the expand call (shared with test_planner's) and ~30 s more, most of it
    # compiling plan assembly for new plan lengths (as for any plan), on 2 idle cores
    seeds = [0, 1]
    infos = []
    # a call budget counts each plan's own calls: 6 a layer on flat ground, so 15 stop both before their 4th layer
    pooled = plan_many(flat_sc, seeds, max_posture_calls=15, progress=infos.append)
    for seed, p in zip(seeds, pooled):
        _same(p, plan(flat_sc, seed, max_posture_calls=15))
        assert p.status == PlanStatus.CALL_LIMIT and p.meta["n_posture_calls"] == 18 and p.meta["n_steps"] == 3
    assert sorted(i["seed"] for i in infos) == sorted(seeds * 3)  # progress names each step's plan
    assert plan_many(flat_sc, []) == []
    with pytest.raises(ValueError, match="horizon"):
        plan_many(flat_sc, seeds, horizon=0)


@pytest.mark.integration  # two whole plans and three of no step, ~1 min on 2 idle cores
def test_a_pooled_plan_to_the_goal_equals_the_plan_alone(flat):
    sc, alone = flat
    pooled = plan_many(sc, [0, 1])
    _same(pooled[0], alone)
    assert pooled[1].status == PlanStatus.REACHED_GOAL
    # a timeout of nothing ends every plan before its first layer, as alone
    assert [p.status for p in plan_many(sc, [0, 1, 2], timeout_s=0.0)] == [PlanStatus.TIMEOUT] * 3


def test_a_pooled_plans_clock_counts_its_own_machine_and_rounds():
    clock = _OwnClock()
    seen = []
    machine = searching(Node("r", 1.0), lambda n: seen.append(clock()) or False, 1, 0.1, 0, 5, clock=clock)
    request = clock.resume(machine)
    assert [n.key for n in request] == ["r"] and clock.since is None
    before = clock()
    assert before == clock.spent > 0 and seen[0] <= before  # read while the machine ran, and stopped after
    clock.spent += 10.0  # a round it took part in
    request[0].children = []
    trace = clock.resume(machine)
    assert trace.status == PlanStatus.DEAD_END and clock() > before + 10.0
