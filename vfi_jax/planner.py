"""Receding-horizon contact planning, RHCP (paper §5.2): the glue of a scenario, the batched
posture generator and the search rule (:mod:`vfi_jax.search`) → a :class:`~vfi_jax.plan.Plan`.

From the current node (a stance and its witness posture) the planner expands every
(foot, surface) pair within reach, with one batched :func:`vfi_jax.posture.expand` call
per layer (all parents of the layer together), down to the horizon k. The horizon node
whose witness posture has the lowest potential Φ wins; the first step of its branch is
executed; the search repeats from there (subtrees already expanded are reused). The rule
— progress, deepening, sidestep, back up — and how a search ends are those of
:func:`vfi_jax.search.search` (its module docstring; docs/planner.md).

Potential of a node (m): Φ = Σ_feet L_f + w_t L_torso, where L is the remaining length of
a guide polyline from the point (the foot centre of the stance, the witness torso
position): the distance to its closest point plus the arc length from there to the end.
With ``balance_weight`` w_b > 0, Φ += w_b · how far (m) the witness CoM lies outside the
support polygon of the stance's feet other than its slowest one (:func:`add_balance_term`).

The goal: the torso within ``tolerance`` of the goal position horizontally, and within
``height_tolerance`` vertically where the scenario gives one; every foot in contact. The
budgets: ``max_steps`` moves (``STEP_LIMIT``), ``max_posture_calls`` (``CALL_LIMIT``,
checked between layers) and ``timeout_s`` of wall clock, not counting the compiles of the
expand call (``TIMEOUT``; checked between layers and between the batches of a layer).
Lifting and placing a foot counts as two stance changes, as in the paper.

A node's stance is a *stance dict* of NumPy arrays (a :class:`~vfi_jax.posture.Stance`
off the device): ``feet`` (6, 3) foot centres (m), ``normals`` (6, 3) outward unit normals,
``in_contact`` (6,) bool, ``surface`` (6,) int (index into the scenario's surfaces, -1 none).

:func:`plan` takes a loaded :class:`~vfi_jax.scenario.Scenario`; names and paths are
resolved at the edge (``vfi_jax.plan``, the CLI).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import machine
from vfi_jax import posture as pm
from vfi_jax import scenario as scm
from vfi_jax.plan import Plan
from vfi_jax.robot import forward_kinematics
from vfi_jax.search import Move, Node, PlanStatus, search
from vfi_jax.support import com_margin, support_polygons


def remaining_length(p, waypoints):
    """Remaining length (m) of the polyline ``waypoints`` (W, 3) from p (3,): distance to
    the closest point plus the arc length from it to the last waypoint."""
    w = np.asarray(waypoints, float)
    if len(w) == 1:
        return float(np.linalg.norm(p - w[0]))
    a, b = w[:-1], w[1:]
    ab = b - a
    L = np.linalg.norm(ab, axis=-1)
    t = np.clip(np.einsum("kj,kj->k", p - a, ab) / np.maximum(L**2, 1e-300), 0.0, 1.0)
    c = a + t[:, None] * ab
    d = np.linalg.norm(c - p, axis=-1)
    k = len(d) - 1 - int(np.argmin(d[::-1]))  # ties → the later segment
    return float(d[k] + (1 - t[k]) * L[k] + L[k + 1:].sum())


_GUIDES: dict[int, tuple] = {}  # id(guide) → (guide, its polylines): see _guide_polylines


def _guide_polylines(g) -> tuple[list[np.ndarray], np.ndarray]:
    """The feet's guide polylines (6 × (W_i, 3)) and the torso's (W, 3) of a guide as NumPy,
    copied from the device once per guide (a node's potential needs them, and a pooled
    round makes tens of thousands of nodes)."""
    hit = _GUIDES.get(id(g))
    if hit is None or hit[0] is not g:
        if len(_GUIDES) >= 256:
            _GUIDES.clear()
        gf, nf = np.asarray(g.feet), np.asarray(g.n_feet_waypoints)
        hit = (g, ([gf[i, : nf[i]] for i in range(len(nf))], np.asarray(g.torso)[: int(g.n_torso_waypoints)]))
        _GUIDES[id(g)] = hit
    return hit[1]


def feet_left(sc: scm.Scenario, feet) -> list[float]:
    """Remaining length (m) of each foot's guide from the stance foot centres ``feet`` (6, 3)."""
    lines, _ = _guide_polylines(sc.guide)
    return [remaining_length(feet[i], lines[i]) for i in range(len(feet))]


def node_potential(sc: scm.Scenario, q, feet) -> float:
    """Φ (m) of a witness posture q (25,) with stance foot centres ``feet`` (6, 3),
    without the balance term (:func:`add_balance_term`)."""
    _, torso = _guide_polylines(sc.guide)
    return sum(feet_left(sc, feet)) + sc.search.torso_weight * remaining_length(np.asarray(q)[4:7], torso)


def slowest_foot(sc: scm.Scenario, stance_np: dict) -> int:
    """The contact foot (an index 0–5) of a stance dict with the most of its guide left
    (remaining length)."""
    left = feet_left(sc, np.asarray(stance_np["feet"]))
    return int(np.argmax(np.where(np.asarray(stance_np["in_contact"]), left, -np.inf)))


@jax.jit
def _coms(robot, q):
    """Whole-body CoM (B, 3) of configurations q (B, 25)."""
    return jax.vmap(lambda x: forward_kinematics(robot, x).com)(q)


@jax.jit
def _feet_and_coms(robot, q):
    """Foot centres (B, 6, 3) and CoM (B, 3) of configurations q (B, 25)."""
    kin = jax.vmap(lambda x: forward_kinematics(robot, x))(q)
    return kin.feet, kin.com


def trajectory_kinematics(robot, q) -> tuple[np.ndarray, np.ndarray]:
    """Foot centres (T, 6, 3) and CoM (T, 3) (m) along a trajectory q (T, 25), computed in
    blocks of 512 samples (the last padded) so that plans of every length share one compile."""
    q = np.asarray(q)
    n, block = len(q), 512
    padded = np.concatenate([q, np.repeat(q[-1:], -n % block, axis=0)])
    parts = [_feet_and_coms(robot, jnp.asarray(padded[k:k + block])) for k in range(0, len(padded), block)]
    return (np.concatenate([np.asarray(f) for f, _ in parts])[:n],
            np.concatenate([np.asarray(c) for _, c in parts])[:n])


_INFEASIBLE = 0.1  # m: the balance term's distance where the other feet cannot hold the robot at all


def add_balance_term(sc: scm.Scenario, nodes: list) -> None:
    """Add Φ's balance term (``search.balance_weight`` w_b) to the potentials of ``nodes``
    (N nodes whose ``data`` has a witness ``q`` (25,) and a stance dict ``stance``): w_b ·
    max(0, d), d the signed distance (m, positive outside) of the witness posture's CoM to
    the support polygon of the stance's contact feet other than its slowest one — how far
    the robot has left the foot it must lift next behind. One batched call, padded to a
    power of two of at least 32 nodes, so that layers and pooled rounds of any size share a
    handful of compiled shapes (a multiple of 32 gave a pool of 256 plans a new shape, and a
    compile, in almost every round: 107 of 389 s on an H100, benchmarks/RESULTS.md)."""
    w = sc.search.balance_weight
    if w == 0 or not nodes:
        return
    n = len(nodes)
    idx = list(range(n)) + [0] * (max(32, 1 << (n - 1).bit_length()) - n)
    st = [nodes[i].data.stance for i in idx]
    feet = np.stack([s["feet"] for s in st])
    normals = np.stack([s["normals"] for s in st])
    contact = np.stack([s["in_contact"] for s in st])
    contact[np.arange(len(idx)), [slowest_foot(sc, s) for s in st]] = False
    assert sc.problem is not None, "a loaded scenario (scenario.with_problem)"
    env, p = sc.problem.env, sc.params
    mu = p.friction_margin * np.asarray(env.friction)[np.clip(np.stack([s["surface"] for s in st]), 0, None)]
    points = feet - np.asarray(sc.robot.foot_radius)[None, :, None] * normals
    com = _coms(sc.robot, jnp.asarray(np.stack([nodes[i].data.q for i in idx])))
    poly = support_polygons(jnp.asarray(points), jnp.asarray(normals), jnp.asarray(contact), jnp.asarray(mu), p.support)
    d = np.where(np.asarray(poly.feasible), np.asarray(com_margin(poly, com)), _INFEASIBLE)
    for node, di in zip(nodes, d[:n]):
        node.potential += w * max(0.0, float(di))


def stance_key(stance_np: dict, resolution: float = 0.005):
    """A hashable identity of a stance dict: its surfaces (6,) and foot centres (6, 3) on a
    ``resolution`` grid (m)."""
    return (tuple(np.asarray(stance_np["surface"]).tolist()),
            tuple(np.round(np.asarray(stance_np["feet"]) / resolution).astype(int).ravel().tolist()))


def candidate_pairs(sc: scm.Scenario, feet) -> list[tuple[int, int]]:
    """(foot, surface) pairs worth a posture call from stance foot centres ``feet``
    (6, 3): the patch's closest point lies within ``search.reach`` of the foot."""
    pairs = []
    for f, p in enumerate(np.asarray(feet)):
        near = np.linalg.norm(scm.closest_on_patches(p, sc.surfaces) - p, axis=-1) <= sc.search.reach
        pairs += [(f, int(s)) for s in np.flatnonzero(near)]
    return pairs


def _stance_np(st: pm.Stance) -> dict:
    """The stance dict of a Stance (its arrays as NumPy)."""
    return {k: np.asarray(getattr(st, k)) for k in ("feet", "normals", "in_contact", "surface")}


def _stack_stances(stances: list) -> pm.Stance:
    """B stance dicts → one batched Stance (leading axis B)."""
    return pm.Stance(**{k: jnp.asarray(np.stack([s[k] for s in stances])) for k in stances[0]})


_COMPILED: dict = {}


def _compiled_expand(problem, batch, example, mixed: bool = False):
    """AOT-compiled ``posture.expand`` (``mixed``: ``posture.expand_mixed_jit``, ``problem``
    stacked) for this problem's shapes and a batch size (cached across plans in the
    process); returns (function, compile seconds)."""
    key = _expand_key(problem, batch, mixed)
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    _check_memory_maps(jax.default_backend())
    t = time.perf_counter()
    fn = (pm.expand_mixed_jit if mixed else pm.expand_jit).lower(problem, *example).compile()
    _COMPILED[key] = fn
    return fn, time.perf_counter() - t


MAPS_PER_COMPILE = 11_000  # memory maps one CPU compile of expand may add (measured: 5,300 to 10,400)


def _check_memory_maps(backend: str) -> None:
    """Make room for one more CPU compile under the kernel's limit on a process's memory maps
    (``machine.memory_maps``), whose breach kills the process in LLVM: near the limit, drop this
    process's compiled expand calls and JAX's caches (they compile again when next used); if
    that is not enough, raise a clear RuntimeError."""
    maps = machine.memory_maps() if backend == "cpu" else None
    if maps is None or maps[0] + MAPS_PER_COMPILE <= maps[1]:
        return
    _COMPILED.clear()
    jax.clear_caches()
    gc.collect()
    maps = machine.memory_maps()
    if maps is not None and maps[0] + MAPS_PER_COMPILE > maps[1]:
        raise RuntimeError(
            f"this process holds {maps[0]:,} memory maps of the {maps[1]:,} the kernel allows (vm.max_map_count), "
            f"and compiling one more posture call on the CPU adds up to {MAPS_PER_COMPILE:,}: raise the limit "
            "(sudo sysctl -w vm.max_map_count=1048576) or plan fewer scenarios or batch sizes in one process "
            "(docs/installation.md)")


def _expand_key(problem, batch: int, mixed: bool):
    leaves = jax.tree.leaves(problem)
    return jax.tree.structure(problem), tuple((l.shape, l.dtype) for l in leaves), batch, mixed


def is_compiled(sc: scm.Scenario, batch: int, stacked: pm.Problem | None = None) -> bool:
    """Whether :func:`compile_expand` with these arguments has nothing left to do."""
    return _expand_key(sc.problem if stacked is None else stacked, batch, stacked is not None) in _COMPILED


def compile_expand(sc: scm.Scenario, batch: int, stacked: pm.Problem | None = None) -> float:
    """Compile (and cache, as :func:`expand_layer` does) the expand call of ``sc``'s problem
    (or, given ``stacked``, the mixed expand call of those problems, ``sc`` one of them) for
    batches of ``batch`` calls, ahead of planning. Returns the compile time (s; 0 if it was
    compiled already)."""
    q = scm.start_configuration(sc, None)
    st = _stance_np(scm.start_stance(sc, q))
    args = (jnp.asarray(np.repeat(q[None], batch, 0)), _stack_stances([st] * batch), jnp.zeros(batch, jnp.int32),
            jnp.zeros(batch, jnp.int32))
    if stacked is not None:
        return _compiled_expand(stacked, batch, (jnp.zeros(batch, jnp.int32), *args), mixed=True)[1]
    return _compiled_expand(sc.problem, batch, args)[1]


@dataclass
class Counters:
    """A plan's work (mutable, filled as it plans): posture calls, QP solves, compile time (s)."""

    posture_calls: int = 0
    qp_solves: int = 0
    compile_s: float = 0.0


def expand_layer(sc: scm.Scenario, q, stances: list, pairs: list, counters: Counters | None = None,
                 deadline: float = float("inf"), clock: Callable[[], float] = time.perf_counter,
                 batch: int | None = None, mixed: tuple | None = None):
    """Solve posture calls (parent, foot, surface) of one layer in fixed-size batches.

    Args: q (P, 25) parent witness postures; ``stances`` P dicts of stance arrays;
    ``pairs`` list of (parent index, foot, surface); ``deadline`` a ``clock()`` value
    after which no further batch is started. Returns the ``PostureResult`` of
    every pair as NumPy arrays with leading axis len(pairs), or None if the deadline
    stopped the layer (the calls made are still counted). Batches are padded to ``batch``
    calls (default ``search.batch_size``) with copies of the first call, so one compiled
    function serves every layer; a row's result does not depend on the batch size.
    ``mixed`` = (stacked problems, ``which`` (len(pairs),) int): the calls belong to several
    problems of ``sc``'s shape (``posture.expand_mixed_jit``), ``which`` naming each one's.
    """
    B = batch or sc.search.batch_size
    n = len(pairs)
    n_pad = -n % B
    idx = [p[0] for p in pairs] + [pairs[0][0]] * n_pad
    feet = np.array([p[1] for p in pairs] + [pairs[0][1]] * n_pad, np.int32)
    surf = np.array([p[2] for p in pairs] + [pairs[0][2]] * n_pad, np.int32)
    qs = np.asarray(q)[idx]
    st = [stances[i] for i in idx]
    problem = sc.problem if mixed is None else mixed[0]
    if mixed is not None:
        which = np.concatenate([np.asarray(mixed[1], np.int32), np.full(n_pad, mixed[1][0], np.int32)])
    outs = []
    for k in range(0, n + n_pad, B):
        if k > 0 and clock() > deadline:
            return None
        args: tuple = (jnp.asarray(qs[k:k + B]), _stack_stances(st[k:k + B]), jnp.asarray(feet[k:k + B]),
                       jnp.asarray(surf[k:k + B]))
        if mixed is not None:
            args = (jnp.asarray(which[k:k + B]), *args)
        fn, c = _compiled_expand(problem, B, args, mixed is not None)
        out = jax.tree.map(np.asarray, fn(problem, *args))
        outs.append(out)
        if counters is not None:
            counters.compile_s += c
            real = min(B, n - k)  # padding copies are not calls
            counters.posture_calls += real
            counters.qp_solves += int(out.qp_solves[:real].sum())
    return jax.tree.map(lambda *a: np.concatenate(a)[:n], *outs)


@dataclass
class _Step:
    """Data of a posture-planner node: the stance, the witness posture and the motion
    from the parent (None at the root)."""

    q: np.ndarray
    stance: dict
    foot: int = -1
    surface: int = -1
    trajectory: np.ndarray | None = None
    stage: np.ndarray | None = None


def _node(sc, q, stance, parent=None, step=None):
    return Node(
        key=stance_key(stance), potential=node_potential(sc, q, stance["feet"]),
        data=step or _Step(q=np.asarray(q), stance=stance), parent=parent,
        depth=0 if parent is None else parent.depth + 1,
    )


def layer_pairs(sc: scm.Scenario, nodes: list) -> list[tuple[int, int, int]]:
    """The posture calls (node index, foot, surface) that expand ``nodes`` (one layer)."""
    return [(i, f, s) for i, n in enumerate(nodes) for f, s in candidate_pairs(sc, n.data.stance["feet"])]


def attach_children(sc: scm.Scenario, nodes: list, pairs: list, res, balance: bool = True) -> None:
    """Set the children of ``nodes`` from the results ``res`` of their posture calls
    ``pairs`` (:func:`layer_pairs`, :func:`expand_layer`; None: the deadline stopped the
    layer, and the nodes stay unexpanded): a node per successful call, with the balance
    term added over all the layer's children at once — unless ``balance`` is False, for a
    caller that adds it over the children of many layers in one call (the pool)."""
    if res is None:
        for n in nodes:
            n.children = None
        return
    for n in nodes:
        n.children = []
    for j, (i, f, s) in enumerate(pairs):
        if not res.success[j]:
            continue
        L = int(res.length[j])
        stance = {k: getattr(res.stance, k)[j] for k in ("feet", "normals", "in_contact", "surface")}
        step = _Step(q=res.q[j], stance=stance, foot=f, surface=s,
                     trajectory=res.trajectory[j, :L], stage=res.trajectory_stage[j, :L])
        nodes[i].children.append(_node(sc, res.q[j], stance, nodes[i], step))
    if balance:
        add_balance_term(sc, [c for n in nodes for c in n.children])


def _posture_expander(sc: scm.Scenario, counters: Counters, deadline: float = float("inf"),
                      clock: Callable[[], float] = time.perf_counter):
    """The search's ``expand`` for posture calls. Past ``deadline`` (a ``clock()`` value)
    a layer stops between batches and its nodes stay unexpanded; the search then ends
    with ``TIMEOUT``."""

    def expand(nodes):
        pairs = layer_pairs(sc, nodes)
        if not pairs:
            for n in nodes:
                n.children = []
            return
        res = expand_layer(sc, np.stack([n.data.q for n in nodes]), [n.data.stance for n in nodes], pairs, counters,
                           deadline, clock)
        attach_children(sc, nodes, pairs, res)
    return expand


def goal_error(sc: scm.Scenario, q) -> tuple[float, float]:
    """(horizontal, vertical) distance (m) of the torso of q (25,) from the goal position."""
    d = np.asarray(q)[4:7] - sc.goal
    return float(np.linalg.norm(d[:2])), float(abs(d[2]))


def goal_test(sc: scm.Scenario):
    """The search's ``is_goal``: the node's torso within the goal tolerances, every foot in contact."""
    def goal(node):
        horizontal, vertical = goal_error(sc, node.data.q)
        high = sc.goal_height_tolerance
        return bool(horizontal <= sc.goal_tolerance and (high is None or vertical <= high)
                    and np.all(node.data.stance["in_contact"]))
    return goal


def plan(sc: scm.Scenario, seed: int = 0, horizon: int | None = None, progress=None, **overrides) -> Plan:
    """Plan the loaded scenario ``sc`` from the start drawn with ``seed``. ``horizon``
    (1 to ``scenario.MAX_HORIZON``) and other ``SearchSettings`` fields given as keywords override the
    scenario's. ``progress(info: dict)`` is called after every executed step. Returns a
    :class:`Plan` (its ``status`` says how it ended; planning never raises on failure to
    plan). Raises ``TypeError`` unless ``sc`` is a :class:`~vfi_jax.scenario.Scenario`
    (``vfi_jax.plan`` also takes a built-in name or a YAML path) and ``ValueError`` on a
    horizon outside 1 to ``MAX_HORIZON`` or an unknown ``target``."""
    if not isinstance(sc, scm.Scenario):
        raise TypeError(f"planner.plan: expected a loaded Scenario, got {type(sc).__name__} "
                        "(vfi_jax.plan also takes a built-in name or a YAML path)")
    sc = settle(sc, horizon, overrides)
    root, counters, on_move, budget, t0 = start(sc, seed, progress)
    s = sc.search

    def clock():  # planning time: the timeout does not count compiling the expand call
        return time.perf_counter() - counters.compile_s

    deadline = clock() + s.timeout_s
    trace = search(root, _posture_expander(sc, counters, deadline, clock), goal_test(sc), s.horizon, s.progress_tol,
                   s.max_backups, s.max_steps, s.timeout_s, on_move, budget, s.deepening, clock, s.target)
    wall = time.perf_counter() - t0
    return assemble(sc, seed, root, trace, counters, wall)


def settle(sc: scm.Scenario, horizon: int | None, overrides: dict) -> scm.Scenario:
    """``sc`` with the ``horizon`` and ``SearchSettings`` ``overrides`` of :func:`plan`
    applied and checked; deepening cut to ``MAX_HORIZON`` layers in all."""
    if horizon is not None:
        overrides = {**overrides, "horizon": horizon}
    if overrides:
        sc = scm.with_search(sc, **overrides)
    if not 1 <= sc.search.horizon <= scm.MAX_HORIZON:
        raise ValueError(f"horizon: expected 1–{scm.MAX_HORIZON}, got {sc.search.horizon}")
    if sc.search.horizon + sc.search.deepening > scm.MAX_HORIZON:  # never deeper than MAX_HORIZON layers in all
        sc = scm.with_search(sc, deepening=scm.MAX_HORIZON - sc.search.horizon)
    return sc


def start(sc: scm.Scenario, seed: int, progress=None, info: dict | None = None, balance: bool = True):
    """What the search of a plan from ``seed`` starts from: (the root node, the plan's
    counters, ``on_move`` — which calls ``progress(info)`` after every step, ``info``
    holding the given fields too —, the call budget or None, and t0, the
    ``time.perf_counter()`` the plan's wall time and ``elapsed_s`` count from). With
    ``balance`` False the root's potential lacks its balance term, for a caller that adds it
    over many roots in one call (:func:`add_balance_term`; the pool)."""
    q0 = scm.start_configuration(sc, seed)
    root = _node(sc, q0, _stance_np(scm.start_stance(sc, q0)))
    if balance:
        add_balance_term(sc, [root])
    counters = Counters()
    t0 = time.perf_counter()
    moves_done = []

    def on_move(a, b, kind):
        moves_done.append((a, b, kind))
        if progress is not None:
            progress({**(info or {}), "step": len(moves_done), "move": kind.name, "potential": b.potential,
                      "root_potential": root.potential, "posture_calls": counters.posture_calls,
                      "elapsed_s": time.perf_counter() - t0})

    limit = sc.search.max_posture_calls
    budget = None if limit is None else (lambda: counters.posture_calls >= limit)
    return root, counters, on_move, budget, t0


def assemble(sc, seed, root, trace, counters, wall) -> Plan:
    """The :class:`Plan` of a finished search: the executed steps' trajectories (a back-up
    retraces its node's own step backwards), witnesses, stances and the plan.json fields."""
    robot = sc.robot
    radius = np.asarray(robot.foot_radius)
    qs, steps, stages = [root.data.q[None]], [np.zeros(1, int)], [np.zeros(1, int)]
    witness, foi, soi, kinds = [], [], [], []
    stances = [root.data.stance]
    for k, (a, b, kind) in enumerate(trace.moves):
        if kind == Move.BACKUP:  # retrace a's own step backwards
            traj, stage, foot, surf = a.data.trajectory[::-1], a.data.stage[::-1], a.data.foot, a.data.surface
        else:
            traj, stage, foot, surf = b.data.trajectory, b.data.stage, b.data.foot, b.data.surface
        qs.append(traj[1:])
        steps.append(np.full(len(traj) - 1, k))
        stages.append(stage[1:])
        witness.append(b.data.q)
        foi.append(foot)
        soi.append(surf)
        kinds.append(int(kind))
        stances.append(b.data.stance)
    q = np.concatenate(qs)
    feet, com = trajectory_kinematics(robot, q)
    st = {k: np.stack([s[k] for s in stances]) for k in stances[0]}
    final = trace.moves[-1][1] if trace.moves else root
    nq = q.shape[1]
    meta = {
        "scenario": sc.name, "scenario_source": sc.source, "preset": sc.preset,
        "preset_source": sc.preset_source, "seed": seed,
        "horizon": sc.search.horizon,
        "deepening": sc.search.deepening, "target": sc.search.target,
        "balance_weight": sc.search.balance_weight,
        "status": trace.status.name, "reached_goal": trace.status == PlanStatus.REACHED_GOAL,
        "n_steps": len(trace.moves), "n_stance_changes": 2 * len(trace.moves),
        "n_backups": sum(1 for m in trace.moves if m[2] == Move.BACKUP),
        "n_sidesteps": sum(1 for m in trace.moves if m[2] == Move.SIDESTEP),
        "planning_time_s": wall, "compile_time_s": counters.compile_s,
        "n_posture_calls": counters.posture_calls, "n_qp_solves": counters.qp_solves,
        "n_layers": trace.layers, "friction": [float(s.friction) for s in sc.surfaces],
        "sliding_radius": sc.params.r_sphere, "mass": float(np.sum(robot.body_mass)),
        "surface_names": list(sc.surface_names), "leg_names": list(robot.leg_names),
        "goal": np.asarray(sc.goal).tolist(), "goal_tolerance": sc.goal_tolerance,
        "goal_height_tolerance": sc.goal_height_tolerance,
        "final_goal_error": goal_error(sc, final.data.q)[0], "final_height_error": goal_error(sc, final.data.q)[1],
        "start_potential": root.potential, "final_potential": final.potential,
        "search": dict(sc.search.__dict__), "qp_backend": sc.params.qp_backend,
        "versions": machine.versions(), "device": machine.device(),
        "dtype": str(q.dtype),
    }
    return Plan(
        q=q, step=np.concatenate(steps), stage=np.concatenate(stages), foot_positions=feet,
        com=com, witness_q=np.asarray(witness).reshape(-1, nq), foot_of_interest=np.asarray(foi, int),
        surface_of_interest=np.asarray(soi, int), move=np.asarray(kinds, int),
        stance_points=st["feet"] - radius[None, :, None] * st["normals"], stance_in_contact=st["in_contact"],
        stance_surface=st["surface"], stance_normals=st["normals"], meta=meta,
    )
