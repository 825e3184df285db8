"""The posture generator end to end (paper §3–5.1) on ``scenes.wall_scene``: flat ground
with a wall beside the robot and a patch out of reach. All calls share one compiled ``expand``
(same padded shapes), and every trajectory sample is checked against the constraints by
recomputing them from the kinematics."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfi_jax import environment as envm
from vfi_jax import posture as pm
from vfi_jax import scenes, support
from vfi_jax.config.robot import load_robot
from vfi_jax.posture.call import prepare
from vfi_jax.posture.stages import _capped
from vfi_jax.robot import forward_kinematics

PARAMS = pm.PostureParams()
PROBLEM, Q0, STANCE = scenes.wall_scene(load_robot(), PARAMS)
ROBOT = PROBLEM.robot
FLOOR, WALL, FAR, WALL_Y = scenes.FLOOR, scenes.WALL, scenes.FAR, scenes.WALL_Y
# L2 already lifted: without L1 too, the CoM at the origin lies on the R1–L3 diagonal, so
# lifting L1 needs the lifting stage
FOUR_LEGS = pm.Stance(STANCE.feet, STANCE.normals, STANCE.in_contact.at[1].set(False), STANCE.surface)
CALLS = [(f, FLOOR, STANCE) for f in range(6)] + [(0, WALL, STANCE), (3, FAR, STANCE), (0, FLOOR, FOUR_LEGS)]


def _batch(calls):
    B = len(calls)
    q = jnp.tile(Q0, (B, 1))
    st = jax.tree.map(lambda *a: jnp.stack(a), *[c[2] for c in calls])
    feet = jnp.array([c[0] for c in calls])
    surf = jnp.array([c[1] for c in calls])
    return q, st, feet, surf


@pytest.fixture(scope="module")
def results():
    return pm.expand(PROBLEM, *_batch(CALLS))


def _take(res, i):
    """Lane i of a batched result, on the host: a lane of the device-split batch lives on
    one of the devices, and a jitted function compiles once for each device of its inputs."""
    return jax.tree.map(lambda a: np.asarray(a[i]), res)


_FK = jax.jit(jax.vmap(forward_kinematics, in_axes=(None, 0)))


def _check_trajectory(res, foot, surface, stance=STANCE):
    """Every sample: other feet within R_sphere of their stance points, CoM in the right
    support polygon, no primitive through a face, joint limits, unit quaternion."""
    env = PROBLEM.env
    T = int(res.length)
    traj = np.asarray(res.trajectory[:T])
    stage = np.asarray(res.trajectory_stage[:T])
    kin = jax.tree.map(lambda a: a[:T], _FK(ROBOT, res.trajectory))  # padded: one compile for all calls
    feet = np.asarray(kin.feet)
    others = [k for k in range(6) if k != foot and bool(stance.in_contact[k])]
    drift = np.linalg.norm(feet[:, others] - np.asarray(stance.feet)[others], axis=-1)
    assert drift.max() <= PARAMS.r_sphere + 1e-9, drift.max()
    # CoM inside Π_with while the FOI carries load (lifting), Π_without afterwards
    contact = np.asarray(STANCE.feet) - ROBOT.foot_radius[:, None] * np.asarray(STANCE.normals)
    mu = jnp.ones(6)
    with_ = support.support_polygon(jnp.asarray(contact), stance.normals, stance.in_contact, mu, PARAMS.support)
    without = support.support_polygon(
        jnp.asarray(contact), stance.normals, stance.in_contact.at[foot].set(False), mu, PARAMS.support
    )
    m_with = np.asarray(support.com_margin(with_, kin.com))
    m_without = np.asarray(support.com_margin(without, kin.com))
    margin = np.where(stage == pm.LIFT, m_with, m_without)
    assert margin[1:].max() <= 1e-9
    # no collision point or foot through a face (feet may sink R_sphere, their tolerance)
    for k, face in enumerate(np.asarray(env.obstacles[: int(env.obstacle_mask.sum())])):
        n, d = face[1:4], face[4]
        pts = np.asarray(kin.points) @ n - d - np.asarray(ROBOT.point_radius)
        assert pts.min() >= -PARAMS.r_sphere - 1e-9, (k, pts.min())
    lo, hi = np.asarray(ROBOT.joint_lower), np.asarray(ROBOT.joint_upper)
    assert np.all(traj[:, 7:] >= lo - 1e-12) and np.all(traj[:, 7:] <= hi + 1e-12)
    np.testing.assert_allclose(np.linalg.norm(traj[:, :4], axis=-1), 1.0, atol=1e-12)
    return feet


@pytest.mark.parametrize("foot", range(6))
def test_each_foot_lifts_and_places_forward_on_flat_ground(results, foot):
    res = _take(results, foot)
    assert pm.PostureStatus(int(res.status)) == pm.PostureStatus.SUCCESS
    feet = _check_trajectory(res, foot, FLOOR)
    placed = np.asarray(res.stance.feet[foot])
    start = np.asarray(STANCE.feet[foot])
    assert placed[0] - start[0] > 0.05, "the foot moves forward along its guide"
    # on the floor (centre one radius up, within the contact height), inside the patch
    assert abs(placed[2] - ROBOT.foot_radius[foot]) < 1e-12
    assert abs(feet[-1, foot, 2] - ROBOT.foot_radius[foot]) <= PARAMS.contact_height + 1e-12
    assert bool(envm.inside_surface(PROBLEM.env, FLOOR, jnp.asarray(placed)))
    assert int(res.stance.surface[foot]) == FLOOR
    np.testing.assert_allclose(res.q, res.trajectory[int(res.length) - 1])


def test_foot_placed_on_a_wall_beside_the_robot(results):
    res = _take(results, 6)
    assert pm.PostureStatus(int(res.status)) == pm.PostureStatus.SUCCESS, pm.PostureStatus(int(res.status))
    _check_trajectory(res, 0, WALL)
    placed = np.asarray(res.stance.feet[0])
    assert abs(placed[1] - (WALL_Y - ROBOT.foot_radius[0])) < 1e-12
    np.testing.assert_allclose(res.stance.normals[0], [0, -1.0, 0])
    assert bool(envm.inside_surface(PROBLEM.env, WALL, jnp.asarray(placed)))
    assert int(res.stance.surface[0]) == WALL


def test_lifting_stage_moves_the_com_before_the_foot_leaves(results):
    res = _take(results, 8)
    assert pm.PostureStatus(int(res.status)) == pm.PostureStatus.SUCCESS, pm.PostureStatus(int(res.status))
    steps = np.asarray(res.stage_steps)
    assert steps[pm.LIFT] > 0, "the lifting stage ran"
    _check_trajectory(res, 0, FLOOR, FOUR_LEGS)
    stage = np.asarray(res.trajectory_stage[: int(res.length)])
    assert np.all(np.diff(stage[1:]) >= 0), "stages run in order"


def test_unreachable_surface_fails_with_a_status(results):
    res = _take(results, 7)
    status = pm.PostureStatus(int(res.status))
    assert status != pm.PostureStatus.SUCCESS and status != pm.PostureStatus.RUNNING
    assert not bool(res.success)
    assert int(res.stance.surface[3]) == FLOOR, "a failed call leaves the stance unchanged"
    np.testing.assert_array_equal(res.stance.feet, STANCE.feet)
    assert int(res.qp_solves) <= 2 * PARAMS.max_attempts
    assert np.all(np.isfinite(np.asarray(res.trajectory)))


def test_a_lane_does_not_depend_on_its_batch(results):
    """Under vmap the while_loop runs until the slowest lane ends, finished lanes masked.
    A call in the mixed batch must equal the same call in a batch of copies of itself
    (where every lane ends together, as an unbatched call would): the same statuses,
    counters and, to round-off, the same motion. Same shapes, so no second compile."""
    for i in (1, 7):
        alone = _take(pm.expand(PROBLEM, *_batch([CALLS[i]] * len(CALLS))), 0)
        mixed = _take(results, i)
        for name in ("status", "length", "stage", "qp_solves", "backoffs", "stage_steps"):
            np.testing.assert_array_equal(getattr(alone, name), getattr(mixed, name), err_msg=name)
        for a, b in zip(jax.tree.leaves(alone), jax.tree.leaves(mixed)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def _first_qp(problem, nearest):
    """QP (6)'s q̇ (B, 25) at each of CALLS' start, lifting and placing, with the nearest
    collision rows or all of them in it."""
    import dataclasses

    from vfi_jax import constraints as C
    from vfi_jax import qp
    from vfi_jax.posture import generator as gen
    from vfi_jax.posture.rows import configuration_limits, stage_rows
    from vfi_jax.posture.stages import task

    p = problem.params

    def one(q, stance, foot, surface, stage):
        call = prepare(problem, stance, foot, surface)
        s = dataclasses.replace(gen.initial_state(problem, call, q), stage=stage)
        rows, _, _, inside = stage_rows(problem, call, s.q, s.kin, s.jac, stage, nearest=nearest)
        J, e, _ = task(problem, call, s.q, s.kin, s.jac, stage, inside, p.tau_eta / s.tau)
        lo, hi = C.velocity_bounds(s.q, *configuration_limits(problem.robot), p.eta_d, p.b_d)
        qd = qp.solve_posture_qp(J, e, p.lam, p.alpha, rows.W, rows.w, rows.s_max, lo, hi,
                                 *C.unit_quaternion(s.q)).qd
        return qd, (J, e, rows.W, rows.w, rows.s_max)

    q, st, feet, surf = _batch(CALLS)
    batched = jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, None)))  # one compile for both stages
    out = [batched(q, st, feet, surf, stage) for stage in (0, 3)]
    return jax.tree.map(lambda *a: np.concatenate([np.asarray(x) for x in a]), *out)  # LIFT, then PLACE


@pytest.mark.slow  # ~35 s alone, 70 s beside another worker (two compiles of the first QP); CI's budget
def test_the_nearest_collision_rows_give_the_qp_of_all_rows():
    """QP (6) keeps the rows (8) of the ``collision_rows`` nearest (point, face) pairs (64 of
    the wall scene's 100) and the validity check all of them; the rows it drops are far from
    their boundaries, so at the start of every call, lifting and placing, its q̇ satisfies
    every row and is optimal for the QP with all of them. (Whole plans: RESULTS.md, "The collision
    rows in the QP"; whole calls: the slow test below.)"""
    import dataclasses

    every = dataclasses.replace(PROBLEM, params=dataclasses.replace(PROBLEM.params, collision_rows=0))
    few, (_, _, W_few, _, _) = _first_qp(PROBLEM, True)
    opt, (J, e, W, w, s_max) = _first_qp(every, False)
    assert W.shape[1] - W_few.shape[1] == 100 - PARAMS.collision_rows  # on: 50 points × 2 faces

    def cost(qd):  # (7) with each row's least slack, and how far qd breaks the full rows
        r = np.einsum("bmn,bn->bm", W, qd) - w
        slack = np.maximum(r, 0.0)
        f = (np.sum((np.einsum("bkn,bn->bk", J, qd) + e) ** 2, -1) + PARAMS.lam**2 * np.sum(qd**2, -1)
             + PARAMS.alpha**2 * np.sum(slack**2, -1))
        return f, np.max(r - s_max, -1)

    (f_few, broken), (f_opt, _) = cost(few), cost(opt)
    assert np.all(broken <= 1e-8)  # feasible for every row, the dropped ones too
    # optimal: the objective of the QP with every row, to tests/test_qp.py's gap tolerance
    np.testing.assert_array_less(np.abs(f_few - f_opt) / np.maximum(1.0, np.abs(f_opt)), 1e-7)


@pytest.mark.slow
def test_the_nearest_collision_rows_give_the_calls_of_all_rows(results):
    """The same for whole calls: every call ends as with all rows in the QP, after the same
    QP solves, at the same posture to the QPs' tolerance."""
    import dataclasses

    every = dataclasses.replace(PROBLEM, params=dataclasses.replace(PROBLEM.params, collision_rows=0))
    full = pm.expand(every, *_batch(CALLS))
    for name in ("status", "length", "stage", "qp_solves", "backoffs", "stage_steps"):
        np.testing.assert_array_equal(np.asarray(getattr(full, name)), np.asarray(getattr(results, name)),
                                      err_msg=name)
    np.testing.assert_allclose(np.asarray(full.q), np.asarray(results.q), rtol=0, atol=1e-6)


def test_shifting_stage_moves_the_torso_to_its_place_on_the_guide():
    """With the torso guide 4 cm ahead of the torso, the torso target p* lies there: the
    shifting stage moves the torso to within shift_tol of it with the FOI still down, and
    every sample keeps the constraints (same shapes: the compiled expand is reused)."""
    ahead = jnp.array([0.04, 0.0, 0.0])
    g = PROBLEM.guide
    problem = pm.make_problem(ROBOT, PROBLEM.env, type(g)(g.feet, g.torso + ahead, g.orientation, g.n_feet_waypoints,
                                                          g.n_torso_waypoints, g.n_waypoints), PARAMS)
    res = _take(pm.expand(problem, *_batch([(4, FLOOR, STANCE)] * len(CALLS))), 0)
    assert pm.PostureStatus(int(res.status)) == pm.PostureStatus.SUCCESS, pm.PostureStatus(int(res.status))
    assert int(res.stage_steps[pm.SHIFT]) > 0
    stage = np.asarray(res.trajectory_stage[: int(res.length)])
    traj = np.asarray(res.trajectory[: int(res.length)])
    last_shift = np.flatnonzero(stage == pm.SHIFT)[-1]
    target = np.asarray(Q0[4:7]) + np.asarray(ahead)
    assert np.linalg.norm(traj[last_shift, 4:7] - target) <= PARAMS.shift_tol + 1e-9
    kin = forward_kinematics(ROBOT, jnp.asarray(traj[last_shift]))
    assert np.linalg.norm(np.asarray(kin.feet[4] - STANCE.feet[4])) <= PARAMS.r_sphere + 1e-9, "the FOI is still down"
    _check_trajectory(res, 4, FLOOR)


def test_task_speed_cap_bounds_the_requested_point_velocity(rng):
    """The minimum-norm point velocity ṗ solving ∇x̃·ṗ = −e (lstsq, an oracle) never
    exceeds task_speed after the cap, and an error already under the cap is kept."""
    v = PARAMS.task_speed
    for _ in range(50):
        grad = rng.normal(size=3) * rng.uniform(1e-3, 2.0)
        e = rng.normal() * rng.uniform(1e-4, 5.0)
        capped = float(_capped(jnp.asarray(e), jnp.linalg.norm(grad), v))
        pdot = np.linalg.lstsq(grad[None], np.array([-capped]), rcond=None)[0]
        assert np.linalg.norm(pdot) <= v * (1 + 1e-12)
        if abs(e) / np.linalg.norm(grad) <= v:
            assert capped == e
        else:
            assert np.sign(capped) == np.sign(e) and np.isclose(np.linalg.norm(pdot), v)


def test_constraint_margins_hold_along_a_trajectory_and_catch_a_sunk_torso(results):
    """posture.constraint_margins (the notebook's view of the rows): every group ≤ 0 at
    every accepted sample of the wall call; a torso pushed 12 cm down (trunk below the
    floor, contact feet dragged) makes collision and no-sliding positive."""
    i = 6  # (0, WALL): the call with the most constraint groups in play
    r = _take(results, i)
    T = int(r.length)
    fn = jax.jit(jax.vmap(lambda q, s: pm.constraint_margins(PROBLEM, q, STANCE, 0, WALL, s)))
    sunk = Q0.at[6].add(-0.12)
    m = fn(jnp.concatenate([r.trajectory[:T], sunk[None]]),
           jnp.concatenate([r.trajectory_stage[:T], jnp.array([pm.LIFT])]))
    assert set(m) == set(pm.ROW_GROUPS)
    for name, g in m.items():
        assert np.all(np.asarray(g)[:T] <= 1e-9), name
    bad = {k: v[T:] for k, v in m.items()}
    assert float(bad["collision"][0]) > 0 and float(bad["no_sliding"][0]) > 0


def test_friction_margin_shrinks_the_support_polygons_only_where_friction_holds_the_robot(results):
    """friction_margin κ: a call's support polygons (Π_with, Π_without) come from κ μ. With
    L1 on the wall (the wall call's stance), the wall foot's normal force must be met by
    floor friction, so κ = 0.3 gives a strictly smaller polygon inside κ = 1's; on flat
    ground vertical forces suffice and the polygons are the same."""
    import dataclasses

    wall_stance = _take(results, 6).stance
    assert int(wall_stance.surface[0]) == WALL
    prepare_jit = jax.jit(prepare)
    polys = {}
    for kappa in (1.0, 0.3):
        problem = pm.make_problem(ROBOT, PROBLEM.env, PROBLEM.guide, dataclasses.replace(PARAMS, friction_margin=kappa))
        for name, stance in (("wall", wall_stance), ("flat", STANCE)):
            polys[kappa, name] = prepare_jit(problem, stance, jnp.asarray(3), jnp.asarray(FLOOR)).without_foi
    for name in ("wall", "flat"):
        assert bool(polys[1.0, name].feasible) and bool(polys[0.3, name].feasible), name
    full, tight = polys[1.0, "wall"], polys[0.3, "wall"]
    assert float(tight.area) < 0.95 * float(full.area), (float(tight.area), float(full.area))
    # every vertex of the κ = 0.3 polygon lies inside the κ = 1 polygon
    verts = np.asarray(tight.vertices)[np.asarray(tight.mask)]
    verts = jnp.asarray(np.c_[verts, np.zeros(len(verts))])
    assert np.all(np.asarray(jax.vmap(lambda v: support.com_margin(full, v))(verts)) <= 1e-6)
    np.testing.assert_allclose(float(polys[0.3, "flat"].area), float(polys[1.0, "flat"].area), rtol=1e-6)
