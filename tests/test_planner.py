"""RHCP end to end on the built-in scenarios (small settings), and the saved plan checked
for self-consistency with code that shares nothing with the planner: contact feet within
R_sphere of their stance points between lift and placement, contact points on their
surfaces inside the boundaries, and the CoM balanced at every sample by an independent
equilibrium LP (scipy HiGHS). All plans of one scenario share one compiled ``expand``."""

from __future__ import annotations

import time

import jax
import numpy as np
import pytest
import yaml

from conftest import balanced
from vfi_jax import cli
from vfi_jax import scenario as scm
from vfi_jax.config import scenario as scfg
from vfi_jax.environment import boundary_planes
from vfi_jax.plan import load_plan, save_plan
from vfi_jax.planner import plan
from vfi_jax.search import Move, PlanStatus


def check_plan(sc, p):
    """The self-consistency checks of the issue, on a Plan (raises AssertionError)."""
    r_sphere = p.meta["sliding_radius"]
    radius = np.asarray(sc.robot.foot_radius)
    cap = sc.params.support.max_normal_force
    K_steps = len(p.witness_q)
    assert p.q.shape == (len(p.step), 25) and p.stance_points.shape == (K_steps + 1, 6, 3)
    centres = p.stance_points + radius[None, :, None] * p.stance_normals
    for k in range(K_steps):
        moving = p.foot_of_interest[k]
        # the stance whose FOI location holds while lifting: the start of a forward step,
        # the end of a back-up (a retraced step runs its lifting stage last)
        before = k if p.move[k] != Move.BACKUP else k + 1
        rows = np.where(p.step == k)[0]
        rows = rows[rows > 0]
        # (a) contact feet stay within R_sphere of their stance points
        fixed = [f for f in range(6) if f != moving and p.stance_in_contact[before, f]]
        drift = np.linalg.norm(p.foot_positions[rows][:, fixed] - centres[before, fixed], axis=-1)
        assert drift.max() <= r_sphere + 1e-9, (k, drift.max())
        # the stance changes only at the moving foot
        others = [f for f in range(6) if f != moving]
        np.testing.assert_allclose(p.stance_points[k + 1, others], p.stance_points[k, others], atol=1e-12)
        # (c) CoM balanced at every sample: all contacts while lifting, without the FOI after
        mu = np.array([sc.surfaces[s].friction for s in p.stance_surface[before]])
        for i in rows:
            with_foi = p.stage[i] == 0
            use = [f for f in range(6) if p.stance_in_contact[before, f] and (with_foi or f != moving)]
            assert balanced(p.com[i, :2], p.stance_points[before, use], p.stance_normals[before, use], mu[use],
                             cap), (k, i)
    # (b) contact points on their surfaces, inside the boundaries
    for k in range(K_steps + 1):
        for f in range(6):
            if not p.stance_in_contact[k, f]:
                continue
            s = sc.surfaces[p.stance_surface[k, f]]
            np.testing.assert_allclose(p.stance_normals[k, f], s.normal, atol=1e-12)
            assert abs((p.stance_points[k, f] - s.vertices[0]) @ s.normal) <= 1e-9
            bn, bp = boundary_planes(s)
            assert np.all(np.einsum("kj,kj->k", bn, p.stance_points[k, f] - bp) <= 1e-9)
    lo, hi = np.asarray(sc.robot.joint_lower), np.asarray(sc.robot.joint_upper)
    assert np.all(p.q[:, 7:] >= lo - 1e-12) and np.all(p.q[:, 7:] <= hi + 1e-12)
    np.testing.assert_allclose(np.linalg.norm(p.q[:, :4], axis=-1), 1.0, atol=1e-12)


def test_flat_ground_reaches_the_goal(flat):
    sc, p = flat
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    assert p.meta["final_goal_error"] <= sc.goal_tolerance
    assert p.meta["n_stance_changes"] == 2 * len(p.witness_q) > 0
    assert p.meta["n_posture_calls"] > 0 and p.meta["n_qp_solves"] > p.meta["n_posture_calls"]
    assert p.meta["mass"] == pytest.approx(float(np.sum(sc.robot.body_mass)))


def test_flat_ground_plan_is_self_consistent(flat):
    check_plan(*flat)


def test_self_consistency_check_catches_a_moved_foot(flat):
    sc, p = flat
    bad = dict(p.__dict__)
    fp = p.foot_positions.copy()
    k = len(p.step) // 2
    fp[k, (p.foot_of_interest[p.step[k]] + 1) % 6] += [0.05, 0, 0]
    bad["foot_positions"] = fp
    with pytest.raises(AssertionError):
        check_plan(sc, type(p)(**bad))


def test_first_steps_is_a_plan_of_its_own(flat):
    sc, p = flat
    K = len(p.witness_q)
    cut = p.first_steps(2)
    check_plan(sc, cut)
    assert len(cut.witness_q) == 2 and cut.stance_points.shape == (3, 6, 3) and cut.meta["first_steps"] == 2
    rows = np.flatnonzero(p.step < 2)
    np.testing.assert_array_equal(cut.q, p.q[rows])
    assert rows[-1] + 1 < len(p.q) and p.step[rows[-1] + 1] == 2  # it ends where step 2 begins
    whole = p.first_steps(K)
    for name in p.ARRAYS:
        np.testing.assert_array_equal(getattr(whole, name), getattr(p, name), err_msg=name)
    for k in (0, K + 1):
        with pytest.raises(ValueError, match="first_steps"):
            p.first_steps(k)


def test_saved_plan_round_trips(flat, tmp_path):
    _, p = flat
    save_plan(p, tmp_path)
    back = load_plan(tmp_path / "plan.npz")
    for name in p.ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(p, name), err_msg=name)
    assert back.meta["status"] == p.meta["status"] and back.meta["friction"] == p.meta["friction"]
    for key in ("scenario", "seed", "horizon", "status", "reached_goal", "n_stance_changes", "planning_time_s",
                "n_posture_calls", "n_qp_solves", "friction", "sliding_radius", "mass", "versions", "device"):
        assert key in back.meta, key
    assert back.meta["versions"]["jax"] == jax.__version__
    assert back.meta["device"]["platform"] == jax.devices()[0].platform


@pytest.mark.slow  # three one-layer plans, ~30 s (slow tier: CI's 20 minutes; CI's main job plans by name)
def test_planner_plan_takes_a_loaded_scenario_and_vfi_jax_plan_also_a_name_or_a_path(flat):
    """Names and paths are resolved at the edge: ``planner.plan`` refuses them (TypeError),
    ``vfi_jax.plan`` loads them and plans the same as with the loaded scenario. One layer
    each (the call budget ends the plans)."""
    import vfi_jax
    import vfi_jax.config.scenario

    sc = flat[0]
    for bad in ("flat_ground", vfi_jax.config.scenario._resolve("flat_ground", "scenarios"), None):
        with pytest.raises(TypeError, match="expected a loaded Scenario"):
            plan(bad, seed=0)
    ref = vfi_jax.plan(sc, seed=0, max_posture_calls=1)
    assert ref.meta["status"] == "CALL_LIMIT" and ref.meta["n_steps"] == 1
    for given in ("flat_ground", str(vfi_jax.config.scenario._resolve("flat_ground", "scenarios"))):
        p = vfi_jax.plan(given, seed=0, max_posture_calls=1)
        assert p.meta["scenario"] == "flat_ground" and p.meta["status"] == ref.meta["status"], given
        for name in p.ARRAYS:
            np.testing.assert_array_equal(getattr(p, name), getattr(ref, name), err_msg=name)
    with pytest.raises(ValueError, match="horizon: expected 1–4"):
        vfi_jax.plan(sc, horizon=scm.MAX_HORIZON + 1)


@pytest.mark.integration  # plans twice through the CLI, ~30 s; CI's install step runs `vfi-jax plan` too
def test_cli_plan_writes_all_files_and_the_same_seed_gives_the_same_plan(flat, tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli.main(["plan", "--seed", "0", "--out", str(out), "-q"])
    assert rc == 0
    for name in ("plan.npz", "plan.json", "plan.png"):
        assert (out / name).stat().st_size > 1000, name
    text = capsys.readouterr().out
    assert "REACHED_GOAL" in text and "stance changes" in text and "QP solves" in text
    assert not [f for f in out.iterdir() if f.name.startswith(".plan-")]
    # the embedded default is flat_ground: planned again here, seed 0 gives the same plan
    again, (_, p) = load_plan(out), flat
    for name in p.ARRAYS:
        np.testing.assert_array_equal(getattr(again, name), getattr(p, name), err_msg=name)


def test_a_layer_stops_between_batches_at_the_deadline(flat):
    """The wall-clock limit holds inside a layer: past the deadline no further batch of
    posture calls starts (a horizon-3 layer of ~1,800 calls ran 850 s past a 480 s limit
    when the clock was read only between layers); the calls made are counted."""
    from vfi_jax import planner as pl

    sc = flat[0]
    q0 = scm.start_configuration(sc, 0)
    stance = pl._stance_np(scm.start_stance(sc, q0))
    pairs = [(0, f, s) for f, s in pl.candidate_pairs(sc, stance["feet"])]
    B = sc.search.batch_size
    pairs = (pairs * (2 * B // len(pairs) + 1))[: 2 * B + 1]  # three batches
    counters = pl.Counters()
    assert pl.expand_layer(sc, q0[None], [stance], pairs, counters, deadline=0.0) is None
    assert counters.posture_calls == B
    full = pl.Counters()
    res = pl.expand_layer(sc, q0[None], [stance], pairs, full)
    assert res.success.shape == (len(pairs),) and full.posture_calls == len(pairs)
    assert full.qp_solves == int(res.qp_solves.sum())


@pytest.mark.integration  # 15-18 s of planning each
def test_the_timeout_does_not_count_compile_time(flat, monkeypatch):
    """A compile that takes longer than the whole timeout does not end the plan: here
    every batch of posture calls reports 6 s of compiling (and sleeps them), against a
    5 s limit. Counted, the first batch alone would end the plan with TIMEOUT and no step
    taken; excluded, the plan takes its one step (STEP_LIMIT: the real planning time of
    one layer is ~1 s) and reports the compile time it was told."""
    from vfi_jax import planner as pl

    sc = flat[0]
    real = pl._compiled_expand

    def slow(problem, batch, example, mixed=False):
        fn, c = real(problem, batch, example, mixed)
        time.sleep(6.0)
        return fn, c + 6.0

    monkeypatch.setattr(pl, "_compiled_expand", slow)
    p = plan(sc, seed=0, max_steps=1, timeout_s=5.0)
    assert p.status == PlanStatus.STEP_LIMIT, p.meta["status"]
    assert p.meta["n_steps"] == 1
    batches = -(-p.meta["n_posture_calls"] // sc.search.batch_size)
    assert p.meta["compile_time_s"] >= 6.0 * batches
    assert p.meta["planning_time_s"] > 5.0  # past the limit in wall-clock time


@pytest.mark.integration  # ~15 s
def test_near_the_memory_map_limit_compiled_calls_are_dropped_or_a_clear_error_raised(monkeypatch):
    """A CPU compile that could pass vm.max_map_count (LLVM would kill the process) first drops
    the compiled expand calls and JAX's caches, and raises a RuntimeError that says what to do
    if that frees too little; far from the limit nothing is dropped."""
    from vfi_jax import machine
    from vfi_jax import planner as pl

    limit = 65_530
    monkeypatch.setitem(pl._COMPILED, "sentinel", object())
    monkeypatch.setattr(machine, "memory_maps", lambda: (1_000, limit))
    pl._check_memory_maps("cpu")
    assert "sentinel" in pl._COMPILED
    seen = iter([(limit - 5_000, limit), (2_000, limit)])  # near the limit, then freed
    monkeypatch.setattr(machine, "memory_maps", lambda: next(seen))
    pl._check_memory_maps("cpu")
    assert "sentinel" not in pl._COMPILED
    monkeypatch.setattr(machine, "memory_maps", lambda: (limit - 5_000, limit))  # nothing to free
    with pytest.raises(RuntimeError, match="vm.max_map_count"):
        pl._check_memory_maps("cpu")
    pl._check_memory_maps("gpu")  # GPU compiles are not counted


def test_unreachable_goal_and_a_spent_call_budget_are_failed_plans(tmp_path):
    """A goal beyond the floor is a failed plan with its status; here the posture-call
    budget (read from the YAML) ends it after the first layer: one step, CALL_LIMIT."""
    import yaml

    d = yaml.safe_load(scfg._resolve("flat_ground", "scenarios").read_text())
    d["goal"]["torso"] = [3.0, 0.0, 0.0997]  # beyond the floor's end
    d["search"].update(max_steps=2, max_posture_calls=1)
    path = tmp_path / "far.yaml"
    path.write_text(yaml.safe_dump(d))
    out = tmp_path / "run"
    rc = cli.main(["plan", str(path), "--out", str(out), "-q", "--no-figure"])
    assert rc == cli.EXIT_PLAN_FAILED
    back = load_plan(out)
    assert not back.reached_goal and back.meta["status"] == "CALL_LIMIT", back.meta["status"]
    assert back.meta["n_steps"] == 1 and back.meta["n_layers"] == 1 and back.meta["n_posture_calls"] > 0, back.meta
    assert back.meta["search"]["max_posture_calls"] == 1


@pytest.mark.integration  # 15-18 s of planning each
def test_deepening_is_cut_to_four_layers_in_all(flat):
    """horizon + deepening ≤ 4: a larger deepening is cut (not rejected), and plan.json
    and the search see the cut value. One layer each (the call budget ends the plan)."""
    for horizon, asked, cut in [(3, 5, 1), (4, 2, 0), (1, 2, 2)]:
        p = plan(flat[0], seed=0, horizon=horizon, deepening=asked, max_posture_calls=1)
        assert p.meta["status"] == "CALL_LIMIT" and p.meta["n_layers"] == 1
        assert p.meta["deepening"] == cut and p.meta["search"]["deepening"] == cut, \
            (horizon, asked, p.meta["deepening"])


@pytest.mark.integration  # ~11 s
def test_search_target_is_recorded_and_an_unknown_one_refused(flat):
    """search.target reaches the search and plan.json; an unknown one fails before any
    posture call."""
    p = plan(flat[0], seed=0, horizon=2, target="tree", max_posture_calls=1)
    assert p.meta["status"] == "CALL_LIMIT" and p.meta["target"] == p.meta["search"]["target"] == "tree"
    with pytest.raises(ValueError, match="target: expected one of"):
        plan(flat[0], seed=0, target="leaf")


@pytest.mark.slow  # ~5 min on 2 cores (27 steps)
def test_backing_up_gets_wall_walking_seed_4_out_of_its_dead_ends():
    """wall_walking seed 4 runs into dead ends (no branch lowers the potential) three
    times on its way (benchmarks/RESULTS.md and CHANGELOG.md): each time the rule backs up, and the plan
    still reaches the goal, self-consistent."""
    sc = scfg.load_scenario("wall_walking")
    p = plan(sc, seed=4)
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    backups = np.flatnonzero(p.move == Move.BACKUP)
    assert len(backups) >= 1 and p.meta["n_backups"] == len(backups)
    # after the last back-up the robot makes progress again
    assert np.any(p.move[backups[-1] + 1:] == Move.PROGRESS)
    check_plan(sc, p)


@pytest.mark.slow  # ~3 min on 2 cores: 60 s compile, two plans
def test_backing_up_gets_the_robot_out_of_the_dead_end_scenario():
    """dead_end (configs/scenarios/dead_end.yaml) is built to strand the rear foot R3: with
    every non-progress move forbidden (max_backups = 0, plain greedy descent) the plan
    stops at the dead end, NO_PROGRESS with R3 never moved and the torso short of the goal;
    with the rule it moves on through non-progress moves, and R3 steps after them; it
    reaches the goal, self-consistent."""
    sc = scfg.load_scenario("dead_end")
    greedy = plan(sc, seed=0, max_backups=0)
    assert greedy.status == PlanStatus.NO_PROGRESS, greedy.meta["status"]
    assert np.all(greedy.move == Move.PROGRESS)
    r3 = list(sc.robot.leg_names).index("R3")
    assert r3 not in set(greedy.foot_of_interest.tolist())  # the stranded foot
    p = plan(sc, seed=0)
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    # the same greedy steps up to the dead end, then non-progress moves out of it
    k = len(greedy.move)
    np.testing.assert_array_equal(p.foot_of_interest[:k], greedy.foot_of_interest)
    assert p.move[k] != Move.PROGRESS
    assert r3 in set(p.foot_of_interest[k:].tolist())
    check_plan(sc, p)


@pytest.mark.slow  # ~3 min on 2 cores: 80 s compile + 90 s plan
def test_gap_crossing_seed_0_reaches_the_goal():
    """Regression: with the QP's shifted retries returning their last iterate, every first
    call of this plan failed TAU_MIN and it ended DEAD_END at its start (docs/qp.md,
    "The retries are speculative"); it reaches the goal, self-consistent."""
    sc = scfg.load_scenario("gap_crossing")
    p = plan(sc, seed=0)
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    check_plan(sc, p)


def _chimney_walking_on_edges(tmp_path):
    """chimney_walking as it was before its guide.patch_margin (0.03 m): the generated foot
    guides on the walls' bottom edge and floor_end's edge."""
    d = yaml.safe_load(scfg._resolve("chimney_walking", "scenarios").read_text())
    assert d["guide"].pop("patch_margin") > 0
    path = tmp_path / "chimney_walking.yaml"
    path.write_text(yaml.safe_dump(d))
    return scfg.load_scenario(path)


@pytest.mark.slow  # ~5 min on 2 cores (25 steps; passed locally in 318 s)
def test_chimney_walking_seed_3_places_its_rear_feet_off_the_walls_edge():
    """Regression: with the foot guides on the walls' bottom edge (z = 0.036 on a patch
    from 0.03) R3 could be lifted but not placed there, and seed 3 walked to and fro until
    its step limit (120 steps, benchmarks/RESULTS.md and CHANGELOG.md); with them 3 cm inside
    (``guide.patch_margin``) it reaches the goal, self-consistent."""
    sc = scfg.load_scenario("chimney_walking")
    p = plan(sc, seed=3)
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    check_plan(sc, p)


@pytest.mark.slow  # ~5 min on 2 cores (34 steps; passed locally in 269 s)
def test_deepening_frees_chimney_walking_seed_3s_stranded_rear_foot(tmp_path):
    """At horizon 1 alone R3 is stranded on floor_start's edge (x = 0.30) with the front
    feet on floor_end, unable to lift without a right foot on the wall, and the plan creeps
    and sidesteps until it times out after 111 steps (benchmarks/RESULTS.md and CHANGELOG.md). One layer
    of deepening (``search.deepening``, off by default) sees R2 → wall_right, then
    R3 → wall_right, and the plan reaches the goal with every foot on floor_end,
    self-consistent. Without Φ's balance term (the scenario's since 2026-12-20; with it
    seed 3 fails with or without deepening), and with the guides on the patches' edges
    (``guide.patch_margin`` 0, the scenario's 0.03 since 2026-12-20)."""
    sc = _chimney_walking_on_edges(tmp_path)
    p = plan(sc, seed=3, deepening=1, balance_weight=0.0)
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    assert list(p.stance_surface[-1]) == [sc.surface_names.index("floor_end")] * 6, p.stance_surface[-1]
    check_plan(sc, p)


@pytest.mark.slow  # ~5 min on 2 cores (27 steps; measured 306 s)
def test_paced_waypoint_handover_takes_chimney_walking_seed_1_past_its_parked_front_feet():
    """Regression: with the paper's U_F this plan stalled for 70 steps with both front
    feet 1 cm before their guides' interior waypoint at x = 1.05, and timed out after 103
    (benchmarks/RESULTS.md and CHANGELOG.md); with the paced hand-over (posture.waypoint_handover) it
    reaches the goal, the front feet past that waypoint, self-consistent."""
    sc = scfg.load_scenario("chimney_walking")
    assert sc.params.waypoint_handover > 0
    p = plan(sc, seed=1)
    assert p.status == PlanStatus.REACHED_GOAL, p.meta["status"]
    front = [sc.robot.leg_names.index(n) for n in ("L1", "R1")]
    assert np.all(p.stance_points[-1, front, 0] > 1.05 + sc.params.waypoint_handover), p.stance_points[-1, :, 0]
    check_plan(sc, p)


@pytest.mark.slow  # ~3 min on 2 cores: two compiles of a chimney's expand
def test_the_papers_method_needs_the_paper_chimneys_short_guide_segments(tmp_path):
    """docs/scenarios.md, "Paper-sized scenarios": with the paper preset (no task-speed cap)
    the first calls of paper_chimney_climbing succeed (its torso guide in 0.125 m segments),
    and every one fails at τ_min when the same climb is one 0.5 m segment."""
    from vfi_jax import planner as pl
    from vfi_jax.posture.types import PostureStatus

    def first_layer(sc):
        root, *_ = pl.start(sc, 0)
        pairs = pl.layer_pairs(sc, [root])
        return np.asarray(pl.expand_layer(sc, root.data.q[None], [root.data.stance], pairs, batch=32).status)

    from vfi_jax.config import schema

    data = yaml.safe_load(schema.packaged(*scfg.SCENARIO_DIR, "paper_chimney_climbing.yaml").read_text())
    short = first_layer(scfg.load_scenario("paper_chimney_climbing", planner="paper"))
    assert np.sum(short == PostureStatus.SUCCESS) >= 12, short
    data["guide"]["torso"] = [data["guide"]["torso"][0], data["guide"]["torso"][-1]]
    (tmp_path / "one_segment.yaml").write_text(yaml.safe_dump(data))
    long = first_layer(scfg.load_scenario(str(tmp_path / "one_segment.yaml"), planner="paper"))
    assert np.all(long == PostureStatus.TAU_MIN), long
