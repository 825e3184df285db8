"""The pool (``vfi_jax.pool``): plans searched together equal the plans made alone (the
same steps, moves, stances and counts, every array bit for bit, as the rows of a batched
posture call depend neither on each other nor on the batch size), whatever the horizons and
scenarios pooled; a plan that raises or times out ends alone, the others with their own
results; slots are refilled from the queue; batch sizes are bucketed.

The fast tier runs pools whose plans end before their first posture call (no expand call
compiled); the integration tier pools flat_ground, whose batch of 8 the planner's tests
compile too; the slow tier is the whole comparison of issue 35 (two scenarios × two
horizons × three seeds in one pool)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import vfi_jax
from vfi_jax import planner, pool
from vfi_jax import scenario as scm
from vfi_jax.api import jobs
from vfi_jax.config.scenario import load_scenario
from vfi_jax.planner import plan
from vfi_jax.pool import Buckets, Job, PlanError, _OwnClock, plan_many, pooled
from vfi_jax.search import Node, PlanStatus, searching

COUNTS = ("status", "n_steps", "n_backups", "n_sidesteps", "n_posture_calls", "n_qp_solves", "n_layers", "seed",
          "horizon", "start_potential", "final_potential")


@pytest.fixture(scope="module")
def flat_sc():
    return load_scenario("flat_ground")


def _same(pooled, alone):
    assert isinstance(pooled, vfi_jax.Plan), pooled
    assert {k: pooled.meta[k] for k in COUNTS} == {k: alone.meta[k] for k in COUNTS}
    for name in vfi_jax.Plan.ARRAYS:
        np.testing.assert_array_equal(getattr(pooled, name), getattr(alone, name), err_msg=name)


# --- the fast tier: no posture call ---------------------------------------------------------

def test_buckets_are_few_fixed_sizes_that_hold_every_call():
    b = Buckets(8, 1024, 2)
    assert b.sizes == [8, 16, 32, 64, 128, 256, 512, 1024]
    assert b.split(0) == [] and b.split(1) == [8] and b.split(9) == [16] and b.split(1024) == [1024]
    assert b.split(2500) == [1024, 1024, 512]
    g = Buckets(64, 1024, 4)
    assert g.sizes == [64, 256, 1024] and g.split(300) == [1024] and g.split(1100) == [1024, 256]
    for n in range(0, 3000, 37):  # every call has a lane, and no batch is bigger than needed
        s = g.split(n)
        assert sum(s) >= n and (not s or sum(s) - s[-1] < n)
    for bad in ((8, 1000, 2), (0, 8, 2), (8, 64, 1), (16, 8, 2)):
        with pytest.raises(ValueError, match="batch sizes"):
            Buckets(*bad)


def test_a_pool_isolates_plans_that_raise_and_refills_its_slots(flat_sc, monkeypatch):
    """Five plans through one slot: one whose start raises (a start draw off the ground),
    one whose search raises (its goal test), and three that time out before their first
    layer (no posture call); each ends with its own result, in the order they end."""
    quick = planner.settle(flat_sc, None, {"timeout_s": 0.0})
    off = dataclasses.replace(quick, start_std_xy=1e3)  # every draw lands off the floor
    goal_test = planner.goal_test

    def failing_goal_test(sc):
        if sc.name == "raises":
            def goal(node):
                raise RuntimeError("a goal test that fails")
            return goal
        return goal_test(sc)

    monkeypatch.setattr(planner, "goal_test", failing_goal_test)
    todo = [Job(quick, 0), Job(off, 1), Job(dataclasses.replace(quick, name="raises"), 2), Job(quick, 3),
            Job(quick, 4)]
    rounds = []
    out = list(pooled(todo, slots=1, on_round=rounds.append))
    assert sorted(i for i, _ in out) == [0, 1, 2, 3, 4]
    got = dict(out)
    for i in (0, 3, 4):
        assert got[i].status == PlanStatus.TIMEOUT and got[i].meta["seed"] == i and got[i].meta["n_posture_calls"] == 0
    assert isinstance(got[1], PlanError) and got[1].stage == "start" and "ConfigError" in got[1].error
    assert isinstance(got[2], PlanError) and got[2].stage == "search" and "a goal test that fails" in got[2].error
    assert got[2].meta["status"] == "ERROR" and not got[2].reached_goal and "Traceback" in got[2].traceback
    assert rounds[-1].done == 5 and rounds[-1].active == 0 and all(r.calls == 0 for r in rounds)


def test_slots_hold_at_most_their_plans_and_are_refilled_in_order(flat_sc, monkeypatch):
    """Five plans through two slots, each needing one round (its root has no calls, so it ends
    DEAD_END after it): rounds of 2, 2 and 1 plans, the queue taken in order."""
    monkeypatch.setattr(planner, "layer_pairs", lambda sc, nodes: [])
    rounds = []
    out = list(pooled([Job(flat_sc, s) for s in range(5)], slots=2, on_round=rounds.append))
    assert [i for i, _ in out] == [0, 1, 2, 3, 4]
    assert all(p.status == PlanStatus.DEAD_END and p.meta["n_layers"] == 1 for _, p in out)
    assert [(r.planned, r.done, r.queued) for r in rounds] == [(2, 2, 3), (2, 4, 1), (1, 5, 0)]


def test_the_roots_balance_terms_are_added_in_one_call_per_scenario(flat_sc, monkeypatch):
    """A refill starts its plans first and then adds their roots' balance terms, one call for
    all roots of a scenario, before any search machine runs; a scenario whose call raises
    ends its own plans (stage ``start``) and the others go on."""
    calls = []

    def add_balance_term(sc, nodes):
        calls.append((sc.name, len(nodes)))
        if sc.name == "unbalanced":
            raise FloatingPointError("no support polygon")
        for n in nodes:
            n.potential += 1.0

    seen = []  # each root's potential as its search machine is made
    monkeypatch.setattr(pool, "searching", lambda root, *a: seen.append(root.potential) or searching(root, *a))
    monkeypatch.setattr(planner, "add_balance_term", add_balance_term)
    monkeypatch.setattr(planner, "layer_pairs", lambda sc, nodes: [])
    bad = dataclasses.replace(flat_sc, name="unbalanced")
    out = dict(pooled([Job(flat_sc, 0), Job(bad, 1), Job(flat_sc, 2), Job(bad, 3), Job(flat_sc, 4)]))
    assert calls == [("flat_ground", 3), ("unbalanced", 2)]
    for i in (1, 3):
        assert isinstance(out[i], PlanError) and out[i].stage == "start" and "no support polygon" in out[i].error
    bare = [planner.start(flat_sc, i, balance=False)[0].potential for i in (0, 2, 4)]
    assert seen == [b + 1.0 for b in bare]
    for i, b in zip((0, 2, 4), bare):
        assert out[i].status == PlanStatus.DEAD_END and out[i].meta["start_potential"] == b + 1.0


def test_pool_arguments_are_checked(flat_sc):
    with pytest.raises(ValueError, match="slots"):
        list(pooled([Job(flat_sc, 0)], slots=0))
    with pytest.raises(ValueError, match="horizon"):
        plan_many(flat_sc, [0], horizon=0)
    with pytest.raises(TypeError, match="Scenario"):
        plan_many("flat_ground", [0])
    with pytest.raises(TypeError, match="Jobs"):
        plan_many([Job(flat_sc, 0)], horizon=2)
    assert plan_many(flat_sc, []) == []


def test_jobs_are_scenarios_by_horizons_by_seeds(flat_sc):
    todo = jobs(["flat_ground", flat_sc], seeds=[3, 1], horizons=[1, 2], max_posture_calls=7)
    assert [(j.scenario.search.horizon, j.seed) for j in todo] == [(1, 3), (1, 1), (2, 3), (2, 1)] * 2
    assert all(j.scenario.search.max_posture_calls == 7 for j in todo)
    # the horizons of a scenario share its problem, so the pool solves their calls in one batch
    assert len({id(j.scenario.problem) for j in todo[4:]}) == 1
    assert jobs(flat_sc)[0].scenario.search.horizon == flat_sc.search.horizon


def test_padding_gives_scenarios_of_one_parameter_set_one_shape():
    names = ["flat_ground", "chimney_walking", "stepping_stones", "gap_crossing"]
    scs = [load_scenario(n) for n in names]
    padded = scm.pad_to_common(scs)
    assert [p.name for p in padded] == names
    # stepping_stones and gap_crossing keep a larger balance margin, which a Problem carries as data:
    # all four compile to one posture call
    shapes = [scm.shape(sc) for sc in scs]
    common = shapes[0].join(shapes[1]).join(shapes[2]).join(shapes[3])
    assert all(scm.shape(sc) == common for sc in padded)
    assert len({pool._compile_key(sc) for sc in padded}) == 1 < len({pool._compile_key(sc) for sc in scs})
    assert [float(sc.problem.balance_margin) for sc in padded] == [0.005, 0.005, 0.02, 0.02]
    other = scm.pad_to_common([scs[0], scm.with_params(scs[2], collision_rows=32)])  # a compiled parameter differs
    assert scm.shape(other[0]) == shapes[0] and pool._compile_key(other[0]) != pool._compile_key(other[1])
    flat, big = padded[0], scs[1]
    np.testing.assert_array_equal(np.asarray(flat.env.obstacle_mask).sum(), np.asarray(scs[0].env.obstacle_mask).sum())
    assert np.asarray(flat.guide.n_feet_waypoints).tolist() == np.asarray(scs[0].guide.n_feet_waypoints).tolist()
    assert scm.pad_to(scs[0], scm.shape(scs[0])) is scs[0]
    with pytest.raises(ValueError, match="larger"):
        scm.pad_to(big, scm.shape(scs[0]))


def test_scenarios_padded_alike_are_stacked_and_each_row_gets_its_own_problem():
    import jax

    from vfi_jax import posture as pm

    scs = [load_scenario(n) for n in ("flat_ground", "dead_end", "stepping_stones")]
    assert pool._stacks(scs) == {}  # unpadded: no two share a compile key
    padded = scm.pad_to_common(scs)
    stacks = pool._stacks(padded + [planner.settle(padded[0], 2, {})])  # another horizon: the same problem
    (stack,) = stacks.values()  # all three: stepping_stones' larger balance margin is data
    assert list(stack.index.values()) == [0, 1, 2] and set(stack.index) == {id(sc.problem) for sc in padded}
    np.testing.assert_array_equal(np.asarray(stack.problems.balance_margin), [0.005, 0.005, 0.02])
    for sc in padded:
        i = stack.index[id(sc.problem)]
        row = jax.tree.map(lambda x, i=i: x[i], stack.problems)
        assert jax.tree.structure(row) == jax.tree.structure(sc.problem)
        for a, b in zip(jax.tree.leaves(row), jax.tree.leaves(sc.problem)):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="pad them alike"):
        pm.stack_problems([scs[0].problem, scs[1].problem])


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


# --- the integration tier: flat_ground's batches of 8 ---------------------------------------

@pytest.mark.integration  # ~1.5 min: the expand call at 8 (shared with test_planner's) and 16, short plans
def test_pooled_plans_equal_the_plans_made_alone_and_a_failing_plan_ends_alone(flat_sc, monkeypatch):
    """One pool: seeds 0 and 1 at horizon 1 and seed 0 at horizon 2, their calls in one batch
    per round (of 8 or 16); a plan whose children cannot be attached (a failure after its
    batched calls) and one with a timeout of nothing. The call budget counts each plan's own
    calls: 6 a layer at horizon 1 on flat ground, so 15 stop it before its 4th layer."""
    attach = planner.attach_children

    def failing_attach(sc, nodes, pairs, res, **kw):
        if sc.name == "breaks":
            raise FloatingPointError("children of the broken plan")
        attach(sc, nodes, pairs, res, **kw)

    monkeypatch.setattr(planner, "attach_children", failing_attach)
    todo = jobs(flat_sc, [0, 1], [1, 2], max_posture_calls=15)[:3]
    broken = dataclasses.replace(todo[0].scenario, name="breaks")
    todo += [Job(broken, 1), Job(planner.settle(flat_sc, None, {"timeout_s": 0.0}), 2)]
    infos, rounds = [], []
    got = plan_many(todo, progress=infos.append, sizes=Buckets(8, 16, 2), on_round=rounds.append)
    assert isinstance(got[3], PlanError) and got[3].stage == "expand" and "broken plan" in got[3].error
    assert got[4].status == PlanStatus.TIMEOUT
    monkeypatch.setattr(planner, "attach_children", attach)
    for job, p in zip(todo[:3], got):
        _same(p, plan(job.scenario, job.seed))
        assert p.status == PlanStatus.CALL_LIMIT and p.meta["pool_share_s"] > 0
    assert [p.meta["n_steps"] for p in got[:2]] == [3, 3]
    assert sorted(i["seed"] for i in infos if i["step"] == 1) == [0, 0, 1]  # progress names each step's plan
    assert rounds[0].calls == 24 and rounds[0].padded == 24 and rounds[0].batches == 2  # 16 + 8
    # what the pool compiled is what precompile would: nothing is left to compile
    assert all(planner.is_compiled(flat_sc, b) for b in (8, 16)) and not planner.is_compiled(flat_sc, 32)
    assert pool.precompile([flat_sc], Buckets(8, 16, 2)) < 1.0


@pytest.mark.integration  # two whole plans and three of no step, ~1 min on 2 idle cores
def test_a_pooled_plan_to_the_goal_equals_the_plan_alone(flat):
    sc, alone = flat
    pooled_plans = plan_many(sc, [0, 1])
    _same(pooled_plans[0], alone)
    assert pooled_plans[1].status == PlanStatus.REACHED_GOAL
    # a timeout of nothing ends every plan before its first layer, as alone
    assert [p.status for p in plan_many(sc, [0, 1, 2], timeout_s=0.0)] == [PlanStatus.TIMEOUT] * 3


# --- the slow tier: issue 35's comparisons ----------------------------------------------------

@pytest.mark.slow  # ~6 min on 2 cores: the mixed expand call and the padded one to compile
@pytest.mark.timeout(3600)
def test_a_mixed_pool_of_padded_scenarios_makes_the_padded_plans_made_alone():
    """flat_ground and dead_end padded alike, their calls in shared batches (each row with its
    own problem): the plans take the steps and stances of the padded scenarios planned alone.
    Batched problems compile to another program than one shared problem, so the positions
    agree to round-off, not bit for bit."""
    todo = jobs(["flat_ground", "dead_end"], [0, 1], 1, pad=True, max_posture_calls=40)
    rounds = []
    got = plan_many(todo, sizes=Buckets(8, 32, 2), on_round=rounds.append, mix=True)
    assert rounds[0].batches == 1  # both scenarios' first layers in one batch
    for job, p in zip(todo, got):
        alone = plan(job.scenario, job.seed)
        exact = [k for k in COUNTS if not k.endswith("potential") and k != "n_qp_solves"]
        assert {k: p.meta[k] for k in exact} == {k: alone.meta[k] for k in exact}
        for k in ("start_potential", "final_potential"):
            assert p.meta[k] == pytest.approx(alone.meta[k], abs=1e-6), k
        for name in ("move", "foot_of_interest", "surface_of_interest", "stance_surface", "stance_in_contact"):
            np.testing.assert_array_equal(getattr(p, name), getattr(alone, name), err_msg=name)
        for name in ("stance_points", "witness_q", "q"):
            np.testing.assert_allclose(getattr(p, name), getattr(alone, name), atol=1e-6, err_msg=name)


@pytest.mark.slow  # ~10 min on 2 cores with the compiles cached (JAX_COMPILATION_CACHE_DIR), ~20 without
@pytest.mark.timeout(3600)
def test_a_mixed_pool_of_scenarios_and_horizons_equals_the_plans_made_alone():
    """Three seeds of flat_ground and of stepping_stones at horizons 1 and 2, all in one
    pool, against each planned alone: the same steps, stances and statuses, every array bit
    for bit (so positions within 1e-9). A call budget of 200 keeps horizon 2 to a few layers."""
    todo = jobs(["flat_ground", "stepping_stones"], [0, 1, 2], [1, 2], max_posture_calls=200)
    rounds = []
    got = plan_many(todo, sizes=Buckets(8, 64, 2), on_round=rounds.append)
    assert len(got) == 12 and all(isinstance(p, vfi_jax.Plan) for p in got)
    assert max(r.planned for r in rounds) == 12 and max(r.calls for r in rounds) > 64  # all in play, full batches
    for job, p in zip(todo, got):
        alone = plan(job.scenario, job.seed)
        assert p.meta["horizon"] == job.scenario.search.horizon and p.meta["n_steps"] == alone.meta["n_steps"] > 0
        _same(p, alone)
